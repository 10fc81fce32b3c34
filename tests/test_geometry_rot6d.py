"""gamma.geometry.rot6d: the continuous 6D representation (Zhou et al., CVPR 2019), both ways."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gamma.geometry import conventions as conv
from gamma.geometry import rot6d
from gamma.geometry.rotations import quat_angle, quat_canonical

DTYPES = [np.float32, np.float64]
ATOL = {np.float32: 1e-5, np.float64: 1e-12}


def _scipy_rotations(n: int, seed: int) -> Rotation:
    return Rotation.random(n, random_state=seed)


@pytest.mark.parametrize("dtype", DTYPES)
def test_matrix_to_rot6d_is_first_two_columns(dtype):
    R = _scipy_rotations(12, 0).as_matrix().astype(dtype).reshape(3, 4, 3, 3)
    r6 = rot6d.matrix_to_rot6d(R)
    assert r6.shape == (3, 4, 6) and r6.dtype == dtype
    np.testing.assert_array_equal(r6[..., :3], R[..., :, 0])
    np.testing.assert_array_equal(r6[..., 3:], R[..., :, 1])


@pytest.mark.parametrize("dtype", DTYPES)
def test_rot6d_to_matrix_round_trip(dtype):
    R = _scipy_rotations(100, 1).as_matrix().astype(dtype)
    back = rot6d.rot6d_to_matrix(rot6d.matrix_to_rot6d(R))
    assert back.shape == (100, 3, 3) and back.dtype == dtype
    np.testing.assert_allclose(back, R, atol=ATOL[dtype])


@pytest.mark.parametrize("dtype", DTYPES)
def test_decoding_arbitrary_vectors_gives_proper_rotations(dtype):
    # Any 6-vector with independent halves decodes to SO(3): orthonormal, det +1, first column
    # along the first half, second column in the span of both halves (Gram-Schmidt).
    r6 = np.random.default_rng(0).normal(size=(2, 50, 6)).astype(dtype) * 3
    R = rot6d.rot6d_to_matrix(r6)
    assert R.shape == (2, 50, 3, 3) and R.dtype == dtype
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, eye, atol=ATOL[dtype])
    np.testing.assert_allclose(np.linalg.det(R.astype(np.float64)), 1.0, atol=ATOL[dtype])
    a1 = r6[..., :3] / np.linalg.norm(r6[..., :3], axis=-1, keepdims=True)
    np.testing.assert_allclose(R[..., :, 0], a1, atol=ATOL[dtype])
    assert np.all(np.sum(R[..., :, 1] * r6[..., 3:], axis=-1) > 0)  # same side as a2
    np.testing.assert_allclose(np.sum(R[..., :, 2] * r6[..., 3:], axis=-1), 0.0,
                               atol=ATOL[dtype] * 10)  # a2 has no height component


def test_decoding_is_scale_invariant_per_half():
    r6 = np.random.default_rng(1).normal(size=(10, 6))
    scaled = r6 * np.repeat(np.array([[2.0, 0.1]]), 3, axis=1)
    np.testing.assert_allclose(rot6d.rot6d_to_matrix(scaled), rot6d.rot6d_to_matrix(r6),
                               atol=1e-12)


def test_decoding_analytic_case():
    # Halves (2, 0, 0) and (1, 1, 0) -> identity; (0, 1, 0) and (-1, 0, 0) -> 90 deg about z.
    np.testing.assert_allclose(rot6d.rot6d_to_matrix([2.0, 0, 0, 1, 1, 0]), np.eye(3), atol=1e-15)
    np.testing.assert_allclose(rot6d.rot6d_to_matrix([0.0, 1, 0, -1, 0, 0]),
                               Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix(), atol=1e-15)


@pytest.mark.parametrize("dtype", DTYPES)
def test_quaternion_round_trip_against_scipy(dtype):
    r = _scipy_rotations(100, 2)
    q = conv.from_scipy(r).astype(dtype)
    r6 = rot6d.quat_to_rot6d(q)
    assert r6.shape == (100, 6) and r6.dtype == dtype
    expected = r.as_matrix()
    np.testing.assert_allclose(r6, np.concatenate([expected[:, :, 0], expected[:, :, 1]], -1),
                               atol=ATOL[dtype])
    back = rot6d.rot6d_to_quat(r6)
    assert back.dtype == dtype and np.all(back[:, 0] >= 0)
    np.testing.assert_allclose(quat_angle(back, q), 0.0, atol=1e-5 if dtype == np.float32
                               else 1e-7)
    np.testing.assert_allclose(back, quat_canonical(conv.from_scipy(r)), atol=ATOL[dtype])


def test_continuity_no_jump_at_the_quaternion_double_cover():
    # The motivation of Zhou et al.: q and -q are one rotation and must encode identically, and a
    # smooth path through w = 0 gives a smooth 6D path.
    q = conv.from_scipy(_scipy_rotations(20, 3))
    np.testing.assert_allclose(rot6d.quat_to_rot6d(-q), rot6d.quat_to_rot6d(q), atol=1e-15)
    angles = np.linspace(np.pi - 0.1, np.pi + 0.1, 201)  # crosses the half turn about x
    r6 = rot6d.matrix_to_rot6d(Rotation.from_rotvec(angles[:, None] * [1.0, 0, 0]).as_matrix())
    assert np.abs(np.diff(r6, axis=0)).max() < 2e-3


@pytest.mark.parametrize("bad, match", [
    (np.zeros(6), "first column"),
    (np.array([1.0, 2, 3, 2, 4, 6]), "parallel"),
    (np.array([1.0, 0, 0, 0, 0, 0]), "parallel"),
])
def test_degenerate_vectors_raise(bad, match):
    with pytest.raises(ValueError, match=match):
        rot6d.rot6d_to_matrix(np.stack([np.array([1.0, 0, 0, 0, 1, 0]), bad]))


def test_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match="r6"):
        rot6d.rot6d_to_matrix(np.ones(5))
    with pytest.raises(ValueError, match="R"):
        rot6d.matrix_to_rot6d(np.ones(9))
