"""Non-learned baselines that use the graspability pipeline (sense-plan-act)."""

from gamma.baselines.sense_plan_act import SensePlanActPolicy, SPAConfig, reach_grasp

__all__ = ["SPAConfig", "SensePlanActPolicy", "reach_grasp"]
