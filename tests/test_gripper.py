"""GripperModel: dimensions, boxes and outline in the GraspNet gripper frame."""

import numpy as np
import pytest

from gamma.grasps import GripperModel


def test_defaults_are_a_common_parallel_gripper():
    g = GripperModel()
    assert 0.08 <= g.max_width <= 0.10
    assert g.finger_thickness == g.finger_width
    assert g.min_width < g.max_width


def test_boxes_layout():
    g = GripperModel()
    w, d = 0.05, 0.02
    lower, upper = g.boxes(w, d)
    # Left finger on -y, right finger on +y, both ending at the tip x = depth and starting
    # finger_depth behind it; the palm behind the fingers spanning both.
    np.testing.assert_allclose(upper[:2, 0], d)
    np.testing.assert_allclose(lower[:2, 0], d - g.finger_depth)
    np.testing.assert_allclose([upper[0, 1], lower[1, 1]], [-w / 2, w / 2])
    np.testing.assert_allclose([lower[0, 1], upper[1, 1]],
                               [-w / 2 - g.finger_width, w / 2 + g.finger_width])
    np.testing.assert_allclose(upper[2, 0], d - g.finger_depth)
    np.testing.assert_allclose(upper[2, 0] - lower[2, 0], g.palm_depth)
    np.testing.assert_allclose(upper[:, 2] - lower[:, 2], g.finger_height)
    assert np.all(upper > lower)


def test_outline_is_closed_and_inside_boxes():
    g = GripperModel()
    line = g.outline(0.04, 0.03)
    np.testing.assert_allclose(line[0], line[-1])
    lower, upper = g.boxes(0.04, 0.03)
    assert np.all(line[:, :2] >= lower.min(0)[:2] - 1e-12)
    assert np.all(line[:, :2] <= upper.max(0)[:2] + 1e-12)


@pytest.mark.parametrize("kwargs", [{"max_width": 0}, {"finger_depth": -1.0},
                                    {"min_width": 0.2}, {"palm_depth": float("nan")}])
def test_bad_dimensions_raise(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        GripperModel(**kwargs)


def test_bad_box_arguments_raise():
    with pytest.raises(ValueError, match="width"):
        GripperModel().boxes(-0.01, 0.02)
