"""``OracleDetector``: annotated grasps seen through a configurable, noisy detector model.

For simulation studies: returns the annotated grasps whose contact region is visible in the
observed cloud and inside the RoI, perturbed with position / rotation noise, dropout,
duplicates and outliers. It separates the effect of fusion from the detector's quality.
Its noise defaults come from ``benchmarks/detector.py`` ("oracle noise"), which matches the
built-in detector's top grasps on single views to the annotation of the same object.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.spatial import cKDTree

from gamma.geometry.rotations import quat_from_axis_angle, quat_multiply, random_quaternions
from gamma.geometry.transforms import check_pose
from gamma.grasps.grasp_set import GraspSet
from gamma.perception.protocol import clean_points


@dataclass(frozen=True)
class OracleConfig:
    """Noise model of ``OracleDetector``."""

    # Defaults measured by benchmarks/detector.py ("Oracle noise": 20 single views of the four
    # shape families; each of the built-in detector's grasps matched to the annotated grasp of
    # the same object nearest by 1 cm ~ 10 degrees, within 2 cm and 30 degrees). The current
    # detector measures 4.3 mm per axis, RMS 6.5 degrees, 0 % outliers, 4 % recall and 0.07
    # duplicates on the same views (python benchmarks/detector.py --skip quality speed
    # annotation); the defaults are kept, close to these, so that evaluations stay comparable.
    position_std: float = 0.005
    """Per-axis Gaussian position noise, metres (measured: 5.1 mm)."""
    rotation_std_deg: float = 7.5
    """Rotation noise: angle of a random-axis rotation, Gaussian std in degrees (measured: RMS
    7.3 degrees, median 5.4)."""
    score_std: float = 0.1
    """Gaussian noise on scores (clipped to [0, 1]); not measured (annotation and detector
    scores are both 1.1 - mu, but of different estimates)."""
    dropout: float = 0.95
    """Probability that a visible grasp is not reported (measured: the detector's top-50
    cover 5 % of the visible annotated grasps)."""
    duplicate_rate: float = 0.1
    """Expected extra noisy copies per reported grasp (measured: 0.10 detections beyond the
    first per matched annotated grasp)."""
    outlier_rate: float = 0.03
    """Outliers (random orientation near a random observed point) per reported grasp
    (measured: 3 % of detections match no annotated grasp)."""
    visibility_radius: float = 0.006
    """A contact is visible if an observed point lies within this distance, metres."""
    min_visible_contacts: int = 1
    """Contacts (of 2) that must be visible."""
    max_grasps: int = 50
    """Grasps reported at most (the best scores)."""


def perturbed_poses(grasps: GraspSet, rng: np.random.Generator, position_std: float,
                    rotation_std_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Noisy copies of the grasps' poses: (N, 4) quaternions (w, x, y, z) turned by a
    random-axis rotation of Gaussian angle (std ``rotation_std_deg`` degrees) and (N, 3)
    positions with per-axis Gaussian noise (std ``position_std``, metres), drawn from
    ``rng`` in that order."""
    n = len(grasps)
    axis = rng.normal(size=(n, 3))
    angle = np.radians(rng.normal(0, rotation_std_deg, size=n))
    q = quat_multiply(quat_from_axis_angle(axis, angle), grasps.quaternions)
    return q, grasps.positions + rng.normal(0, position_std, size=(n, 3))


