"""The learning state vector (``"state"`` of the learning environment's observation): its
parts and their layout, built from one PickSim observation.

Layout (``state_layout``), float32: arm joints (rad), p_goal in the base frame (3) and in the
grasp frame (3), the grasp frame's position (3) and 6D rotation (6) in the base frame,
t / t_max, 1.0 when the grasp rows are reachability rows; with the nearest-grasp part 11 more
(``nearest_grasp``). Pure numpy: the policy, its teacher and the evaluation wrappers build the
same vector from the same observation.
"""

from __future__ import annotations

import numpy as np

from gamma.geometry.rot6d import matrix_to_rot6d, rot6d_to_matrix
from gamma.grasps.symmetry import HALF_TURN_MATRIX, symmetric_trace
from gamma.sim.robots import get_robot

#: Length of the nearest-grasp part of the state.
NEAREST_SIZE = 11
_IDENTITY_6D = matrix_to_rot6d(np.eye(3))


def state_size(robot: str, nearest_grasp_state: bool = False) -> int:
    """Length of the ``"state"`` vector for a robot."""
    return get_robot(robot).n_arm + 17 + (NEAREST_SIZE if nearest_grasp_state else 0)


def state_layout(n_arm: int) -> dict[str, slice]:
    """Where each part of the ``"state"`` vector is, for an arm of ``n_arm`` joints: names
    ``arm_joints``, ``goal_base``, ``goal_gripper``, ``gripper_position``,
    ``gripper_rotation``, ``time``, ``reachability`` and, with ``nearest_grasp_state``,
    ``nearest_position``, ``nearest_rotation``, ``nearest_distance``, ``nearest_angle``
    (the order ``proprio_state`` writes them in)."""
    sizes = [("arm_joints", n_arm), ("goal_base", 3), ("goal_gripper", 3),
             ("gripper_position", 3), ("gripper_rotation", 6), ("time", 1),
             ("reachability", 1), ("nearest_position", 3), ("nearest_rotation", 6),
             ("nearest_distance", 1), ("nearest_angle", 1)]
    layout, start = {}, 0
    for name, size in sizes:
        layout[name] = slice(start, start + size)
        start += size
    return layout


def nearest_grasp(rows: np.ndarray, reachability: bool, beta1: float = 0.3,
                  beta2: float = 0.2) -> np.ndarray:
    """(11,) the grasp row nearest to the gripper: position (3, m) and 6D rotation (6) in the
    gripper frame, distance (m) and angle (rad).

    Args:
        rows: (K, 10) grasp rows in the gripper frame (``"grasps"``).
        reachability: the rows are reachability rows (p_goal with random orientations): the
            result is p_goal with the identity rotation, angle 0.
        beta1, beta2: weights of distance (per m) and angle (per rad) in "nearest"
            (Eq. (7)'s, without its score factor).

    Of a grasp's two equivalent parallel-jaw poses the one closer to the gripper's is given,
    so that the rotation is the one to turn by.
    """
    rows = np.asarray(rows, dtype=np.float64)
    p = rows[:, :3]
    dist = np.linalg.norm(p, axis=1)
    if reachability:
        i = 0
        return np.concatenate([p[i], _IDENTITY_6D, [dist[i], 0.0]])
    R = rot6d_to_matrix(rows[:, 3:9])
    d0, d1, d2 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]  # column dots with the gripper's axes
    angle = np.arccos(np.clip((symmetric_trace(d0, d1, d2) - 1.0) / 2.0, -1.0, 1.0))
    i = int(np.argmin(beta1 * dist + beta2 * angle))
    Ri = R[i] @ HALF_TURN_MATRIX if d1[i] + d2[i] < 0 else R[i]  # the twin is nearer
    return np.concatenate([p[i], matrix_to_rot6d(Ri), [dist[i], angle[i]]])


def proprio_state(obs: dict, step: int, max_steps: int, reachability: bool,
                  rows: np.ndarray | None = None) -> np.ndarray:
    """The ``"state"`` vector (see the module docstring) of one PickSim observation; with
    the grasp rows (K, 10) given, their ``nearest_grasp`` is appended."""
    T_grip = np.asarray(obs["gripper_pose"], dtype=np.float64)
    x, y, yaw = np.asarray(obs["base_pose"], dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    R_base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    p = R_base.T @ (T_grip[:3, 3] - np.array([x, y, 0.0]))
    r6 = matrix_to_rot6d(R_base.T @ T_grip[:3, :3])
    parts = [obs["arm_joints"], obs["goal_base"], obs["goal_gripper"], p, r6,
             [step / max_steps, float(reachability)]]
    if rows is not None:
        parts.append(nearest_grasp(rows, reachability))
    return np.concatenate(parts).astype(np.float32)


__all__ = ["NEAREST_SIZE", "nearest_grasp", "proprio_state", "state_layout", "state_size"]
