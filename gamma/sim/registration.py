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


def register_ids(ids: dict[str, str], entry_point: str, vector_entry_point: str) -> None:
    """Register each env id of ``ids`` (id -> robot name) with the entry points given as
    ``"module:Class"`` strings (idempotent; nothing is imported until an env is made)."""
    for env_id, robot in ids.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=entry_point, vector_entry_point=vector_entry_point,
                         kwargs={"robot": robot}, max_episode_steps=None,
                         disable_env_checker=True)


def register_envs() -> None:
    """Register every id in ENV_IDS (idempotent)."""
    register_ids(ENV_IDS, "gamma.sim.env:PickEnv", "gamma.sim.gym_vector:PickVecEnv")

