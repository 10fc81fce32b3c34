"""The observe-to-grasp reward of Sec. V-B and the extra terms, as pure functions.

Every function takes (E,) arrays, one entry per environment, and returns (E,) float64.

r_go(t)  = G(t) - G(t-1)                             grasping observation reward, Eq. (6)
r_gg(t)  = D_gg(t-1) - D_gg(t)                       gripper-to-grasp reward, Eq. (6)
r_o2g(t) = (1 - sigma) r_go + sigma r_gg,  sigma = 1 / (1 + exp(0.5 - t / t_max))   Eq. (8)

G is the graspability of the fused map. The paper's G is the sum of the valid grasps' fused
scores (``RewardConfig.paper()``, ``FusionSummary.score_sum``). Fused scores are sums over
merged predictions, so that G grows by the score of every re-observation of a known grasp, by
~10-20 per detector call on a well-seen object, and r_go then dwarfs every other term and
rewards looking at the same grasps again. The default G is the sum of the valid grasps' *mean*
scores (``FusionSummary.mean_score_sum``, each in [0, 1]), which grows only with the number
and quality of distinct valid grasps: what the paper calls "the enhancement of graspability
observation".
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Literal

import numpy as np


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward terms (Sec. V-B). Every term is also returned unweighted."""

    graspability: Literal["mean_score_sum", "score_sum"] = "mean_score_sum"
    """G in r_go: the sum of mean scores (default, see the module docstring) or the paper's sum
    of fused scores."""
    o2g_weight: float = 1.0
    """Weight of r_o2g (Eq. (8)) in the total."""
    graspability_cap: float | None = 10.0
    """G enters r_go as min(G, cap) / cap, so that the whole episode's r_go sums to at most 1
    (None: G as it is, the paper's). With the mean-score G a cap of 10 is ten well-seen
    grasps; uncapped, r_go summed to 10-60 per episode against r_gg's ~1 (the distance the
    gripper closes on the fused grasps, metres), and a policy learned to look, not to
    approach."""
    gg_weight: float = 5.0
    """Factor of r_gg inside r_o2g (1 in the paper): closing 1 m on the fused grasps is worth
    half a success bonus."""
    approach_weight: float = 1.0
    """r_approach = approach_weight * (D_ee(t-1) - D_ee(t)), metres of approach of the grasp
    point to p_goal (``approach_gate`` says on which steps). Not in the paper (0 in
    ``paper()``): from 1-2.5 m away the gripper camera sees the target's RoI with the 30
    points the detector needs only once it is within about half a metre, and without this
    term nothing but the slack penalty rewards getting there."""
    approach_gate: Literal["no_grasps", "always"] = "no_grasps"
    """``"no_grasps"``: r_approach only on steps that begin with no valid fused grasp
    (D_gg(t-1) = inf), where r_gg is 0; ``"always"``: on every step but the grasp call's.
    Gated, the term pays more for approaching while the camera sees nothing than r_gg pays
    for closing on fused grasps (~0.75 against 1 per metre); neither gate reached a useful
    policy in the runs of docs/learning.md."""
    t_max: int = 300
    """t_max of the sigma schedule: the episode's step limit."""
    success_reward: float = 10.0
    """r_success (Sec. V-B: 10), paid once, at the grasp call, when ``success_on`` holds."""
    success_on: Literal["grasp", "distance"] = "grasp"
    """When r_success is paid: ``"grasp"`` (default) when the call meets GraspSR, the test
    the evaluation reports (gripper within 10 cm and 10 degrees of a feasible annotated
    grasp, gamma.sim.tasks.success.grasp_success); ``"distance"`` (the paper's text,
    ``RewardConfig.paper()``) when the call is made with the end effector within
    ``success_distance`` of p_goal, which a call 14 cm from the target with any orientation
    also meets."""
    success_distance: float = 0.15
    """D_ee threshold of r_success when ``success_on="distance"``, metres (Sec. V-B: 15 cm)."""
    slack_penalty: float = 1e-2
    """Paid every step (Sec. V-B: 1e-2)."""
    force_penalty: float = 1e-4
    """Per newton of contact force above ``force_threshold`` (Sec. V-B: 1e-4)."""
    force_threshold: float = 20.0
    """Contact force, newtons, below which no force penalty is paid. The paper gives none;
    20 N is the threshold of its public code and of Habitat 2.0's rearrangement tasks."""
    force_penalty_max: float | None = None
    """Cap of the force penalty per step (the public code caps at 0.01); None for no cap."""

    def __post_init__(self):
        if self.graspability not in ("mean_score_sum", "score_sum"):
            raise ValueError(f"RewardConfig.graspability: invalid {self.graspability!r}")
        if self.approach_gate not in ("always", "no_grasps"):
            raise ValueError(f"RewardConfig.approach_gate: invalid {self.approach_gate!r}")
        if self.success_on not in ("grasp", "distance"):
            raise ValueError(f"RewardConfig.success_on: invalid {self.success_on!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and v < 0:
                raise ValueError(f"RewardConfig.{f.name}: must be non-negative, got {v}")
        if self.graspability_cap is not None and not self.graspability_cap > 0:
            raise ValueError("RewardConfig.graspability_cap: must be positive or None")
        if self.t_max < 1:
            raise ValueError(f"RewardConfig.t_max: must be >= 1, got {self.t_max}")

    @classmethod
    def paper(cls, **overrides) -> RewardConfig:
        """Sec. V-B literally: G is the sum of fused scores (uncapped), r_gg unscaled,
        r_success on D_ee < 15 cm."""
        return replace(cls(graspability="score_sum", success_on="distance",
                           graspability_cap=None, gg_weight=1.0, approach_weight=0.0),
                       **overrides)


@dataclass(frozen=True)
class RewardTerms:
    """The terms and the weighted total, each (E,) float64 (penalties are <= 0). ``r_go``
    and ``r_gg`` are as they enter r_o2g (after RewardConfig's cap and factor); ``r_o2g`` is
    before ``o2g_weight``."""

    r_go: np.ndarray
    r_gg: np.ndarray
    sigma: np.ndarray
    r_o2g: np.ndarray
    approach: np.ndarray
    success: np.ndarray
    slack: np.ndarray
    force: np.ndarray
    total: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _f64(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim > 1:
        raise ValueError(f"{name}: expected shape (E,), got {a.shape}")
    return np.atleast_1d(a)


def grasp_observation_reward(graspability, graspability_prev) -> np.ndarray:
    """r_go of Eq. (6): G(t) - G(t-1). Args: (E,) graspability now and one step before."""
    g, g0 = _f64(graspability, "graspability"), _f64(graspability_prev, "graspability_prev")
    return g - g0


def gripper_to_grasp_reward(dgg, dgg_prev) -> np.ndarray:
    """r_gg of Eq. (6): D_gg(t-1) - D_gg(t).

    Args:
        dgg: (E,) D_gg of Eq. (7) now; +inf where no grasp is valid.
        dgg_prev: (E,) D_gg one step before.

    Returns:
        (E,) reward; 0 where either distance is +inf (there is nothing to approach, and the
        step at which the first valid grasps appear must not pay an infinite reward).
    """
    d, d0 = _f64(dgg, "dgg"), _f64(dgg_prev, "dgg_prev")
    if np.any(np.isnan(d)) or np.any(np.isnan(d0)):
        raise ValueError("dgg, dgg_prev: must not be NaN (use +inf for 'no valid grasp')")
    finite = np.isfinite(d) & np.isfinite(d0)
    return np.where(finite, d0 - np.where(finite, d, 0.0), 0.0)


def schedule_sigma(step, t_max: int) -> np.ndarray:
    """sigma of Eq. (8): 1 / (1 + exp(0.5 - t / t_max)); (E,) steps -> (E,) in (0, 1)."""
    t = _f64(step, "step")
    return 1.0 / (1.0 + np.exp(0.5 - t / float(t_max)))


def success_reward(ee_to_goal, grasp_called, grasp_success=None, reward: float = 10.0,
                   distance: float = 0.15, on: str = "distance") -> np.ndarray:
    """r_success: ``reward`` where the grasp was called and, for ``on="grasp"``, the call met
    GraspSR (``grasp_success``, the environment's flag), or for ``on="distance"`` the end
    effector was within ``distance`` metres of the target.

    Args:
        ee_to_goal: (E,) end-effector to p_goal distance, metres.
        grasp_called: (E,) bool, the grasp call ended the episode this step.
        grasp_success: (E,) bool GraspSR flags of the call; required for ``on="grasp"``.
    """
    d = _f64(ee_to_goal, "ee_to_goal")
    called = np.atleast_1d(np.asarray(grasp_called, dtype=bool))
    if on == "grasp":
        if grasp_success is None:
            raise ValueError("grasp_success: required when r_success is paid on GraspSR")
        met = np.atleast_1d(np.asarray(grasp_success, dtype=bool))
    elif on == "distance":
        met = d < distance
    else:
        raise ValueError(f"on: expected 'grasp' or 'distance', got {on!r}")
    return np.where(called & met, reward, 0.0)


def task_reward(*, ee_to_goal, grasp_called, grasp_success,
                config: RewardConfig | None = None) -> np.ndarray:
    """The sparse terms alone, r_success + r_slack, (E,): what the simulator's Gymnasium
    reward is (the shaping terms need the graspability pipeline's output). Arguments as
    ``observe_to_grasp_reward``."""
    cfg = config if config is not None else RewardConfig()
    succ = success_reward(ee_to_goal, grasp_called, grasp_success, cfg.success_reward,
                          cfg.success_distance, cfg.success_on)
    return succ + slack_penalty(len(succ), cfg.slack_penalty)


def slack_penalty(n_envs: int, penalty: float = 1e-2) -> np.ndarray:
    """r_slack: -penalty for every environment, every step."""
    return np.full(n_envs, -penalty)


def force_penalty(contact_force, penalty: float = 1e-4, threshold: float = 20.0,
                  max_penalty: float | None = None) -> np.ndarray:
    """r_force: -penalty per newton of contact force above ``threshold``.

    Args:
        contact_force: (E,) magnitude of the robot's contact force with the scene, newtons.

    Returns:
        (E,) non-positive penalty, at most ``max_penalty`` in magnitude if given.
    """
    f = _f64(contact_force, "contact_force")
    if np.any(f < 0):
        raise ValueError("contact_force: must be non-negative")
    p = penalty * np.maximum(f - threshold, 0.0)
    if max_penalty is not None:
        p = np.minimum(p, max_penalty)
    return -p


def goal_distance_reward(ee_to_goal, ee_to_goal_prev, weight: float = 5.0) -> np.ndarray:
    """The reachability reward of the baselines without a grasp state (ReachMM, Habitat's
    pick): ``weight * (D_ee(t-1) - D_ee(t))``, metres of approach to p_goal. Args: (E,) now
    and one step before."""
    d, d0 = _f64(ee_to_goal, "ee_to_goal"), _f64(ee_to_goal_prev, "ee_to_goal_prev")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(d0))):
        raise ValueError("ee_to_goal, ee_to_goal_prev: must be finite")
    return weight * (d0 - d)


