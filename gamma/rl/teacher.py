"""An observation-only servo controller on the learning state: a teacher for the policy.

``ServoTeacher`` maps the learning environment's ``"state"`` vector (twist actions,
``nearest_grasp_state``; gamma.rl.env) to actions by a few fixed rules:

1. **Base.** Turn towards p_goal (base frame) and drive until it is ``reach`` metres ahead.
2. **Look.** While the rows are reachability rows (nothing fused yet), move the gripper to
   ``look_distance`` from p_goal with its approach axis (x) pointing at it, so that the gripper
   camera sees the region of interest.
3. **Align, then approach.** With fused grasps, servo onto the nearest one (the state's
   nearest-grasp part: its position and rotation in the gripper frame): turn by the rotation's
   log; move to a pre-grasp point ``pregrasp`` metres back along the grasp's approach axis
   until aligned (lateral offset and angle below ``align_*``), then along that axis onto it.
4. **Call** the grasp once within ``call_distance`` and ``call_angle`` of it.

With ``goal_approach`` (for a state that never holds grasps: reachability rows or no rows),
rule 2 becomes an approach to a grasp guessed at p_goal: descending at ``goal_elevation``
along the horizontal bearing from the gripper, closing axis horizontal, first to
``look_distance`` before it along that axis (the gripper camera sees p_goal on the way),
then onto it, calling within ``call_distance``; as the sense-plan-act baseline without
grasps guesses along its camera's view.

It reads only the state (joints, p_goal in base and gripper frames, the nearest fused grasp),
which is what the learned policy reads, and serves as a demonstrator for behaviour cloning
(gamma.rl.bc) and as a reference of what the state makes possible.
"""

from __future__ import annotations

import numpy as np

from gamma.geometry.rot6d import rot6d_to_matrix
from gamma.geometry.rotations import rotation_log
from gamma.rl.config import ServoConfig
from gamma.rl.state import state_layout, state_size
from gamma.sim.control import EndEffectorConfig
from gamma.sim.robots import get_robot


