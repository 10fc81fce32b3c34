"""Gaze-test camera mounts in the grasp frame (gamma.sim.tasks.gaze_mounts)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gamma.sim.tasks.gaze_mounts import GazeMount, habitat_fetch_mounts, perception_mount


def test_habitat_fetch_camera_analytic():
    """Habitat's arm camera: look_at((0,0,.1), (.1,0,0), up y) then R_y(-90) R_z(90); its
    optical axis (-z) comes out as (1, 0, 1)/sqrt(2) of gripper_link (scipy composes the same
    rotations independently)."""
    as_defined, look_at, ee_relative = habitat_fetch_mounts(0.0)
    r = np.sqrt(0.5)
    # look_at columns: right = (r, 0, r), up = (0, 1, 0), backward = (-r, 0, r)
    L = np.array([[r, 0, -r], [0, 1, 0], [r, 0, r]])
    R = L @ Rotation.from_euler("y", -90, degrees=True).as_matrix() \
        @ Rotation.from_euler("z", 90, degrees=True).as_matrix()
    np.testing.assert_allclose(as_defined.axis, -R[:, 2], atol=1e-12)
    np.testing.assert_allclose(as_defined.axis, [r, 0, r], atol=1e-12)
    np.testing.assert_allclose(look_at.axis, [r, 0, -r], atol=1e-12)
    np.testing.assert_allclose(as_defined.position, [0, 0, 0.1])
    # relative to Habitat's ee point (0.08, 0, 0): 12.8 cm away, 6.3 degrees off its axis
    d, a = ee_relative.errors([0.0, 0.0, 0.0])
    assert d[0] == pytest.approx(math.hypot(0.08, 0.1))
    assert a[0] == pytest.approx(math.degrees(math.atan2(0.1, 0.08) - math.pi / 4))
    # as defined, it looks 96 degrees away from Habitat's own ee point
    d, a = as_defined.errors([0.08, 0.0, 0.0])
    assert a[0] == pytest.approx(math.degrees(math.acos((0.08 - 0.1) * r / math.hypot(0.08, 0.1))))


def test_habitat_mounts_shift_with_the_grasp_point():
    a0, _, c0 = habitat_fetch_mounts(0.0)
    a1, _, c1 = habitat_fetch_mounts(0.02)
    np.testing.assert_allclose(a1.position, a0.position - [0.02, 0, 0])
    np.testing.assert_allclose(c1.position, c0.position)  # placed relative to the ee point
    np.testing.assert_allclose(a1.axis, a0.axis)


@pytest.mark.parametrize("robot", ["fetch", "b1z1"])
def test_perception_mount_aims_at_the_grasp_point(robot):
    m = perception_mount(robot)
    assert np.linalg.norm(m.axis) == pytest.approx(1.0)
    d, a = m.errors(np.zeros(3))
    assert a[0] < 1e-3 and 0.08 < d[0] < 0.15  # behind the grasp point, aimed at it
    assert m.position[0] < 0  # behind the grasp point along the approach


def test_errors_batched_and_degrees():
    m = GazeMount("t", np.zeros(3), np.array([1.0, 0, 0]), "test")
    d, a = m.errors([[0.1, 0, 0], [0, 0.2, 0], [0.1, 0.1, 0]])
    np.testing.assert_allclose(d, [0.1, 0.2, math.hypot(0.1, 0.1)])
    np.testing.assert_allclose(a, [0.0, 90.0, 45.0])
    # GazeSR of the mount: 15 cm and 10 degrees, strict
    g = [[0.1, 0, 0], [0.16, 0, 0], [0.1, 0.1 * math.tan(math.radians(9.9)), 0],
         [0.1, 0.1 * math.tan(math.radians(10.1)), 0]]
    assert m.passes(g).tolist() == [True, False, True, False]
