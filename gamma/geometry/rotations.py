"""Unit quaternions in the (w, x, y, z) convention, scalar first, as MuJoCo.

Every function accepts arbitrary leading batch dimensions (``...``) and keeps the input's
floating dtype (float32 stays float32). A quaternion ``q`` and ``-q`` are the same rotation;
functions that compare rotations handle this double cover.

Rotation matrices act on column vectors: ``v_world = R @ v_body``, and ``quat_to_matrix(q)``
is the matrix whose columns are the body axes expressed in the world frame.
"""

from __future__ import annotations

import numpy as np

_EPS_NORM = 1e-12


def _float_array(x, name: str) -> np.ndarray:
    """Return ``x`` as a floating array (float64 unless it already is float32/float64)."""
    a = np.asarray(x)
    if a.dtype not in (np.float32, np.float64):
        a = a.astype(np.float64)
    return a


def _check_last_dim(a: np.ndarray, size: int, name: str) -> None:
    if a.ndim == 0 or a.shape[-1] != size:
        raise ValueError(f"{name}: expected shape (..., {size}), got {a.shape}")


def quat_norm(q) -> np.ndarray:
    """Euclidean norms of quaternions, without overflow or underflow.

    ``np.linalg.norm`` squares the components, so a norm above ~1.3e154 (float64; ~1.8e19 for
    float32) overflows to inf and one below ~1e-154 loses its digits; such rows are recomputed
    after scaling by their largest absolute component. Other rows are ``np.linalg.norm``'s,
    bit for bit.

    Args:
        q: (..., 4) quaternions (w, x, y, z), finite.

    Returns:
        (...) norms, same floating dtype (float64 for integer input).
    """
    q = _float_array(q, "q")
    _check_last_dim(q, 4, "q")
    with np.errstate(over="ignore", under="ignore"):
        norm = np.asarray(np.linalg.norm(q, axis=-1))
    redo = ~np.isfinite(norm) | (norm < np.sqrt(np.finfo(q.dtype).tiny))
    if np.any(redo):
        scale = np.max(np.abs(q[redo]), axis=-1)
        safe = np.where(scale > 0, scale, 1.0).astype(q.dtype)
        norm[redo] = scale * np.linalg.norm(q[redo] / safe[..., None], axis=-1)
    return norm


def quat_normalize(q, name: str = "q") -> np.ndarray:
    """Scale quaternions to unit norm (overflow-free, see ``quat_norm``).

    Args:
        q: (..., 4) quaternions (w, x, y, z), any finite norm of at least 1e-12.
        name: the caller's argument name, used in error messages.

    Returns:
        (..., 4) unit quaternions, same dtype.

    Raises:
        ValueError: naming ``name``, if a quaternion has (near) zero norm or is not finite.
    """
    q = _float_array(q, name)
    _check_last_dim(q, 4, name)
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name}: quaternions must be finite")
    norm = quat_norm(q)[..., None]
    if np.any(norm < _EPS_NORM):
        raise ValueError(f"{name}: zero-norm quaternion cannot be normalized (norm < "
                         f"{_EPS_NORM:g})")
    return q / norm


def quat_canonical(q) -> np.ndarray:
    """Pick the representative of each rotation with w >= 0.

    Args:
        q: (..., 4) unit quaternions (w, x, y, z).

    Returns:
        (..., 4) the same rotations with non-negative scalar part.
    """
    q = _float_array(q, "q")
    _check_last_dim(q, 4, "q")
    return np.where(q[..., :1] < 0, -q, q)


