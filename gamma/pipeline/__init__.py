"""The graspability pipeline in the loop: depth -> RoI -> detector -> fusion -> state."""

from gamma.pipeline.graspability import (
    GraspabilityPipeline,
    PipelineConfig,
    PipelineOutput,
)

__all__ = ["GraspabilityPipeline", "PipelineConfig", "PipelineOutput"]