def observe_to_grasp_reward(*, graspability, graspability_prev, dgg, dgg_prev, step,
                            ee_to_goal, grasp_called, contact_force, grasp_success=None,
                            ee_to_goal_prev=None,
                            config: RewardConfig | None = None) -> RewardTerms:
    """All terms of Sec. V-B for E environments.

    Args:
        graspability, graspability_prev: (E,) G now and one step before (see
            ``RewardConfig.graspability`` for which summary to pass).
        dgg, dgg_prev: (E,) D_gg now and one step before (+inf: no valid grasp).
        step: (E,) step index t within the episode.
        ee_to_goal: (E,) end-effector to target distance, metres.
        grasp_called: (E,) bool, the grasp action ended the episode this step.
        contact_force: (E,) contact force magnitude, newtons.
        grasp_success: (E,) bool GraspSR flags of this step's calls (the environment's
            ``grasp_success``); required when ``config.success_on == "grasp"``.
        ee_to_goal_prev: (E,) D_ee one step before; required when ``approach_weight > 0``.
        config: RewardConfig.

    Returns:
        RewardTerms.
    """
    cfg = config if config is not None else RewardConfig()
    g, g0 = _f64(graspability, "graspability"), _f64(graspability_prev, "graspability_prev")
    if cfg.graspability_cap is not None:
        g = np.minimum(g, cfg.graspability_cap) / cfg.graspability_cap
        g0 = np.minimum(g0, cfg.graspability_cap) / cfg.graspability_cap
    r_go = grasp_observation_reward(g, g0)
    r_gg = cfg.gg_weight * gripper_to_grasp_reward(dgg, dgg_prev)
    sigma = schedule_sigma(step, cfg.t_max)
    r_o2g = (1.0 - sigma) * r_go + sigma * r_gg
    succ = success_reward(ee_to_goal, grasp_called, grasp_success, cfg.success_reward,
                          cfg.success_distance, cfg.success_on)
    if cfg.approach_weight > 0:
        if ee_to_goal_prev is None:
            raise ValueError("ee_to_goal_prev: required when approach_weight > 0")
        paid = ~np.atleast_1d(np.asarray(grasp_called, dtype=bool))
        if cfg.approach_gate == "no_grasps":
            paid = paid & ~np.isfinite(_f64(dgg_prev, "dgg_prev"))
        approach = np.where(paid,
                            goal_distance_reward(ee_to_goal, ee_to_goal_prev,
                                                 cfg.approach_weight), 0.0)
    else:
        approach = np.zeros_like(r_go)
    slack = slack_penalty(len(r_go), cfg.slack_penalty)
    force = force_penalty(contact_force, cfg.force_penalty, cfg.force_threshold,
                          cfg.force_penalty_max)
    shapes = {a.shape for a in (r_go, r_gg, sigma, succ, force)}
    if len(shapes) != 1:
        raise ValueError(f"inputs: all must have the same shape (E,), got {sorted(shapes)}")
    total = cfg.o2g_weight * r_o2g + approach + succ + slack + force
    return RewardTerms(r_go=r_go, r_gg=r_gg, sigma=sigma, r_o2g=r_o2g, approach=approach,
                       success=succ, slack=slack, force=force, total=total)
