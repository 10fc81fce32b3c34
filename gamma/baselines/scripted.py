"""The privileged scripted pick policy: the grasp planner with the simulator's whole state.

**Privileged.** It reads what no deployable policy could: the target's feasible annotated grasps
(``PickSim.feasible_grasps``, the very grasps GraspSR is measured against), the base pose and
arm targets from the simulator, and it tests collisions on the simulator's full scene
(gamma.sim.motion.scene_free), hidden obstacles included. It acts only through the normal action
vector. Its success rates are the ceiling of the benchmark (every episode of the v1 sets is
solvable by the same motion primitives) and a check of the environment and the metrics; it is
not a baseline.

Plan (at reset; gamma.baselines.planner.GraspPlanner): the feasible grasps in the order of
gamma.sim.tasks.solvable.candidate_order (at most ``max_candidates``, each with its half-turn
twin), for each the base poses of gamma.sim.motion.base_poses; the first grasp and base pose
whose arm moves (home -> pre-grasp -> grasp) are clear, whose route (staging pose, then the
base goal) is clear as the drive controller drives it, and which fits in the step limit.
Execution (gamma.baselines.planner.PlanExecutor): drive the route with the arm at home, move
the arm to the pre-grasp and the grasp with closed-loop IK, call the grasp. When the base or
the arm stops moving although commanded, it plans again from where it is.

``outcome`` says how the episode went as far as the policy knows, and ``failure_cause`` turns
it and the final ``info`` into one cause per failed episode (gamma.eval and
benchmarks/scripted.py count them).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gamma.baselines.planner import GraspPlanner, PlanExecutor, PlannerConfig, PlanResult
from gamma.sim.motion import ArmKinematics, grasp_matrix, scene_free
from gamma.sim.tasks.solvable import candidate_order

#: Values of ``ScriptedPolicy.outcome`` (see there).
OUTCOMES = ("no-plan", "path-blocked", "too-slow", "planned", "base-blocked", "arm-blocked",
            "time", "called")
#: Causes ``failure_cause`` gives a failed episode.
FAILURE_CAUSES = ("no-plan", "path-blocked", "too-slow", "base-blocked", "arm-blocked", "time",
                  "grasp-missed", "lift-failed")


@dataclass(frozen=True)
class ScriptedConfig:
    """Scripted policy settings.

    Attributes:
        planner: grasp planner and executor settings (motion primitives included).
    """

    planner: PlannerConfig = field(default_factory=PlannerConfig)


def _outcome_of(result: PlanResult) -> str:
    return {"none": "no-plan", "clear": "planned"}.get(result.status, result.status)


class ScriptedPolicy:
    """Privileged scripted pick policy for one PickSim episode.

    Args:
        sim: the simulator, just reset.
        config: ScriptedConfig.

    Attributes:
        plan_ok: a plan exists (clear or not); then ``T_grasp`` (4, 4) is its grasp pose.
        plan: the GraspPlan being executed, or None.
        result: the PlanResult of the latest planning.
        outcome: ``"no-plan"`` (no reachable feasible grasp), ``"path-blocked"`` (executing a
            plan whose route collides: nothing clear was found), ``"too-slow"`` (executing a
            clear plan estimated to run past the step limit), ``"planned"`` (executing a clear
            plan), ``"base-blocked"`` / ``"arm-blocked"`` (the base / arm stopped moving and
            planning again found nothing clear), ``"time"`` (grasp called at the step limit
            before the arm reached the grasp), ``"called"`` (grasp called at the planned
            grasp).
        replans: plans made again after a blocked move.
    """

    def __init__(self, sim, config: ScriptedConfig | None = None):
        self.sim, self.config = sim, config or ScriptedConfig()
        pc = self.config.planner
        self.kin = ArmKinematics(sim.model, sim.index, sim.robot, pc.motion, sim.data.qpos)
        self.planner = GraspPlanner(self.kin, self._free, sim.robot, pc, sim.config.control_dt)
        self.home = np.asarray(sim.robot.arm_home, dtype=np.float64)
        self.replans = 0
        self.plan = self.executor = None
        self.T_grasp = None
        grasps = sim.feasible_grasps()
        self.candidates = []
        if grasps is not None and len(grasps):
            order = candidate_order(grasps.scores, pc.max_candidates)
            self.candidates = [grasp_matrix(grasps.rotations[k], grasps.positions[k])
                               for k in order]
        # from the start pose (1-2.5 m away, arm at home) nothing is reachable without a drive
        self.result = self.planner.plan(self.candidates, sim.base_pose(), sim.arm_target(),
                                        self.home, sim.max_steps - sim.steps, here=False)
        self._adopt(self.result)
        self.plan_ok = self.plan is not None

    def _free(self, base, q) -> bool:
        """Privileged: the robot at (base, q) is clear of the simulator's whole scene."""
        return scene_free(self.sim, self.kin.scratch(base, q))

    def _adopt(self, result: PlanResult) -> None:
        self.outcome = _outcome_of(result)
        if result.plan is not None:
            self.plan = result.plan
            self.T_grasp = result.plan.T_grasp
            self.executor = PlanExecutor(self.planner, result.plan)

    def _replan(self, reason: str) -> None:
        """The base or arm stopped moving: plan again from where the robot is (from the
        current base pose first); keep going with the old plan if nothing clear is found."""
        sim = self.sim
        self.replans += 1
        result = self.planner.plan(self.candidates, sim.base_pose(), sim.arm_target(),
                                   self.home, sim.max_steps - sim.steps)
        if result.status == "clear":
            self.result = result
            self._adopt(result)
        else:
            self.executor.blocked = None
            self.outcome = reason

    def act(self, obs=None, graspability=None) -> np.ndarray:
        """The next (A,) action. ``obs`` and ``graspability`` are ignored: the policy reads
        the simulator."""
        sim = self.sim
        if self.executor is None:
            return np.concatenate([np.zeros(sim.action_dim - 1), [-1.0]])  # nothing to do
        ex = self.executor
        if ex.blocked is not None and self.replans < self.config.planner.max_replans:
            self._replan(ex.blocked)
            ex = self.executor
        a = ex.act(sim.base_pose(), sim.arm_target(), sim.arm_joints(),
                   sim.max_steps - sim.steps)
        if ex.phase == "called" and self.outcome not in ("time", "called"):
            self.outcome = "time" if ex.timed_out else "called"
        return a


