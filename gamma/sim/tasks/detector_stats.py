"""What a grasp detector reports in the simulator's loop, measured against the annotation.

Each detector call of an episode is scored against the target's annotated grasps (world
frame, ``PickSim.target_grasps``) and the feasible ones among them (``feasible_grasps``,
those GraspSR tests against). A reported grasp is

- ``true``: within ``MATCH_DISTANCE`` and ``MATCH_ANGLE_DEG`` (strictly, symmetric about the
  approach axis: GraspSR's test, ``success.grasp_match_index``, at these tolerances) of a
  feasible annotated grasp; its position and orientation errors are to the
  nearest such grasp;
- ``infeasible``: not true, but that close to one of the target's other annotated grasps
  (fingers through the support, approach from below);
- ``off``: neither (the support, a neighbour, a wall, or the target at no annotated pose).

Every call also records the feasible grasps visible in the policy's own gripper image (the
oracle's visibility test, ``OracleDetector.visible``, on that image's RoI points), so that a
stand-in fed that image can be given the measured recall.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from gamma.geometry.rotations import matrix_to_quat
from gamma.grasps.grasp_set import GraspSet
from gamma.perception.standin import approach_to_ray_deg
from gamma.sim.tasks import success

#: A reported grasp matches an annotated one within this distance, metres ...
MATCH_DISTANCE = 0.02
#: ... and this angle, degrees (the built-in detector's errors on free objects: 4-5 mm per
#: axis, 6.5-7.5 degrees RMS, benchmarks/detector.py).
MATCH_ANGLE_DEG = 20.0
CLASSES = ("true", "infeasible", "off")
#: Weights (per m, per rad) of distance and angle in "nearest to the gripper"
#: (``gamma.rl.state.nearest_grasps``' defaults).
NEAREST_BETA = (0.3, 0.2)
#: Edges of the camera-to-goal distance bins of ``summarize``, metres.
DISTANCE_BINS = (0.0, 0.2, 0.3, 0.4, 0.6, np.inf)


@dataclass(frozen=True)
class CallStats:
    """One detector call, scored.

    Attributes:
        camera_distance: gripper camera to p_goal, m.
        n_visible: feasible annotated grasps visible in the policy's gripper image.
        classes: (D,) str, each reported grasp's class (CLASSES).
        scores: (D,) reported scores.
        position_error: (D, 3) reported minus matched feasible position, world frame, m
            (NaN rows where not ``true``).
        angle_error_deg: (D,) orientation error to that grasp, degrees (NaN likewise).
        goal_distance: (D,) reported position to p_goal, m.
        approach_to_ray_deg: (D,) angle between the reported approach axis and the ray from
            the camera to the reported position, degrees.
        n_true_unique: distinct feasible annotated grasps matched by a ``true`` grasp.
        matched: their indices in the feasible grasps, sorted.
        positions: (D, 3) the reported grasp points, world frame, m.
        quaternions: (D, 4) the reported orientations (w, x, y, z), world frame.
    """

    camera_distance: float
    n_visible: int
    classes: np.ndarray
    scores: np.ndarray
    position_error: np.ndarray
    angle_error_deg: np.ndarray
    goal_distance: np.ndarray
    approach_to_ray_deg: np.ndarray
    n_true_unique: int
    matched: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray


def _nearest_match(grasps: GraspSet, annotated: GraspSet | None):
    """(index (D,) of the nearest matching annotated grasp or -1, distance (D,), angle (D,)
    degrees)."""
    d = len(grasps)
    if annotated is None or len(annotated) == 0 or d == 0:
        return np.full(d, -1), np.full(d, np.nan), np.full(d, np.nan)
    n = len(annotated)
    return success.grasp_match_index(
        grasps.positions, grasps.quaternions, np.broadcast_to(annotated.positions, (d, n, 3)),
        np.broadcast_to(annotated.quaternions, (d, n, 4)), max_distance=MATCH_DISTANCE,
        max_angle_deg=MATCH_ANGLE_DEG, symmetric=True)


def score_call(reported: GraspSet, feasible: GraspSet | None, target: GraspSet | None,
               camera_pose: np.ndarray, goal: np.ndarray, n_visible: int) -> CallStats:
    """Score one call's ``reported`` grasps (world frame) against the target's ``feasible``
    and all its ``target`` annotated grasps (world frame; None: no annotation).

    Args:
        camera_pose: (4, 4) ``T_world_camera`` of the camera the detector read.
        goal: (3,) p_goal, world frame, m.
        n_visible: feasible grasps visible in the policy's image (``OracleDetector.visible``).
    """
    d = len(reported)
    idx, _, ang = _nearest_match(reported, feasible)
    true = idx >= 0
    other, _, _ = _nearest_match(reported, target)
    classes = np.where(true, "true", np.where(other >= 0, "infeasible", "off"))
    err = np.full((d, 3), np.nan)
    if true.any():
        err[true] = reported.positions[true] - feasible.positions[idx[true]]
    return CallStats(
        camera_distance=float(np.linalg.norm(camera_pose[:3, 3] - goal)),
        n_visible=int(n_visible), classes=classes.astype(str),
        scores=np.asarray(reported.scores, float), position_error=err,
        angle_error_deg=np.where(true, ang, np.nan),
        goal_distance=np.linalg.norm(reported.positions - goal, axis=1),
        approach_to_ray_deg=approach_to_ray_deg(reported, camera_pose[:3, 3]),
        n_true_unique=len(np.unique(idx[true])), matched=np.unique(idx[true]),
        positions=np.asarray(reported.positions, float).reshape(d, 3),
        quaternions=np.asarray(reported.quaternions, float).reshape(d, 4))


def repeat_share(episode_calls: list[CallStats]) -> tuple[int, int]:
    """(matched annotated grasps matched again: in an earlier call of the same episode,
    all matched annotated grasps) over one episode's calls, in order: how consistently a
    detector reports the same grasps from one view to the next (which the fusion's support
    counts rely on)."""
    seen: set[int] = set()
    again = total = 0
    for c in episode_calls:
        m = set(c.matched.tolist())
        again += len(m & seen)
        total += len(m)
        seen |= m
    return again, total


def recurrence_share(episode_calls: list[CallStats],
                     classes: tuple[str, ...] = ("infeasible", "off")) -> tuple[int, int]:
    """(reported grasps of ``classes`` within ``MATCH_DISTANCE`` and ``MATCH_ANGLE_DEG``
    (symmetric) of a grasp of those classes reported in an earlier call of the same episode,
    all reported grasps of ``classes``) over one episode's calls, in order: whether a
    detector's wrong grasps come back from view to view (and so gather the fusion's
    support), measured on the reported poses (no annotation needed)."""
    again = total = 0
    earlier_p, earlier_q = np.zeros((0, 3)), np.zeros((0, 4))
    for c in episode_calls:
        mine = np.isin(c.classes, classes)
        p, q = c.positions[mine], c.quaternions[mine]
        total += len(p)
        if len(p) and len(earlier_p):
            n = len(earlier_p)
            idx, _, _ = success.grasp_match_index(
                p, q, np.broadcast_to(earlier_p, (len(p), n, 3)),
                np.broadcast_to(earlier_q, (len(p), n, 4)), max_distance=MATCH_DISTANCE,
                max_angle_deg=MATCH_ANGLE_DEG, symmetric=True)
            again += int(np.sum(idx >= 0))
        earlier_p, earlier_q = np.concatenate([earlier_p, p]), np.concatenate([earlier_q, q])
    return again, total


@dataclass(frozen=True)
class FusedStats:
    """The fused map after one detector call, scored as ``score_call`` scores a call.

    Attributes:
        n_valid: valid fused grasps.
        classes: (V,) str, each valid fused grasp's class (CLASSES).
        nearest_class: the class of the valid fused grasp nearest to the gripper (0.3 per m
            + 0.2 per rad, symmetric: the servo's and the state's ``nearest_grasp``), or None
            without a valid grasp.
        n_fused: fused grasps, valid or not (how many distinct grasps the detector has
            reported so far in the episode).
        nearest_graspsr: whether a gripper at that nearest grasp would pass GraspSR
            (``success.grasp_success`` against the feasible grasps: 10 cm, 10 degrees), None
            without a valid grasp.
    """

    n_valid: int
    classes: np.ndarray
    nearest_class: str | None
    n_fused: int = 0
    nearest_graspsr: bool | None = None


def score_fused(valid: GraspSet, feasible: GraspSet | None, target: GraspSet | None,
                gripper_pose: np.ndarray, n_fused: int = 0) -> FusedStats:
    """Score the valid fused grasps ``valid`` (world frame) against the annotation, and the
    one nearest to ``gripper_pose`` ((4, 4) world-frame grasp-point pose, GraspNet axes);
    ``n_fused``: the map's fused grasps, valid or not."""
    n = len(valid)
    if n == 0:
        return FusedStats(0, np.zeros(0, dtype=str), None, n_fused)
    idx, _, _ = _nearest_match(valid, feasible)
    other, _, _ = _nearest_match(valid, target)
    classes = np.where(idx >= 0, "true", np.where(other >= 0, "infeasible", "off")).astype(str)
    gripper_pose = np.asarray(gripper_pose, float)
    dist, angle = success.grasp_errors(gripper_pose[None, :3, 3],
                                       matrix_to_quat(gripper_pose[:3, :3])[None],
                                       valid.positions[None], valid.quaternions[None], True)
    nearest = int(np.argmin(NEAREST_BETA[0] * dist[0] + NEAREST_BETA[1] * angle[0]))
    passes = False
    if feasible is not None and len(feasible):
        passes = bool(success.grasp_success(valid.positions[nearest:nearest + 1],
                                            valid.quaternions[nearest:nearest + 1],
                                            feasible.positions[None],
                                            feasible.quaternions[None])[0])
    return FusedStats(n, classes, str(classes[nearest]), n_fused, passes)


