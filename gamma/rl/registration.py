"""Gymnasium ids of the learning environment, registered when ``gamma.rl`` is imported.

``gamma/Graspability-Fetch-v0`` and ``gamma/Graspability-B1Z1-v0`` (gamma.rl.gym_env):
``gymnasium.make`` gives one environment, ``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")`` E of them. Named by their entry points, so
registering them loads neither torch nor the simulator.
"""

from __future__ import annotations

import gymnasium as gym

#: env id -> robot name
GRASPABILITY_IDS = {"gamma/Graspability-Fetch-v0": "fetch",
                    "gamma/Graspability-B1Z1-v0": "b1z1"}


def register_envs() -> None:
    """Register every id in GRASPABILITY_IDS (idempotent)."""
    for env_id, robot in GRASPABILITY_IDS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="gamma.rl.gym_env:GraspabilityEnv",
                         vector_entry_point="gamma.rl.gym_env:GraspabilityVecEnv",
                         kwargs={"robot": robot}, max_episode_steps=None,
                         disable_env_checker=True)


__all__ = ["GRASPABILITY_IDS", "register_envs"]
