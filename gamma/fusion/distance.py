"""D_gg of Eq. (7) for a plain GraspSet (numpy), used by the no-fusion ablation."""

from __future__ import annotations

import math

import numpy as np

from gamma.fusion.fusion import check_gripper_poses
from gamma.fusion.quality import grasp_angles
from gamma.grasps import GraspSet


def distance_to_grasps(grasps: GraspSet, gripper_q, gripper_p, *, beta1: float = 0.3,
                       beta2: float = 0.2, symmetric: bool = True, scores=None) -> float:
    """min over grasps of exp(-s) (beta1 |p_grip - p| + beta2 theta(q_grip, q)), Eq. (7).

    Args:
        grasps: N grasps, world frame.
        gripper_q: (4,) gripper orientation (w, x, y, z), GraspNet axes, world frame; any
            finite non-zero norm (normalized here, overflow-free).
        gripper_p: (3,) gripper grasp point, world frame, metres.
        beta1: weight per metre; beta2: weight per radian.
        symmetric: theta is the smaller of the angles to the grasp and to its 180-degree turn
            about the approach axis.
        scores: (N,) finite non-negative scores s to use instead of ``grasps.scores``.

    Returns:
        D_gg; +inf for an empty set.

    Raises:
        ValueError / TypeError naming ``grasps``, ``gripper_q``, ``gripper_p`` or ``scores``.
    """
    if not isinstance(grasps, GraspSet):
        raise TypeError(f"grasps: expected a GraspSet, got {type(grasps).__name__}")
    q, p = check_gripper_poses(gripper_q, gripper_p, None)
    if len(grasps) == 0:
        return math.inf
    s = grasps.scores if scores is None else np.asarray(scores, dtype=np.float64)
    if s.shape != (len(grasps),):
        raise ValueError(f"scores: expected shape ({len(grasps)},), got {s.shape}")
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise ValueError("scores: must be finite and non-negative")
    theta = grasp_angles(q, grasps.quaternions, symmetric)[0]
    dist = np.linalg.norm(grasps.positions - p[0], axis=1)
    return float(np.min(np.exp(-s) * (beta1 * dist + beta2 * theta)))
