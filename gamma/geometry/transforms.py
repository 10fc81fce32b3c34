"""Rigid transforms as 4x4 homogeneous matrices ``T_parent_child`` (child -> parent)."""

from __future__ import annotations

import numpy as np

from gamma.geometry.rotations import _check_last_dim, _float_array, matrix_to_quat, quat_to_matrix

#: Largest allowed entry of ``R^T R - I`` for a matrix to count as a rotation. Loose enough
#: for float32 poses from simulators and networks, tight enough to refuse scaled, sheared or
#: degenerate matrices (a 1.001x scale already fails).
ORTHONORMAL_TOL = 1e-3


def check_rotation(R, name: str = "rotation") -> np.ndarray:
    """Validate (..., 3, 3) rotation matrices and return them as a float array.

    A rotation is finite, orthonormal (``max |R^T R - I| <= ORTHONORMAL_TOL``) and proper
    (determinant +1): zero, scaled (e.g. 2I) and reflection matrices are refused rather than
    silently turned into some quaternion.

    Args:
        R: (..., 3, 3) matrices.
        name: the caller's argument name, used in error messages.

    Returns:
        (..., 3, 3) float array (float32 stays float32).

    Raises:
        ValueError: naming ``name``, with the largest orthonormality error or the determinant.
    """
    R = _float_array(R, name)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise ValueError(f"{name}: expected shape (..., 3, 3), got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError(f"{name}: must be finite")
    if R.size == 0:
        return R
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max()
    if err > ORTHONORMAL_TOL:
        raise ValueError(f"{name}: rotation block is not orthonormal (max |R^T R - I| "
                         f"{err:.2e} > {ORTHONORMAL_TOL:g})")
    # An orthonormal block can still be a reflection (det -1), which no quaternion represents.
    det = np.linalg.det(R)
    if np.any(det < 0):
        raise ValueError(f"{name}: rotation block is a reflection (determinant "
                         f"{det.min():.3g}, expected +1)")
    return R


def check_pose(pose, name: str = "pose") -> np.ndarray:
    """Validate (..., 4, 4) rigid transforms and return them as a float array.

    The one rigid-pose check of the project: finite, the rotation block a proper rotation
    (``check_rotation``), the last row ``[0, 0, 0, 1]`` (within 1e-6).

    Args:
        pose: (..., 4, 4) homogeneous transforms ``T_parent_child``, translation in metres.
        name: the caller's argument name, used in error messages.

    Returns:
        (..., 4, 4) float array (float32 stays float32).

    Raises:
        ValueError: naming ``name`` and what is wrong.
    """
    pose = _float_array(pose, name)
    if pose.ndim < 2 or pose.shape[-2:] != (4, 4):
        raise ValueError(f"{name}: expected shape (..., 4, 4), got {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise ValueError(f"{name}: must be finite")
    check_rotation(pose[..., :3, :3], name)
    if pose.size and np.abs(pose[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max() > 1e-6:
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1]")
    return pose


def make_pose(rotation=None, translation=None, *, quaternion=None) -> np.ndarray:
    """Build a 4x4 transform from a rotation matrix or quaternion and a translation.

    Args:
        rotation: (..., 3, 3) rotation matrix, or None.
        translation: (..., 3) translation in metres, or None for zero.
        quaternion: (..., 4) (w, x, y, z), alternative to ``rotation``.

    Returns:
        (..., 4, 4) transforms.
    """
    if rotation is not None and quaternion is not None:
        raise ValueError("pass rotation or quaternion, not both")
    R = quat_to_matrix(quaternion) if quaternion is not None else (
        None if rotation is None else _float_array(rotation, "rotation"))
    if R is not None and (R.ndim < 2 or R.shape[-2:] != (3, 3)):
        raise ValueError(f"rotation: expected shape (..., 3, 3), got {R.shape}")
    t = None if translation is None else _float_array(translation, "translation")
    # Defaults take the other argument's dtype so that float32 inputs give a float32 pose.
    if R is None:
        R = np.eye(3, dtype=np.float64 if t is None else t.dtype)
    if t is None:
        t = np.zeros(3, dtype=R.dtype)
    _check_last_dim(t, 3, "translation")
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros((*batch, 4, 4), dtype=np.result_type(R, t))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_pose(pose) -> np.ndarray:
    """Inverse of rigid transforms: (..., 4, 4) -> (..., 4, 4)."""
    pose = check_pose(pose)
    R = np.swapaxes(pose[..., :3, :3], -1, -2)
    return make_pose(R, -(R @ pose[..., :3, 3:])[..., 0])


def transform_points(pose, points) -> np.ndarray:
    """Apply a 4x4 transform to points.

    Args:
        pose: (4, 4) transform ``T_target_source``.
        points: (N, 3) points in the source frame, metres.

    Returns:
        (N, 3) points in the target frame.
    """
    pose = check_pose(pose)
    # One transform only: pose[:3, :3] of a stacked (B, 4, 4) input would slice the batch axis.
    if pose.shape != (4, 4):
        raise ValueError(f"pose: expected shape (4, 4), got {pose.shape}")
    points = _float_array(points, "points")
    _check_last_dim(points, 3, "points")
    # one dtype before the product: numpy's mixed float32 x float64 matmul skips BLAS and is
    # several times slower on the ~10^5 points of a depth image
    points = points.astype(np.result_type(points.dtype, pose.dtype), copy=False)
    return points @ pose[:3, :3].T + pose[:3, 3]


def pose_to_quat_pos(pose) -> tuple[np.ndarray, np.ndarray]:
    """Split (..., 4, 4) transforms into (..., 4) quaternions (w, x, y, z), w >= 0, and (..., 3)
    positions (a copy)."""
    pose = check_pose(pose)
    return matrix_to_quat(pose[..., :3, :3]), pose[..., :3, 3].copy()
