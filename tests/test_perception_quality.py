"""Ground-truth grasp checks (MeshTruth) on analytic box grasps."""

import numpy as np
import pytest

from gamma.grasps import GraspSet, GripperModel
from gamma.grasps.symmetry import grasp_rotation_angle
from gamma.perception import shapes
from gamma.perception.quality import MeshTruth


def _topdown(closing_angle_deg, z=0.05, depth=0.02, width=0.06, x=0.0):
    """A top-down grasp over the box centre; closing axis turned about world z."""
    t = np.radians(closing_angle_deg)
    a = np.array([0.0, 0.0, -1.0])
    b = np.array([np.cos(t), np.sin(t), 0.0])
    R = np.stack([a, b, np.cross(a, b)], axis=1)
    return GraspSet.from_matrices(R[None], [[x, 0.0, z]], [1.0], widths=[width],
                                  depths=[depth])


@pytest.fixture(scope="module")
def box_truth():
    # 4 cm along x, 6 cm along y, 5 cm tall, on the table.
    return MeshTruth(shapes.box([0.04, 0.06, 0.05]))


def test_aligned_grasps_are_antipodal(box_truth):
    for angle, width in ((0, 0.05), (90, 0.07)):
        t = box_truth.check(_topdown(angle, width=width))
        assert t.antipodal[0] and t.collision_free[0]
        assert t.contact_angle_deg[0] < 5.0   # the top face's edge blends in a little
    t = box_truth.check(_topdown(0, width=0.05))
    assert t.contact_width[0] == pytest.approx(0.04, abs=1e-3)


def test_turned_grasps_fail_by_friction(box_truth):
    ok = box_truth.check(_topdown(15, width=0.07)).antipodal[0]     # inside atan(0.4) = 21.8
    bad = box_truth.check(_topdown(35, width=0.08)).antipodal[0]
    assert ok and not bad
    assert box_truth.check(_topdown(35, width=0.08), friction=1.0).antipodal[0]


def test_collisions(box_truth):
    # Opening narrower than the box: the fingers are inside it.
    assert not box_truth.check(_topdown(0, width=0.03)).collision_free[0]
    # Fingers reaching below the table.
    assert not box_truth.check(_topdown(0, z=0.01, depth=0.02, width=0.05)).collision_free[0]
    # Too wide for the gripper: not antipodal within its range.
    wide = MeshTruth(shapes.box([0.1, 0.1, 0.05]))
    assert not wide.check(_topdown(0, width=0.085), GripperModel()).antipodal[0]


def test_rotation_angle_is_half_turn_symmetric():
    R = _topdown(0).rotations[0]
    flip = R @ np.diag([1.0, -1.0, -1.0])
    assert grasp_rotation_angle(R, flip) == pytest.approx(0.0, abs=1e-7)
    turned = _topdown(40).rotations[0]
    assert np.degrees(grasp_rotation_angle(R, turned)) == pytest.approx(40.0, abs=1e-6)
