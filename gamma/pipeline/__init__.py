"""The graspability pipeline in the loop: depth -> RoI -> detector -> fusion -> state.

``PipelineConfig`` loads without the fusion kernels (numba); the pipeline itself on first use.
"""

from gamma.pipeline.config import PipelineConfig

__all__ = ["GraspabilityPipeline", "PipelineConfig", "PipelineOutput"]


def __getattr__(name):
    if name in ("GraspabilityPipeline", "PipelineOutput"):
        from gamma.pipeline import graspability

        return getattr(graspability, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
