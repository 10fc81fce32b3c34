"""Encoding the fused grasps as the policy's graspability state (Sec. V-A, Eqs. (4) and (5))."""

from gamma.encoding.graspability_state import (
    GraspStateConfig,
    GraspStateEncoder,
    grasp_features,
    reachability_grasps,
)

__all__ = ["GraspStateConfig", "GraspStateEncoder", "grasp_features", "reachability_grasps"]
