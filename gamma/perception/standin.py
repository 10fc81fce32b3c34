"""``StandInDetector``: a fast detector whose output is calibrated to the built-in detector's
in the simulator's loop (privileged: it reads the target's annotation, as the oracle).

Per call, on the RoI points of the policy's own gripper image (as the in-loop oracle),
nothing with probability 1 - ``report_probability`` (by the camera's distance; in the
``blind_share`` of episodes drawn blind, 1 - ``blind_report_probability``), else:

- **true grasps**: each feasible annotated grasp whose contacts are seen (the oracle's
  visibility test) and that belongs to the episode's detectable share (``detectable``, drawn
  once) is reported with probability ``recall / detectable``, with Gaussian position noise
  and a random-axis rotation (drawn per call, over an error drawn once per episode for
  each grasp: ``persistent_*``);
- **infeasible grasps**: ``infeasible_per_call`` (Poisson mean) of the target's other
  annotated grasps whose contacts are seen (fingers through the support, approach from
  below), with the same noise;
- **off grasps**: ``off_per_call`` (Poisson mean) grasps at random RoI points (the support,
  neighbours, the target at no annotated pose), approaching along the camera's ray to the
  point turned by a Gaussian angle, closing about it at random;
- with ``wrong_repeat``, each infeasible or off grasp of a call is, with that probability,
  one of the episode's earlier wrong grasps still in view, reported again (a real
  detector's mistakes recur from view to view, and so gather the fusion's support);
- scores Gaussian per class, clipped to [0, 1]; at most ``max_grasps``, best first.

``StandInConfig``'s defaults are measured by ``benchmarks/detector_in_loop.py`` (the built-in
detector on the perception image of the shipped policy's own episodes, v2 validation
episodes of Fetch); docs/perception.md gives the measurement, the stand-in's statistics on
the same views, and the GraspSR of a fixed policy with each.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.spatial import cKDTree

from gamma.geometry.rotations import matrix_to_quat
from gamma.geometry.transforms import check_pose
from gamma.grasps.grasp_set import GraspSet
from gamma.perception.oracle import IN_LOOP_VISIBILITY_RADIUS, OracleDetector, perturbed_poses
from gamma.perception.protocol import clean_points


@dataclass(frozen=True)
class StandInConfig:
    """The stand-in's error model (per detector call)."""

    report_probability: tuple[float, ...] = (0.46, 0.73)
    """Probability that a call reports anything at all, by the camera's distance to the RoI
    points' centroid (bins split at ``report_distance_edges``; one value: any distance)."""
    report_distance_edges: tuple[float, ...] = (0.2,)
    """Edges of those distance bins, metres, increasing (one fewer than the
    probabilities)."""
    blind_share: float = 0.0
    """Share of episodes in which the detector is all but blind to the target (drawn once
    per detector, i.e. per episode): then a call reports anything with probability
    ``blind_report_probability`` only, at any distance. The built-in detector finds
    nothing on some targets in almost every view and on others in almost none."""
    blind_share_by_kind: tuple[tuple[str, float], ...] = ()
    """(object kind, share) pairs replacing ``blind_share`` for targets of those kinds."""
    blind_report_probability: float = 0.0
    """Probability that a call of a blind episode reports anything."""
    detectable: float = 1.0
    """Share of the feasible annotated grasps the detector can report at all in an episode
    (drawn once per detector, i.e. per episode): a real detector reports the same few grasps
    from one view to the next, which is what the fusion's support counts rely on."""
    true_approach_std_deg: float | None = 35.0
    """Prefer the visible feasible grasps that approach along the camera's ray to them: each
    is weighted by a Gaussian of this std (degrees) in that angle, the per-call probabilities
    scaled so that the expected number reported stays ``recall`` x visible; None: uniform."""
    recall: float = 0.0095
    """Probability that a visible feasible annotated grasp is reported, in a call that
    reports anything (over all feasible grasps: a detectable one is reported with
    probability ``recall / detectable``)."""
    position_std: float = 0.0045
    """Per-axis Gaussian position noise of reported annotated grasps, metres, drawn afresh
    in every call."""
    rotation_std_deg: float = 9.0
    """Angle of their random-axis rotation noise, Gaussian std, degrees, drawn afresh in
    every call."""
    persistent_position_std: float = 0.0
    """Per-axis Gaussian position error of each annotated grasp (feasible or infeasible),
    metres, drawn once per episode and kept in every report of it, under the per-call
    ``position_std``: a real detector reports a grasp with much the same error from one
    view to the next."""
    persistent_rotation_std_deg: float = 0.0
    """Angle of each annotated grasp's random-axis rotation error, Gaussian std, degrees,
    drawn once per episode likewise (under the per-call ``rotation_std_deg``)."""
    infeasible_per_call: float = 0.88
    """Mean number of visible infeasible annotated grasps reported per call (Poisson)."""
    off_per_call: float = 0.89
    """Mean number of grasps at random RoI points per call (Poisson)."""
    off_approach_std_deg: float = 50.0
    """Std of the angle between an off grasp's approach and the camera ray, degrees."""
    wrong_repeat: float = 0.0
    """Probability that each infeasible or off grasp of a call is one of the episode's
    earlier wrong grasps that is still seen (an infeasible annotated grasp whose contacts
    are seen; an off grasp within ``visibility_radius`` of an observed point), reported
    again with fresh position and rotation noise, rather than a new one: a real detector's
    wrong grasps come back from view to view and gather the fusion's support. 0: every
    wrong grasp drawn afresh."""
    score_true: tuple[float, float] = (0.81, 0.06)
    """(mean, std) of the true grasps' scores."""
    score_infeasible: tuple[float, float] = (0.77, 0.045)
    """(mean, std) of the infeasible grasps' scores."""
    score_off: tuple[float, float] = (0.79, 0.065)
    """(mean, std) of the off grasps' scores."""
    width: float = 0.08
    """Opening of the off grasps, metres."""
    max_grasps: int = 50
    """Grasps reported at most (the best scores)."""
    visibility_radius: float = IN_LOOP_VISIBILITY_RADIUS
    """A contact is seen within this distance of an observed point, metres (the in-loop
    oracle's)."""

    def __post_init__(self):
        if not 0 < self.detectable <= 1:
            raise ValueError(f"StandInConfig.detectable: must be in (0, 1], got "
                             f"{self.detectable}")
        if not 0 <= self.recall <= self.detectable:
            raise ValueError(f"StandInConfig.recall: must be in [0, detectable = "
                             f"{self.detectable}], got {self.recall}")
        for name, v in [("blind_share", self.blind_share),
                        ("blind_report_probability", self.blind_report_probability),
                        *((f"blind_share_by_kind[{k!r}]", x)
                          for k, x in self.blind_share_by_kind)]:
            if not 0 <= v <= 1:
                raise ValueError(f"StandInConfig.{name}: must be in [0, 1], got {v}")
        if not 0 <= self.wrong_repeat <= 1:
            raise ValueError(f"StandInConfig.wrong_repeat: must be in [0, 1], got "
                             f"{self.wrong_repeat}")
        for name in ("position_std", "rotation_std_deg", "persistent_position_std",
                     "persistent_rotation_std_deg", "infeasible_per_call",
                     "off_per_call", "off_approach_std_deg", "visibility_radius"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"StandInConfig.{name}: must be >= 0, got "
                                 f"{getattr(self, name)}")
        p, edges = self.report_probability, self.report_distance_edges
        if len(p) != len(edges) + 1 or not all(0 <= v <= 1 for v in p) \
                or list(edges) != sorted(edges):
            raise ValueError(f"StandInConfig.report_probability: expected {len(edges) + 1} "
                             f"probabilities in [0, 1] for increasing edges {edges}, got {p}")
        if self.width <= 0:
            raise ValueError(f"StandInConfig.width: must be positive, got {self.width}")
        if isinstance(self.max_grasps, bool) or not isinstance(self.max_grasps, int) \
                or self.max_grasps < 1:
            raise ValueError(f"StandInConfig.max_grasps: expected an integer >= 1, got "
                             f"{self.max_grasps!r}")


