"""Gymnasium ids of the pick environments.

``gamma/Pick-Fetch-v0`` and ``gamma/Pick-B1Z1-v0``; keyword arguments of
gamma.sim.env.PickEnv (``cluttered``, ``mode``, ``width``, ``height``, ``max_steps``, ...)
pass through ``gymnasium.make``. Registered when ``gamma.sim`` is imported.
"""

from __future__ import annotations

import gymnasium as gym

#: env id -> robot name
ENV_IDS = {"gamma/Pick-Fetch-v0": "fetch", "gamma/Pick-B1Z1-v0": "b1z1"}


def register_envs() -> None:
    """Register every id in ENV_IDS (idempotent)."""
    for env_id, robot in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="gamma.sim.env:PickEnv", kwargs={"robot": robot},
                         max_episode_steps=None, disable_env_checker=True)
