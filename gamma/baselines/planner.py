"""Grasp plans for the non-learned pick policies: where to drive, which joints to reach, and
the controller that executes a plan.

A plan (``GraspPlan``) is a grasp pose, a base goal from which the arm reaches the grasp and its
pre-grasp by IK, and the route the base drives there. ``GraspPlanner`` accepts a plan only if,
under its collision test (a gamma.sim.motion.FreeTest, so that the privileged scripted policy
tests against the simulator's scene and the sense-plan-act baseline against what its cameras
have seen):

1. the arm is clear along every straight joint-space move it will execute: from its
   configuration at the base goal to the pre-grasp, and from the pre-grasp to the grasp
   (sampled at the arm's largest joint increment per control step, the resolution at which
   the kinematic simulator tests each step's configuration);
2. the base route is clear as it will be driven: the drive controller
   (gamma.sim.motion.drive_action) is rolled out step by step through the kinematic base model
   (gamma.sim.robot_controller.integrate_base) from the start pose to the goal, with the arm
   moving as it does during the drive, and every pose it produces is tested (a holonomic drive that
   turns while moving is tested as it turns);
3. its estimated duration (drive steps plus arm steps) fits in the steps left.

Routes tried for each base goal (``GraspPlanner.routes``): through a staging pose behind the
goal or straight, with the arm unfolding to the pre-grasp at the goal, at the staging pose or
while driving; when all of them collide, the same from the end of a clear drive to a via point
(a grid of points where the robot can turn in place, shortest detours first), and for a
holonomic base from the start turned in place to the goal heading. A plan that fails (2) is
never taken while a plan passes all three; when none passes, the first clear but slow one, or
else the first blocked one, may still be executed (``PlanResult.status`` says which).

``PlanExecutor`` drives the route with the same controller, then moves the arm along straight
joint-space lines to the pre-grasp and the grasp, refining the IK from the base pose as measured
every step (the base drifts in physics mode), and calls the grasp. It reports when the base or
the arm stops moving although commanded (the kinematic simulator refuses colliding moves), so
that its owner can plan again.

Frames and units: world frame, metres and radians; base poses (x, y, yaw); grasp poses (4, 4)
``T_world_grasp`` in GraspNet axes.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gamma.grasps.symmetry import HALF_TURN_MATRIX
from gamma.sim.motion import (
    ArmKinematics,
    FreeTest,
    MotionConfig,
    base_poses,
    base_yaws,
    drive_action,
    line_free,
    pregrasp_pose,
    wrap_angle,
)
from gamma.sim.robot_controller import integrate_base
from gamma.sim.robots.base import RobotSpec

#: Half turn about the gripper's approach (x) axis, as a right-multiplied rotation matrix: a
#: parallel-jaw grasp and this twin are the same grasp.
HALF_TURN = HALF_TURN_MATRIX


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the grasp planner and its executor.

    Attributes:
        motion: finger box, IK tolerances, pre-grasp stand-off and base pose search
            (gamma.sim.motion.MotionConfig).
        max_candidates: grasps tried when planning.
        twins: also try each grasp turned half about its approach (the arm may reach only
            one of the two, wrist limits).
        staging: the base first drives to a pose this far behind its goal (or half of it, or
            none, whichever route is clear) and turns there, so that the final approach is
            straight (a turn next to a receptacle swings the arm into it), m.
        base_tol: base position tolerance at the goal, m (twice this at the staging pose).
        yaw_tol: base heading tolerance at the goal, rad (twice this at the staging pose).
        joint_tol: joint-target error at which an arm waypoint counts as reached, rad.
        settle_tol: largest joint lag behind the target before moving on (physics mode), rad.
        track_iters: IK iterations per step refining the arm goal from the measured base pose.
        line_step: joint-space spacing of the samples of an arm move's collision test, rad;
            None takes the robot's max_joint_step (every configuration the arm passes).
        step_margin: a plan must leave this many steps unused of those left.
        stuck_steps: the base or arm counts as blocked when it has not moved over this many
            steps while commanded to.
        max_replans: plans made again from where the robot is after a blocked move.
        yaw_offsets: base headings tried for a grasp approached from the side, as offsets
            from its approach's horizontal direction, rad (gamma.sim.motion.base_yaws gives
            that direction alone; the arm reaches most side grasps from a base turned a little,
            and a turned base goal may be free where the aligned one is not).
        via_spacing: detours pass a via point on a grid of this spacing over the box around
            the start and the target grown by 1.5 m, where the robot can turn in place, m.
        max_vias: via points tried per base goal (shortest detours first).
        detour_bases: base goals per planning whose direct routes are blocked that are
            tried with detours.
    """

    motion: MotionConfig = field(default_factory=MotionConfig)
    max_candidates: int = 24
    twins: bool = True
    staging: float = 0.5
    base_tol: float = 0.04
    yaw_tol: float = 0.05
    joint_tol: float = 2e-3
    settle_tol: float = 0.01
    track_iters: int = 5
    line_step: float | None = None
    step_margin: int = 10
    stuck_steps: int = 10
    max_replans: int = 2
    yaw_offsets: tuple[float, ...] = (0.0, 0.3, -0.3, 0.6, -0.6)
    via_spacing: float = 0.25
    max_vias: int = 24
    detour_bases: int = 12

    def __post_init__(self):
        for name in ("max_candidates", "track_iters", "stuck_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: must be >= 1, got {getattr(self, name)}")
        for name in ("base_tol", "yaw_tol", "joint_tol", "settle_tol"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be positive, got {getattr(self, name)}")
        if self.staging < 0:
            raise ValueError(f"staging: must be >= 0, got {self.staging}")
        if self.line_step is not None and not self.line_step > 0:
            raise ValueError(f"line_step: must be positive or None, got {self.line_step}")
        if not self.via_spacing > 0:
            raise ValueError(f"via_spacing: must be positive, got {self.via_spacing}")
        if self.max_vias < 0 or self.detour_bases < 0:
            raise ValueError("max_vias, detour_bases: must be >= 0, got "
                             f"{self.max_vias}, {self.detour_bases}")
        if self.step_margin < 0 or self.max_replans < 0:
            raise ValueError("step_margin, max_replans: must be >= 0, got "
                             f"{self.step_margin}, {self.max_replans}")


@dataclass(frozen=True)
class Leg:
    """One part of a route: the base drives to ``pose`` while the arm moves (straight joint
    line) to ``q``; the leg ends when both are there.

    Attributes:
        pose: (3,) base pose (x, y, yaw) to reach.
        q: (n_arm,) arm joints to reach, rad.
        tol_scale: the base tolerances (``base_tol``, ``yaw_tol``) times this.
        turn: False: the leg ends once the position is reached, whatever the heading (a
            via point on a detour).
    """

    pose: np.ndarray
    q: np.ndarray
    tol_scale: float = 1.0
    turn: bool = True

    def tolerances(self, config: PlannerConfig) -> tuple[float, float]:
        """(position m, heading rad) tolerances of this leg."""
        yaw = config.yaw_tol * self.tol_scale if self.turn else math.inf
        return config.base_tol * self.tol_scale, yaw


@dataclass
class GraspPlan:
    """A grasp, the base goal it is reached from and the route there.

    Attributes:
        T_grasp: (4, 4) grasp pose ``T_world_grasp`` (GraspNet axes).
        T_pre: (4, 4) pre-grasp pose, ``MotionConfig.pregrasp`` back along the approach.
        base: (3,) base goal (x, y, yaw).
        q: (n_arm,) arm joints at the grasp from ``base``, rad.
        q_pre: (n_arm,) arm joints at the pre-grasp from ``base``, rad.
        route: the legs driven before the arm moves to the pre-grasp; empty when the base
            stays where it is.
        steps: estimated control steps to the grasp call (route plus arm moves).
        path_free: whether the route passed the collision test.
    """

    T_grasp: np.ndarray
    T_pre: np.ndarray
    base: np.ndarray
    q: np.ndarray
    q_pre: np.ndarray
    route: tuple[Leg, ...]
    steps: int
    path_free: bool = True


@dataclass
class PlanResult:
    """What ``GraspPlanner.plan`` found.

    Attributes:
        plan: the plan to execute, or None when no grasp was reachable.
        status: ``"clear"`` (the plan passed every test), ``"too-slow"`` (clear, but
            estimated to run past the steps left: nothing faster was clear),
            ``"path-blocked"`` (its route collides: nothing clear was found) or ``"none"``.
        tried: grasp poses tried (twins included).
        reachable: base poses from which a grasp solved by IK with the arm clear at the
            pre-grasp, at the grasp and on the move between them.
        path_blocked: routes rejected because a driven pose collides.
        too_slow: clear plans rejected because they would not finish in time.
    """

    plan: GraspPlan | None
    status: str = "none"
    tried: int = 0
    reachable: int = 0
    path_blocked: int = 0
    too_slow: int = 0


def with_twins(Ts: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Each (4, 4) grasp pose followed by its half turn about the approach axis."""
    out = []
    for T in Ts:
        twin = np.array(T, dtype=np.float64, copy=True)
        twin[:3, :3] = twin[:3, :3] @ HALF_TURN
        out += [np.asarray(T, dtype=np.float64), twin]
    return out


class GraspPlanner:
    """Plans grasps for one robot under one collision test.

    Args:
        kin: the arm's kinematics (on the simulator's model or on the robot-only model).
        free: the collision test ``free(base, q) -> bool``.
        robot: the RobotSpec (drive, speed limits, reach).
        config: PlannerConfig.
        dt: control step of the task, s.
    """

    def __init__(self, kin: ArmKinematics, free: FreeTest, robot: RobotSpec,
                 config: PlannerConfig | None = None, dt: float = 0.1):
        if not dt > 0:
            raise ValueError(f"dt: must be positive, got {dt}")
        self.kin, self.free, self.robot = kin, free, robot
        self.config = config or PlannerConfig()
        self.dt = dt
        self._step = float(robot.max_joint_step)
        self._line_step = self.config.line_step or self._step
        self._lo = np.asarray(robot.arm_lower, dtype=np.float64)
        self._hi = np.asarray(robot.arm_upper, dtype=np.float64)

    # -- arm --------------------------------------------------------------------------------

    def joint_steps(self, q0, q1) -> int:
        """Control steps of the straight joint move q0 -> q1 at the arm's joint speed limit."""
        return math.ceil(float(np.abs(np.asarray(q1) - np.asarray(q0)).max())
                         / self._step - 1e-9)

    def line_free(self, base, q0, q1) -> bool:
        """Is the straight joint move q0 -> q1 clear from ``base``, sampled every
        ``line_step`` rad of its largest joint change?"""
        n = max(1, math.ceil(float(np.abs(np.asarray(q1) - np.asarray(q0)).max())
                             / self._line_step))
        return line_free(self.free, base, q0, q1, n)

    def arm_step(self, q, q_goal) -> np.ndarray:
        """The arm target after one step of the straight joint move towards ``q_goal``."""
        err = np.asarray(q_goal, dtype=np.float64) - q
        scale = max(1.0, float(np.abs(err).max()) / self._step)
        return np.clip(q + err / scale, self._lo, self._hi)

    # -- base -------------------------------------------------------------------------------

    def stages(self, base) -> list[np.ndarray]:
        """Staging poses (x, y, yaw) ``staging`` and ``staging / 2`` m behind ``base``, same
        heading (none when ``staging`` is 0)."""
        base = np.asarray(base, dtype=np.float64)
        h = np.array([math.cos(base[2]), math.sin(base[2])])
        run = self.config.staging
        return [np.array([*(base[:2] - r * h), base[2]]) for r in ((run, run / 2)
                                                                   if run > 0 else ())]

    def routes(self, base, q_drive, q_pre) -> list[tuple[tuple[Leg, ...], bool]]:
        """Routes to ``base`` to try, each with whether the arm still has to move from
        ``q_drive`` to the pre-grasp at the goal. The arm unfolds to the pre-grasp joints:
        at the goal after driving via a staging pose (``stages``) or straight; at the staging
        pose before the last straight stretch (away from the receptacle); while driving that
        stretch; while driving to the staging pose; while driving straight to the goal (the
        last three save time: the arm's joint speed limit, not the drive, takes most of an
        episode)."""
        base = np.asarray(base, dtype=np.float64)
        stages = self.stages(base)
        out = [((Leg(st, q_drive, 2.0), Leg(base, q_drive)), True) for st in stages]
        out.append(((Leg(base, q_drive),), True))
        out += [((Leg(st, q_drive, 2.0), Leg(st, q_pre, 2.0), Leg(base, q_pre)), False)
                for st in stages]
        out += [((Leg(st, q_drive, 2.0), Leg(base, q_pre)), False) for st in stages]
        out += [((Leg(st, q_pre, 2.0), Leg(base, q_pre)), False) for st in stages]
        out.append(((Leg(base, q_pre),), False))
        return out

    def via_points(self, start, target, q_drive) -> np.ndarray:
        """(V, 2) detour points: a grid of ``via_spacing`` over the box around ``start`` and
        the ``target`` (x, y) grown by 1.5 m, where the robot with its arm at ``q_drive`` is
        clear at eight headings (it can turn in place there)."""
        lo = np.minimum(start[:2], target[:2]) - 1.5
        hi = np.maximum(start[:2], target[:2]) + 1.5
        sp = self.config.via_spacing
        xs, ys = np.arange(lo[0], hi[0] + 1e-9, sp), np.arange(lo[1], hi[1] + 1e-9, sp)
        pts = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
        yaws = np.arange(8) * math.pi / 4
        ok = [all(self.free(np.array([x, y, yaw]), q_drive) for yaw in yaws) for x, y in pts]
        return pts[np.asarray(ok, dtype=bool)]

    def drive_rollout(self, start, q_start, route: Sequence[Leg], max_steps: int):
        """Roll the route out through the kinematic base model and the arm's straight joint
        moves, as PlanExecutor drives it.

        Args:
            start: (3,) base pose the drive starts from.
            q_start: (n_arm,) arm joints at the start.
            route: the legs.
            max_steps: the rollout gives up after this many steps.

        Returns:
            (poses (K, 3), arm joints (K, n_arm), reached): the base pose and arm joints after
            each of the K steps, and whether the route's end was reached.
        """
        cfg = self.config
        pose = np.asarray(start, dtype=np.float64)
        q = np.asarray(q_start, dtype=np.float64)
        poses, qs = [], []
        for leg in route:
            while True:
                a = drive_action(pose, leg.pose, self.robot, self.dt, *leg.tolerances(cfg))
                arm_there = float(np.abs(leg.q - q).max()) < cfg.joint_tol
                if a is None and arm_there:
                    break
                if len(poses) >= max_steps:
                    return self._stack(poses, qs, False)
                if a is not None:
                    pose = integrate_base(pose, a, self.robot, self.dt)
                q = self.arm_step(q, leg.q)
                poses.append(pose)
                qs.append(q)
        return self._stack(poses, qs, True)

    def _stack(self, poses, qs, reached):
        n = self.robot.n_arm
        return (np.array(poses, dtype=np.float64).reshape(-1, 3),
                np.array(qs, dtype=np.float64).reshape(-1, n), reached)

    def route_check(self, start, q_start, route: Sequence[Leg], max_steps: int):
        """Drive steps and whether every pose of the rollout is clear: (steps, clear,
        reached)."""
        poses, qs, reached = self.drive_rollout(start, q_start, route, max_steps)
        for p, q in zip(poses, qs):
            if not self.free(p, q):
                return len(poses), False, reached
        return len(poses), True, reached

    # -- search -----------------------------------------------------------------------------

    def plan(self, grasps: Sequence[np.ndarray], start, q_start, q_drive, steps_left: int, *,
             here: bool = True, search: bool = True, seed=None) -> PlanResult:
        """The first grasp of ``grasps`` (priority order) with a plan that passes every test.

        Args:
            grasps: (4, 4) grasp poses ``T_world_grasp`` in priority order (twins added when
                ``config.twins``).
            start: (3,) base pose now.
            q_start: (n_arm,) arm joint targets now.
            q_drive: (n_arm,) arm joints held while driving.
            steps_left: control steps left in the episode.
            here: try each grasp from the current base pose first (no drive; the arm moves
                from ``q_start``).
            search: try the base poses of gamma.sim.motion.base_poses.
            seed: (n_arm,) IK start of the search (default ``q_drive``; from the current base
                pose the IK starts at ``q_start``).

        Returns:
            PlanResult; its plan is clear and in time when one was found, else the first
            plan that is clear but too slow, else the first one with a blocked route
            (``path_free=False``), else None.
        """
        cfg, kin = self.config, self.kin
        start = np.asarray(start, dtype=np.float64)
        q_start = np.asarray(q_start, dtype=np.float64)
        q_drive = np.asarray(q_drive, dtype=np.float64)
        seed = q_drive if seed is None else np.asarray(seed, dtype=np.float64)
        Ts = with_twins(grasps) if cfg.twins else [np.asarray(T, np.float64) for T in grasps]
        budget = steps_left - cfg.step_margin
        result = PlanResult(None)
        slow = blocked = vias = None
        detours = 0
        for T in Ts:
            result.tried += 1
            T_pre = pregrasp_pose(T, cfg.motion.pregrasp)
            if here:
                solved = kin.solve_grasp(start, T, T_pre, q_start)
                if solved is not None and self.grasp_free(start, *solved):
                    q, q_pre = solved
                    if self.line_free(start, q_start, q_pre):
                        result.reachable += 1
                        steps = self.joint_steps(q_start, q_pre) + self.joint_steps(q_pre, q)
                        plan = GraspPlan(T, T_pre, start.copy(), q, q_pre, (), steps)
                        if steps <= budget:
                            result.plan, result.status = plan, "clear"
                            return result
                        result.too_slow += 1
                        slow = slow or plan
            if not search:
                continue
            for base in self.base_goals(T, start):
                solved = kin.solve_grasp(base, T, T_pre, seed)
                if solved is None or not self.grasp_free(base, *solved):
                    continue
                q, q_pre = solved
                result.reachable += 1
                arm_goal = self.joint_steps(q_pre, q)
                unfold = self.joint_steps(q_drive, q_pre)
                unfold_free = None  # the arm's move q_drive -> q_pre at the goal, tested once
                # (legs so far, pose, arm, steps) to go on from: the start; for a holonomic
                # base also the start turned in place to the goal heading (a long body that
                # turns while it moves sweeps a wide band)
                firsts = [((), start, q_start, 0)]
                detoured = False
                if self.robot.drive == "holonomic" and abs(wrap_angle(base[2] - start[2])) > 0.3:
                    turn = Leg(np.array([start[0], start[1], base[2]]), q_drive)
                    poses, qs, reached = self.drive_rollout(start, q_start, (turn,), budget)
                    if reached and all(self.free(b, qq) for b, qq in zip(poses, qs)):
                        firsts.append(((turn,), poses[-1] if len(poses) else start,
                                       qs[-1] if len(qs) else q_start, len(poses)))
                while firsts:
                    legs0, pose0, q0, n0 = firsts.pop(0)
                    for route, unfold_at_goal in self.routes(base, q_drive, q_pre):
                        arm = arm_goal
                        if unfold_at_goal:
                            if unfold_free is None:
                                unfold_free = self.line_free(base, q_drive, q_pre)
                            if not unfold_free:
                                continue
                            arm += unfold
                        n, clear, reached = self.route_check(pose0, q0, route,
                                                             max(budget - arm - n0, 1))
                        plan = GraspPlan(T, T_pre, base, q, q_pre, legs0 + route,
                                         n0 + n + arm, clear)
                        if not clear:
                            result.path_blocked += 1
                            blocked = blocked or plan
                            continue
                        if reached and n0 + n + arm <= budget:
                            result.plan, result.status = plan, "clear"
                            return result
                        result.too_slow += 1
                        slow = slow or plan
                    if (not firsts and not detoured and detours < cfg.detour_bases
                            and cfg.max_vias > 0):
                        # every direct route collides: go on from the ends of clear drives to
                        # via points, the shortest detours first
                        detours += 1
                        detoured = True
                        if vias is None:
                            vias = _Vias(self, start, q_start, q_drive, T[:3, 3], budget)
                        goal = self.stages(base)[0] if cfg.staging > 0 else base
                        firsts = vias.towards(goal[:2], cfg.max_vias)
        if slow is not None:
            result.plan, result.status = slow, "too-slow"
        elif blocked is not None:
            result.plan, result.status = blocked, "path-blocked"
        return result

    def base_goals(self, T: np.ndarray, start) -> list[np.ndarray]:
        """Base poses (x, y, yaw) to try grasp T from: the headings of
        gamma.sim.motion.base_yaws (each side-grasp heading turned by every ``yaw_offsets``),
        at each of the reach scales."""
        cfg = self.config
        yaws = base_yaws(T, start, cfg.motion.n_yaws)
        if len(yaws) == 1:  # a side grasp: one aligned heading
            yaws = [yaws[0] + off for off in cfg.yaw_offsets]
        return [b for yaw in yaws
                for b in base_poses(T[:3, 3], yaw, self.robot.reach, cfg.motion.reach_scales)]

    def grasp_free(self, base, q, q_pre) -> bool:
        """Is the arm clear from ``base`` at the pre-grasp joints ``q_pre``, at the grasp
        joints ``q`` and on the straight move between them?"""
        return self.free(base, q_pre) and self.free(base, q) and self.line_free(base, q_pre, q)


class _Vias:
    """Detour via points of one planning call: the drives from the start to each, rolled out
    and tested once, kept when clear."""

    def __init__(self, planner: GraspPlanner, start, q_start, q_drive, target, budget: int):
        self.planner, self.start, self.q_start = planner, start, q_start
        self.q_drive, self.budget = q_drive, budget
        self.points = planner.via_points(start, target, q_drive)
        self._ends: dict[int, tuple | None] = {}

    def _end(self, k: int):
        """(legs, pose, arm joints, steps) at the end of the clear drive to via point k, or
        None when that drive collides or does not arrive."""
        if k not in self._ends:
            p = self.planner
            x, y = self.points[k]
            # the base keeps its heading (a holonomic base does not turn on the way); the leg
            # ends on arrival, whatever the heading (a differential base turned to get there)
            leg = Leg(np.array([x, y, self.start[2]]), self.q_drive, 2.0, turn=False)
            poses, qs, reached = p.drive_rollout(self.start, self.q_start, (leg,), self.budget)
            clear = reached and all(p.free(b, q) for b, q in zip(poses, qs))
            self._ends[k] = ((leg,), poses[-1] if len(poses) else self.start,
                             qs[-1] if len(qs) else self.q_start, len(poses)) if clear else None
        return self._ends[k]

    def towards(self, goal, n: int) -> list[tuple]:
        """At most ``n`` clear via ends, shortest detour (start -> via -> ``goal`` (2,))
        first."""
        if not len(self.points):
            return []
        length = (np.linalg.norm(self.points - self.start[:2], axis=1)
                  + np.linalg.norm(self.points - goal, axis=1))
        out = []
        for k in np.argsort(length):
            end = self._end(int(k))
            if end is not None:
                out.append(end)
                if len(out) == n:
                    break
        return out


class PlanExecutor:
    """Executes a GraspPlan from the measured state, one action per step.

    Args:
        planner: the GraspPlanner that made the plan (its kinematics, drive and arm moves).
        plan: the plan.

    Attributes:
        phase: "drive", "pregrasp", "grasp" or "called".
        blocked: None, or why the robot stopped moving although commanded: "base-blocked"
            (the base moved less than 1 cm and 0.02 rad over ``stuck_steps`` steps of a
            drive) or "arm-blocked" (the arm targets did not move over ``stuck_steps`` steps
            of an arm move); the owner may plan again.
        timed_out: the grasp was called at the step limit instead of at the grasp.
    """

    def __init__(self, planner: GraspPlanner, plan: GraspPlan):
        self.planner, self.plan = planner, plan
        self.phase = "drive" if plan.route else "pregrasp"
        self._leg = 0
        self.q_pre = np.array(plan.q_pre, dtype=np.float64)
        self.q = np.array(plan.q, dtype=np.float64)
        n = planner.config.stuck_steps
        self._bases: deque = deque(maxlen=n + 1)
        self._targets: deque = deque(maxlen=n + 1)
        self.blocked: str | None = None
        self.timed_out = False

    def _arm_towards(self, q_goal, arm_target, arm_joints):
        """(n_arm,) arm action of the straight joint move towards q_goal, and whether the
        target is reached and the joints have settled there."""
        robot, cfg = self.planner.robot, self.planner.config
        err = q_goal - arm_target
        # one common scale for all joints: a straight line in joint space (per-joint clipping
        # bends the path, off the line that was collision-checked)
        scaled = err / robot.max_joint_step
        a = scaled / max(1.0, float(np.abs(scaled).max()))
        lag = float(np.abs(q_goal - arm_joints).max())  # physics mode: servos lag behind
        return a, bool(np.abs(err).max() < cfg.joint_tol and lag < cfg.settle_tol)

    def act(self, base, arm_target, arm_joints, steps_left: int) -> np.ndarray:
        """The next action (3 + n_arm + 1,).

        Args:
            base: (3,) measured base pose (x, y, yaw).
            arm_target: (n_arm,) current arm joint targets, rad.
            arm_joints: (n_arm,) measured arm joints, rad.
            steps_left: control steps left in the episode.
        """
        planner, cfg = self.planner, self.planner.config
        n = planner.robot.n_arm
        base = np.asarray(base, dtype=np.float64)
        arm_target = np.asarray(arm_target, dtype=np.float64)
        a = np.zeros(3 + n + 1)
        a[-1] = -1.0
        if self.phase == "called":
            a[-1] = 1.0
            return a
        if self.phase == "drive":
            route = self.plan.route
            while self._leg < len(route):
                leg = route[self._leg]
                cmd = drive_action(base, leg.pose, planner.robot, planner.dt,
                                   *leg.tolerances(cfg))
                arm, arm_done = self._arm_towards(leg.q, arm_target, arm_joints)
                if cmd is not None or not arm_done:
                    if cmd is not None:
                        a[:3] = cmd
                        self._check_base(base)
                    else:
                        self._check_arm(arm_target, leg.q)
                    a[3:3 + n] = arm
                    return a
                self._leg += 1
                self._bases.clear()
                self._targets.clear()
            # at the base goal: solve the arm goals again from where the base stopped, each
            # from the planned joints (the nearest solution: the moves stay near the tested
            # ones), and test the moves from here once more
            self.q_pre, _, _ = planner.kin.solve(base, self.plan.T_pre, self.q_pre)
            self.q, _, _ = planner.kin.solve(base, self.plan.T_grasp, self.q)
            self.phase = "pregrasp"
            if not (planner.grasp_free(base, self.q, self.q_pre)
                    and planner.line_free(base, arm_target, self.q_pre)):
                self.blocked = "arm-blocked"
        kin = planner.kin
        if self.phase == "pregrasp":
            self.q_pre, _, _ = kin.solve(base, self.plan.T_pre, self.q_pre, cfg.track_iters)
            arm, done = self._arm_towards(self.q_pre, arm_target, arm_joints)
            if not done:
                a[3:3 + n] = arm
                self._check_arm(arm_target, self.q_pre)
                return a
            self.phase = "grasp"
            self._targets.clear()
        self.q, _, _ = kin.solve(base, self.plan.T_grasp, self.q, cfg.track_iters)
        arm, done = self._arm_towards(self.q, arm_target, arm_joints)
        a[3:3 + n] = arm
        self._check_arm(arm_target, self.q)
        if done or steps_left <= 2:
            self.timed_out = not done
            self.phase = "called"
            a[:] = 0.0
            a[-1] = 1.0
        return a

    def _check_base(self, base) -> None:
        b = self._bases
        b.append(base)
        if len(b) == b.maxlen and (np.linalg.norm(b[-1][:2] - b[0][:2]) < 0.01
                                   and abs(wrap_angle(b[-1][2] - b[0][2])) < 0.02):
            self.blocked = "base-blocked"

    def _check_arm(self, arm_target, q_goal) -> None:
        t = self._targets
        if np.abs(q_goal - arm_target).max() < self.planner.config.joint_tol:
            t.clear()  # at the goal, waiting for the joints to settle: not a blocked move
            return
        t.append(arm_target)
        if len(t) == t.maxlen and np.abs(t[-1] - t[0]).max() < 1e-6:
            self.blocked = "arm-blocked"


__all__ = ["HALF_TURN", "GraspPlan", "GraspPlanner", "Leg", "PlanExecutor", "PlanResult",
           "PlannerConfig", "with_twins"]
