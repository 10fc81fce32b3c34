"""The online grasp fusion module of Sec. IV-B, single and batched."""

from gamma.fusion.config import FusionConfig
from gamma.fusion.fusion import BatchedGraspFusion, FusionSummary, GraspFusion, UpdateStats

__all__ = ["BatchedGraspFusion", "FusionConfig", "FusionSummary", "GraspFusion", "UpdateStats"]
