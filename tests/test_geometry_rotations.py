"""gamma.geometry.rotations and .conventions against scipy's Rotation and analytic cases.

scipy is the oracle; it is reached only through gamma.geometry.conventions (the one place that
knows scipy's (x, y, z, w) order), and that conversion is itself pinned by a round trip and by a
case whose answer is known independently of both libraries.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

from gamma.geometry import conventions as conv
from gamma.geometry import rotations as rot

DTYPES = [np.float32, np.float64]
# Absolute tolerances per dtype for O(1) quantities (matrix entries, unit quaternions).
ATOL = {np.float32: 2e-6, np.float64: 1e-12}


def _random_wxyz(n: int, seed: int, dtype) -> np.ndarray:
    """(n, 4) unit quaternions (w, x, y, z) drawn by scipy, not by the code under test."""
    return conv.from_scipy(Rotation.random(n, random_state=seed)).astype(dtype)


def _same_rotation(a: np.ndarray, b: np.ndarray, atol: float) -> None:
    """Assert (..., 4) quaternions a and b are the same rotations (q ~ -q)."""
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(a, sign * b, atol=atol, rtol=0)


# -- conventions ------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_order_conversion_round_trip_and_known_layout(dtype):
    q = np.arange(1, 25, dtype=dtype).reshape(2, 3, 4)
    xyzw = conv.wxyz_to_xyzw(q)
    assert xyzw.dtype == dtype and xyzw.shape == (2, 3, 4)
    np.testing.assert_array_equal(xyzw[..., 3], q[..., 0])  # scalar moves last
    np.testing.assert_array_equal(xyzw[..., :3], q[..., 1:])
    np.testing.assert_array_equal(conv.xyzw_to_wxyz(xyzw), q)
    np.testing.assert_array_equal(conv.wxyz_to_xyzw(conv.xyzw_to_wxyz(q)), q)


def test_to_scipy_matches_an_independently_known_rotation():
    # 90 degrees about +z, (w, x, y, z) = (cos 45, 0, 0, sin 45): scipy must see rotvec (0,0,pi/2).
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    r = conv.to_scipy(q)
    np.testing.assert_allclose(r.as_rotvec(), [[0.0, 0.0, np.pi / 2]], atol=1e-12)
    np.testing.assert_allclose(conv.from_scipy(Rotation.from_rotvec([0, 0, np.pi / 2])), [q],
                               atol=1e-12)


def test_scipy_round_trip_batched():
    q = _random_wxyz(50, seed=0, dtype=np.float64)
    _same_rotation(conv.from_scipy(conv.to_scipy(q)), q, atol=1e-12)
    assert conv.from_scipy(Rotation.identity()).shape == (1, 4)


@pytest.mark.parametrize("dtype", DTYPES)
def test_graspnet_rotation_round_trip_is_row_major(dtype):
    q = _random_wxyz(20, seed=1, dtype=dtype)
    rot9 = conv.quat_to_graspnet_rotation(q)
    assert rot9.shape == (20, 9) and rot9.dtype == dtype
    R = conv.to_scipy(q).as_matrix()
    # Row-major: entry 3*i + j is R[i, j], so the approach axis (column 0) is entries 0, 3, 6.
    np.testing.assert_allclose(rot9.reshape(20, 3, 3), R, atol=ATOL[dtype] * 5)
    np.testing.assert_allclose(rot9[:, [0, 3, 6]], R[:, :, 0], atol=ATOL[dtype] * 5)
    back = conv.graspnet_rotation_to_quat(rot9)
    assert back.dtype == dtype and np.all(back[:, 0] >= 0)
    _same_rotation(back, q, atol=ATOL[dtype] * 5)


def test_graspnet_rotation_rejects_bad_shape():
    with pytest.raises(ValueError, match="rot9"):
        conv.graspnet_rotation_to_quat(np.eye(3))


# -- normalize, conjugate, multiply -----------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_normalize_batched(dtype):
    q = np.random.default_rng(0).normal(size=(3, 5, 4)).astype(dtype) * 7
    n = rot.quat_normalize(q)
    assert n.dtype == dtype and n.shape == q.shape
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=ATOL[dtype])
    # Direction unchanged: n is a positive multiple of q.
    np.testing.assert_allclose(n * np.linalg.norm(q, axis=-1, keepdims=True), q,
                               rtol=1e-5 if dtype == np.float32 else 1e-12)


@pytest.mark.parametrize("bad", [[0.0, 0, 0, 0], [np.nan, 0, 0, 1], [np.inf, 0, 0, 0]])
def test_normalize_rejects_bad_quaternions(bad):
    with pytest.raises(ValueError, match="q"):
        rot.quat_normalize(np.array([[1.0, 0, 0, 0], bad]))


@pytest.mark.parametrize("dtype, big", [(np.float64, 1e200), (np.float64, 1e-200),
                                        (np.float32, 1e25), (np.float32, 1e-25)])
def test_normalize_and_norm_do_not_overflow_or_underflow(dtype, big):
    """Norms past sqrt(max float) used to overflow to inf and normalize to (0, 0, 0, 0).
    Truth: math.hypot (exact scaling) and the 3-4-5 triangle."""
    q = np.array([[3.0, 4.0, 0.0, 0.0], [1.0, 2.0, 2.0, 4.0]], dtype=dtype) * dtype(big)
    with np.errstate(all="raise"):
        norms = rot.quat_norm(q)
    expect = [math.hypot(*map(float, row)) for row in q]
    np.testing.assert_allclose(norms, expect, rtol=1e-6 if dtype == np.float32 else 1e-15)
    if big > 1:  # a tiny norm is (correctly) refused as zero, below
        n = rot.quat_normalize(q)
        assert n.dtype == dtype
        np.testing.assert_allclose(n, [[0.6, 0.8, 0, 0], [0.2, 0.4, 0.4, 0.8]],
                                   atol=ATOL[dtype])
    else:
        with pytest.raises(ValueError, match="zero-norm"):
            rot.quat_normalize(q)


def test_normalize_errors_name_the_callers_argument():
    with pytest.raises(ValueError, match="gripper_q: zero-norm"):
        rot.quat_normalize([0.0, 0, 0, 0], name="gripper_q")
    with pytest.raises(ValueError, match="gripper_q: quaternions must be finite"):
        rot.quat_normalize([np.inf, 0, 0, 0], name="gripper_q")
    with pytest.raises(ValueError, match=r"gripper_q: expected shape \(\.\.\., 4\)"):
        rot.quat_normalize(np.ones(3), name="gripper_q")


def test_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match=r"q: expected shape \(\.\.\., 4\)"):
        rot.quat_normalize(np.ones(3))
    with pytest.raises(ValueError, match="b"):
        rot.quat_multiply(np.ones(4), np.ones(3))
    with pytest.raises(ValueError, match="R"):
        rot.matrix_to_quat(np.eye(4))
    with pytest.raises(ValueError, match="R"):
        rot.matrix_to_quat(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="v"):
        rot.quat_apply(np.array([1.0, 0, 0, 0]), np.ones(4))
    with pytest.raises(ValueError, match="axis"):
        rot.quat_from_axis_angle(np.zeros(3), 1.0)


@pytest.mark.parametrize("dtype", DTYPES)
def test_multiply_matches_scipy_composition(dtype):
    a = _random_wxyz(30, seed=2, dtype=dtype)
    b = _random_wxyz(30, seed=3, dtype=dtype)
    ab = rot.quat_multiply(a, b)
    assert ab.dtype == dtype and ab.shape == (30, 4)
    # Hamilton a * b is "b, then a": scipy's Rotation a * b has the same meaning.
    expected = conv.from_scipy(conv.to_scipy(a) * conv.to_scipy(b))
    _same_rotation(ab, expected, atol=ATOL[dtype] * 5)


def test_multiply_analytic_and_broadcast():
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_array_equal(rot.quat_multiply(i, j), k)  # ij = k
    np.testing.assert_array_equal(rot.quat_multiply(j, i), -k)  # ji = -k
    np.testing.assert_array_equal(rot.quat_multiply(i, i), [-1, 0, 0, 0])
    a = _random_wxyz(6, seed=4, dtype=np.float64).reshape(2, 3, 4)
    b = _random_wxyz(3, seed=5, dtype=np.float64)
    out = rot.quat_multiply(a, b)  # (2, 3, 4) x (3, 4) -> (2, 3, 4)
    assert out.shape == (2, 3, 4)
    np.testing.assert_allclose(out[1, 2], rot.quat_multiply(a[1, 2], b[2]), atol=1e-15)


@pytest.mark.parametrize("dtype", DTYPES)
def test_conjugate_is_inverse(dtype):
    q = _random_wxyz(25, seed=6, dtype=dtype)
    c = rot.quat_conjugate(q)
    assert c.dtype == dtype
    np.testing.assert_array_equal(c[:, 0], q[:, 0])
    np.testing.assert_array_equal(c[:, 1:], -q[:, 1:])
    eye = np.broadcast_to(np.array([1, 0, 0, 0], dtype=dtype), q.shape)
    _same_rotation(rot.quat_multiply(q, c), eye, atol=ATOL[dtype] * 5)
    _same_rotation(c, conv.from_scipy(conv.to_scipy(q).inv()), atol=ATOL[dtype] * 5)


@pytest.mark.parametrize("dtype", DTYPES)
def test_canonical_has_nonnegative_w_and_same_rotation(dtype):
    q = _random_wxyz(40, seed=7, dtype=dtype)
    flipped = q * np.where(np.arange(40) % 2, -1, 1)[:, None].astype(dtype)
    c = rot.quat_canonical(flipped)
    assert c.dtype == dtype and np.all(c[:, 0] >= 0)
    _same_rotation(c, q, atol=0)


# -- matrices and vectors ---------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_quat_to_matrix_matches_scipy(dtype):
    q = _random_wxyz(60, seed=8, dtype=dtype).reshape(3, 20, 4)
    R = rot.quat_to_matrix(q)
    assert R.dtype == dtype and R.shape == (3, 20, 3, 3)
    expected = conv.to_scipy(q).as_matrix().reshape(3, 20, 3, 3)
    np.testing.assert_allclose(R, expected, atol=ATOL[dtype] * 5)
    # Non-unit input is normalized first: 3q is the same rotation.
    np.testing.assert_allclose(rot.quat_to_matrix(3 * q), R, atol=ATOL[dtype] * 5)


def test_quat_to_matrix_columns_are_body_axes():
    # 90 degrees about z: body x maps to world y, body y to world -x.
    R = rot.quat_to_matrix([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    np.testing.assert_allclose(R[:, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(R[:, 1], [-1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-15)


@pytest.mark.parametrize("dtype", DTYPES)
def test_matrix_to_quat_matches_scipy_and_round_trips(dtype):
    q = _random_wxyz(200, seed=9, dtype=dtype)
    R = conv.to_scipy(q).as_matrix().astype(dtype)
    back = rot.matrix_to_quat(R)
    assert back.dtype == dtype and np.all(back[:, 0] >= 0)
    _same_rotation(back, q, atol=ATOL[dtype] * 10)
    np.testing.assert_allclose(rot.quat_to_matrix(back), R, atol=ATOL[dtype] * 10)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]])
def test_matrix_to_quat_near_and_at_pi(dtype, axis):
    # Each Shepperd branch is hit by a half-turn about a different axis; trace ~ -1 is where the
    # naive w = sqrt(1 + tr) / 2 formula breaks down.
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    for angle in (np.pi, np.pi - 1e-6, 1e-8, 0.0):
        r = Rotation.from_rotvec(axis * angle)
        q = rot.matrix_to_quat(r.as_matrix().astype(dtype))
        _same_rotation(q, conv.from_scipy(r)[0].astype(dtype), atol=ATOL[dtype] * 10)


@pytest.mark.parametrize("dtype", DTYPES)
def test_apply_matches_scipy_and_matrix(dtype):
    q = _random_wxyz(30, seed=10, dtype=dtype)
    v = np.random.default_rng(1).normal(size=(30, 3)).astype(dtype)
    out = rot.quat_apply(q, v)
    assert out.dtype == dtype and out.shape == (30, 3)
    expected = conv.to_scipy(q).apply(v.astype(np.float64))
    np.testing.assert_allclose(out, expected, atol=ATOL[dtype] * 20)
    np.testing.assert_allclose(out, np.einsum("nij,nj->ni", rot.quat_to_matrix(q), v),
                               atol=ATOL[dtype] * 20)
    # Rotations preserve length.
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), np.linalg.norm(v, axis=-1),
                               rtol=1e-5 if dtype == np.float32 else 1e-12)


def test_apply_broadcasts_one_rotation_over_many_vectors():
    q = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])  # 90 deg about z
    v = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 2]])
    np.testing.assert_allclose(rot.quat_apply(q, v), [[0, 1, 0], [-1, 0, 0], [0, 0, 2]],
                               atol=1e-15)


@pytest.mark.parametrize("dtype", DTYPES)
def test_from_axis_angle_matches_scipy_rotvec(dtype):
    rng = np.random.default_rng(2)
    axis = rng.normal(size=(40, 3)) * rng.uniform(0.1, 10, size=(40, 1))  # non-unit axes
    angle = rng.uniform(-2 * np.pi, 2 * np.pi, size=40)
    q = rot.quat_from_axis_angle(axis.astype(dtype), angle.astype(dtype))
    assert q.dtype == dtype and q.shape == (40, 4)
    rotvec = axis / np.linalg.norm(axis, axis=-1, keepdims=True) * angle[:, None]
    _same_rotation(q, conv.from_scipy(Rotation.from_rotvec(rotvec)), atol=ATOL[dtype] * 10)


def test_from_axis_angle_broadcasts_axis_against_angle():
    axes = np.array([[1.0, 0, 0], [0, 2, 0], [0, 0, 3]])
    q = rot.quat_from_axis_angle(axes, np.pi / 2)  # (3, 3) axes, one angle
    assert q.shape == (3, 4)
    np.testing.assert_allclose(q, np.hstack([np.full((3, 1), np.cos(np.pi / 4)),
                                             np.eye(3) * np.sin(np.pi / 4)]), atol=1e-15)
    q = rot.quat_from_axis_angle([0.0, 0, 1], np.array([0.0, np.pi]))  # one axis, (2,) angles
    np.testing.assert_allclose(q, [[1, 0, 0, 0], [0, 0, 0, 1]], atol=1e-15)


# -- geodesic angle ---------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_angle_matches_scipy_magnitude(dtype):
    a = _random_wxyz(100, seed=11, dtype=dtype)
    b = _random_wxyz(100, seed=12, dtype=dtype)
    ang = rot.quat_angle(a, b)
    assert ang.dtype == dtype and ang.shape == (100,)
    expected = (conv.to_scipy(a).inv() * conv.to_scipy(b)).magnitude()
    np.testing.assert_allclose(ang, expected, atol=1e-5 if dtype == np.float32 else 1e-12)
    assert np.all((ang >= 0) & (ang <= np.pi))


@pytest.mark.parametrize("dtype", DTYPES)
def test_angle_double_cover_and_symmetry(dtype):
    a = _random_wxyz(50, seed=13, dtype=dtype)
    b = _random_wxyz(50, seed=14, dtype=dtype)
    np.testing.assert_allclose(rot.quat_angle(a, -a), 0.0, atol=1e-6 if dtype == np.float32
                               else 1e-14)
    np.testing.assert_allclose(rot.quat_angle(a, -b), rot.quat_angle(a, b), atol=ATOL[dtype] * 5)
    np.testing.assert_allclose(rot.quat_angle(b, a), rot.quat_angle(a, b), atol=ATOL[dtype] * 5)


def test_angle_of_half_turn_is_pi():
    half_turn = rot.quat_from_axis_angle([0.0, 1.0, 0.0], np.pi)
    assert rot.quat_angle([1.0, 0, 0, 0], half_turn) == pytest.approx(np.pi, abs=1e-12)


@pytest.mark.parametrize("theta", [1e-7, 1e-9, 3e-5])
def test_angle_accurate_for_tiny_angles_float64(theta):
    # 2 acos(|<a, b>|) would give 0 or ~2e-8 garbage here; the atan2 form keeps full precision.
    a = _random_wxyz(20, seed=15, dtype=np.float64)
    axis = np.random.default_rng(3).normal(size=(20, 3))
    b = rot.quat_multiply(a, rot.quat_from_axis_angle(axis, theta))
    np.testing.assert_allclose(rot.quat_angle(a, b), theta, rtol=1e-6)


# -- slerp (Eq. (3)) --------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_slerp_same_axis_interpolates_the_angle(dtype):
    axis = np.array([1.0, -2.0, 0.5])
    a0, a1 = 0.3, 2.4
    w = np.linspace(0, 1, 11)
    q0 = rot.quat_from_axis_angle(axis, a0).astype(dtype)
    q1 = rot.quat_from_axis_angle(axis, a1).astype(dtype)
    out = rot.slerp(q0, q1, w)
    assert out.dtype == dtype and out.shape == (11, 4)
    expected = rot.quat_from_axis_angle(np.broadcast_to(axis, (11, 3)), (1 - w) * a0 + w * a1)
    _same_rotation(out, expected.astype(dtype), atol=ATOL[dtype] * 10)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=ATOL[dtype] * 5)


@pytest.mark.parametrize("dtype", DTYPES)
def test_slerp_matches_scipy_slerp(dtype):
    from scipy.spatial.transform import Slerp

    q0 = _random_wxyz(30, seed=16, dtype=dtype)
    q1 = _random_wxyz(30, seed=17, dtype=dtype)
    w = np.random.default_rng(4).uniform(0, 1, size=30)
    out = rot.slerp(q0, q1, w.astype(dtype))
    assert out.dtype == dtype
    for i in range(30):
        pair = Rotation.concatenate([conv.to_scipy(q0[i]), conv.to_scipy(q1[i])])
        expected = conv.from_scipy(Slerp([0.0, 1.0], pair)(w[i]))[0]
        _same_rotation(out[i], expected, atol=1e-5 if dtype == np.float32 else 1e-10)


def test_slerp_endpoints_and_shortest_path():
    q0 = _random_wxyz(20, seed=18, dtype=np.float64)
    q1 = _random_wxyz(20, seed=19, dtype=np.float64)
    _same_rotation(rot.slerp(q0, q1, 0.0), q0, atol=1e-12)
    _same_rotation(rot.slerp(q0, q1, 1.0), q1, atol=1e-12)
    w = 0.37
    mid = rot.slerp(q0, q1, w)
    total = rot.quat_angle(q0, q1)
    # Along the geodesic: the angle from q0 is w times the total, and the rest is left to q1.
    np.testing.assert_allclose(rot.quat_angle(q0, mid), w * total, atol=1e-10)
    np.testing.assert_allclose(rot.quat_angle(mid, q1), (1 - w) * total, atol=1e-10)
    # Shortest path: giving -q1 (the same rotation) must not change the result.
    _same_rotation(rot.slerp(q0, -q1, w), mid, atol=1e-12)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("w", [0.0, 0.25, 0.5, 1.0])
def test_slerp_equal_and_opposite_quaternions_give_no_nan(dtype, w):
    q = _random_wxyz(10, seed=20, dtype=dtype)
    for other in (q, -q):
        out = rot.slerp(q, other, w)
        assert out.dtype == dtype and np.all(np.isfinite(out))
        _same_rotation(out, q, atol=ATOL[dtype] * 5)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("delta", [1e-9, 1e-7, 1e-4])
def test_slerp_stable_for_nearly_equal_quaternions(dtype, delta):
    q0 = _random_wxyz(10, seed=21, dtype=np.float64)
    axis = np.random.default_rng(5).normal(size=(10, 3))
    q1 = rot.quat_multiply(q0, rot.quat_from_axis_angle(axis, delta))
    w = 0.3
    out = rot.slerp(q0.astype(dtype), q1.astype(dtype), w)
    assert out.dtype == dtype and np.all(np.isfinite(out))
    expected = rot.quat_multiply(q0, rot.quat_from_axis_angle(axis, w * delta))
    _same_rotation(out, expected, atol=ATOL[dtype] * 5)
    if dtype == np.float64:
        # The result lies between the two: w * delta from q0, to within rounding.
        np.testing.assert_allclose(rot.quat_angle(q0, out), w * delta, rtol=1e-4, atol=1e-15)


def test_slerp_renormalizes_inputs_and_broadcasts_weights():
    q0 = np.array([1.0, 0, 0, 0])
    q1 = 5 * rot.quat_from_axis_angle([0.0, 0, 1], 1.0)  # not unit
    w = np.array([[0.0, 0.5], [0.75, 1.0]])
    out = rot.slerp(q0, q1, w)
    assert out.shape == (2, 2, 4)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(rot.quat_angle(q0, out), w, atol=1e-12)


# -- uniform random rotations -----------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_random_quaternions_are_uniform_on_so3(dtype):
    n = 20000
    q = rot.random_quaternions(n, rng=123, dtype=dtype)
    assert q.shape == (n, 4) and q.dtype == dtype
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=ATOL[dtype] * 5)
    assert np.all(q[:, 0] >= 0)
    # Haar measure: the rotation angle t has density (1 - cos t) / pi, CDF (t - sin t) / pi.
    t = rot.quat_angle(np.array([1.0, 0, 0, 0]), q.astype(np.float64))
    assert stats.kstest(t, lambda x: (x - np.sin(x)) / np.pi).pvalue > 1e-3
    # The image of a fixed axis is uniform on S^2: its z component is uniform on [-1, 1].
    z = rot.quat_apply(q.astype(np.float64), np.array([0.0, 0.0, 1.0]))[:, 2]
    assert stats.kstest(z, stats.uniform(loc=-1, scale=2).cdf).pvalue > 1e-3
    # E[R] = 0 under the Haar measure; each entry has variance 1/3, so the mean's sd is ~0.004.
    np.testing.assert_allclose(rot.quat_to_matrix(q).mean(axis=0), 0.0, atol=0.03)


def test_random_quaternions_ks_test_can_fail():
    # The same KS test rejects a plausible mistake: uniform per-component quaternions.
    q = np.random.default_rng(0).uniform(-1, 1, size=(20000, 4))
    t = rot.quat_angle(np.array([1.0, 0, 0, 0]), q)
    assert stats.kstest(t, lambda x: (x - np.sin(x)) / np.pi).pvalue < 1e-3


def test_random_quaternions_seeding_and_edge_cases():
    np.testing.assert_array_equal(rot.random_quaternions(5, 7), rot.random_quaternions(5, 7))
    assert not np.allclose(rot.random_quaternions(5, 7), rot.random_quaternions(5, 8))
    gen = np.random.default_rng(9)
    assert not np.allclose(rot.random_quaternions(3, gen), rot.random_quaternions(3, gen))
    assert rot.random_quaternions(0).shape == (0, 4)
    with pytest.raises(ValueError, match="n"):
        rot.random_quaternions(-1)


def test_rotation_log_against_scipy_including_half_turns():
    from scipy.spatial.transform import Rotation

    from gamma.geometry.rotations import rotation_log

    rng = np.random.default_rng(11)
    for r in Rotation.random(200, rng):
        np.testing.assert_allclose(rotation_log(r.as_matrix()), r.as_rotvec(), atol=1e-7)
    np.testing.assert_array_equal(rotation_log(np.eye(3)), np.zeros(3))
    for axis in np.eye(3):  # angle pi: either axis is right
        v = rotation_log(Rotation.from_rotvec(np.pi * axis).as_matrix())
        assert np.isclose(np.linalg.norm(v), np.pi) and np.isclose(abs(v @ axis), np.pi)
    with pytest.raises(ValueError, match="R"):
        rotation_log(np.eye(4))


def test_rotation_log_of_a_batch_is_each_matrix_log_exactly():
    """A (2, N, 3, 3) batch, with identities and half turns among random rotations, gives
    bit for bit what each matrix gives alone, in the batch's shape."""
    from scipy.spatial.transform import Rotation

    from gamma.geometry.rotations import rotation_log

    R = Rotation.random(30, np.random.default_rng(3)).as_matrix()
    R[4] = np.eye(3)
    R[7] = Rotation.from_rotvec([0.0, np.pi, 0.0]).as_matrix()
    R[9] = Rotation.from_rotvec([1e-8, 0.0, 0.0]).as_matrix()
    batch = R.reshape(2, 15, 3, 3)
    out = rotation_log(batch)
    assert out.shape == (2, 15, 3)
    np.testing.assert_array_equal(out.reshape(30, 3), np.stack([rotation_log(r) for r in R]))
    np.testing.assert_allclose(out.reshape(30, 3)[[0, 1, 2, 3, 5]],
                               Rotation.from_matrix(R[[0, 1, 2, 3, 5]]).as_rotvec(), atol=1e-7)
    with pytest.raises(ValueError, match="R"):
        rotation_log(np.eye(3)[0])
