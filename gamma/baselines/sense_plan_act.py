"""A non-learned sense-plan-act baseline that uses the graspability pipeline's grasps.

What it reads, and nothing else:

- its own robot (the RobotSpec): a robot-only MuJoCo model (gamma.sim.robot_model) for the arm's
  inverse kinematics, the gripper camera's mount, and the robot's own collision geometry;
- its observations: ``base_pose`` (odometry), ``goal_world`` (p_goal), ``arm_joints``, the head
  and gripper depth images with their intrinsics and camera poses, and ``step``;
- the graspability pipeline's output (its fused or latest grasps).

Its collision world is what its cameras have seen (gamma.baselines.occupancy.ObservedWorld):
every step both depth images are back-projected into a point map, the floor and the robot's own
points dropped, and the space the robot occupies is cleared; a configuration collides when a
seen point's ball reaches into one of the robot's geoms at it, except points within the
pipeline's RoI radius of p_goal (the target, which the grasp touches; the RoI of Eq. (1)).
**Space no camera has seen counts as free.** The arm's joint targets are its own commands
integrated (the simulator refuses a colliding arm move in kinematic mode: a commanded move
after which the measured joints stayed exactly where they were resets the targets to them).

1. Approach: drive to a base pose facing the target (at the robot's comfortable reach, on the
   robot's side first, its viewpoints and straight drive clear of what is seen so far) while
   the arm moves to the first viewpoint. The viewpoint (elevation and camera roll about its
   optical axis) is the one whose arm joints are the shortest move from home: the arm's joint
   speed limit, not the gaze, decides how soon the camera sees the target.
2. Observe: the viewpoint travels an arc around the target (closed-loop IK every step, camera
   roll kept), advancing only while the arm keeps up, so the gripper camera stays on the target
   while the pipeline detects and fuses grasps (the detector runs every ``detect_every`` steps).
   With no grasp at the end of the arc, it sweeps back while time allows, the arc moved to
   the next of the configured elevations (the target seen from another height).
3. Plan and act (gamma.baselines.planner): take the grasps the pipeline offers (those approached
   from the robot's side first, then by score; fingers clear of the support surface estimated
   from the depth, retreated along their approach by up to ``max_support_backoff`` where
   they would touch it) and execute the first one the arm reaches, or whose half-turn twin it
   reaches: first from where the base already stands, with the arm's straight joint-space
   moves collision-checked; else with the planner's base pose search, its route checked as it
   will be driven (the arm folds home on the way). Then pre-grasp, grasp and the grasp call.
   When the base or the arm stops moving although commanded, it plans again with what it has
   seen by then.

Which grasps it plans with (``SPAConfig.grasps``):
- ``"fused"``: the valid fused grasps (GAMMA's fusion module); when none of them gives a plan
  and no time is left to look again, the grasps of the fusion map that it has not confirmed,
  rather than give up;
- ``"frame"``: the latest detector call's predictions only (the pipeline without fusion);
- ``"none"``: no grasp at all: a grasp at p_goal approached along the gripper camera's view
  direction (reachability only, like the paper's ReachMM input).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Literal

import mujoco
import numpy as np

from gamma.baselines.occupancy import ObservedWorld, OccupancyConfig, RobotShape
from gamma.baselines.planner import GraspPlanner, Leg, PlanExecutor, PlannerConfig, PlanResult
from gamma.geometry.camera import depth_to_world_points, look_at
from gamma.grasps import GraspSet
from gamma.sim.depth import camera_pose_cv
from gamma.sim.motion import ArmKinematics, drive_action, grasp_matrix, wrap_angle
from gamma.sim.robot_model import build_robot_model, robot_qpos
from gamma.sim.robots.base import RobotSpec
from gamma.sim.tasks.grasps import support_backoff
from gamma.sim.tasks.pick import PickConfig
from gamma.sim.tasks.solvable import candidate_order


@dataclass(frozen=True)
class SPAConfig:
    """Settings of the sense-plan-act baseline."""

    grasps: Literal["fused", "frame", "none"] = "fused"
    """Grasps to plan with (see the module docstring)."""
    gaze_distance: float = 0.35
    """Camera-to-target distance while observing, metres."""
    gaze_elevation_deg: tuple[float, ...] = (45.0, 60.0, 30.0)
    """Elevations of the viewpoints above the target's horizontal plane tried, degrees; with
    ``n_rolls`` camera rolls about the optical axis each, the view whose arm joints are the
    shortest move from home wins (gazing does not care, the arm's speed limit does)."""
    n_rolls: int = 8
    """Camera rolls about the optical axis tried per elevation (evenly spaced)."""
    search_ik_iters: int = 60
    """IK iterations per view tried in that search (the chosen view is refined after)."""
    sweep_deg: float = 60.0
    """The viewpoints span this arc around the target (centred on the robot's side)."""
    sweep_steps: int = 60
    """Steps the viewpoint takes to travel the arc (it waits whenever the arm lags behind, so
    the camera stays on the target; the detector runs every ``detect_every`` of them)."""
    track_tol: float = 0.1
    """The viewpoint advances only while the arm is within this many radians (largest joint)
    of the current viewpoint's joints."""
    max_observe_steps: int = 90
    """The sweep ends after this many observing steps even if the arc is not finished."""
    support_clearance: float = 0.005
    """Least height of the fingers above the observed support surface when choosing a grasp,
    metres (fused grasps carry a few millimetres of noise; the feasible annotated grasps keep
    MotionConfig.support_margin above the true support)."""
    max_support_backoff: float = 0.015
    """A grasp whose open fingers would come closer to the observed support than
    ``support_clearance`` is retreated along its approach axis by up to this much, metres, to
    clear it (a detector places grasps where the contacts are and knows no support; the tips
    reach MotionConfig.finger_reach, 2 cm, past the grasp point, so 5 mm of finger still passes
    the contacts); 0 rejects such grasps instead."""
    replan_budget: int = 150
    """With fewer than ``min_grasps`` grasps after the sweep, the arc is swept again (the other
    way) while more than this many steps remain."""
    stuck_steps: int = 20
    """The approach ends where it is when the base has moved less than 2 cm and turned less
    than 0.05 rad over this many steps (blocked by the scene)."""
    min_grasps: int = 1
    """Grasps needed to plan; with fewer when no time is left for another sweep, it gives up
    (and holds the grasp switch on, which ends the episode where the simulator lets it)."""
    resweep_elevation: bool = True
    """Each sweep back moves the arc to the next of ``gaze_elevation_deg`` (cycling), so that
    the target is seen from another height; False: the same arc again."""
    unconfirmed_fallback: bool = True
    """With ``grasps="fused"``: when no valid fused grasp gives a plan and no time is left for
    another sweep, plan with the grasps of the fusion map that its validity test (temporal
    support, cluster size) has not confirmed, before giving up (giving up fails the episode
    for certain). False: give up."""
    planner: PlannerConfig = field(
        default_factory=lambda: PlannerConfig(max_candidates=12, detour_bases=4))
    """Grasp planner and executor (fewer candidates and detours than the scripted policy's:
    each costs IK solves and collision tests against the point map, several times slower
    than the simulator's own; fused grasps near one another mostly fail or succeed
    together)."""
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    """The point map its collision tests use."""

    def __post_init__(self):
        if self.grasps not in ("fused", "frame", "none"):
            raise ValueError(f"SPAConfig.grasps: invalid value {self.grasps!r}")
        if not self.gaze_elevation_deg or self.n_rolls < 1:
            raise ValueError("SPAConfig.gaze_elevation_deg, n_rolls: need at least one view")
        if self.sweep_steps < 1 or self.max_observe_steps < 1:
            raise ValueError("SPAConfig.sweep_steps, max_observe_steps: must be >= 1")
        if self.track_tol <= 0:
            raise ValueError(f"SPAConfig.track_tol: must be positive, got {self.track_tol}")
        if self.max_support_backoff < 0:
            raise ValueError(f"SPAConfig.max_support_backoff: must be >= 0, got "
                             f"{self.max_support_backoff}")
        for name in ("search_ik_iters", "stuck_steps", "min_grasps"):
            if getattr(self, name) < 1:
                raise ValueError(f"SPAConfig.{name}: must be >= 1, got {getattr(self, name)}")


def reach_grasp(goal, camera_position) -> GraspSet:
    """The reachability-only grasp: at ``goal``, approaching along the camera's view of it.

    Args:
        goal: (3,) p_goal, world frame, metres.
        camera_position: (3,) gripper camera position, world frame.

    Returns:
        GraspSet of one grasp (approach = unit vector camera -> goal, closing horizontal).
    """
    goal = np.asarray(goal, dtype=float)
    a = goal - np.asarray(camera_position, dtype=float)
    a /= np.linalg.norm(a)
    c = np.cross([0.0, 0.0, 1.0], a)
    if np.linalg.norm(c) < 1e-6:  # looking straight down
        c = np.array([0.0, 1.0, 0.0])
    c /= np.linalg.norm(c)
    R = np.stack([a, c, np.cross(a, c)], axis=1)
    return GraspSet.from_matrices(R[None], goal[None], [0.1])


class SensePlanActPolicy:
    """Sense-plan-act controller for one episode, from observations and its pipeline only.

    Args:
        robot: the robot it drives (its own model; nothing of the scene).
        pipeline: the episode's GraspabilityPipeline (E = 1), already reset.
        config: SPAConfig.
        control_dt: the task's control step, s (default PickConfig's).
        max_steps: the episode's step limit (default the robot's ``episode_steps``).

    Attributes:
        phase: "approach", "observe", "execute" or "failed" ("start" before the first act).
        view_base: (3,) base pose (x, y, yaw) it observes from, world frame.
        world: the ObservedWorld of this episode.
        candidates: the GraspSet it planned with (world frame; scores are its planning
            priorities), None before planning.
        plan_ok: whether a plan was found; then ``T_grasp`` (4, 4) is the grasp pose it
            executes (T_world_gripper, GraspNet axes).
        outcome: as gamma.baselines.scripted.ScriptedPolicy.outcome ("no-plan" also when
            nothing was detected).
        replans: plans made again after a blocked move.
    """

    def __init__(self, robot: RobotSpec, pipeline, config: SPAConfig | None = None, *,
                 control_dt: float | None = None, max_steps: int | None = None):
        self.robot, self.pipeline = robot, pipeline
        self.spa = config if config is not None else SPAConfig()
        self.max_steps = robot.episode_steps if max_steps is None else int(max_steps)
        if self.max_steps < 1:
            raise ValueError(f"max_steps: must be >= 1, got {max_steps}")
        self.model, self.index = build_robot_model(robot)
        pc = self.spa.planner
        self.kin = ArmKinematics(self.model, self.index, robot, pc.motion,
                                 robot_qpos(self.model, self.index, robot))
        self.world = ObservedWorld(RobotShape(self.model, self.index.robot_geom),
                                   self.spa.occupancy)
        dt = PickConfig().control_dt if control_dt is None else control_dt
        self.planner = GraspPlanner(self.kin, self._free, robot, pc, dt)
        self.home = np.asarray(robot.arm_home, dtype=np.float64)
        self._lo = np.asarray(robot.arm_lower, dtype=np.float64)
        self._hi = np.asarray(robot.arm_upper, dtype=np.float64)
        # the gripper camera's fixed mount, T_cam_grip, from the robot's own model
        d = self.kin.scratch(np.zeros(3), self.home)
        mujoco.mj_camlight(self.model, d)
        T_grip = grasp_matrix(d.site_xmat[self.index.ee_site].reshape(3, 3),
                              d.site_xpos[self.index.ee_site])
        self._grip_from_cam = np.linalg.inv(camera_pose_cv(d, self.index.gripper_cam)) @ T_grip
        self.phase = "start"
        self.view_base = None
        self._support_z: float | None = None
        self._support_hist = None
        self._sweep = 0.0  # progress along the arc, 0 .. 1
        self._sweep_dir = 1.0
        self._observe_steps = 0
        # base poses of the last stuck_steps + 1 approach steps (blocked-approach test)
        self._base_track: deque = deque(maxlen=self.spa.stuck_steps + 1)
        self.candidates: GraspSet | None = None
        self.plan_ok = False
        self.plan = self.executor = self.result = None
        self.T_grasp = None
        self.outcome = "no-plan"
        self.replans = 0
        self._target = self._last_joints = self._last_step = None

    # -- what it knows ----------------------------------------------------------------------

    def _free(self, base, q) -> bool:
        """The robot at (base, q) clear of what its cameras have seen."""
        return self.world.free(self.kin.scratch(base, q))

    def _read(self, obs) -> None:
        """Take in one observation: pose, goal, joints, the step, both depth images."""
        self.base = np.asarray(obs["base_pose"], dtype=np.float64)
        self.goal = np.asarray(obs["goal_world"], dtype=np.float64)
        self.step = int(np.asarray(obs["step"]).reshape(-1)[0])
        self.cam_pose = np.asarray(obs["gripper_camera_pose"], dtype=np.float64)
        joints = np.asarray(obs["arm_joints"])
        if self._target is None:
            self._target = joints.astype(np.float64)
        elif (self._last_step is not None and np.abs(self._last_step).max() > 0
              and np.array_equal(joints, self._last_joints)):
            # a commanded move left the joints exactly where they were: refused (colliding)
            self._target = joints.astype(np.float64)
        self._last_joints = joints.copy()
        self.joints = joints.astype(np.float64)
        world = self.world
        r = self.pipeline.config.roi_radius
        if world.exempt_center is None or np.linalg.norm(world.exempt_center - self.goal) > 0.01:
            world.set_exempt(self.goal, r)
        state = self.kin.scratch(self.base, self.joints)  # the robot as the images saw it
        for cam in ("head", "gripper"):
            world.add_depth(obs[f"{cam}_depth"], obs[f"{cam}_intrinsics"],
                            obs[f"{cam}_camera_pose"], state)
        world.carve(state)  # where the robot stands is free

    def _emit(self, a: np.ndarray) -> np.ndarray:
        """Record the arm command of action ``a`` into the policy's own joint targets."""
        n = self.robot.n_arm
        step = np.clip(a[3:3 + n], -1.0, 1.0) * self.robot.max_joint_step
        self._target = np.clip(self._target + step, self._lo, self._hi)
        self._last_step = step
        return a

    def _action(self) -> np.ndarray:
        a = np.zeros(3 + self.robot.n_arm + 1)
        a[-1] = -1.0
        return a

    def _arm_towards(self, q_goal) -> np.ndarray:
        """(n_arm,) arm action of the straight joint move towards q_goal."""
        scaled = (np.asarray(q_goal) - self._target) / self.robot.max_joint_step
        return scaled / max(1.0, float(np.abs(scaled).max()))

    # -- observing --------------------------------------------------------------------------

    def _base_at(self, side: float, dist: float) -> np.ndarray:
        """Base pose (x, y, yaw) on the ``side`` of the target, facing it, placing the target at
        ``dist`` ahead (plus the robot's lateral reach offset)."""
        heading = wrap_angle(side + math.pi)
        c, s = math.cos(heading), math.sin(heading)
        lateral = float(self.robot.reach[1])
        return np.array([self.goal[0] - (c * dist - s * lateral),
                         self.goal[1] - (s * dist + c * lateral), heading])

    def _choose_view_base(self, start_side: float):
        """The viewing base pose, nearest the robot's side of the target first, from which the
        arc's start, middle and end viewpoints solve by IK with the robot clear of what is seen
        and to which the straight drive is clear; returns (base, side, arm joints at the arc's
        start). Without such a pose: the first whose viewpoints solve and are clear, else the
        first tried."""
        reach = float(self.robot.reach[0])
        sides = [start_side + math.radians(d) for d in (0, 30, -30, 60, -60, 90, -90, 135, -135,
                                                          180)]
        fallback = second = None
        for side in sides:
            for dist in (reach, 1.2 * reach, 0.85 * reach, 1.4 * reach):
                base = self._base_at(side, dist)
                self._side = side
                self._elevation = math.radians(self.spa.gaze_elevation_deg[0])
                # one quick solve screens the base; the view search runs only where it passes
                q, pos_err, rot_err = self.kin.solve(base, self._view_pose(0.0), self.home)
                if fallback is None:
                    fallback = (base, side, q, self._elevation)
                if pos_err > 0.05 or rot_err > math.radians(20):
                    continue
                views, ok = self._view_joints(base)
                if not (ok and all(self._free(base, q) for q in views)):
                    continue
                _, clear, _ = self.planner.route_check(self.base, self._target,
                                                       (Leg(base, views[0]),), self.max_steps)
                if clear:
                    return base, side, views[0]
                if second is None:
                    second = (base, side, views[0], self._elevation)
        base, side, q, self._elevation = second or fallback
        self._side = side
        return base, side, q

    def _view_pose(self, u: float, up=(0.0, 0.0, 1.0), roll: float = 0.0) -> np.ndarray:
        """T_world_gripper that puts the gripper camera at fraction ``u`` in [0, 1] of the arc,
        at the chosen elevation, looking at p_goal with world direction ``up`` (3,) upwards in
        the image, then turned by ``roll`` rad about the optical axis."""
        spa = self.spa
        az = self._side + (u - 0.5) * math.radians(spa.sweep_deg)
        el = self._elevation
        eye = self.goal + spa.gaze_distance * np.array([math.cos(el) * math.cos(az),
                                                        math.cos(el) * math.sin(az),
                                                        math.sin(el)])
        T = look_at(eye, self.goal, up)
        c, s = math.cos(roll), math.sin(roll)
        T[:3, :3] = T[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return T @ self._grip_from_cam

    def _view_joints(self, base) -> tuple[list, bool]:
        """Arm joints at the arc's start, middle and end from ``base`` for the elevation and
        roll whose start is the shortest joint move from home, and whether all three IK solves
        converged (sets the elevation used from then on)."""
        spa, kin, home = self.spa, self.kin, self.home
        best = None
        for el in spa.gaze_elevation_deg:
            self._elevation = math.radians(el)
            for j in range(spa.n_rolls):
                roll = 2 * math.pi * j / spa.n_rolls
                q, pos_err, rot_err = kin.solve(base, self._view_pose(0.0, roll=roll), home,
                                                spa.search_ik_iters)
                if pos_err < 0.03 and rot_err < math.radians(10):
                    move = float(np.abs(q - home).max())
                    if best is None or move < best[0]:
                        best = (move, self._elevation, roll, q)
        if best is None:
            self._elevation = math.radians(spa.gaze_elevation_deg[0])
            q, _, _ = kin.solve(base, self._view_pose(0.0), home)
            return [q], False
        _, self._elevation, roll, q = best
        q, _, _ = kin.solve(base, self._view_pose(0.0, roll=roll), q)  # refine the winner
        out, ok = [q], True
        # the rest of the arc keeps the camera's roll: the start's image "up" (optical -y)
        up = -(self._view_pose(0.0, roll=roll) @ np.linalg.inv(self._grip_from_cam))[:3, 1]
        for u in (0.5, 1.0):
            q, pos_err, rot_err = kin.solve(base, self._view_pose(u, up), q)
            ok &= pos_err < 0.03 and rot_err < math.radians(10)
            out.append(q)
        return out, ok

    def _gaze_from_here(self) -> np.ndarray:
        """Arm joints near the first viewpoint's that turn the camera onto p_goal from the base
        pose as it is now (same camera position as the viewpoint's joints give here, optical
        axis through p_goal, roll kept): the camera looks at the target while driving."""
        d = self.kin.scratch(self.base, self._view_q)
        mujoco.mj_camlight(self.model, d)  # camera poses of the robot's own model
        cam = camera_pose_cv(d, self.index.gripper_cam)
        ray = self.goal - cam[:3, 3]
        up = -cam[:3, 1]
        if np.linalg.norm(ray) < 0.05 or abs(up @ ray) > 0.95 * np.linalg.norm(ray):
            return self._view_q
        T = look_at(cam[:3, 3], self.goal, up) @ self._grip_from_cam
        q, pos_err, _ = self.kin.solve(self.base, T, self._view_q, self.spa.search_ik_iters // 3)
        return q if pos_err < 0.02 else self._view_q

    def _track_view(self, u: float, iters: int) -> np.ndarray:
        """Arm joints of viewpoint ``u`` from the base pose as it is now, refined from the last
        ones (a few IK iterations per step: closed-loop gaze while the base or the arc moves).
        The camera keeps its roll about the optical axis (which does not matter for gazing), so
        the wrist does not turn for it."""
        up = -self.cam_pose[:3, 1]  # image "up" is the optical -y
        if abs(up[2]) < 0.2:  # camera rolled sideways: level it again
            up = np.array([0.0, 0.0, 1.0])
        self._view_q, _, _ = self.kin.solve(self.base, self._view_pose(u, up), self._view_q,
                                            iters)
        return self._view_q

    def _next_elevation(self) -> None:
        """Move the arc to the next of ``gaze_elevation_deg`` after the one in use (cycling):
        a sweep back then sees the target from another height."""
        els = [math.radians(e) for e in self.spa.gaze_elevation_deg]
        k = int(np.argmin([abs(e - self._elevation) for e in els]))
        self._elevation = els[(k + 1) % len(els)]

    def _observe_support(self, obs) -> None:
        """Estimate the support surface's height from the gripper camera's RoI points: the
        most populated 5 mm height bin below p_goal (the table top is the largest horizontal
        surface there). Bins accumulate over the episode."""
        pts, _ = depth_to_world_points(obs["gripper_depth"], obs["gripper_intrinsics"],
                                       obs["gripper_camera_pose"])
        goal = self.goal
        r = self.pipeline.config.roi_radius
        z = pts[np.sum((pts - goal) ** 2, axis=1) < r * r, 2]
        z = z[z < goal[2]]
        if len(z) == 0:
            return
        edges = goal[2] - r + 0.005 * np.arange(int(r / 0.005) + 1)
        counts, _ = np.histogram(z, bins=edges)
        self._support_hist = counts if self._support_hist is None else self._support_hist + counts
        if self._support_hist.max() >= 20:
            k = int(np.argmax(self._support_hist))
            self._support_z = float(edges[k + 1])  # top of the densest bin

    def _clear_of_support(self, grasps: GraspSet) -> tuple[GraspSet, np.ndarray, np.ndarray]:
        """The grasps retreated along their approach until the open fingers (MotionConfig's
        finger box) clear the observed support surface; (N,) bool, those that needed at most
        ``max_support_backoff`` and do not approach from below; (N,) the retreats, metres."""
        m = self.spa.planner.motion
        ok = grasps.rotations[:, 2, 0] <= m.max_approach_up
        if self._support_z is None:
            return grasps, ok, np.zeros(len(grasps))
        d = support_backoff(grasps, self._support_z, self.spa.support_clearance, m.finger_reach,
                            m.finger_half_span, m.finger_half_height)
        ok &= d <= self.spa.max_support_backoff
        d = np.where(ok, d, 0.0)
        lifted = replace(grasps, positions=grasps.positions - d[:, None] * grasps.approach)
        return lifted, ok, d

    def _candidates(self, unconfirmed: bool = False) -> GraspSet:
        """Grasps to plan with, as a GraspSet whose scores are planning priorities: grasps
        approached from the robot's side of the target first (a grasp from the far side needs
        a drive around the receptacle), then by score. The fusion map's valid grasps, or with
        ``unconfirmed=True`` those its validity test has not confirmed (their fused scores
        grow with their support)."""
        if self.spa.grasps == "none":
            return reach_grasp(self.goal, self.cam_pose[:3, 3])
        maps = self.pipeline.maps
        grasps = maps.unconfirmed_grasps(0) if unconfirmed else maps.grasps(0)
        if len(grasps) == 0:
            return grasps
        toward = self.goal[:2] - self.base[:2]
        toward /= max(np.linalg.norm(toward), 1e-9)
        a = grasps.approach
        horiz = np.linalg.norm(a[:, :2], axis=1)
        # top-down grasps (small horizontal part) count as facing the robot
        facing = np.where(horiz < 0.3, 1.0, (a[:, :2] @ toward) / np.maximum(horiz, 1e-9))
        score = grasps.scores / max(grasps.scores.max(), 1e-9)
        priority = (facing > 0.5) * 2.0 + score
        return GraspSet(grasps.quaternions, grasps.positions, priority, widths=grasps.widths)

    # -- planning ---------------------------------------------------------------------------

    def _plan(self, grasps: GraspSet) -> PlanResult:
        """Plan with ``grasps`` (priorities as scores; those clear of the support as they are
        before those retreated to clear it): from where the base stands first, then with the
        base pose search."""
        grasps, ok, retreat = self._clear_of_support(grasps)
        ok = np.flatnonzero(ok)
        if not len(ok):
            return PlanResult(None)
        # grasps that need no retreat first: a retreated grasp reaches less far past its
        # contacts (the priorities of _candidates lie in [0, 3])
        priority = grasps.scores + 3.0 * (retreat == 0)
        order = ok[candidate_order(priority[ok], self.spa.planner.max_candidates)]
        Ts = [grasp_matrix(grasps.rotations[k], grasps.positions[k]) for k in order]
        left = self.max_steps - self.step
        result = self.planner.plan(Ts, self.base, self._target, self.home, left, search=False)
        if result.status != "clear":
            result = self.planner.plan(Ts, self.base, self._target, self.home, left,
                                       here=False)
        return result

    def _adopt(self, result: PlanResult) -> bool:
        self.result = result
        if result.plan is None:
            return False
        self.outcome = {"clear": "planned"}.get(result.status, result.status)
        self.plan = result.plan
        self.T_grasp = result.plan.T_grasp
        self.executor = PlanExecutor(self.planner, result.plan)
        return True

    # -- acting -----------------------------------------------------------------------------

    def act(self, obs, graspability=None) -> np.ndarray:
        """The next (3 + n_arm + 1,) action from this step's observation; ``graspability``
        (this step's PipelineOutput) is unused: the grasps are read from the pipeline's map
        when planning."""
        self._read(obs)
        spa = self.spa
        if self.phase == "start":
            start_side = math.atan2(self.base[1] - self.goal[1], self.base[0] - self.goal[0])
            self._elevation = math.radians(spa.gaze_elevation_deg[0])
            self.view_base, self._side, self._view_q = self._choose_view_base(start_side)
            self.phase = "approach"
        if self.phase == "approach":
            a = self._action()
            cmd = drive_action(self.base, self.view_base, self.robot, self.planner.dt,
                               spa.planner.base_tol, spa.planner.yaw_tol)
            # the arm moves to the arc's first viewpoint as planned from the viewing base,
            # turned so that the camera looks at the target from wherever the base is (seeded
            # from the viewpoint's joints every step, so that it does not wander)
            arm = self._arm_towards(self._gaze_from_here())
            track = self._base_track
            track.append(self.base)
            stuck = (len(track) == track.maxlen  # compare over the last stuck_steps poses
                     and np.linalg.norm(track[-1][:2] - track[1][:2]) < 0.02
                     and abs(wrap_angle(track[-1][2] - track[1][2])) < 0.05)
            if cmd is not None and not stuck:
                a[:3] = cmd
                a[3:3 + self.robot.n_arm] = arm
                return self._emit(a)
            self.phase = "observe"
        if self.phase == "observe":
            a = self._observe(obs)
            if a is not None:
                return self._emit(a)
        if self.phase == "failed":
            a = self._action()
            a[-1] = 1.0  # nothing to grasp: hold the switch (ends the episode near the goal)
            return self._emit(a)
        ex = self.executor
        if ex.blocked is not None and self.replans < spa.planner.max_replans:
            # stopped although commanded: plan again with what has been seen by now
            reason, self.replans = ex.blocked, self.replans + 1
            result = self._plan(self.candidates)
            if result.status == "clear":
                self._adopt(result)
            else:
                ex.blocked = None
                self.outcome = reason
            ex = self.executor
        a = ex.act(self.base, self._target, self.joints, self.max_steps - self.step)
        if ex.phase == "called" and self.outcome not in ("time", "called"):
            self.outcome = "time" if ex.timed_out else "called"
        return self._emit(a)

    def _observe(self, obs) -> np.ndarray | None:
        """One observing step: the arm's action, or None once planned (phase "execute") or
        given up (phase "failed")."""
        spa = self.spa
        self._observe_support(obs)
        self._observe_steps += 1
        q = self._track_view(self._sweep, spa.planner.track_iters)
        a = self._action()
        a[3:3 + self.robot.n_arm] = self._arm_towards(q)
        if np.abs(q - self._target).max() < spa.track_tol:  # the arm keeps up
            self._sweep = min(max(self._sweep + self._sweep_dir / spa.sweep_steps, 0.0), 1.0)
        swept = self._sweep == (1.0 if self._sweep_dir > 0 else 0.0)
        budget_left = self.max_steps - self.step
        if not swept and self._observe_steps < spa.max_observe_steps and budget_left > 60:
            return a
        grasps = self._candidates()
        if len(grasps) < spa.min_grasps and budget_left > spa.replan_budget:
            self._sweep_dir = -self._sweep_dir  # nothing to plan with yet: sweep back
            self._observe_steps = 0
            if spa.resweep_elevation:
                self._next_elevation()
            return a
        self.candidates = grasps
        self.plan_ok = len(grasps) >= spa.min_grasps and self._adopt(self._plan(grasps))
        if not self.plan_ok and spa.unconfirmed_fallback and spa.grasps == "fused":
            # the last chance: the map's unconfirmed grasps (failing is certain otherwise)
            unconfirmed = self._candidates(unconfirmed=True)
            if len(unconfirmed):
                self.candidates = unconfirmed
                self.plan_ok = self._adopt(self._plan(unconfirmed))
        self.phase = "execute" if self.plan_ok else "failed"
        return None


__all__ = ["SPAConfig", "SensePlanActPolicy", "reach_grasp"]
