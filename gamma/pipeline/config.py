"""The graspability pipeline's settings (importable without the fusion kernels)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass

import numpy as np

from gamma.encoding.graspability_state import GraspStateConfig
from gamma.fusion.config import FusionConfig
from gamma.geometry.camera import ROI_RADIUS

#: The settings besides the fusion's that shape the grasp state a policy is trained on: a
#: learned method is evaluated with its checkpoint's (gamma.rl.agent.checkpoint_pipeline).
#: ``detect_views`` is the detector's side, the evaluation's.
STATE_SHAPING_FIELDS = ("roi_radius", "detect_every", "min_roi_points")


@dataclass(frozen=True)
class PipelineConfig:
    """Parameters of the graspability pipeline."""

    roi_radius: float = ROI_RADIUS
    """tau of Eq. (1), metres (10 cm)."""
    detect_every: int = 10
    """Run the detector every this many steps, starting at the episode's first step
    (Sec. V-B implementation details: every 10 frames)."""
    min_roi_points: int = 30
    """Skip the detector when the RoI holds fewer points (nothing useful to detect on)."""
    detect_views: int = 1
    """The detector sees the views of the episode's last this many detection steps, the
    current one last (``gamma.perception.protocol.detect_views``: the built-in detector
    merges their RoI clouds, orients each normal to a camera that saw it and counts space
    as hidden only where every view's surface hides it). 1: the current view only, as the
    paper's GSNet. Each kept view holds its back-projected image (a 448x448 perception
    image: up to ~5 MB)."""
    use_fusion: bool = True
    """False: the paper's "GAMMA without fusion" ablation, only the latest predictions."""
    fusion: FusionConfig = field(default_factory=FusionConfig)
    """The fusion map's parameters."""
    state: GraspStateConfig = field(default_factory=GraspStateConfig)
    """The graspability state's parameters."""

    def __post_init__(self):
        if self.detect_every < 1:
            raise ValueError(f"PipelineConfig.detect_every: must be >= 1, got "
                             f"{self.detect_every}")
        if self.roi_radius <= 0:
            raise ValueError("PipelineConfig.roi_radius: must be positive")
        if isinstance(self.detect_views, bool) or not isinstance(self.detect_views,
                                                                 (int, np.integer)) \
                or self.detect_views < 1:
            raise ValueError(f"PipelineConfig.detect_views: expected an integer >= 1, got "
                             f"{self.detect_views!r}")

    @classmethod
    def from_dict(cls, d: dict) -> PipelineConfig:
        """The configuration ``dataclasses.asdict`` wrote (a run's ``config.json``, a
        checkpoint's ``env.pipeline``): nested settings rebuilt, lists as tuples, fields
        unknown to this version ignored and fields it lacks at their defaults."""
        return _from_dict(cls, d)


def _from_dict(cls, d: dict):
    defaults, out = cls(), {}
    for f in fields(cls):
        if f.name not in d:
            continue
        value = d[f.name]
        if is_dataclass(getattr(defaults, f.name)) and isinstance(value, dict):
            value = _from_dict(type(getattr(defaults, f.name)), value)
        elif isinstance(value, list):
            value = tuple(value)
        out[f.name] = value
    return cls(**out)


__all__ = ["STATE_SHAPING_FIELDS", "PipelineConfig"]
