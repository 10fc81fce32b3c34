"""A non-learned sense-plan-act baseline that uses the graspability pipeline's grasps.

1. Approach: drive to a base pose facing the target (at the robot's comfortable reach) while
   the arm moves to the first viewpoint. The viewpoint (elevation and camera roll about its
   optical axis) is the one whose arm joints are the shortest move from home: the arm's joint
   speed limit, not the gaze, decides how soon the camera sees the target.
2. Observe: the viewpoint travels an arc around the target (closed-loop IK every step, camera
   roll kept), advancing only while the arm keeps up, so the gripper camera stays on the target
   while the pipeline detects and fuses grasps (the detector runs every ``detect_every`` steps).
   With no grasp at the end of the arc, it sweeps back while time allows.
3. Plan and act: take the grasps the pipeline offers (those approached from the robot's side
   first, then by score) and execute the first one the arm reaches, or whose half-turn twin it
   reaches: first from where the base already stands, with the arm's straight joint-space move
   to the pre-grasp collision-checked; else with the scripted policy's base pose search (the arm
   folds home while the base drives). Then pre-grasp, grasp and the grasp call.

Which grasps it plans with (``SPAConfig.grasps``):
- ``"fused"``: the valid fused grasps (GAMMA's fusion module);
- ``"frame"``: the latest detector call's predictions only (the pipeline without fusion);
- ``"none"``: no grasp at all: a grasp at p_goal approached along the gripper camera's view
  direction (reachability only, like the paper's ReachMM input).

Nothing privileged is read: only the observation (depth, camera and gripper poses, p_goal), the
pipeline's output and the robot's own kinematics.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np

from gamma.geometry.camera import depth_to_world_points, look_at
from gamma.grasps import GraspSet
from gamma.sim.scripted import ScriptedConfig, ScriptedPolicy, _wrap
from gamma.sim.tasks.grasps import clear_of_support

#: Half turn about the gripper's approach (x) axis, as a right-multiplied rotation matrix.
_HALF_TURN = np.diag([1.0, -1.0, -1.0])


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
    metres (fused grasps carry a few millimetres of noise; the scripted policy uses 3 mm on
    exact grasps)."""
    replan_budget: int = 150
    """With fewer than ``min_grasps`` grasps after the sweep, the arc is swept again (the other
    way) while more than this many steps remain."""
    stuck_steps: int = 20
    """The approach ends where it is when the base has moved less than 2 cm and turned less
    than 0.05 rad over this many steps (blocked by the scene)."""
    min_grasps: int = 1
    """Grasps needed to plan; with fewer when no time is left for another sweep, the episode
    is ended (grasp called on nothing)."""
    scripted: ScriptedConfig = field(
        default_factory=lambda: ScriptedConfig(max_candidates=12))
    """Motion settings shared with the scripted policy (more candidates: fused grasps are
    noisier than annotated ones)."""

    def __post_init__(self):
        if self.grasps not in ("fused", "frame", "none"):
            raise ValueError(f"SPAConfig.grasps: invalid value {self.grasps!r}")
        if not self.gaze_elevation_deg or self.n_rolls < 1:
            raise ValueError("SPAConfig.gaze_elevation_deg, n_rolls: need at least one view")
        if self.sweep_steps < 1 or self.max_observe_steps < 1:
            raise ValueError("SPAConfig.sweep_steps, max_observe_steps: must be >= 1")
        if self.track_tol <= 0:
            raise ValueError(f"SPAConfig.track_tol: must be positive, got {self.track_tol}")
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