#: Stand-in settings of the robots whose views differ from Fetch's (the defaults'), each from
#: ``benchmarks/detector_in_loop.py`` on that robot's validation episodes. B1Z1 (the servo
#: row, v2 episodes 0-59 of both sets, 3,718 calls, docs/data/perception/in_loop_b1z1_servo.json
#: and docs/perception.md): the built-in detector reports in fewer than 20% of the calls of
#: 26% of the episodes (blind: 2.4% of their calls), most of them on packages, hulls, capsules
#: and boxes; ``blind_share_by_kind`` is each kind's blind share over those episodes, drawn
#: towards the 26% with the weight of four episodes; in the other episodes it reports in 71 /
#: 80 / 95 / 94 / 71% of the calls within 0.2 / 0.3 / 0.4 / 0.6 m / beyond (over the 0.95 of
#: reporting calls a draw leaves non-empty); its grasps come back from view to view with
#: much the same error (repeated reports of one annotated grasp 5.5 degrees apart, median,
#: against 15.8 degrees to the annotation; position spread within such repeats 2.0-2.6 mm
#: per axis against 3.6-4.1 mm in all), and 85% of its wrong grasps near an earlier one;
#: the recall, infeasible and off amounts are the built-in / stand-in ratios of the calls
#: with any output (true 7.0 / 6.33, infeasible 1.47 / 0.75, off 0.67 / 0.92 per call).
#: Its GraspSR validation misses the 5-point margin (+5.5 on 400 held-out episodes): B1Z1
#: has no validated stand-in yet.
ROBOT_CONFIGS: dict[str, StandInConfig] = {
    "b1z1": StandInConfig(
        report_probability=(0.745, 0.844, 0.995, 0.985, 0.748),
        report_distance_edges=(0.2, 0.3, 0.4, 0.6), recall=0.0105,
        infeasible_per_call=1.73, off_per_call=0.65,
        blind_share=0.258, blind_report_probability=0.025,
        blind_share_by_kind=(("package", 0.60), ("hull", 0.54), ("capsule", 0.31),
                             ("box", 0.26), ("sphere", 0.17), ("cylinder", 0.18),
                             ("can", 0.045), ("bottle", 0.069), ("mug", 0.17)),
        position_std=0.0026, persistent_position_std=0.0028, rotation_std_deg=5.8,
        persistent_rotation_std_deg=7.5, wrong_repeat=1.0),
}


