"""Noisy multi-view grasp streams with known truth, for testing and measuring the fusion map.

True grasps lie densely along an object as GraspNet-style detectors see them: each *family* is
a line of grasps 3 cm apart sharing one orientation (sliding along the object's edge, i.e.
along the gripper's height axis), and families are at least 90 degrees apart. A camera circles
the object; each frame reports the true grasps whose approach side faces the camera, with
position and rotation noise, random drop-outs, some reported twice, a random 180-degree turn
about the approach axis (detectors report either of the two equivalent parallel-jaw poses),
and a few isolated outliers inside the RoI sphere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gamma.geometry.rotations import (
    quat_apply,
    quat_from_axis_angle,
    quat_multiply,
    random_quaternions,
)
from gamma.grasps import GraspSet
from gamma.grasps.symmetry import grasp_angle, half_turn


@dataclass(frozen=True)
class StreamConfig:
    """Parameters of a synthetic multi-view grasp stream."""

    n_frames: int = 30
    """Number of frames (detector calls) in the stream."""
    n_families: int = 4
    """Number of grasp families (distinct orientations) on the object."""
    line_length: tuple[int, int] = (3, 5)
    """Inclusive range of the number of grasps per family line."""
    spacing: float = 0.03
    """Distance between neighbouring grasps of a line, metres."""
    min_family_angle_deg: float = 90.0
    """Minimum angle between family orientations (parallel-jaw symmetric), degrees."""
    position_noise: float = 0.004
    """RMS norm of the reported position error, metres."""
    rotation_noise_deg: float = 5.0
    """RMS angle of the reported rotation error, degrees."""
    dropout: float = 0.3
    """Probability that a visible true grasp is not reported in a frame."""
    duplicate_prob: float = 0.2
    """Probability that a reported grasp is reported a second time (independent noise)."""
    flip_prob: float = 0.5
    """Probability that a report is turned 180 degrees about its approach axis."""
    outliers: tuple[int, int] = (1, 3)
    """Inclusive range of isolated outliers (random pose in the RoI) per frame."""
    score_range: tuple[float, float] = (0.3, 1.0)
    """Uniform range of the reported scores, true grasps and outliers alike."""
    visibility_deg: float = 75.0
    """A grasp is visible when the camera lies within this angle of its approach side."""
    camera_radius: float = 0.5
    """Radius of the camera's circle around the object, metres."""
    camera_height: float = 0.3
    """Camera height above the object centre, metres."""
    arc_deg: float = 360.0
    """Arc of the circle covered over the stream, degrees."""
    roi_radius: float = 0.10
    """Outliers are drawn uniformly in this sphere around the centre, metres."""

    @classmethod
    def single_report(cls, **overrides) -> StreamConfig:
        """Streams whose detector reports each visible grasp at most once per frame, in its
        true pose (no second report, no half-turn), with the same 1-3 outliers per frame: the
        statistics of a detector unlike the one the defaults were measured on."""
        return cls(**{"duplicate_prob": 0.0, "flip_prob": 0.0, **overrides})


@dataclass(frozen=True)
class GraspStream:
    """A generated stream and its truth.

    Attributes:
        truth: GraspSet of the T true grasps, world frame.
        frames: per frame, the reported GraspSet (world frame).
        source: per frame, (n_reports,) int index of the true grasp each report comes from,
            -1 for outliers.
        observed: (T,) bool, true grasps reported at least once.
        camera_positions: (n_frames, 3) world-frame camera positions, metres.
        center: (3,) object centre (p_goal).
    """

    truth: GraspSet
    frames: list[GraspSet]
    source: list[np.ndarray]
    observed: np.ndarray
    camera_positions: np.ndarray
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def outlier(self) -> list[np.ndarray]:
        """Per frame, (n_reports,) bool, True for outlier reports."""
        return [src < 0 for src in self.source]