def summarize(calls: list[CallStats]) -> dict:
    """Per-call and per-grasp figures of a list of scored calls (plain floats, for JSON).

    ``recall``: matched distinct feasible grasps over the feasible grasps visible in the
    policy's image, summed over calls; ``per_call``: the mean number of each class per call;
    ``position_std``: per-axis standard deviation of the true grasps' position errors, m;
    ``angle_rms_deg``; ``score_mean`` / ``score_std`` per class; ``off_goal_distance``:
    quartiles of the off grasps' distance to p_goal; ``off_approach_to_ray_deg``: their
    approach's angle to the camera ray, quartiles (``true_approach_to_ray_deg``: the true
    grasps'); ``calls_with_any``: the share of calls
    that report anything.
    """
    if not calls:
        raise ValueError("calls: expected at least one scored call")
    cls = np.concatenate([c.classes for c in calls])
    scores = np.concatenate([c.scores for c in calls])
    err = np.concatenate([c.position_error for c in calls])
    ang = np.concatenate([c.angle_error_deg for c in calls])
    goal_d = np.concatenate([c.goal_distance for c in calls])
    ray = np.concatenate([c.approach_to_ray_deg for c in calls])
    visible = sum(c.n_visible for c in calls)
    true = cls == "true"

    def q(x):
        return [float(v) for v in np.quantile(x, [0.25, 0.5, 0.75])] if len(x) else None

    def stat(fn, x):
        return float(fn(x)) if len(x) else None

    nonempty = [c for c in calls if len(c.classes)]
    seen_nonempty = sum(c.n_visible for c in nonempty)
    dist = np.array([c.camera_distance for c in calls])
    out = {
        "calls": len(calls),
        "calls_with_any": float(np.mean([len(c.classes) > 0 for c in calls])),
        "reported_per_call": float(len(cls) / len(calls)),
        "per_call": {k: float(np.sum(cls == k) / len(calls)) for k in CLASSES},
        "visible_per_call": float(visible / len(calls)),
        "recall": float(sum(c.n_true_unique for c in calls) / visible) if visible else None,
        "position_std": [float(v) for v in np.std(err[true], axis=0)] if true.any() else None,
        "angle_rms_deg": stat(lambda a: np.sqrt(np.mean(a ** 2)), ang[true]),
        "score_mean": {k: stat(np.mean, scores[cls == k]) for k in CLASSES},
        "score_std": {k: stat(np.std, scores[cls == k]) for k in CLASSES},
        "off_goal_distance": q(goal_d[cls == "off"]),
        "off_approach_to_ray_deg": q(ray[cls == "off"]),
        "true_approach_to_ray_deg": q(ray[true]),
        "camera_distance": q(dist),
        # the calls that report anything: how many of each class, and their recall
        "given_any": {
            "per_call": {k: float(sum(np.sum(c.classes == k) for c in nonempty)
                                  / max(len(nonempty), 1)) for k in CLASSES},
            "recall": (float(sum(c.n_true_unique for c in nonempty) / seen_nonempty)
                       if seen_nonempty else None)},
        # the share of calls that report anything, by the camera's distance to p_goal
        "calls_with_any_by_distance": {
            f"{lo:.2f}-{hi:.2f}": (float(np.mean([len(c.classes) > 0 for c, d in
                                                  zip(calls, dist) if lo <= d < hi]))
                                   if np.any((dist >= lo) & (dist < hi)) else None)
            for lo, hi in itertools.pairwise(DISTANCE_BINS)},
    }
    return out