def standin_config(robot: str) -> StandInConfig:
    """The stand-in's settings for a robot (by name): ``ROBOT_CONFIGS``' entry, else the
    defaults (calibrated on Fetch)."""
    return ROBOT_CONFIGS.get(robot, StandInConfig())


def _unit(v: np.ndarray) -> np.ndarray:
    """(N, 3) rows scaled to unit length (a zero row stays zero)."""
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def approach_to_ray_deg(grasps: GraspSet, camera_position: np.ndarray) -> np.ndarray:
    """(N,) angle between each grasp's approach axis and the ray from ``camera_position``
    ((3,), world frame, m) to the grasp point, degrees (0: approaching straight from the
    camera)."""
    ray = _unit(grasps.positions - camera_position)
    return np.degrees(np.arccos(np.clip(np.sum(ray * grasps.approach, axis=1), -1.0, 1.0)))


class StandInDetector:
    """A ``GraspDetector`` calibrated to the built-in detector's errors in the loop.

    Args:
        feasible: the target's feasible annotated grasps, world frame
            (``PickSim.feasible_grasps()``).
        infeasible: the target's other annotated grasps, world frame
            (``PickSim.infeasible_grasps()``); None: none reported.
        config: the error model.
        seed: seed of its generator.
        target_kind: the target's object kind (``SceneObject.kind``), for
            ``blind_share_by_kind``; None: ``blind_share``.
        **overrides: fields of ``StandInConfig`` replacing ``config``'s.
    """

    def __init__(self, feasible: GraspSet, infeasible: GraspSet | None = None,
                 config: StandInConfig = StandInConfig(), seed: int = 0,
                 target_kind: str | None = None, **overrides):
        if not isinstance(feasible, GraspSet):
            raise ValueError("feasible: expected a GraspSet")
        unknown = set(overrides) - {f.name for f in fields(StandInConfig)}
        if unknown:
            raise ValueError(f"overrides: unknown StandInConfig fields {sorted(unknown)}")
        self.config = cfg = replace(config, **overrides)
        self.rng = np.random.default_rng(seed)
        self._true = OracleDetector(feasible, visibility_radius=cfg.visibility_radius)
        self._detectable = self.rng.random(len(feasible)) < cfg.detectable
        # whether this episode's detector is all but blind to its target
        blind = dict(cfg.blind_share_by_kind).get(target_kind, cfg.blind_share)
        self.blind = bool(self.rng.random() < blind) if blind > 0 else False
        infeasible = GraspSet.empty() if infeasible is None else infeasible
        self._infeasible = OracleDetector(infeasible, visibility_radius=cfg.visibility_radius)
        # the off grasps carry the fields the annotated ones do (so that the sets concatenate)
        first = feasible if len(feasible) else infeasible
        self._extra = {name: None if getattr(first, name) is None or len(first) == 0
                       else float(getattr(first, name)[0]) for name in ("heights", "depths")}
        # the episode's wrong grasps so far (``wrong_repeat``): infeasible annotated indices,
        # and the off grasps' poses as first drawn
        self._infeasible_reported = np.zeros(len(infeasible), dtype=bool)
        self._off_reported = GraspSet.empty()
        # what each annotated grasp is reported as before the per-call noise: the
        # annotation, or with the episode's persistent error
        self._true_as = self._persistent(self._true.annotated)
        self._infeasible_as = self._persistent(self._infeasible.annotated)

    def _persistent(self, g: GraspSet) -> GraspSet:
        cfg = self.config
        if len(g) == 0 or (cfg.persistent_position_std == 0
                           and cfg.persistent_rotation_std_deg == 0):
            return g
        q, pos = perturbed_poses(g, self.rng, cfg.persistent_position_std,
                                 cfg.persistent_rotation_std_deg)
        return replace(g, quaternions=q, positions=pos)

    def _noisy(self, g: GraspSet, score: tuple[float, float]) -> GraspSet:
        cfg = self.config
        q, pos = perturbed_poses(g, self.rng, cfg.position_std, cfg.rotation_std_deg)
        return GraspSet(q, pos, self._scores(len(g), score), widths=g.widths,
                        heights=g.heights, depths=g.depths)

    def _scores(self, n: int, score: tuple[float, float]) -> np.ndarray:
        return np.clip(self.rng.normal(score[0], score[1], size=n), 0.0, 1.0)

    def _infeasible_grasps(self, pts: np.ndarray) -> GraspSet:
        """This call's infeasible grasps: a Poisson number of the visible infeasible
        annotated grasps (with ``wrong_repeat``, each an earlier one again when one is
        seen), noisy."""
        cfg, rng = self.config, self.rng
        seen = np.flatnonzero(self._infeasible.visible(pts))
        k = min(int(rng.poisson(cfg.infeasible_per_call)), len(seen))
        if k == 0:
            return GraspSet.empty()
        if cfg.wrong_repeat > 0:
            earlier = seen[self._infeasible_reported[seen]]
            m = min(int(rng.binomial(k, cfg.wrong_repeat)), len(earlier))
            again = rng.choice(earlier, size=m, replace=False)
            rest = np.setdiff1d(seen, again)
            pick = np.concatenate([again, rng.choice(rest, size=k - m, replace=False)])
            self._infeasible_reported[pick] = True
        else:
            pick = rng.choice(seen, size=k, replace=False)
        return self._noisy(self._infeasible_as[pick], cfg.score_infeasible)

    def _off_grasps(self, pts: np.ndarray, camera_pose: np.ndarray) -> GraspSet:
        """This call's off grasps: a Poisson number (with ``wrong_repeat``, each an earlier
        one again, noisy, when one is seen)."""
        cfg, rng = self.config, self.rng
        n = int(rng.poisson(cfg.off_per_call))
        if n == 0 or len(pts) == 0:
            return GraspSet.empty()
        if cfg.wrong_repeat <= 0:
            return self._off(pts, camera_pose, n)
        earlier = self._off_reported
        if len(earlier):
            d, _ = cKDTree(pts).query(earlier.positions)
            earlier = earlier[d <= cfg.visibility_radius]
        m = min(int(rng.binomial(n, cfg.wrong_repeat)), len(earlier))
        again = earlier[rng.choice(len(earlier), size=m, replace=False)] if m else \
            GraspSet.empty()
        fresh = self._off(pts, camera_pose, n - m) if n > m else GraspSet.empty()
        self._off_reported = GraspSet.concatenate([self._off_reported, fresh])
        if m:
            again = self._noisy(again, cfg.score_off)
        return GraspSet.concatenate([again, fresh])

    def _off(self, pts: np.ndarray, camera_pose: np.ndarray, n: int) -> GraspSet:
        """``n`` new off grasps at random points of ``pts`` (N, 3), world frame."""
        cfg, rng = self.config, self.rng
        pos = pts[rng.integers(len(pts), size=n)]
        ray = _unit(pos - camera_pose[:3, 3])
        # the approach: the ray turned by a Gaussian angle about a random perpendicular axis
        tilt = np.radians(rng.normal(0, cfg.off_approach_std_deg, size=n))
        perp = _unit(np.cross(ray, rng.normal(size=(n, 3))))
        approach = (ray * np.cos(tilt)[:, None] + np.cross(perp, ray) * np.sin(tilt)[:, None])
        closing = _unit(np.cross(approach, rng.normal(size=(n, 3))))
        R = np.stack([approach, closing, np.cross(approach, closing)], axis=-1)
        extra = {k: None if v is None else np.full(n, v) for k, v in self._extra.items()}
        return GraspSet(matrix_to_quat(R), pos, self._scores(n, cfg.score_off),
                        widths=np.full(n, cfg.width), **extra)

    def detect(self, points, camera_pose, *, scene_points=None) -> GraspSet:
        """Grasps of one view, world frame, best first (``GraspDetector``): ``points`` the
        RoI's observed points (N, 3), ``camera_pose`` (4, 4) ``T_world_camera``."""
        camera_pose = check_pose(camera_pose, "camera_pose")
        cfg, rng = self.config, self.rng
        pts, _, _ = clean_points(points, "points")
        if len(pts) == 0:
            return GraspSet.empty()
        distance = float(np.linalg.norm(pts.mean(axis=0) - camera_pose[:3, 3]))
        p_any = cfg.blind_report_probability if self.blind else cfg.report_probability[
            int(np.searchsorted(cfg.report_distance_edges, distance, side="right"))]
        if rng.random() >= p_any:
            return GraspSet.empty()
        parts = []
        seen = np.flatnonzero(self._true.visible(pts) & self._detectable)
        chance = np.full(len(seen), cfg.recall / cfg.detectable)
        if cfg.true_approach_std_deg is not None and len(seen):
            angle = approach_to_ray_deg(self._true.annotated[seen], camera_pose[:3, 3])
            w = np.exp(-0.5 * (angle / max(cfg.true_approach_std_deg, 1e-9)) ** 2)
            if w.sum() > 0:
                chance = np.minimum(1.0, chance * len(seen) * w / w.sum())
        keep = seen[rng.random(len(seen)) < chance]
        if len(keep):
            parts.append(self._noisy(self._true_as[keep], cfg.score_true))
        parts.append(self._infeasible_grasps(pts))
        parts.append(self._off_grasps(pts, camera_pose))
        parts = [p for p in parts if len(p)]
        if not parts:
            return GraspSet.empty()
        out = GraspSet.concatenate(parts) if len(parts) > 1 else parts[0]
        return out.sorted_by_score()[: cfg.max_grasps]


__all__ = ["ROBOT_CONFIGS", "StandInConfig", "StandInDetector", "approach_to_ray_deg",
           "standin_config"]
