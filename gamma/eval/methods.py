"""The methods of the evaluation table (rows), registered in gamma.eval.runner.METHODS.

- ``scripted``: the privileged scripted policy (reads the target's annotated grasps): an upper
  reference that checks the environment and the metrics, not a baseline.
- ``spa-fused``: sense-plan-act on the valid fused grasps (GAMMA's fusion, no learning).
- ``spa-frame``: the same on the latest detector call's grasps (the paper's "without fusion").
- ``spa-reach``: the same with no grasps, approaching p_goal along the camera's view
  (reachability only).
"""

from __future__ import annotations

from dataclasses import replace

from gamma.baselines import SensePlanActPolicy, SPAConfig
from gamma.eval.runner import METHODS, Method, register_method
from gamma.sim.scripted import ScriptedPolicy


class _Scripted:
    def __init__(self, sim):
        self.policy = ScriptedPolicy(sim)

    def act(self, obs, graspability):
        return self.policy.act()


def _spa(grasps: str):
    def make(sim, pipeline, config):
        return SensePlanActPolicy(sim, pipeline, replace(SPAConfig(), grasps=grasps))

    return make


_BUILTIN = {
    "scripted": Method(lambda sim, pipeline, config: _Scripted(sim), True,
                       "privileged scripted policy (annotated grasps): upper reference"),
    "spa-fused": Method(_spa("fused"), True, "sense-plan-act on the valid fused grasps"),
    "spa-frame": Method(_spa("frame"), False, "sense-plan-act on the latest frame's grasps"),
    "spa-reach": Method(_spa("none"), True, "sense-plan-act with no grasps (reachability)"),
}
for _name, _method in _BUILTIN.items():
    if _name not in METHODS:
        register_method(_name, _method)
