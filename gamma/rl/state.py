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
    return nearest_grasps(np.asarray(rows)[None], np.array([reachability]), beta1, beta2)[0]


def nearest_grasps(rows: np.ndarray, reachability: np.ndarray, beta1: float = 0.3,
                   beta2: float = 0.2) -> np.ndarray:
    """(B, 11) ``nearest_grasp`` of B environments: rows (B, K, 10), reachability (B,) bool."""
    rows = np.asarray(rows, dtype=np.float64)
    reach = np.asarray(reachability, dtype=bool)
    B = rows.shape[0]
    p = rows[:, :, :3]
    dist = np.linalg.norm(p, axis=2)
    out = np.empty((B, NEAREST_SIZE))
    grasp = np.flatnonzero(~reach)
    if len(grasp):
        R = rot6d_to_matrix(rows[grasp, :, 3:9])  # (b, K, 3, 3)
        d0, d1, d2 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]  # dots with the gripper's axes
        angle = np.arccos(np.clip((symmetric_trace(d0, d1, d2) - 1.0) / 2.0, -1.0, 1.0))
        i = np.argmin(beta1 * dist[grasp] + beta2 * angle, axis=1)
        b = np.arange(len(grasp))
        Ri = R[b, i]
        twin = (d1[b, i] + d2[b, i]) < 0  # the twin is nearer
        Ri[twin] = Ri[twin] @ HALF_TURN_MATRIX
        out[grasp, :3] = p[grasp, i]
        out[grasp, 3:9] = matrix_to_rot6d(Ri)
        out[grasp, 9] = dist[grasp, i]
        out[grasp, 10] = angle[b, i]
    if reach.any():
        out[reach, :3] = p[reach, 0]
        out[reach, 3:9] = _IDENTITY_6D
        out[reach, 9] = dist[reach, 0]
        out[reach, 10] = 0.0
    return out


#: The PickSim observation fields the state vector is built from.
STATE_FIELDS = ("gripper_pose", "base_pose", "arm_joints", "goal_base", "goal_gripper")


def proprio_state(obs: dict, step: int, max_steps: int, reachability: bool,
                  rows: np.ndarray | None = None) -> np.ndarray:
    """The ``"state"`` vector (see the module docstring) of one PickSim observation; with
    the grasp rows (K, 10) given, their ``nearest_grasp`` is appended."""
    batch = {k: np.asarray(obs[k])[None] for k in STATE_FIELDS}
    return proprio_states(batch, np.array([step]), max_steps, np.array([reachability]),
                          None if rows is None else np.asarray(rows)[None])[0]


def proprio_states(obs: dict, steps: np.ndarray, max_steps: int, reachability: np.ndarray,
                   rows: np.ndarray | None = None) -> np.ndarray:
    """(B, D) float32 ``proprio_state`` of B environments.

    Args:
        obs: the ``STATE_FIELDS`` of B PickSim observations, stacked: ``gripper_pose``
            (B, 4, 4), ``base_pose`` (B, 3), ``arm_joints`` (B, n_arm), ``goal_base`` (B, 3),
            ``goal_gripper`` (B, 3).
        steps: (B,) steps taken in each episode.
        max_steps: the episode step limit.
        reachability: (B,) bool, the grasp rows are reachability rows.
        rows: (B, K, 10) grasp rows for the nearest-grasp part, or None.
    """
    T = np.asarray(obs["gripper_pose"], dtype=np.float64)
    base = np.asarray(obs["base_pose"], dtype=np.float64)
    B = T.shape[0]
    yaw = base[:, 2]
    c, s = np.cos(yaw), np.sin(yaw)
    R_base = np.zeros((B, 3, 3))
    R_base[:, 0, 0], R_base[:, 0, 1], R_base[:, 1, 0], R_base[:, 1, 1] = c, -s, s, c
    R_base[:, 2, 2] = 1.0
    Rt = np.swapaxes(R_base, 1, 2)
    offset = T[:, :3, 3].copy()
    offset[:, :2] -= base[:, :2]
    p = np.matmul(Rt, offset[:, :, None])[:, :, 0]
    R = np.matmul(Rt, T[:, :3, :3])
    n_arm = np.asarray(obs["arm_joints"]).shape[1]
    D = n_arm + 17 + (NEAREST_SIZE if rows is not None else 0)
    out = np.empty((B, D), dtype=np.float32)
    out[:, :n_arm] = obs["arm_joints"]
    out[:, n_arm:n_arm + 3] = obs["goal_base"]
    out[:, n_arm + 3:n_arm + 6] = obs["goal_gripper"]
    out[:, n_arm + 6:n_arm + 9] = p
    out[:, n_arm + 9:n_arm + 15] = matrix_to_rot6d(R)
    out[:, n_arm + 15] = np.asarray(steps, dtype=np.float64) / max_steps
    out[:, n_arm + 16] = np.asarray(reachability, dtype=np.float64)
    if rows is not None:
        out[:, n_arm + 17:] = nearest_grasps(rows, reachability)
    return out


__all__ = ["NEAREST_SIZE", "STATE_FIELDS", "nearest_grasp", "nearest_grasps", "proprio_state",
           "proprio_states", "state_layout", "state_size"]
