"""Gymnasium ids of the pick environments, registered when ``gamma.sim`` is imported.

- ``gamma/Pick-Fetch-v0``, ``gamma/Pick-B1Z1-v0``: the pick task (gamma.sim.env.PickEnv; its
  keyword arguments ``cluttered``, ``mode``, ``width``, ``height``, ``max_steps``, ... pass
  through ``gymnasium.make``; ``gymnasium.make_vec(..., num_envs=E,
  vectorization_mode="vector_entry_point")`` gives E of them in worker processes,
  gamma.sim.gym_vector.PickVecEnv);
- ``gamma/Graspability-Fetch-v0``, ``gamma/Graspability-B1Z1-v0``: the learning environment,
  the task with the graspability pipeline and a learned method's observation and reward
  (gamma.rl.gym_env: ``gymnasium.make`` gives one environment, ``gymnasium.make_vec(...,
  vectorization_mode="vector_entry_point")`` E of them in worker processes). Named by their
  entry points, so registering them loads neither module.
"""

from __future__ import annotations

import gymnasium as gym

#: env id -> robot name
ENV_IDS = {"gamma/Pick-Fetch-v0": "fetch", "gamma/Pick-B1Z1-v0": "b1z1"}
#: env id -> robot name, the learning environment's
GRASPABILITY_IDS = {"gamma/Graspability-Fetch-v0": "fetch",
                    "gamma/Graspability-B1Z1-v0": "b1z1"}


def register_envs() -> None:
    """Register every id in ENV_IDS (idempotent)."""
    for env_id, robot in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="gamma.sim.env:PickEnv",
                         vector_entry_point="gamma.sim.gym_vector:PickVecEnv",
                         kwargs={"robot": robot}, max_episode_steps=None,
                         disable_env_checker=True)
    for env_id, robot in GRASPABILITY_IDS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="gamma.rl.gym_env:GraspabilityEnv",
                         vector_entry_point="gamma.rl.gym_env:GraspabilityVecEnv",
                         kwargs={"robot": robot}, max_episode_steps=None,
                         disable_env_checker=True)