def quat_conjugate(q) -> np.ndarray:
    """Conjugate (the inverse for unit quaternions).

    Args:
        q: (..., 4) quaternions (w, x, y, z).

    Returns:
        (..., 4) ``(w, -x, -y, -z)``.
    """
    q = _float_array(q, "q")
    _check_last_dim(q, 4, "q")
    return q * np.array([1, -1, -1, -1], dtype=q.dtype)


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product ``a * b``: the rotation ``b`` followed by ``a``.

    Args:
        a: (..., 4) quaternions (w, x, y, z).
        b: (..., 4) quaternions (w, x, y, z), broadcastable against ``a``.

    Returns:
        (..., 4) product, the broadcast shape of the inputs.
    """
    a = _float_array(a, "a")
    b = _float_array(b, "b")
    _check_last_dim(a, 4, "a")
    _check_last_dim(b, 4, "b")
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrices of unit quaternions.

    Args:
        q: (..., 4) quaternions (w, x, y, z); normalized here.

    Returns:
        (..., 3, 3) rotation matrices; column k is body axis k in the parent frame.
    """
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [
        [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)],
        [2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)],
        [2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_quat(R) -> np.ndarray:
    """Unit quaternions of rotation matrices (Shepperd's method, stable for all angles).

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 4) unit quaternions (w, x, y, z) with w >= 0.
    """
    R = _float_array(R, "R")
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise ValueError(f"R: expected shape (..., 3, 3), got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError("R: rotation matrices must be finite")
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # Four candidate solutions; each is well conditioned where its leading term is largest.
    cands = np.stack(
        [
            np.stack([1 + m00 + m11 + m22, R[..., 2, 1] - R[..., 1, 2],
                      R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1),
            np.stack([R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22,
                      R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]], -1),
            np.stack([R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0],
                      1 - m00 + m11 - m22, R[..., 1, 2] + R[..., 2, 1]], -1),
            np.stack([R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0],
                      R[..., 1, 2] + R[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )
    choice = np.argmax(np.stack([m00 + m11 + m22, m00, m11, m22], -1), axis=-1)
    q = np.take_along_axis(cands, choice[..., None, None], axis=-2)[..., 0, :]
    return quat_canonical(quat_normalize(q))


def quat_apply(q, v) -> np.ndarray:
    """Rotate vectors by quaternions.

    Args:
        q: (..., 4) unit quaternions (w, x, y, z).
        v: (..., 3) vectors, broadcastable against ``q[..., :3]``.

    Returns:
        (..., 3) rotated vectors ``R(q) @ v``.
    """
    q = quat_normalize(q)
    v = _float_array(v, "v")
    _check_last_dim(v, 3, "v")
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_from_axis_angle(axis, angle) -> np.ndarray:
    """Quaternions of rotations by ``angle`` about ``axis``.

    Args:
        axis: (..., 3) rotation axes, any non-zero length.
        angle: (...) angles in radians (right-hand rule), broadcastable against
            ``axis[..., 0]``.

    Returns:
        (..., 4) unit quaternions (w, x, y, z).
    """
    axis = _float_array(axis, "axis")
    _check_last_dim(axis, 3, "axis")
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm < _EPS_NORM):
        raise ValueError("axis: zero-length rotation axis")
    half = 0.5 * np.asarray(angle, dtype=axis.dtype)[..., None]
    # Broadcast first: a scalar angle with (N, 3) axes (or one axis with (N,) angles) would
    # otherwise give parts of different rank, which concatenate rejects.
    half, unit = np.broadcast_arrays(half, axis / norm)
    return np.concatenate([np.cos(half[..., :1]), np.sin(half) * unit], axis=-1)


def quat_angle(a, b) -> np.ndarray:
    """Geodesic angle between rotations, in radians, in [0, pi].

    Handles the double cover: ``quat_angle(q, -q) == 0``. Computed as
    ``2 atan2(|vec(a^-1 b)|, |w(a^-1 b)|)``, which stays accurate for tiny angles
    where ``2 acos(|<a, b>|)`` loses half of the digits.

    Args:
        a: (..., 4) unit quaternions (w, x, y, z).
        b: (..., 4) unit quaternions, broadcastable against ``a``.

    Returns:
        (...) angles in radians.
    """
    d = quat_multiply(quat_conjugate(quat_normalize(a)), quat_normalize(b))
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))


def slerp(q0, q1, w) -> np.ndarray:
    """Spherical linear interpolation of Eq. (3) of the paper.

    ``slerp(q0, q1, 0) = q0`` and ``slerp(q0, q1, 1) = q1`` (as rotations). Takes the
    shortest path (``q1`` is flipped when ``<q0, q1> < 0``), falls back to normalized linear
    interpolation when the two quaternions are nearly equal (``sin(theta)`` -> 0), and
    renormalizes the result.

    Args:
        q0: (..., 4) unit quaternions (w, x, y, z), the fused orientation.
        q1: (..., 4) unit quaternions, the new orientation, broadcastable against ``q0``.
        w: (...) interpolation weights in [0, 1], weight of ``q1``.

    Returns:
        (..., 4) unit quaternions.
    """
    q0 = quat_normalize(q0)
    q1 = quat_normalize(q1)
    w = np.asarray(w, dtype=np.result_type(q0, q1))[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-6
    safe = np.where(small, 1.0, sin_theta)
    c0 = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / safe)
    c1 = np.where(small, w, np.sin(w * theta) / safe)
    return quat_normalize(c0 * q0 + c1 * q1)


def rotation_log(R) -> np.ndarray:
    """The rotation vectors (axis * angle, rad) of rotation matrices: the log map of SO(3).

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 3) rotation vectors, angle in [0, pi] (at pi either of the two axes).
    """
    R = np.asarray(R, dtype=np.float64)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise ValueError(f"R: expected shape (..., 3, 3), got {R.shape}")
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    angle = np.arccos(np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0))
    v = np.empty((len(R), 3))
    np.subtract(R[:, 2, 1], R[:, 1, 2], out=v[:, 0])
    np.subtract(R[:, 0, 2], R[:, 2, 0], out=v[:, 1])
    np.subtract(R[:, 1, 0], R[:, 0, 1], out=v[:, 2])
    s = np.linalg.norm(v, axis=-1)
    small = s < 1e-9
    out = v / np.where(small, 1.0, s)[:, None] * angle[:, None]
    for i in np.flatnonzero(small):
        if angle[i] < 1e-6:
            out[i] = 0.0
        else:  # angle ~ pi: the axis is the column of R + I with the largest norm
            M = R[i] + np.eye(3)
            axis = M[:, np.argmax(np.linalg.norm(M, axis=0))]
            out[i] = axis / np.linalg.norm(axis) * angle[i]
    return out.reshape(*shape, 3)


def random_quaternions(n: int, rng: np.random.Generator | int | None = None,
                       dtype=np.float64) -> np.ndarray:
    """Rotations drawn uniformly (Haar measure) on SO(3).

    A normalized 4-D standard Gaussian is uniform on S^3, and S^3 -> SO(3) preserves
    uniformity.

    Args:
        n: number of rotations.
        rng: a numpy Generator or a seed.
        dtype: float32 or float64.

    Returns:
        (n, 4) unit quaternions (w, x, y, z) with w >= 0.
    """
    if n < 0:
        raise ValueError(f"n: must be >= 0, got {n}")
    rng = np.random.default_rng(rng)
    q = rng.standard_normal((n, 4))
    while n and np.any(np.linalg.norm(q, axis=-1) < 1e-6):  # practically never
        q = rng.standard_normal((n, 4))
    return quat_canonical(quat_normalize(q)).astype(dtype)
