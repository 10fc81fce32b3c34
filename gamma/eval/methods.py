"""The methods of the evaluation table (rows): ``METHODS``, name -> Method.

A method's factory is ``make(robot, pipeline, config, sim=None) -> policy``: the RobotSpec, the
episode's graspability pipeline and the EvalConfig. Only a factory marked ``privileged`` (an
attribute set by ``privileged`` below) is given the simulator; every other policy sees only
its observations, its pipeline and its own robot.

- ``scripted`` (**privileged**): the scripted planner with the simulator's whole state (the
  target's feasible annotated grasps, the full scene for collision tests): the benchmark's
  ceiling and a check of the environment and the metrics, not a baseline.
- ``spa-fused``: sense-plan-act on the valid fused grasps (GAMMA's fusion, no learning;
  the unconfirmed ones too rather than give up).
- ``spa-frame``: the same on the latest detector call's grasps (the paper's "without fusion").
- ``spa-reach``: the same with no grasps, approaching p_goal along the camera's view
  (reachability only).
- ``servo``: an observation-only servo controller on the learning state (the nearest valid
  fused grasp, p_goal): base towards p_goal, look, align, approach, call
  (gamma.rl.teacher; the demonstrator of the learned policy's warm start).
- ``gamma``, ``gamma-nofusion``, ``reachmm``, ``hb``: the learned policies (gamma.rl), from
  ``EvalConfig.checkpoint`` or the checkpoint shipped for the method and robot, acting
  deterministically on their observations and the pipeline's map.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

# the factories import their policies when called: listing the methods (gamma eval --help)
# needs neither the planners (trimesh) nor torch


@dataclass(frozen=True)
class Method:
    """A row of the evaluation table."""

    make: Callable
    """``make(robot, pipeline, config, sim=None) -> policy`` with
    ``policy.act(obs, graspability)``."""
    use_fusion: bool = True
    """Whether the method's pipeline fuses grasps (False: latest predictions only)."""
    description: str = ""
    """One line for ``gamma eval --help``."""
    pipeline: Callable | None = None
    """``pipeline(config) -> dict``: pipeline settings the method runs with whatever the
    evaluation's (a learned method: the fusion, RoI and detector period its checkpoint was
    trained with, which shaped its state; gamma.rl.agent.checkpoint_pipeline); None: the
    evaluation's ``pipeline``."""


def privileged(make):
    """Mark a method factory as privileged: gamma.eval.runner.start_episode passes it the
    simulator (``sim=``); unmarked factories get ``sim=None``."""
    make.privileged = True
    return make


@privileged
def _scripted(robot, pipeline, config, sim=None):
    if sim is None:
        raise ValueError("sim: the privileged scripted method needs the simulator")
    from gamma.baselines import ScriptedPolicy

    return ScriptedPolicy(sim)


def _spa(grasps: str):
    def make(robot, pipeline, config, sim=None):
        from gamma.baselines import SensePlanActPolicy, SPAConfig

        return SensePlanActPolicy(robot, pipeline, replace(SPAConfig(), grasps=grasps))

    return make


def _servo(robot, pipeline, config, sim=None):
    from gamma.rl.teacher import ServoPolicy

    return ServoPolicy(robot, pipeline, seed=config.seed)


def _learned(name: str):
    def make(robot, pipeline, config, sim=None):
        from gamma.rl.agent import LearnedPolicy, default_checkpoint

        ckpt = config.checkpoint or default_checkpoint(name, robot.name)
        return LearnedPolicy(ckpt, pipeline, seed=config.seed,
                             deterministic=not config.stochastic)

    return make


def _checkpoint_pipeline(name: str):
    def pipeline(config):
        from gamma.rl.agent import checkpoint_pipeline, default_checkpoint

        return checkpoint_pipeline(config.checkpoint or default_checkpoint(name, config.robot))

    return pipeline


def _learned_methods() -> dict:
    from gamma.rl.methods import METHODS as PRESETS

    return {name: Method(_learned(name), preset.grasp_state.use_fusion,
                         f"learned (PPO): {preset.description}", _checkpoint_pipeline(name))
            for name, preset in PRESETS.items()}


#: The table's rows by name.
METHODS: dict[str, Method] = {
    "scripted": Method(_scripted, True,
                       "privileged scripted planner (annotated grasps, full scene): ceiling"),
    "spa-fused": Method(_spa("fused"), True, "sense-plan-act on the valid fused grasps"),
    "spa-frame": Method(_spa("frame"), False, "sense-plan-act on the latest frame's grasps"),
    "spa-reach": Method(_spa("none"), True, "sense-plan-act with no grasps (reachability)"),
    "servo": Method(_servo, True, "servo controller on the nearest valid fused grasp"),
    **_learned_methods(),
}


def register_method(name: str, method: Method) -> None:
    """Add a method to the table (names are unique)."""
    if name in METHODS:
        raise ValueError(f"name: method {name!r} is already registered")
    METHODS[name] = method


__all__ = ["METHODS", "Method", "privileged", "register_method"]
