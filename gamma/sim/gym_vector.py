"""The batched pick environment as a ``gymnasium.vector.VectorEnv`` (``PickVecEnv``).

``gymnasium.make_vec("gamma/Pick-Fetch-v0", num_envs=E, vectorization_mode="vector_entry_point")``
gives one: E PickSims in worker processes (gamma.sim.vector.BatchedPickEnv, shared memory),
observations as the single environment's (gamma.sim.env.observation_space) batched to
(E, ...) arrays and copied out of the shared block, actions (E, A) in [-1, 1]. Episodes reset
in the step that ends them (``AutoresetMode.SAME_STEP``): the returned observation is the new
episode's first, the ended episode's last is in ``info["final_obs"]`` (a (E,) object array,
None where ``info["_final_obs"]`` is False), its statistics in ``info["final_info"]`` (a dict
of (E,) arrays with their ``_`` masks, as Gymnasium's own vector environments give them).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from gamma.sim.env import observation_space
from gamma.sim.robots import get_robot
from gamma.sim.tasks.pick import DepthConfig, PickConfig
from gamma.sim.vector import INFO_KEYS, BatchedPickEnv, WorkerExtension


class _KeepFinal:
    """In a worker: the ended episodes' last observations into ``final_<name>``."""

    def __init__(self, lo: int, views: dict, names: tuple[str, ...]):
        self.lo, self.v, self.names = lo, views, names

    def after_reset(self, js, obs) -> None:
        pass

    def after_step(self, js, obs, infos, dones) -> None:
        for j, o, done in zip(js, obs, dones):
            if done:
                for name in self.names:
                    self.v[f"final_{name}"][self.lo + j] = o[name]

    def get_state(self):
        return None

    def set_state(self, state) -> None:
        pass


class _FinalObservations(WorkerExtension):
    """A WorkerExtension that keeps each ended episode's last observation (shared arrays
    ``final_<name>`` beside the observations)."""

    def __init__(self, space: spaces.Dict):
        self.names = tuple(space.spaces)
        self.fields = {f"final_{k}": (s.shape, s.dtype) for k, s in space.spaces.items()}

    def start(self, lo, hi, sims, views, seed):
        return _KeepFinal(lo, views, self.names)


class PickVecEnv(gym.vector.VectorEnv):
    """E pick environments (BatchedPickEnv) behind Gymnasium's vector API.

    Args:
        num_envs: E.
        robot: ``"fetch"`` or ``"b1z1"``.
        cluttered: training episode kind.
        mode, width, height, max_steps: as gamma.sim.env.PickEnv; or
        config: a full PickConfig.
        num_workers: worker processes (None: one per core; 0: in this process).
        seed: base seed of the episode draws (environment i draws from (seed, i)).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012 (gymnasium API)

    def __init__(self, num_envs: int = 1, robot: str = "fetch", cluttered: bool = False,
                 mode: str = "kinematic", width: int = 64, height: int = 64,
                 max_steps: int | None = None, config: PickConfig | None = None,
                 num_workers: int | None = None, seed: int = 0):
        config = config or PickConfig(mode=mode, max_steps=max_steps,
                                      depth=DepthConfig(width=width, height=height))
        self.num_envs = num_envs
        self.single_observation_space = observation_space(robot, config)
        self.single_action_space = spaces.Box(-1.0, 1.0, (3 + get_robot(robot).n_arm + 1,),
                                              np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.env = BatchedPickEnv(num_envs, robot, cluttered, config, num_workers, seed,
                                  extension=_FinalObservations(self.single_observation_space))

    def _obs(self, prefix: str = "") -> dict[str, np.ndarray]:
        views = self.env.extra if prefix else self.env.obs
        return {k: np.array(views[prefix + k]) for k in self.single_observation_space.spaces}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """New episodes in every environment; ``seed`` restarts their draws from
        (seed, i). Returns (obs, {})."""
        self.env.reset(seed=seed)
        return self._obs(), {}

    def step(self, actions):
        """Step all environments with (E, A) actions; (obs, reward (E,) float64, terminated
        (E,) bool, truncated (E,) bool, info: INFO_KEYS as (E,) arrays, ``final_obs``,
        ``final_info`` and their masks)."""
        _, reward, terminated, truncated, stats = self.env.step(actions)
        done = terminated | truncated
        info = dict(stats)
        if done.any():
            final = self._obs("final_")
            info["final_obs"] = np.array([{k: v[i] for k, v in final.items()} if d else None
                                          for i, d in enumerate(done)], dtype=object)
            # as Gymnasium's own vector envs: each statistic an (E,) array, 0 where the
            # episode goes on, beside its ``_`` mask
            final_info = {}
            for k, v in stats.items():
                final_info[k] = np.where(done, v, 0.0)
                final_info[f"_{k}"] = done.copy()
            info["final_info"] = final_info
            info["_final_obs"] = info["_final_info"] = done.copy()
        return self._obs(), reward, terminated, truncated, info

    def close(self, **kwargs) -> None:
        """Stop the workers."""
        self.env.close()


__all__ = ["INFO_KEYS", "PickVecEnv"]
