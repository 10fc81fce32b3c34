"""The one place where gamma's (w, x, y, z) quaternions meet other conventions.

- scipy's ``Rotation`` uses (x, y, z, w), scalar last.
- GraspNet-1Billion ``GraspGroup`` arrays store a row-major 3x3 rotation whose columns are the
  gripper's approach, closing and height axes in the parent frame; gamma's grasp quaternion is
  exactly that rotation.
"""

from __future__ import annotations

import numpy as np

from gamma.geometry.rotations import (
    _check_last_dim,
    _float_array,
    matrix_to_quat,
    quat_normalize,
    quat_to_matrix,
)


def wxyz_to_xyzw(q) -> np.ndarray:
    """(..., 4) gamma quaternions (w, x, y, z) -> (..., 4) scipy order (x, y, z, w)."""
    q = _float_array(q, "q")
    _check_last_dim(q, 4, "q")
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def xyzw_to_wxyz(q) -> np.ndarray:
    """(..., 4) scipy quaternions (x, y, z, w) -> (..., 4) gamma order (w, x, y, z)."""
    q = _float_array(q, "q")
    _check_last_dim(q, 4, "q")
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def to_scipy(q):
    """A ``scipy.spatial.transform.Rotation`` from (..., 4) quaternions (w, x, y, z)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(wxyz_to_xyzw(quat_normalize(q)).reshape(-1, 4))


def from_scipy(rotation) -> np.ndarray:
    """(N, 4) quaternions (w, x, y, z) of a scipy ``Rotation`` (single or stacked)."""
    return xyzw_to_wxyz(np.atleast_2d(rotation.as_quat()))


def graspnet_rotation_to_quat(rot9) -> np.ndarray:
    """Quaternions from GraspNet's row-major rotation entries.

    Args:
        rot9: (..., 9) row-major rotation matrices (columns: approach, closing, height).

    Returns:
        (..., 4) unit quaternions (w, x, y, z), w >= 0.
    """
    rot9 = _float_array(rot9, "rot9")
    _check_last_dim(rot9, 9, "rot9")
    return matrix_to_quat(rot9.reshape(*rot9.shape[:-1], 3, 3))


def quat_to_graspnet_rotation(q) -> np.ndarray:
    """GraspNet's row-major rotation entries from quaternions.

    Args:
        q: (..., 4) unit quaternions (w, x, y, z).

    Returns:
        (..., 9) row-major matrices whose columns are approach, closing and height axes.
    """
    R = quat_to_matrix(q)
    return R.reshape(*R.shape[:-2], 9)