def _family_orientations(n: int, min_angle: float, rng: np.random.Generator) -> np.ndarray:
    for _ in range(10_000):
        q = random_quaternions(n, rng)
        sym = grasp_angle(q[:, None], q[None])
        np.fill_diagonal(sym, np.pi)
        if sym.min() >= min_angle:
            return q
    raise ValueError(f"n_families: cannot place {n} orientations {math.degrees(min_angle):.0f}"
                     " degrees apart")


def _noisy_rotation(q: np.ndarray, rms_rad: float, rng: np.random.Generator) -> np.ndarray:
    rotvec = rng.normal(scale=rms_rad / math.sqrt(3), size=(len(q), 3))
    angle = np.linalg.norm(rotvec, axis=1)
    axis = np.where(angle[:, None] > 0, rotvec, [[1.0, 0.0, 0.0]])
    return quat_multiply(quat_from_axis_angle(axis, angle), q)


def generate_stream(config: StreamConfig | None = None, seed: int = 0,
                    center=(0.0, 0.0, 0.0)) -> GraspStream:
    """Generate one stream; deterministic for a seed.

    Args:
        config: StreamConfig.
        seed: random seed.
        center: (3,) world-frame object centre (p_goal), metres.

    Returns:
        GraspStream.
    """
    cfg = config if config is not None else StreamConfig()
    rng = np.random.default_rng(seed)
    center = np.asarray(center, dtype=np.float64)
    fam_q = _family_orientations(cfg.n_families, math.radians(cfg.min_family_angle_deg), rng)
    tq, tp = [], []
    for q in fam_q:
        n = int(rng.integers(cfg.line_length[0], cfg.line_length[1] + 1))
        height_axis = quat_apply(q, [0.0, 0.0, 1.0])
        offset = rng.uniform(-0.015, 0.015, 3)
        steps = (np.arange(n) - (n - 1) / 2) * cfg.spacing
        tp.append(center + offset + steps[:, None] * height_axis)
        tq.append(np.repeat(q[None], n, axis=0))
    truth = GraspSet(np.concatenate(tq), np.concatenate(tp), np.ones(sum(map(len, tq))))
    approach = truth.approach

    angles = np.radians(cfg.arc_deg) * np.arange(cfg.n_frames) / cfg.n_frames
    angles = angles + rng.uniform(0, 2 * np.pi)
    cams = center + np.stack([cfg.camera_radius * np.cos(angles),
                              cfg.camera_radius * np.sin(angles),
                              np.full(cfg.n_frames, cfg.camera_height)], axis=1)
    cos_vis = math.cos(math.radians(cfg.visibility_deg))
    frames, sources = [], []
    observed = np.zeros(len(truth), dtype=bool)
    for cam in cams:
        view = cam - truth.positions
        view /= np.linalg.norm(view, axis=1, keepdims=True)
        visible = np.sum(view * -approach, axis=1) > cos_vis
        reported = np.flatnonzero(visible & (rng.random(len(truth)) >= cfg.dropout))
        dup = reported[rng.random(len(reported)) < cfg.duplicate_prob]
        idx = np.concatenate([reported, dup])
        observed[idx] = True
        q = _noisy_rotation(truth.quaternions[idx], math.radians(cfg.rotation_noise_deg), rng)
        flip = rng.random(len(idx)) < cfg.flip_prob
        q[flip] = half_turn(q[flip])
        p = truth.positions[idx] + rng.normal(scale=cfg.position_noise / math.sqrt(3),
                                              size=(len(idx), 3))
        n_out = int(rng.integers(cfg.outliers[0], cfg.outliers[1] + 1))
        direction = rng.normal(size=(n_out, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        radius = cfg.roi_radius * rng.random(n_out) ** (1 / 3)
        q = np.concatenate([q, random_quaternions(n_out, rng)])
        p = np.concatenate([p, center + direction * radius[:, None]])
        s = rng.uniform(*cfg.score_range, size=len(q))
        order = rng.permutation(len(q))
        frames.append(GraspSet(q[order], p[order], s[order]))
        sources.append(np.concatenate([idx, np.full(n_out, -1)])[order])
    return GraspStream(truth=truth, frames=frames, source=sources, observed=observed,
                       camera_positions=cams, center=center)