class ServoTeacher:
    """Actions (E, 10) in [-1, 1] (base 3, twist 6, switch 1) from states (E, D).

    Args:
        robot: robot name (the state's layout depends on its arm's joint count).
        end_effector: the twist scales the environment uses.
        config: ServoConfig.
    """

    def __init__(self, robot: str, end_effector: EndEffectorConfig | None = None,
                 config: ServoConfig | None = None):
        self.robot = get_robot(robot)
        self.ee = end_effector or EndEffectorConfig()
        self.config = config or ServoConfig()
        self._at = state_layout(self.robot.n_arm)

    def act(self, state: np.ndarray) -> np.ndarray:
        s = np.asarray(state, dtype=np.float64)
        size = state_size(self.robot.name, nearest_grasp_state=True)
        if s.ndim != 2 or s.shape[1] != size:
            raise ValueError(f"state: expected shape (E, {size}) (with the nearest-grasp "
                             f"part), got {s.shape}")
        return np.stack([self._act_one(row) for row in s])

    def _act_one(self, s: np.ndarray) -> np.ndarray:
        c, at = self.config, self._at
        goal_base, goal_grip = s[at["goal_base"]], s[at["goal_gripper"]]
        reach_rows = s[at["reachability"]][0] > 0.5
        near_p = s[at["nearest_position"]]
        near_R = rot6d_to_matrix(s[at["nearest_rotation"]])
        near_dist, near_angle = s[at["nearest_distance"]][0], s[at["nearest_angle"]][0]
        a = np.zeros(10)
        # base
        bearing = np.arctan2(goal_base[1], goal_base[0])
        ahead = np.hypot(goal_base[0], goal_base[1]) - c.reach
        a[2] = np.clip(c.heading_gain * bearing, -1, 1)
        if abs(bearing) < c.drive_bearing:
            a[0] = np.clip(c.drive_gain * ahead, -1, 1)
        # arm
        if reach_rows and c.goal_approach:
            trans, rot, a[9] = self._goal_approach(s)
        elif reach_rows:
            d = np.linalg.norm(goal_grip)
            u = goal_grip / max(d, 1e-9)
            trans = (d - c.look_distance) * u
            axis = np.cross([1.0, 0.0, 0.0], u)
            sin = np.linalg.norm(axis)
            rot = axis / max(sin, 1e-9) * np.arctan2(sin, u[0])
        else:
            rot = rotation_log(near_R)
            approach = near_R[:, 0]
            along = float(near_p @ approach)
            lateral = np.linalg.norm(near_p - along * approach)
            aligned = lateral < c.align_lateral and near_angle < c.align_angle
            trans = near_p if aligned else near_p - c.pregrasp * approach
            if near_dist < c.call_distance and near_angle < c.call_angle:
                a[9] = 1.0
        t = c.gain * trans / self.ee.max_translation
        r = c.gain * rot / self.ee.max_rotation
        a[3:6] = t / max(1.0, np.abs(t).max())
        a[6:9] = r / max(1.0, np.abs(r).max())
        if a[9] <= 0:
            a[9] = -1.0
        return a

    def _goal_approach(self, s: np.ndarray):
        """(translation (3,), rotation vector (3,), switch) in the gripper frame towards the
        goal grasp: at p_goal, approach axis descending at ``goal_elevation`` along the
        horizontal bearing from the gripper, closing axis horizontal (the twin nearer the
        gripper's)."""
        c, at = self.config, self._at
        goal, grip = s[at["goal_base"]], s[at["gripper_position"]]
        R_bg = rot6d_to_matrix(s[at["gripper_rotation"]])
        flat = np.array([goal[0] - grip[0], goal[1] - grip[1], 0.0])
        flat = flat / max(np.linalg.norm(flat), 1e-9)
        x = np.cos(c.goal_elevation) * flat - np.array([0.0, 0.0, np.sin(c.goal_elevation)])
        y = np.cross([0.0, 0.0, 1.0], x)
        y /= max(np.linalg.norm(y), 1e-9)
        if y @ R_bg[:, 1] < 0:
            y = -y
        R_bd = np.stack([x, y, np.cross(x, y)], axis=1)
        rot = rotation_log(R_bg.T @ R_bd)
        to_goal = goal - grip
        along = float(to_goal @ x)
        lateral = np.linalg.norm(to_goal - along * x)
        aligned = lateral < c.align_lateral and np.linalg.norm(rot) < c.align_angle
        target = goal if aligned else goal - c.look_distance * x
        call = 1.0 if np.linalg.norm(to_goal) < c.call_distance and aligned else -1.0
        return R_bg.T @ (target - grip), rot, call


class ServoPolicy:
    """The servo teacher as an evaluation method: ``act(obs, graspability)`` on one PickSim
    observation and the episode's pipeline map (E = 1), PickSim's joint action out.

    Args:
        robot: RobotSpec or name.
        pipeline: the episode's GraspabilityPipeline (E = 1), reset.
        seed: seed of the grasp-row sampling.
        n_grasps: K, rows the nearest grasp is chosen from (as in a learning environment).
        config: ServoConfig.
        end_effector: twist scales.
    """

    def __init__(self, robot, pipeline, seed: int = 0, n_grasps: int = 128,
                 config: ServoConfig | None = None,
                 end_effector: EndEffectorConfig | None = None):
        from gamma.encoding.graspability_state import GraspStateConfig
        from gamma.rl.agent import PolicyObservation
        from gamma.rl.contract import GraspStateKind, PolicyIO
        from gamma.sim.control import EndEffectorController

        spec = get_robot(robot) if isinstance(robot, str) else robot
        self.teacher = ServoTeacher(spec.name, end_effector, config)
        io = PolicyIO(spec.name, GraspStateKind.FUSED, n_grasps, use_depth=False,
                      depth_size=(1, 1), max_depth=1.0, nearest_grasp_state=True,
                      arm_control="ee", end_effector=end_effector or EndEffectorConfig(),
                      max_steps=spec.episode_steps)
        self.observe = PolicyObservation(pipeline, io, GraspStateConfig(n_grasps=n_grasps), seed)
        self.controller = EndEffectorController(spec, end_effector)

    def act(self, obs, graspability=None) -> np.ndarray:
        """PickSim's (3 + n_arm + 1,) action in [-1, 1]."""
        twist = self.teacher.act(self.observe(obs)["state"])[0]
        return self.controller.joint_action(twist, obs["arm_joints"])


__all__ = ["ServoConfig", "ServoPolicy", "ServoTeacher"]
