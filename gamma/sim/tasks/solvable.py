"""Is an episode solvable? The test every episode of the v1 sets passes.

An episode is *solvable* when its target has at least one annotated grasp that

1. keeps the opened fingers clear of the surface the target stands on (the mesh annotations
   know no support; ``support_clear``) and does not approach from below, and
2. the robot reaches by IK, together with its pre-grasp pose, from a base pose near the target
   at which the robot is clear of every wall, receptacle, obstacle and other object at the
   pre-grasp, at the grasp and along the straight joint-space move between them
   (gamma.sim.motion.reachable_from on the simulator's scene).

This is a property of the benchmark, checked at generation time with the simulator's full
state; no policy calls it. GraspSR is measured against the grasps of (1) only
(``PickSim.feasible_grasps``), so that the annotations a policy is judged against are the ones a
gripper could execute.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gamma.grasps import GraspSet
from gamma.sim.motion import (
    ArmKinematics,
    MotionConfig,
    base_poses,
    base_yaws,
    grasp_matrix,
    reachable_from,
    scene_free,
)
from gamma.sim.tasks.grasps import clear_of_support, lowest_point

#: Outcomes of ``check_solvable``, in the order the tests run.
REASONS = ("no-annotation", "no-support-clear-grasp", "unreachable", "solvable")


@dataclass(frozen=True)
class SolvabilityConfig:
    """Settings of the solvability test.

    Attributes:
        motion: finger box, IK tolerances and base pose search (gamma.sim.motion).
        max_candidates: grasps tried by IK, best annotation score first then spread over the
            rest (the annotations of one object hold hundreds of near-duplicates).
    """

    motion: MotionConfig = field(default_factory=MotionConfig)
    max_candidates: int = 24

    def __post_init__(self):
        if self.max_candidates < 1:
            raise ValueError(f"max_candidates: must be >= 1, got {self.max_candidates}")


@dataclass(frozen=True)
class Solvability:
    """The outcome of ``check_solvable``.

    Attributes:
        solvable: True when a reachable support-clear grasp exists.
        reason: one of REASONS.
        n_annotated: annotated grasps of the target.
        n_clear: of those, support-clear and not from below.
        tried: grasps tried by IK.
        base: (3,) the base pose (x, y, yaw) found, or None.
        grasp: (4, 4) the reachable grasp ``T_world_grasp``, or None.
    """

    solvable: bool
    reason: str
    n_annotated: int
    n_clear: int
    tried: int = 0
    base: np.ndarray | None = None
    grasp: np.ndarray | None = None


def support_clear(grasps: GraspSet, support_z: float,
                  config: MotionConfig | None = None) -> np.ndarray:
    """(N,) bool: grasps whose open fingers (MotionConfig's finger box) stay
    ``support_margin`` above a horizontal support at height ``support_z`` (world, m) and
    whose approach does not point upwards by more than ``max_approach_up``."""
    cfg = config or MotionConfig()
    clear = clear_of_support(grasps, support_z, cfg.support_margin, cfg.finger_reach,
                             cfg.finger_half_span, cfg.finger_half_height)
    return clear & (grasps.rotations[:, 2, 0] <= cfg.max_approach_up)


def candidate_order(scores: np.ndarray, k: int) -> np.ndarray:
    """Indices of at most ``k`` of ``scores`` (N,): the best half by score, then the rest
    spread evenly over the remaining ranking (so that the candidates differ)."""
    order = np.argsort(-np.asarray(scores), kind="stable")
    half = k // 2
    rest = order[half:]
    if len(rest):
        rest = rest[np.unique(np.linspace(0, len(rest) - 1,
                                          min(len(rest), k - half)).astype(int))]
    return np.concatenate([order[:half], rest])


def check_solvable(sim, config: SolvabilityConfig | None = None) -> Solvability:
    """Test the episode a PickSim was just reset on (kinematic mode: objects as generated).

    Args:
        sim: gamma.sim.tasks.pick.PickSim after ``reset(episode)``.
        config: SolvabilityConfig.

    Returns:
        Solvability.
    """
    cfg = config or SolvabilityConfig()
    grasps = sim.target_grasps()
    if grasps is None or len(grasps) == 0:
        return Solvability(False, "no-annotation", 0, 0)
    bottom = lowest_point(sim.episode.target_object.mesh, sim.target_pose())
    clear = np.flatnonzero(support_clear(grasps, bottom, cfg.motion))
    if len(clear) == 0:
        return Solvability(False, "no-support-clear-grasp", len(grasps), 0)
    kin = ArmKinematics(sim.model, sim.index, sim.robot, cfg.motion, sim.data.qpos)

    def free(base, q):
        return scene_free(sim, kin.scratch(base, q))

    home = np.asarray(sim.robot.arm_home, dtype=np.float64)
    start = sim.base_pose()
    picks = clear[candidate_order(grasps.scores[clear], cfg.max_candidates)]
    R = grasps.rotations
    for n, k in enumerate(picks, start=1):
        T = grasp_matrix(R[k], grasps.positions[k])
        bases = [b for yaw in base_yaws(T, start, cfg.motion.n_yaws)
                 for b in base_poses(T[:3, 3], yaw, sim.robot.reach, cfg.motion.reach_scales)]
        found = reachable_from(kin, free, T, bases, home)
        if found is not None:
            return Solvability(True, "solvable", len(grasps), len(clear), n, found[0], T)
    return Solvability(False, "unreachable", len(grasps), len(clear), len(picks))


__all__ = ["REASONS", "Solvability", "SolvabilityConfig", "candidate_order", "check_solvable",
           "support_clear"]