class SensePlanActPolicy(ScriptedPolicy):
    """Sense-plan-act controller for one PickSim and its graspability pipeline.

    Args:
        sim: the simulator, just reset.
        pipeline: the episode's GraspabilityPipeline (E = 1), already reset.
        config: SPAConfig.

    Attributes:
        phase: "approach", "observe", "drive", "pregrasp", "grasp" or "failed".
        view_base: (3,) base pose (x, y, yaw) it observes from, world frame.
        candidates: the GraspSet it planned with (world frame; scores are its planning
            priorities), None before planning.
        plan_ok: whether a reachable grasp was found; then ``T_grasp`` (4, 4) is the grasp
            pose it executes (T_world_gripper, GraspNet axes).
    """

    def __init__(self, sim, pipeline, config: SPAConfig | None = None):
        self.spa = config if config is not None else SPAConfig()
        self._here_only = False  # _plan's first pass: grasps from the current base pose only
        super().__init__(sim, self.spa.scripted, plan=False)
        self.pipeline = pipeline
        T_grip = sim.gripper_pose()
        T_cam = sim.gripper.pose(sim.data)
        self._grip_from_cam = np.linalg.inv(T_cam) @ T_grip  # fixed mount: T_cam_grip
        goal = sim.goal()
        x, y, _ = sim.base_pose()
        start_side = math.atan2(y - goal[1], x - goal[0])  # from the target towards the robot
        self._elevation = math.radians(self.spa.gaze_elevation_deg[0])
        self.view_base, self._side, self._view_q = self._choose_view_base(start_side)
        self._support_z: float | None = None
        self._support_hist = None
        self.phase = "approach"
        self._sweep = 0.0  # progress along the arc, 0 .. 1
        self._sweep_dir = 1.0
        self._observe_steps = 0
        # base poses of the last stuck_steps + 1 approach steps (blocked-approach test)
        self._base_track: deque = deque(maxlen=self.spa.stuck_steps + 1)
        self.candidates: GraspSet | None = None  # what was planned with (priorities as scores)
        self.plan_ok = False

    # -- observing ------------------------------------------------------------------------------

    def _base_at(self, side: float, dist: float) -> np.ndarray:
        """Base pose (x, y, yaw) on the ``side`` of the target, facing it, placing the target at
        ``dist`` ahead (plus the robot's lateral reach offset)."""
        goal = self.sim.goal()
        heading = _wrap(side + math.pi)
        c, s = math.cos(heading), math.sin(heading)
        lateral = float(self.sim.robot.reach[1])
        return np.array([goal[0] - (c * dist - s * lateral), goal[1] - (s * dist + c * lateral),
                         heading])

    def _choose_view_base(self, start_side: float):
        """The viewing base pose, nearest the robot's side of the target first, from which the
        arc's start, middle and end viewpoints solve by IK with the robot clear of the scene;
        returns (base, side, arm joints at the arc's start)."""
        reach = float(self.sim.robot.reach[0])
        sides = [start_side + math.radians(d) for d in (0, 30, -30, 60, -60, 90, -90, 135, -135,
                                                          180)]
        home = np.asarray(self.sim.robot.arm_home, dtype=float)
        fallback = None
        for side in sides:
            for dist in (reach, 1.2 * reach, 0.85 * reach, 1.4 * reach):
                base = self._base_at(side, dist)
                self._side = side
                self._elevation = math.radians(self.spa.gaze_elevation_deg[0])
                # one quick solve screens the base; the view search runs only where it passes
                q, pos_err, rot_err = self._solve(base, self._view_pose(0.0), home)
                if fallback is None:
                    fallback = (base, side, q, self._elevation)
                if pos_err > 0.05 or rot_err > math.radians(20):
                    continue
                views, ok = self._view_joints(base)
                if ok and all(self._free(base, q) for q in views):
                    return base, side, views[0]
        base, side, q, self._elevation = fallback
        self._side = side
        return base, side, q

    def _view_pose(self, u: float, up=(0.0, 0.0, 1.0), roll: float = 0.0) -> np.ndarray:
        """T_world_gripper that puts the gripper camera at fraction ``u`` in [0, 1] of the arc,
        at the chosen elevation, looking at p_goal with world direction ``up`` (3,) upwards in
        the image, then turned by ``roll`` rad about the optical axis."""
        spa = self.spa
        goal = self.sim.goal()
        az = self._side + (u - 0.5) * math.radians(spa.sweep_deg)
        el = self._elevation
        eye = goal + spa.gaze_distance * np.array([math.cos(el) * math.cos(az),
                                                   math.cos(el) * math.sin(az), math.sin(el)])
        T = look_at(eye, goal, up)
        c, s = math.cos(roll), math.sin(roll)
        T[:3, :3] = T[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return T @ self._grip_from_cam

    def _view_joints(self, base) -> tuple[list, bool]:
        """Arm joints at the arc's start, middle and end from ``base`` for the elevation and
        roll whose start is the shortest joint move from home, and whether all three IK solves
        converged (sets the elevation used from then on)."""
        spa = self.spa
        home = np.asarray(self.sim.robot.arm_home, dtype=float)
        best = None
        for el in spa.gaze_elevation_deg:
            self._elevation = math.radians(el)
            for j in range(spa.n_rolls):
                roll = 2 * math.pi * j / spa.n_rolls
                q, pos_err, rot_err = self._solve(base, self._view_pose(0.0, roll=roll), home,
                                                  self.spa.search_ik_iters)
                if pos_err < 0.03 and rot_err < math.radians(10):
                    move = float(np.abs(q - home).max())
                    if best is None or move < best[0]:
                        best = (move, self._elevation, roll, q)
        if best is None:
            self._elevation = math.radians(spa.gaze_elevation_deg[0])
            q, _, _ = self._solve(base, self._view_pose(0.0), home)
            return [q], False
        _, self._elevation, roll, q = best
        q, _, _ = self._solve(base, self._view_pose(0.0, roll=roll), q)  # refine the winner
        out, ok = [q], True
        # the rest of the arc keeps the camera's roll: the start's image "up" (optical -y)
        up = -(self._view_pose(0.0, roll=roll) @ np.linalg.inv(self._grip_from_cam))[:3, 1]
        for u in (0.5, 1.0):
            q, pos_err, rot_err = self._solve(base, self._view_pose(u, up), q)
            ok &= pos_err < 0.03 and rot_err < math.radians(10)
            out.append(q)
        return out, ok

    def _gaze_from_here(self) -> np.ndarray:
        """Arm joints near the first viewpoint's that turn the camera onto p_goal from the base
        pose as it is now (same camera position as the viewpoint's joints give here, optical
        axis through p_goal, roll kept): the camera looks at the target while driving."""
        sim, base = self.sim, self.sim.base_pose()
        d = self._scratch(base, self._view_q)
        mujoco.mj_comPos(sim.model, d)
        mujoco.mj_camlight(sim.model, d)  # camera poses
        cam = sim.gripper.pose(d)
        ray = sim.goal() - cam[:3, 3]
        up = -cam[:3, 1]
        if np.linalg.norm(ray) < 0.05 or abs(up @ ray) > 0.95 * np.linalg.norm(ray):
            return self._view_q
        T = look_at(cam[:3, 3], sim.goal(), up) @ self._grip_from_cam
        q, pos_err, _ = self._solve(base, T, self._view_q, self.spa.search_ik_iters // 3)
        return q if pos_err < 0.02 else self._view_q

    def _track_view(self, u: float, iters: int) -> np.ndarray:
        """Arm joints of viewpoint ``u`` from the base pose as it is now, refined from the last
        ones (a few IK iterations per step: closed-loop gaze while the base or the arc moves).
        The camera keeps its roll about the optical axis (which does not matter for gazing), so
        the wrist does not turn for it."""
        up = -self.sim.gripper.pose(self.sim.data)[:3, 1]  # image "up" is the optical -y
        if abs(up[2]) < 0.2:  # camera rolled sideways: level it again
            up = np.array([0.0, 0.0, 1.0])
        self._view_q, _, _ = self._solve(self.sim.base_pose(), self._view_pose(u, up),
                                         self._view_q, iters)
        return self._view_q

    def _observe_support(self, obs) -> None:
        """Estimate the support surface's height from the gripper camera's RoI points: the
        most populated 5 mm height bin below p_goal (the table top is the largest horizontal
        surface there; nothing privileged is read). Bins accumulate over the episode."""
        if obs is None:
            return
        pts, _ = depth_to_world_points(obs["gripper_depth"], obs["gripper_intrinsics"],
                                       obs["gripper_camera_pose"])
        goal = self.sim.goal()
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

    def _clear_of_support(self, grasps) -> np.ndarray:
        """(N,) bool: fingers clear of the observed support surface (the scripted policy's
        test, on the estimated instead of the true support height)."""
        cfg = self.cfg
        if self._support_z is None:
            return np.ones(len(grasps), dtype=bool)
        return clear_of_support(grasps, self._support_z, self.spa.support_clearance,
                                cfg.finger_reach, cfg.finger_half_span, cfg.finger_half_height)

    def _ik_seed(self) -> np.ndarray:
        """Plan from where the arm is (a viewpoint), not from home: the nearest IK solution
        saves the long joint-space moves that otherwise use up the step budget."""
        return self.sim.arm_target().astype(np.float64)

    def _candidates(self, graspability) -> GraspSet:
        """Grasps to plan with, as a GraspSet whose scores are planning priorities: grasps
        approached from the robot's side of the target first (a grasp from the far side needs
        a drive around the receptacle), then by score."""
        if self.spa.grasps == "none":
            return reach_grasp(self.sim.goal(), self.sim.gripper.pose(self.sim.data)[:3, 3])
        grasps = self.pipeline.maps.grasps(0)
        if len(grasps) == 0:
            return grasps
        x, y, _ = self.sim.base_pose()
        goal = self.sim.goal()
        toward = np.array([goal[0] - x, goal[1] - y])
        toward /= max(np.linalg.norm(toward), 1e-9)
        a = grasps.approach
        horiz = np.linalg.norm(a[:, :2], axis=1)
        # top-down grasps (small horizontal part) count as facing the robot
        facing = np.where(horiz < 0.3, 1.0, (a[:, :2] @ toward) / np.maximum(horiz, 1e-9))
        score = grasps.scores / max(grasps.scores.max(), 1e-9)
        priority = (facing > 0.5) * 2.0 + score
        return GraspSet(grasps.quaternions, grasps.positions, priority, widths=grasps.widths)

    # -- planning -------------------------------------------------------------------------------

    def _plan(self, grasps=None) -> bool:
        """Plan from the base pose the robot observed from first (no drive: the arm is already
        near the target), then with the scripted policy's base pose search."""
        self._here_only = True
        try:
            if super()._plan(grasps):
                return True
        finally:
            self._here_only = False
        return super()._plan(grasps)

    def _try_grasp(self, T: np.ndarray, yaws):
        """The scripted policy's search (only the current base pose in the first pass), for the
        grasp and then for its half turn about the approach: a parallel-jaw grasp and its twin
        are the same grasp, and the arm may reach only one of them (wrist joint limits)."""
        twin = T.copy()
        twin[:3, :3] = T[:3, :3] @ _HALF_TURN
        for G in (T, twin):
            plan = self._try_here(G) if self._here_only else super()._try_grasp(G, yaws)
            if plan is not None:
                return plan
        return None

    def _try_here(self, T: np.ndarray):
        """A plan for grasp T from the current base pose (no drive), with the arm's straight
        move from where it is to the pre-grasp collision-free, or None."""
        base, T_pre = self.sim.base_pose(), self._pregrasp_pose(T)
        solved = self._solve_grasp(base, T, T_pre)
        if solved is None:
            return None
        q, q_pre = solved
        if self._line_free(base, self.sim.arm_target(), q_pre) and self._free(base, q):
            return base, base, T, T_pre, q, q_pre
        return None

    def _line_free(self, base, q0, q1, n: int = 8) -> bool:
        """Is the straight joint-space move q0 -> q1 (how the arm moves) collision-free from
        ``base``? Sampled at ``n`` points after q0."""
        return all(self._free(base, q0 + t * (q1 - q0)) for t in np.linspace(0, 1, n + 1)[1:])

    # -- acting ---------------------------------------------------------------------------------

    def _drive(self) -> np.ndarray:
        """The scripted drive, with the arm folding back home on the way: the observing pose
        reaches over the receptacle, and the drive's path was checked with the arm at home."""
        a = super()._drive()
        if a is not None:
            arm, _ = self._arm_towards(np.asarray(self.sim.robot.arm_home, dtype=float))
            n = self.sim.robot.n_arm
            a[3:3 + n] = arm[3:3 + n]
        return a

    def act(self, obs=None, graspability=None) -> np.ndarray:
        """The next action; ``graspability`` is this step's PipelineOutput (unused here: the
        grasps are read from the pipeline's map when planning)."""
        sim, spa = self.sim, self.spa
        if self.phase == "approach":
            a = self._drive_to(*self.view_base)
            # the arm moves to the arc's first viewpoint as planned from the viewing base,
            # turned so that the camera looks at the target from wherever the base is (seeded
            # from the viewpoint's joints every step, so that it does not wander)
            arm, _ = self._arm_towards(self._gaze_from_here())
            track = self._base_track
            track.append(sim.base_pose())
            stuck = (len(track) == track.maxlen  # compare over the last stuck_steps poses
                     and np.linalg.norm(track[-1][:2] - track[1][:2]) < 0.02
                     and abs(_wrap(track[-1][2] - track[1][2])) < 0.05)
            if a is not None and not stuck:
                a[3:3 + sim.robot.n_arm] = arm[3:3 + sim.robot.n_arm]
                return a
            self.phase = "observe"
        if self.phase == "failed":
            a = np.zeros(sim.action_dim)
            a[-1] = 1.0  # nothing to grasp: end the episode here
            return a
        if self.phase == "observe":
            self._observe_support(obs)
            self._observe_steps += 1
            q = self._track_view(self._sweep, self.cfg.track_iters)
            a, _ = self._arm_towards(q)
            if np.abs(q - sim.arm_target()).max() < spa.track_tol:  # the arm keeps up
                self._sweep = min(max(self._sweep + self._sweep_dir / spa.sweep_steps, 0.0), 1.0)
            swept = self._sweep == (1.0 if self._sweep_dir > 0 else 0.0)
            budget_left = sim.max_steps - sim.steps
            if not swept and self._observe_steps < spa.max_observe_steps and budget_left > 60:
                return a
            grasps = self._candidates(graspability)
            if len(grasps) < spa.min_grasps and budget_left > spa.replan_budget:
                self._sweep_dir = -self._sweep_dir  # nothing to plan with yet: sweep back
                self._observe_steps = 0
                return a
            self.candidates = grasps
            self.plan_ok = len(grasps) >= spa.min_grasps and self._plan(grasps)
            if not self.plan_ok:
                self.phase = "failed"
                return self.act()
            self.phase = "drive"
        return super().act()
