"""Gripper outlines: analytic geometry, and drawing onto a real matplotlib axes."""

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

from gamma.geometry import quat_from_axis_angle
from gamma.grasps import GraspSet
from gamma.plotting import draw_grasps, gripper_outlines
from gamma.plotting.grasps import FINGER_DEPTH, PALM_OFFSET, STEM


def test_identity_grasp_outline():
    g = GraspSet([[1.0, 0, 0, 0]], [[0.1, 0.2, 0.3]], [1.0], widths=[0.06])
    seg = gripper_outlines(g)[0] - [0.1, 0.2, 0.3]
    np.testing.assert_allclose(seg[0], [[FINGER_DEPTH, -0.03, 0], [-PALM_OFFSET, -0.03, 0]])
    np.testing.assert_allclose(seg[1], [[-PALM_OFFSET, -0.03, 0], [-PALM_OFFSET, 0.03, 0]])
    np.testing.assert_allclose(seg[3], [[-PALM_OFFSET, 0, 0], [-PALM_OFFSET - STEM, 0, 0]])


def test_outline_rotates_with_the_grasp():
    # 90 deg about z: the approach axis (x) becomes world +y
    q = quat_from_axis_angle([0, 0, 1.0], math.pi / 2)
    g = GraspSet([q], [[0, 0, 0]], [1.0])
    seg = gripper_outlines(g)[0]
    stem = seg[3][1] - seg[3][0]
    np.testing.assert_allclose(stem, [0, -STEM, 0], atol=1e-12)


def test_draw_grasps_colours_by_value():
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    g = GraspSet(np.tile([1.0, 0, 0, 0], (3, 1)), np.zeros((3, 3)), [0.1, 0.5, 0.9])
    lines = draw_grasps(ax, g)
    assert len(lines.get_array()) == 12  # 4 segments per grasp
    assert lines.norm.vmin == pytest.approx(0.1) and lines.norm.vmax == pytest.approx(0.9)
    assert draw_grasps(ax, GraspSet.empty()) is None
    with pytest.raises(ValueError, match="values"):
        draw_grasps(ax, g, values=[1.0])
    plt.close(fig)
