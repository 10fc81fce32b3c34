"""The learned methods, as the rows of the paper's Table I: what each observes and is rewarded
for (gamma.rl.env.LearningEnvConfig). Plain data, importable without torch (gamma eval lists
them); the training presets are in gamma.rl.presets.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from gamma.rl.contract import GraspStateKind, grasp_state_kind


@dataclass(frozen=True)
class MethodPreset:
    """What a learned method observes and is rewarded for (gamma.rl.env.LearningEnvConfig)."""

    grasp_state: GraspStateKind
    reward: Literal["observe_to_grasp", "goal_distance"]
    description: str
    needs_depth: bool = False
    """The method's only perception is depth (the Habitat baseline): depth images are in its
    observation whatever the training preset says."""

    def __post_init__(self):
        object.__setattr__(self, "grasp_state", grasp_state_kind(self.grasp_state))


METHODS: dict[str, MethodPreset] = {
    "gamma": MethodPreset("fused", "observe_to_grasp",
                          "GAMMA: PPO on fused grasps, observe-to-grasp reward"),
    "gamma-nofusion": MethodPreset("latest", "observe_to_grasp",
                                   "GAMMA without fusion: the latest detector call's grasps"),
    "reachmm": MethodPreset("reach", "goal_distance",
                            "ReachMM-like: reachability rows only, distance-to-goal reward"),
    "hb": MethodPreset("none", "goal_distance",
                       "Habitat-style baseline: depth + state, distance-to-goal reward",
                       needs_depth=True),
}


__all__ = ["METHODS", "MethodPreset"]
