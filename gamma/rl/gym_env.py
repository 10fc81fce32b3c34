"""The learning environment as plain Gymnasium environments: numpy in and out.

- ``GraspabilityVecEnv``: E learning environments (gamma.rl.env.GammaVecEnv: the simulator
  and the graspability pipeline in the workers) as a ``gymnasium.vector.VectorEnv`` whose
  observations (the policy's: gamma.rl.contract.PolicyIO), rewards and flags are numpy
  arrays; same-step autoreset, the ended episodes' last observations in
  ``info["final_obs"]`` where ``info["_final_obs"]`` is True.
- ``GraspabilityEnv``: one such environment as a ``gymnasium.Env``.

Gym ids ``gamma/Graspability-Fetch-v0`` and ``gamma/Graspability-B1Z1-v0``, registered when
``gamma.rl`` is imported: ``gymnasium.make(id)`` gives a ``GraspabilityEnv``,
``gymnasium.make_vec(id, num_envs=E, vectorization_mode="vector_entry_point")`` a
``GraspabilityVecEnv``. Keyword arguments: ``method`` (gamma.rl.presets.METHODS: the grasp
state and the reward), ``preset`` (gamma.rl.presets.PRESETS: K, depth, arm control, reward
weights; default the shipped policies' ``cpu-dagger``, whose observations and actions they
act on), ``cluttered``, ``seed`` and, for the vector env, ``num_workers`` (0, the default:
in this process; None: the preset's worker processes).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from gamma.rl.env import GammaVecEnv, LearningEnvConfig
from gamma.rl.presets import DEFAULT_PRESET


def learning_env_config(robot: str = "fetch", method: str = "gamma", preset: str = DEFAULT_PRESET,
                        cluttered: bool = False, num_envs: int = 1,
                        num_workers: int | None = 0, seed: int = 0) -> LearningEnvConfig:
    """The LearningEnvConfig that ``gamma train --method METHOD --robot ROBOT --preset
    PRESET`` steps, with E = ``num_envs`` on ``num_workers`` processes (None: the preset's)."""
    from dataclasses import replace

    from gamma.rl.train import TrainConfig

    config = TrainConfig(method=method, robot=robot, cluttered=cluttered, preset=preset,
                         seed=seed, num_envs=num_envs, num_workers=num_workers,
                         steps=1).env_config()
    return replace(config, num_envs=num_envs,
                   num_workers=config.num_workers if num_workers is None else num_workers)


def _numpy(x):
    return x.detach().cpu().numpy() if torch.is_tensor(x) else x


class GraspabilityVecEnv(GammaVecEnv):
    """GammaVecEnv with numpy observations (dict of (E, ...) float32 arrays), rewards ((E,)
    float32), flags ((E,) bool) and final observations, as Gymnasium's vector API expects.

    Args:
        robot, method, preset, cluttered, num_envs, num_workers, seed: as
            ``learning_env_config``; or
        config: a LearningEnvConfig (then the others are ignored).
    """

    def __init__(self, robot: str = "fetch", method: str = "gamma", preset: str = DEFAULT_PRESET,
                 cluttered: bool = False, num_envs: int = 1, num_workers: int | None = 0,
                 seed: int = 0, config: LearningEnvConfig | None = None):
        super().__init__(config or learning_env_config(robot, method, preset, cluttered,
                                                       num_envs, num_workers, seed))

    def _obs(self, final: bool = False) -> dict[str, np.ndarray]:
        return {k: _numpy(v) for k, v in super()._obs(final).items()}

    def step(self, actions):
        obs, reward, terminated, truncated, info = super().step(actions)
        return obs, _numpy(reward), _numpy(terminated), _numpy(truncated), info


class GraspabilityEnv(gym.Env):
    """One learning environment (GraspabilityVecEnv with E = 1, in this process) as a
    ``gymnasium.Env``: observations are the policy's (a Dict of float32 arrays), the reward
    the method's; an ended episode returns its last observation and waits for ``reset``.

    Args: as ``learning_env_config`` (``num_envs`` 1, no worker process).
    """

    metadata = {"render_modes": []}  # noqa: RUF012 (gymnasium API)

    def __init__(self, robot: str = "fetch", method: str = "gamma", preset: str = DEFAULT_PRESET,
                 cluttered: bool = False, seed: int = 0):
        self._vec = GraspabilityVecEnv(robot, method, preset, cluttered, 1, 0, seed)
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space
        self._next = None  # the episode the vector env began when the last one ended

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new training episode; ``seed`` restarts the episode draws from it. Without a
        seed, after an ended episode: the one the environment began then (the episodes
        are the vector env's, in its order)."""
        super().reset(seed=seed)
        if seed is None and self._next is not None:
            obs, self._next = self._next, None
            return obs, {}
        obs, _ = self._vec.reset(seed=seed)
        self._next = None
        return {k: v[0] for k, v in obs.items()}, {}

    def step(self, action):
        action = np.asarray(action, dtype=np.float32)
        obs, reward, terminated, truncated, info = self._vec.step(action[None])
        if terminated[0] or truncated[0]:
            self._next = {k: v[0].copy() for k, v in obs.items()}
            obs = info["final_obs"]
        # the step's statistics (gamma.sim.vector.INFO_KEYS, ...); None where undefined (NaN:
        # lift_success in kinematic mode)
        out = {k: None if np.isnan(v[0]) else float(v[0]) for k, v in info.items()
               if isinstance(v, np.ndarray) and v.shape == (1,) and not k.startswith("_")}
        out["terms"] = {k: float(v[0]) for k, v in info["terms"].items()}
        return ({k: v[0] for k, v in obs.items()}, float(reward[0]), bool(terminated[0]),
                bool(truncated[0]), out)

    def close(self):
        self._vec.close()


__all__ = ["GraspabilityEnv", "GraspabilityVecEnv", "learning_env_config"]
