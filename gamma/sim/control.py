"""Arm controllers: what a policy's arm action means.

PickSim's arm action is a vector of joint increments (``"joint"``, fractions of the robot's
``max_joint_step``, the paper's). ``EndEffectorController`` offers the other common choice of
this field (ManiSkill's ``pd_ee_delta_pose``, a real arm's Cartesian velocity mode): the arm
action is a twist of the end effector in its own frame,

    [dx, dy, dz, rx, ry, rz] in [-1, 1]  ->  translation ``max_translation`` * [dx, dy, dz]
    (m, grasp frame) and rotation vector ``max_rotation`` * [rx, ry, rz] (rad, grasp frame),

turned into PickSim's joint action by one damped least-squares step on the arm's Jacobian at
the measured joints, scaled as a whole (direction kept) so that no joint exceeds
``max_joint_step``. It reads only what the robot knows of itself (its kinematic model and
joint readings, gamma.sim.robot_model), so a policy acting through it stays observation-only.

The grasp rows of the policy's state are grasp poses in the same gripper frame, so reaching a
row means commanding its position and its rotation's log: a map a small network learns far
sooner than the arm's inverse Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from gamma.geometry.rotations import rotation_log
from gamma.sim.ik import dls_twists
from gamma.sim.robots.base import RobotSpec

ARM_CONTROLS = ("joint", "ee")


@dataclass(frozen=True)
class EndEffectorConfig:
    """Scales of the end-effector twist action.

    Attributes:
        max_translation: translation at action 1 per control step, m (0.01: 0.1 m/s at the
            task's 10 Hz; Fetch's joint step limit caps it near 0.008 m at its home pose).
        max_rotation: rotation at action 1 per control step, rad (0.05: 2.9 degrees).
        damping: lambda of the damped least-squares step, in the units of the weighted error.
        rot_weight: metres per radian weighting rotation against translation in that step.
    """

    max_translation: float = 0.01
    max_rotation: float = 0.05
    damping: float = 0.02
    rot_weight: float = 0.3

    def __post_init__(self):
        for name in ("max_translation", "max_rotation", "damping", "rot_weight"):
            if not getattr(self, name) > 0:
                raise ValueError(f"EndEffectorConfig.{name}: must be positive, got "
                                 f"{getattr(self, name)}")


def arm_action_size(robot: RobotSpec, arm_control: str) -> int:
    """Length of the arm part of an action: n_arm joint increments or a 6-D twist."""
    if arm_control not in ARM_CONTROLS:
        raise ValueError(f"arm_control: expected one of {ARM_CONTROLS}, got {arm_control!r}")
    return robot.n_arm if arm_control == "joint" else 6


def action_size(robot: RobotSpec, arm_control: str = "joint") -> int:
    """A = 3 (base) + arm part + 1 (gripper switch)."""
    return 3 + arm_action_size(robot, arm_control) + 1


class EndEffectorController:
    """Turns end-effector twist actions into PickSim joint actions on the robot's own model.

    Args:
        robot: the RobotSpec.
        config: EndEffectorConfig.
    """

    def __init__(self, robot: RobotSpec, config: EndEffectorConfig | None = None):
        from gamma.sim.robot_model import build_robot_model, robot_qpos

        self.robot = robot
        self.config = config or EndEffectorConfig()
        self.model, self.index = build_robot_model(robot)
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = robot_qpos(self.model, self.index, robot)

    def joint_increments(self, arm_joints, twist) -> np.ndarray:
        """(n_arm,) joint increments, rad, realising the twist (6,) in [-1, 1] from joints
        ``arm_joints`` (n_arm,), rad, scaled so that none exceeds max_joint_step."""
        tw = np.asarray(twist, dtype=np.float64).reshape(6)
        q = np.asarray(arm_joints, dtype=np.float64).reshape(1, -1)
        return self.joint_increments_many(q, tw[None])[0]

    def joint_increments_many(self, arm_joints, twists) -> np.ndarray:
        """(B, n_arm) ``joint_increments`` of B arm states (B, n_arm), rad, and twists (B, 6)
        in [-1, 1]: the Jacobians one by one on the robot model, the damped least-squares
        steps together."""
        m, d, ix, c = self.model, self.data, self.index, self.config
        tw = np.clip(np.asarray(twists, dtype=np.float64), -1.0, 1.0)
        q = np.asarray(arm_joints, dtype=np.float64)
        B = q.shape[0]
        jacp = np.zeros((B, 3, m.nv))
        jacr = np.zeros((B, 3, m.nv))
        R = np.empty((B, 3, 3))  # grasp frame in the robot's base frame
        for b in range(B):
            d.qpos[ix.arm_qpos] = q[b]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            R[b] = d.site_xmat[ix.ee_site].reshape(3, 3)
            mujoco.mj_jacSite(m, d, jacp[b], jacr[b], ix.ee_site)
        dp = np.matmul(R, (c.max_translation * tw[:, :3])[:, :, None])[:, :, 0]
        drot = np.matmul(R, (c.max_rotation * tw[:, 3:])[:, :, None])[:, :, 0]
        dq = dls_twists(jacp[:, :, ix.arm_dof], jacr[:, :, ix.arm_dof], dp, drot, c.damping,
                        c.rot_weight)
        peak = np.abs(dq).max(axis=1) / self.robot.max_joint_step
        return np.where((peak > 1.0)[:, None], dq / np.maximum(peak, 1.0)[:, None], dq)

    def joint_action(self, action, arm_joints) -> np.ndarray:
        """PickSim's (3 + n_arm + 1,) joint action of an (3 + 6 + 1,) twist action in [-1, 1],
        given the measured ``arm_joints`` (n_arm,), rad."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (10,):
            raise ValueError(f"action: expected shape (10,) (base 3, twist 6, switch 1), got "
                             f"{a.shape}")
        return self.joint_actions(a[None], np.asarray(arm_joints, dtype=np.float64)[None])[0]

    def joint_actions(self, actions, arm_joints) -> np.ndarray:
        """(B, 3 + n_arm + 1) ``joint_action`` of B twist actions (B, 10) at the measured
        joints (B, n_arm), rad."""
        a = np.asarray(actions, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 10:
            raise ValueError(f"actions: expected shape (B, 10) (base 3, twist 6, switch 1), "
                             f"got {a.shape}")
        dq = self.joint_increments_many(arm_joints, a[:, 3:9])
        # the increments are clipped to the joint step, so the quotient is within [-1, 1] but
        # for its rounding: clipped so that the action stays inside PickSim's action space
        steps = np.clip(dq / self.robot.max_joint_step, -1.0, 1.0)
        return np.concatenate([a[:, :3], steps, a[:, 9:]], axis=1)

    def pose(self, arm_joints) -> np.ndarray:
        """(4, 4) the grasp frame in the robot's base frame at ``arm_joints``."""
        d, ix = self.data, self.index
        d.qpos[ix.arm_qpos] = np.asarray(arm_joints, dtype=np.float64)
        mujoco.mj_kinematics(self.model, d)
        T = np.eye(4)
        T[:3, :3] = d.site_xmat[ix.ee_site].reshape(3, 3)
        T[:3, 3] = d.site_xpos[ix.ee_site]
        return T


def twist_of(T_from: np.ndarray, T_to: np.ndarray) -> np.ndarray:
    """(6,) the displacement (translation, rotation vector) taking pose T_from to T_to, both
    (4, 4), expressed in T_from's frame (m, rad)."""
    R = T_from[:3, :3]
    return np.concatenate([R.T @ (T_to[:3, 3] - T_from[:3, 3]),
                           rotation_log(R.T @ T_to[:3, :3])])


__all__ = ["ARM_CONTROLS", "EndEffectorConfig", "EndEffectorController", "action_size",
           "arm_action_size", "twist_of"]
