"""Configuration of the online grasp fusion module (Sec. IV-B)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal


@dataclass(frozen=True)
class FusionConfig:
    """Parameters of the grasp fusion map. ``FusionConfig()`` is the best measured default;
    ``FusionConfig.paper()`` is Sec. IV-B with nothing added.

    The defaults were chosen with ``python benchmarks/fusion_quality.py`` on the synthetic
    multi-view streams of ``gamma.fusion.synthetic`` (figures in docs/fusion.md).
    """

    voxel_size: float = 0.03
    """Edge of a voxel in metres (Sec. IV-B: 3 cm)."""

    grid_size: int = 64
    """Voxels per axis of the cube centred at p_goal (Sec. IV-B: 64^3, i.e. 1.92 m across);
    grasps outside it are dropped and counted."""

    angle_threshold: float = math.radians(30)
    """tau_angle in radians (Sec. IV-B: pi/4; ``paper()`` keeps it). A prediction whose nearest
    fused grasp of the same voxel is closer than this is merged into it (Eq. (3)); otherwise it
    is added. 30 degrees: on streams that report each grasp once per frame, two outliers of
    different frames within the symmetric 45 degrees of each other merge into one grasp with
    the two frames' support, which then passes ``min_support``; 30 degrees keeps the same
    recall on both stream kinds of ``gamma.fusion.synthetic`` (docs/fusion.md)."""

    cluster_angle_factor: float = 1.5
    """Grasps of the same or adjacent voxels are connected into a cluster when their angle is
    below ``cluster_angle_factor * angle_threshold`` (Sec. IV-B: 1.5)."""

    min_cluster_size: int = 3
    """tau_count: grasps in connected clusters with fewer members are invalid. The paper gives
    no value; 3 was measured best on the synthetic streams (a line of true grasps along an
    object edge is 3 or more voxels long, isolated outliers are clusters of one or two)."""

    min_support: int = 2
    """A grasp is valid only if predictions from at least this many distinct updates (frames)
    were merged into it; applied before the cluster test. Beyond the paper (1 = off): it drops
    one-frame outliers next to the object, which the spatial cluster test keeps."""

    symmetric: bool = True
    """Treat a grasp and the same grasp turned 180 degrees about its approach axis as one grasp
    (parallel-jaw symmetry) in the angle tests, the merge and D_gg. Beyond the paper (False)."""

    dgg_score: Literal["mean", "fused"] = "mean"
    """Score in the exp(-s) weight of D_gg (Eq. (7)). ``"fused"`` is the paper's accumulated
    score, which grows with every merge so that exp(-s) -> 0 and D_gg stops depending on the
    gripper pose once a grasp has been seen a few times; ``"mean"`` uses the fused score divided
    by the number of merged predictions, which stays in the detector's [0, 1] range."""

    beta1: float = 0.3
    """Weight of the gripper-to-grasp distance in D_gg, per metre (Eq. (7): 0.3)."""

    beta2: float = 0.2
    """Weight of the gripper-to-grasp angle in D_gg, per radian (Eq. (7): 0.2)."""

    initial_capacity: int = 256
    """Grasp slots allocated per map at first; doubled whenever a map fills up."""

    def __post_init__(self):
        checks = [
            ("voxel_size", self.voxel_size > 0),
            ("grid_size", self.grid_size >= 1 and self.grid_size <= 1024),
            ("angle_threshold", 0 < self.angle_threshold <= math.pi),
            ("cluster_angle_factor", self.cluster_angle_factor > 0),
            ("min_cluster_size", self.min_cluster_size >= 1),
            ("min_support", self.min_support >= 1),
            ("dgg_score", self.dgg_score in ("mean", "fused")),
            ("beta1", self.beta1 >= 0),
            ("beta2", self.beta2 >= 0),
            ("initial_capacity", self.initial_capacity >= 1),
        ]
        for name, ok in checks:
            if not ok:
                raise ValueError(f"FusionConfig.{name}: invalid value {getattr(self, name)!r}")

    @classmethod
    def paper(cls, **overrides) -> FusionConfig:
        """Sec. IV-B literally: tau_angle pi/4, no temporal support, no symmetry, the
        accumulated score in D_gg. tau_count, which the paper leaves open, keeps the default's
        measured value."""
        return replace(cls(angle_threshold=math.pi / 4, min_support=1, symmetric=False,
                           dgg_score="fused"), **overrides)

    def replace(self, **changes) -> FusionConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)
