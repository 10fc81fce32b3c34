"""The parallel-jaw half-turn symmetry: a grasp and the same grasp turned 180 degrees about its
approach axis are one grasp (the fingers swap sides).

Grasp frames follow gamma.grasps.GraspSet: rotation columns approach, closing, height
(GraspNet axes); quaternions (w, x, y, z). The twin of rotation R is ``R @ HALF_TURN_MATRIX``,
of quaternion q the product ``q * HALF_TURN_QUAT``.
"""

from __future__ import annotations

import numpy as np

from gamma.geometry.rotations import quat_angle, quat_multiply

#: Half turn about the approach (x) axis, as a quaternion (w, x, y, z) and as a matrix.
HALF_TURN_QUAT = np.array([0.0, 1.0, 0.0, 0.0])
HALF_TURN_MATRIX = np.diag([1.0, -1.0, -1.0])


def half_turn(q) -> np.ndarray:
    """(..., 4) the twins of grasp quaternions ``q`` (..., 4)."""
    return quat_multiply(np.asarray(q, dtype=np.float64), HALF_TURN_QUAT)


def grasp_angle(qa, qb, symmetric: bool = True) -> np.ndarray:
    """Rotation angle between grasp quaternions, radians in [0, pi].

    Args:
        qa, qb: (..., 4) quaternions (w, x, y, z), broadcastable.
        symmetric: the smaller of the angles to ``qb`` and to its twin.
    """
    qa, qb = np.asarray(qa, dtype=np.float64), np.asarray(qb, dtype=np.float64)
    angle = quat_angle(qa, qb)
    return np.minimum(angle, quat_angle(qa, half_turn(qb))) if symmetric else angle


def symmetric_trace(d0, d1, d2):
    """``max(tr(R1^T R2), tr(R1^T R2 HALF_TURN_MATRIX))`` from the column dot products
    ``dk = R1[:, k] . R2[:, k]`` (arrays or torch tensors of any shape): the trace of the
    relative rotation to the nearer of R2 and its twin, ``1 + 2 cos(angle)``."""
    return d0 + abs(d1 + d2)


def grasp_rotation_angle(R1, R2) -> np.ndarray:
    """Angle between parallel-jaw grasp rotations, half-turn symmetric, radians in [0, pi].

    Args:
        R1, R2: (..., 3, 3) rotations (columns approach, closing, height), broadcastable.
    """
    R1, R2 = np.asarray(R1, dtype=np.float64), np.asarray(R2, dtype=np.float64)
    dots = np.sum(R1 * R2, axis=-2)                     # (..., 3) column dot products
    cos = (symmetric_trace(dots[..., 0], dots[..., 1], dots[..., 2]) - 1) / 2
    return np.arccos(np.clip(cos, -1.0, 1.0))


__all__ = ["HALF_TURN_MATRIX", "HALF_TURN_QUAT", "grasp_angle", "grasp_rotation_angle",
           "half_turn", "symmetric_trace"]
