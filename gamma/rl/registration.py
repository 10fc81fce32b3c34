"""Gymnasium ids of the learning environment, registered when ``gamma.rl`` is imported.

``gamma/Graspability-Fetch-v0`` and ``gamma/Graspability-B1Z1-v0`` (gamma.rl.gym_env):
``gymnasium.make`` gives one environment, ``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")`` E of them. Named by their entry points, so
registering them loads neither torch nor the simulator.
"""

from __future__ import annotations

from gamma.sim.registration import register_ids

#: env id -> robot name
GRASPABILITY_IDS = {"gamma/Graspability-Fetch-v0": "fetch",
                    "gamma/Graspability-B1Z1-v0": "b1z1"}


def register_envs() -> None:
    """Register every id in GRASPABILITY_IDS (idempotent)."""
    register_ids(GRASPABILITY_IDS, "gamma.rl.gym_env:GraspabilityEnv",
                 "gamma.rl.gym_env:GraspabilityVecEnv")


__all__ = ["GRASPABILITY_IDS", "register_envs"]
