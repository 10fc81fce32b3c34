"""Gymnasium ids of the pick environments, registered when ``gamma.sim`` is imported.

- ``gamma/Pick-Fetch-v0``, ``gamma/Pick-B1Z1-v0``: the pick task (gamma.sim.env.PickEnv; its
  keyword arguments ``cluttered``, ``mode``, ``width``, ``height``, ``max_steps``, ... pass
  through ``gymnasium.make``; ``gymnasium.make_vec(..., num_envs=E,
  vectorization_mode="vector_entry_point")`` gives E of them in worker processes,
  gamma.sim.gym_vector.PickVecEnv).

The learning environment's ids (``gamma/Graspability-*-v0``) are registered by ``gamma.rl``
(gamma.rl.gym_env).
"""

from __future__ import annotations

import gymnasium as gym

#: env id -> robot name
ENV_IDS = {"gamma/Pick-Fetch-v0": "fetch", "gamma/Pick-B1Z1-v0": "b1z1"}


def register_envs() -> None:
    """Register every id in ENV_IDS (idempotent)."""
    for env_id, robot in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="gamma.sim.env:PickEnv",
                         vector_entry_point="gamma.sim.gym_vector:PickVecEnv",
                         kwargs={"robot": robot}, max_episode_steps=None,
                         disable_env_checker=True)

