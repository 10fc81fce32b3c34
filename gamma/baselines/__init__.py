"""Non-learned pick policies: the sense-plan-act baseline on the graspability pipeline's
grasps (observations only), and the privileged scripted planner (the benchmark's ceiling).

``planner`` holds what both share (grasp plans, route checks, the executor), ``occupancy``
the sense-plan-act baseline's map of what its cameras have seen.
"""

from gamma.baselines.scripted import ScriptedConfig, ScriptedPolicy
from gamma.baselines.sense_plan_act import SensePlanActPolicy, SPAConfig, reach_grasp

__all__ = ["SPAConfig", "ScriptedConfig", "ScriptedPolicy", "SensePlanActPolicy", "reach_grasp"]
