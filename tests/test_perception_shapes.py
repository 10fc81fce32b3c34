"""Test shapes: the documented resting pose, sizes and the lying capsule's geometry."""

import numpy as np
import pytest

from gamma.perception import shapes


@pytest.mark.parametrize("family", shapes.FAMILIES)
def test_every_family_rests_on_the_plane_centred_and_fits_the_gripper(family):
    rng = np.random.default_rng(5)
    for _ in range(8):
        m = shapes.random_shape(family, rng)
        lo, hi = m.bounds
        assert m.is_watertight and m.is_convex
        assert lo[2] == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-12)
        ext = hi - lo
        assert 0.029 < ext.max() < 0.125
        # the narrowest horizontal width: a side the 8.5 cm gripper can close across
        theta = np.linspace(0, np.pi, 180, endpoint=False)
        widths = np.ptp(m.vertices[:, :2] @ np.stack([np.cos(theta), np.sin(theta)]), axis=0)
        assert widths.min() < 0.071  # 7 cm, up to the 1-degree sampling of directions


def test_a_capsule_lies_on_its_side_along_its_heading():
    r, length = 0.02, 0.09
    for yaw in (0.0, np.pi / 3):
        m = shapes.capsule(r, length, yaw)
        v = np.asarray(m.vertices)
        axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        side = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        assert np.ptp(v @ axis) == pytest.approx(length, abs=1e-9)
        assert np.ptp(v @ side) == pytest.approx(2 * r, abs=1e-9)
        assert np.ptp(v[:, 2]) == pytest.approx(2 * r, abs=1e-9)
        # every vertex on the analytic surface: distance to the axis segment equals r
        c = np.array([0.0, 0.0, r])
        t = np.clip((v - c) @ axis, -(length / 2 - r), length / 2 - r)
        d = np.linalg.norm(v - c - t[:, None] * axis, axis=1)
        np.testing.assert_allclose(d, r, atol=1e-9)
    with pytest.raises(ValueError, match="radius, length"):
        shapes.capsule(0.03, 0.05)
