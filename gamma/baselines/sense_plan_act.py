"""A non-learned sense-plan-act baseline that uses the graspability pipeline's grasps.

1. Approach: drive to a base pose facing the target (at the robot's comfortable reach), with the
   arm holding the gripper camera on the target (IK on the camera pose).
2. Observe: from that base pose, look at the target from a few viewpoints spread over an arc,
   while the pipeline detects and fuses grasps (the detector runs every ``detect_every`` steps).
3. Plan and act: take the grasps the pipeline offers, best first, and execute the first one the
   arm can reach without collision (the motion code of the privileged scripted policy:
   base pose search, damped least-squares IK, pre-grasp, grasp, then the grasp call).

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
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from gamma.geometry.camera import depth_to_world_points, look_at
from gamma.grasps import GraspSet
from gamma.sim.scripted import ScriptedConfig, ScriptedPolicy, _wrap
from gamma.sim.tasks.grasps import clear_of_support


@dataclass(frozen=True)
class SPAConfig:
    """Settings of the sense-plan-act baseline."""

    grasps: Literal["fused", "frame", "none"] = "fused"
    """Grasps to plan with (see the module docstring)."""
    gaze_distance: float = 0.35
    """Camera-to-target distance while observing, metres."""
    gaze_elevation_deg: float = 45.0
    """Elevation of the viewpoints above the target's horizontal plane, degrees."""
    sweep_deg: float = 60.0
    """The viewpoints span this arc around the target (centred on the robot's side)."""
    n_views: int = 3
    """Viewpoints visited while observing."""
    steps_per_view: int = 12
    """Steps spent at each viewpoint (>= detect_every, so each view is detected on)."""
    support_clearance: float = 0.005
    """Least height of the fingers above the observed support surface when choosing a grasp,
    metres (fused grasps carry a few millimetres of noise; the scripted policy uses 3 mm on
    exact grasps)."""
    max_view_wait: int = 20
    """Steps after which a viewpoint's steps count even if the arm has not settled on it."""
    replan_budget: int = 150
    """With fewer than ``min_grasps`` grasps after the last view, the views are visited again
    while more than this many steps remain."""
    min_grasps: int = 1
    """Grasps needed to plan; with fewer after the last view, the episode is ended."""
    scripted: ScriptedConfig = field(
        default_factory=lambda: ScriptedConfig(max_candidates=12))
    """Motion settings shared with the scripted policy (more candidates: fused grasps are
    noisier than annotated ones)."""

    def __post_init__(self):
        if self.grasps not in ("fused", "frame", "none"):
            raise ValueError(f"SPAConfig.grasps: invalid value {self.grasps!r}")
        if self.n_views < 1 or self.steps_per_view < 1:
            raise ValueError("SPAConfig.n_views, steps_per_view: must be >= 1")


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
    """

    def __init__(self, sim, pipeline, config: SPAConfig | None = None):
        self.spa = config if config is not None else SPAConfig()
        super().__init__(sim, self.spa.scripted, plan=False)
        self.pipeline = pipeline
        T_grip = sim.gripper_pose()
        T_cam = sim.gripper.pose(sim.data)
        self._grip_from_cam = np.linalg.inv(T_cam) @ T_grip  # fixed mount: T_cam_grip
        goal = sim.goal()
        x, y, _ = sim.base_pose()
        start_side = math.atan2(y - goal[1], x - goal[0])  # from the target towards the robot
        self.view_base, self._side, self._views = self._choose_view_base(start_side)
        self._support_z: float | None = None
        self._support_hist = None
        self.phase = "approach"
        self._view = 0
        self._view_steps = 0
        self._view_wait = 0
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
        """The first viewing base pose, nearest the robot's side of the target first, from which
        every viewpoint's IK solves and the robot is clear of the scene."""
        reach = float(self.sim.robot.reach[0])
        sides = [start_side + math.radians(d) for d in (0, 30, -30, 60, -60, 90, -90, 135, -135,
                                                          180)]
        fallback = None
        for side in sides:
            for dist in (reach, 1.2 * reach, 0.85 * reach, 1.4 * reach):
                base = self._base_at(side, dist)
                self._side = side
                views, ok = self._view_joints(base)
                if fallback is None:
                    fallback = (base, side, views)
                if ok and all(self._free(base, q) for q in views):
                    return base, side, views
        return fallback

    def _view_pose(self, k: int) -> np.ndarray:
        """T_world_gripper that puts the gripper camera on viewpoint k looking at p_goal."""
        spa = self.spa
        goal = self.sim.goal()
        n = spa.n_views
        offset = 0.0 if n == 1 else (k / (n - 1) - 0.5) * math.radians(spa.sweep_deg)
        az, el = self._side + offset, math.radians(spa.gaze_elevation_deg)
        eye = goal + spa.gaze_distance * np.array([math.cos(el) * math.cos(az),
                                                   math.cos(el) * math.sin(az), math.sin(el)])
        return look_at(eye, goal) @ self._grip_from_cam

    def _view_joints(self, base) -> tuple[list, bool]:
        """Arm joints of every viewpoint from ``base``, and whether all IK solves converged."""
        q0 = np.asarray(self.sim.robot.arm_home, dtype=float)
        out, ok = [], True
        for k in range(self.spa.n_views):
            q, pos_err, rot_err = self._solve(base, self._view_pose(k), q0)
            ok &= pos_err < 0.03 and rot_err < math.radians(10)
            out.append(q)
            q0 = q
        return out, ok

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

    # -- acting ---------------------------------------------------------------------------------

    def act(self, obs=None, graspability=None) -> np.ndarray:
        """The next action; ``graspability`` is this step's PipelineOutput (unused here: the
        grasps are read from the pipeline's map when planning)."""
        sim = self.sim
        if self.phase == "approach":
            a = self._drive_to(*self.view_base)
            arm, _ = self._arm_towards(self._views[0])
            if a is not None:
                a[3:3 + sim.robot.n_arm] = arm[3:3 + sim.robot.n_arm]
                return a
            self._views, _ = self._view_joints(sim.base_pose())  # where the base stopped
            self.phase = "observe"
        if self.phase == "failed":
            a = np.zeros(sim.action_dim)
            a[-1] = 1.0  # nothing to grasp: end the episode here
            return a
        if self.phase == "observe":
            self._observe_support(obs)
            a, arrived = self._arm_towards(self._views[min(self._view, self.spa.n_views - 1)])
            # a view's steps count once the arm holds it (or after a while, if it never does)
            self._view_wait += 1
            self._view_steps += arrived or self._view_wait > self.spa.max_view_wait
            if self._view_steps >= self.spa.steps_per_view:
                self._view_wait = 0
                self._view += 1
                self._view_steps = 0
            budget_left = sim.config.max_steps - sim.steps
            if self._view < self.spa.n_views and budget_left > 60:
                return a
            grasps = self._candidates(graspability)
            if len(grasps) < self.spa.min_grasps and budget_left > self.spa.replan_budget:
                self._view = 0  # nothing to plan with yet: look again while time allows
                return a
            self.plan_ok = len(grasps) >= self.spa.min_grasps and self._plan(grasps)
            if not self.plan_ok:
                self.phase = "failed"
                return self.act()
            self.phase = "drive"
        return super().act()