class OracleDetector:
    """A ``GraspDetector`` that perturbs ground-truth grasps.

    Args:
        annotated: the object's annotated grasps, **world frame** (the simulator transforms
            ``annotate(mesh)`` by the object's pose), with widths and depths (defaults 8.5 cm
            and 2 cm where missing).
        config: noise model.
        seed: seed of the noise generator (one stream per detector).
        **noise: fields of ``OracleConfig`` overriding ``config`` (e.g. ``dropout=0.2``).

    ``detect`` needs only the observed points: a grasp is kept when its contact points (the
    grasp point +- width/2 along the closing axis, moved depth/2 along the approach axis) have
    observed points within ``visibility_radius``: they are on a visible surface and in the RoI.
    """

    def __init__(self, annotated: GraspSet, config: OracleConfig = OracleConfig(),
                 seed: int = 0, **noise):
        if not isinstance(annotated, GraspSet):
            raise ValueError("annotated: expected a GraspSet")
        unknown = set(noise) - {f.name for f in fields(OracleConfig)}
        if unknown:
            raise ValueError(f"noise: unknown OracleConfig fields {sorted(unknown)}")
        config = replace(config, **noise)
        # A max_grasps below 1 would slice off the last grasps ([:-1]) or return none.
        if isinstance(config.max_grasps, bool) or \
                not isinstance(config.max_grasps, (int, np.integer)) or config.max_grasps < 1:
            raise ValueError(f"max_grasps: expected an integer >= 1, got {config.max_grasps!r}")
        if config.min_visible_contacts not in (0, 1, 2):
            raise ValueError(f"min_visible_contacts: expected 0, 1 or 2, got "
                             f"{config.min_visible_contacts!r}")
        for name in ("dropout",):
            if not 0 <= getattr(config, name) <= 1:
                raise ValueError(f"{name}: must be in [0, 1], got {getattr(config, name)}")
        for name in ("position_std", "rotation_std_deg", "score_std", "duplicate_rate",
                     "outlier_rate", "visibility_radius"):
            if getattr(config, name) < 0:
                raise ValueError(f"{name}: must be non-negative, got {getattr(config, name)}")
        self.annotated, self.config = annotated, config
        self.rng = np.random.default_rng(seed)
        self.n_nonfinite = 0   # non-finite rows dropped by the last detect
        n = len(annotated)
        w = annotated.widths if annotated.widths is not None else np.full(n, 0.085)
        d = annotated.depths if annotated.depths is not None else np.full(n, 0.02)
        centre = annotated.positions + annotated.approach * (d / 2)[:, None]
        half = annotated.closing * (w / 2)[:, None]
        self._contacts = np.stack([centre + half, centre - half], 1)   # (n, 2, 3)

    def visible(self, points) -> np.ndarray:
        """(n,) bool: annotated grasps whose contacts are seen in ``points`` ((N, 3) world)."""
        pts, _, _ = clean_points(points, "points")
        if len(pts) == 0 or len(self.annotated) == 0:
            return np.zeros(len(self.annotated), dtype=bool)
        dist, _ = cKDTree(pts).query(self._contacts.reshape(-1, 3))
        seen = (dist <= self.config.visibility_radius).reshape(-1, 2).sum(1)
        return seen >= self.config.min_visible_contacts

    def detect(self, points, camera_pose, *, scene_points=None) -> GraspSet:
        """Noisy visible annotated grasps, world frame, best first (``GraspDetector``)."""
        check_pose(camera_pose, "camera_pose")
        cfg, rng = self.config, self.rng
        pts, _, self.n_nonfinite = clean_points(points, "points")
        vis = np.nonzero(self.visible(pts))[0]
        vis = vis[rng.random(len(vis)) >= cfg.dropout]
        if len(vis) == 0:
            return GraspSet.empty()
        dup = rng.poisson(cfg.duplicate_rate, size=len(vis))
        src = np.concatenate([vis, np.repeat(vis, dup)])
        g = self.annotated[src]
        n = len(g)
        q, pos = perturbed_poses(g, rng, cfg.position_std, cfg.rotation_std_deg)
        scores = np.clip(g.scores + rng.normal(0, cfg.score_std, size=n), 0, 1)
        out = GraspSet(q, pos, scores, widths=g.widths, heights=g.heights, depths=g.depths)
        n_out = rng.poisson(cfg.outlier_rate * n)
        if n_out and len(pts):
            anchor = pts[rng.integers(len(pts), size=n_out)]
            outliers = GraspSet(random_quaternions(n_out, rng), anchor,
                                rng.uniform(0, 1, size=n_out),
                                widths=None if g.widths is None else np.full(n_out, g.widths[0]),
                                heights=None if g.heights is None else
                                np.full(n_out, g.heights[0]),
                                depths=None if g.depths is None else np.full(n_out, 0.02))
            out = GraspSet.concatenate([out, outliers])
        return out.sorted_by_score()[: cfg.max_grasps]


#: Drop-out of the oracle in the simulator's loop (evaluation and training). The default
#: (95%) was measured against *all* annotations of objects in free space; in the loop the
#: oracle reports only the feasible ones (fingers clear of the support, about 1-5% of a small
#: object's annotations), on which 95% would leave nothing, so 70% of the visible feasible
#: grasps are dropped per call (the fusion benchmark streams drop 30%).
IN_LOOP_DROPOUT = 0.7
#: A grasp contact counts as seen within this distance of an observed point in the loop,
#: metres. The default (6 mm) suits dense clouds; a 64x64 gripper camera at 30-40 cm samples
#: the object every ~6 mm and the annotated contacts sit a few mm off the surface (the
#: opening exceeds the object's width), so the nearest observed point is 8-15 mm away.
IN_LOOP_VISIBILITY_RADIUS = 0.015


def in_loop_oracle(feasible: GraspSet, seed: int) -> OracleDetector:
    """The oracle detector of one simulated episode: its target's feasible annotated grasps
    (``PickSim.feasible_grasps()``, world frame) with the in-loop drop-out and visibility."""
    return OracleDetector(feasible, seed=seed, dropout=IN_LOOP_DROPOUT,
                          visibility_radius=IN_LOOP_VISIBILITY_RADIUS)
