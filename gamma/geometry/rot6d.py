"""The continuous 6D rotation representation of Zhou et al. (CVPR 2019), used by Eq. (4).

A rotation is represented by the first two columns of its matrix, concatenated:
``r6 = [R[:, 0], R[:, 1]]``. Decoding applies Gram-Schmidt, so any 6-vector whose two halves
are linearly independent maps to a valid rotation (which is what makes it learnable).
"""

from __future__ import annotations

import numpy as np

from gamma.geometry.rotations import _check_last_dim, _float_array, matrix_to_quat, quat_to_matrix


def matrix_to_rot6d(R) -> np.ndarray:
    """6D representation of rotation matrices.

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 6) ``[R[:, 0], R[:, 1]]``.
    """
    R = _float_array(R, "R")
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise ValueError(f"R: expected shape (..., 3, 3), got {R.shape}")
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def rot6d_to_matrix(r6) -> np.ndarray:
    """Rotation matrices from 6D vectors by Gram-Schmidt.

    Args:
        r6: (..., 6) vectors; the two 3-vector halves must be linearly independent.

    Returns:
        (..., 3, 3) rotation matrices.

    Raises:
        ValueError: if a half is zero or the halves are parallel.
    """
    r6 = _float_array(r6, "r6")
    _check_last_dim(r6, 6, "r6")
    a1, a2 = r6[..., :3], r6[..., 3:]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    if np.any(n1 < 1e-12):
        raise ValueError("r6: first column has zero length")
    b1 = a1 / n1
    u2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    n2 = np.linalg.norm(u2, axis=-1, keepdims=True)
    if np.any(n2 < 1e-12):
        raise ValueError("r6: the two columns are parallel")
    b2 = u2 / n2
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def quat_to_rot6d(q) -> np.ndarray:
    """6D representation of quaternions.

    Args:
        q: (..., 4) unit quaternions (w, x, y, z).

    Returns:
        (..., 6) vectors.
    """
    return matrix_to_rot6d(quat_to_matrix(q))


def rot6d_to_quat(r6) -> np.ndarray:
    """Quaternions from 6D vectors.

    Args:
        r6: (..., 6) vectors.

    Returns:
        (..., 4) unit quaternions (w, x, y, z), w >= 0.
    """
    return matrix_to_quat(rot6d_to_matrix(r6))
