"""Gymnasium environment around PickSim (ids ``gamma/Pick-Fetch-v0``, ``gamma/Pick-B1Z1-v0``).

``reset(seed=...)`` seeds the environment's generator, from which each episode draws a
training seed (gamma.sim.episodes.training_seed_limit: the pinned training pool's seeds);
``options={"episode": Episode}`` or
``options={"eval": (kind, i)}`` runs a given episode (e.g. one of the evaluation sets).
Observation and action layout: gamma.sim.tasks.pick.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gamma.sim.depth import DepthConfig
from gamma.sim.episodes import eval_episode, training_episode, training_seed_limit
from gamma.sim.robots import get_robot
from gamma.sim.scenes.types import Episode
from gamma.sim.tasks.grasps import mesh_annotation_source
from gamma.sim.tasks.pick import PickConfig, PickSim


def observation_space(robot_name: str, config: PickConfig) -> spaces.Dict:
    """The Dict observation space of PickSim observations."""
    r = get_robot(robot_name)
    h, w, far = config.depth.height, config.depth.width, config.depth.max_depth
    f32, inf = np.float32, 100.0  # "inf": finite bounds, poses and goals stay within a room
    lo = np.asarray(r.arm_lower, f32) - 0.05  # physics-mode joints may overshoot a little
    hi = np.asarray(r.arm_upper, f32) + 0.05
    return spaces.Dict({
        "head_depth": spaces.Box(0.0, far, (h, w), f32),
        "gripper_depth": spaces.Box(0.0, far, (h, w), f32),
        "head_intrinsics": spaces.Box(0.0, 1e5, (3, 3), f32),
        "gripper_intrinsics": spaces.Box(0.0, 1e5, (3, 3), f32),
        "head_camera_pose": spaces.Box(-inf, inf, (4, 4), f32),
        "gripper_camera_pose": spaces.Box(-inf, inf, (4, 4), f32),
        "arm_joints": spaces.Box(lo, hi, (r.n_arm,), f32),
        "base_pose": spaces.Box(-inf, inf, (3,), f32),
        "goal_world": spaces.Box(-inf, inf, (3,), f32),
        "step": spaces.Box(0, np.iinfo(np.int32).max, (1,), np.int32),
        "goal_base": spaces.Box(-inf, inf, (3,), f32),
        "goal_gripper": spaces.Box(-inf, inf, (3,), f32),
        "gripper_pose": spaces.Box(-inf, inf, (4, 4), f32),
    })


class PickEnv(gym.Env):
    """The paper's mobile pick task in a generated MuJoCo room.

    Args:
        robot: ``"fetch"`` or ``"b1z1"``.
        cluttered: draw cluttered (True) or non-cluttered training episodes.
        mode: ``"kinematic"`` (default) or ``"physics"``.
        width, height: depth image size, pixels (default 64x64).
        max_steps: step limit (default: the robot's ``episode_steps``).
        config: a full PickConfig; overrides mode/width/height/max_steps when given.
        grasp_source: object-frame grasp annotations for GraspSR (default: mesh annotation).
        render_mode: None or ``"rgb_array"`` (third-person view beside the depth images).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 (gymnasium API)

    def __init__(self, robot: str = "fetch", cluttered: bool = False, mode: str = "kinematic",
                 width: int = 64, height: int = 64, max_steps: int | None = None,
                 config: PickConfig | None = None, grasp_source=None,
                 render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.robot_name = robot
        self.cluttered = bool(cluttered)
        self._seed_limit = training_seed_limit(robot, self.cluttered)
        self.config = config or PickConfig(mode=mode, max_steps=max_steps,
                                           depth=DepthConfig(width=width, height=height))
        self.sim = PickSim(get_robot(robot), self.config, grasp_source or mesh_annotation_source)
        self.observation_space = observation_space(robot, self.config)
        self.action_space = spaces.Box(-1.0, 1.0, (self.sim.action_dim,), np.float32)
        self.render_mode = render_mode
        self._last_obs = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "episode" in options:
            episode = options["episode"]
            if not isinstance(episode, Episode):
                raise ValueError("options['episode']: expected an Episode")
        elif "eval" in options:
            kind, i = options["eval"]
            episode = eval_episode(self.robot_name, kind, int(i))
        else:
            ep_seed = int(self.np_random.integers(self._seed_limit))
            episode = training_episode(self.robot_name, ep_seed, self.cluttered)
        obs, info = self.sim.reset(episode)
        self._last_obs = obs
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.sim.step(action)
        self._last_obs = obs
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self):
        """(H, W, 3) uint8: third-person view beside the head and gripper depth images."""
        if self.render_mode != "rgb_array" or self._last_obs is None:
            return None
        from gamma.sim.render import episode_frame

        return episode_frame(self.sim, self._last_obs)
