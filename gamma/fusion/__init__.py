"""The online grasp fusion module of Sec. IV-B, single and batched.

``FusionConfig`` loads without the fusion kernels (numba); the fusion classes on first use.
"""

from gamma.fusion.config import FusionConfig

__all__ = ["BatchedGraspFusion", "FusionConfig", "FusionSummary", "GraspFusion", "UpdateStats"]


def __getattr__(name):
    if name in ("BatchedGraspFusion", "FusionSummary", "GraspFusion", "UpdateStats"):
        from gamma.fusion import fusion

        return getattr(fusion, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