def summarize_fused(fused: list[FusedStats]) -> dict:
    """Per-call figures of the fused maps after each call: valid and all fused grasps per
    call, the share of the valid ones of each class, and the share of calls (with a valid
    grasp) whose nearest valid grasp is of each class (what the servo and the state's nearest
    grasp point at) and would pass GraspSR."""
    if not fused:
        raise ValueError("fused: expected at least one scored map")
    cls = np.concatenate([f.classes for f in fused])
    near = [f.nearest_class for f in fused if f.nearest_class is not None]
    return {
        "valid_per_call": float(np.mean([f.n_valid for f in fused])),
        "fused_per_call": float(np.mean([f.n_fused for f in fused])),
        "calls_with_valid": float(len(near) / len(fused)),
        "valid_share": {k: (float(np.mean(cls == k)) if len(cls) else None) for k in CLASSES},
        "nearest_share": {k: (float(np.mean([c == k for c in near])) if near else None)
                          for k in CLASSES},
        # what a call at the nearest valid grasp would score
        "nearest_graspsr": (float(np.mean([f.nearest_graspsr for f in fused
                                           if f.nearest_graspsr is not None]))
                            if near else None),
    }


__all__ = ["CLASSES", "MATCH_ANGLE_DEG", "MATCH_DISTANCE", "NEAREST_BETA", "CallStats",
           "FusedStats", "recurrence_share", "repeat_share", "score_call", "score_fused",
           "summarize", "summarize_fused"]