def failure_cause(outcome: str, info: dict) -> str | None:
    """Why an episode failed, one of FAILURE_CAUSES; None when it succeeded.

    Args:
        outcome: the policy's ``outcome`` at the end of the episode.
        info: the ``info`` of the episode's last step (success flags; ``lift_success`` in
            physics mode).
    """
    grasp = bool(info.get("grasp_success"))
    lift = info.get("lift_success")
    if grasp and lift in (None, True):
        return None
    if grasp:
        return "lift-failed"
    if outcome == "called":
        return "grasp-missed"
    if outcome == "planned" or (outcome == "too-slow" and info.get("truncated_by_limit")):
        return "time"
    return outcome


def run_scripted_episode(sim, episode, config: ScriptedConfig | None = None,
                         frames: list | None = None) -> dict:
    """Run one episode with the scripted policy; returns the final info dict with
    ``plan_ok``, ``outcome`` and ``failure_cause`` added.

    ``frames``: if a list, the observation of every step is appended (for rendering).
    """
    obs, info = sim.reset(episode)
    policy = ScriptedPolicy(sim, config)
    if frames is not None:
        frames.append(obs)
    while True:
        obs, _, term, trunc, info = sim.step(policy.act())
        if frames is not None:
            frames.append(obs)
        if term or trunc:
            info["plan_ok"] = policy.plan_ok
            info["outcome"] = policy.outcome
            info["failure_cause"] = failure_cause(policy.outcome, info)
            return info


__all__ = ["FAILURE_CAUSES", "OUTCOMES", "ScriptedConfig", "ScriptedPolicy", "failure_cause",
           "run_scripted_episode"]
