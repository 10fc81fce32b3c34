"""The pick task of the paper (Sec. III) on one robot in one generated episode.

``PickSim`` is the plain simulator object (no Gymnasium): ``reset(episode)`` then
``step(action)`` until the episode ends. It holds the task (episode, success tests,
observations, reward); moving the robot is left to its RobotController
(gamma.sim.robot_controller). The Gymnasium wrapper (gamma.sim.env) and the batched
environment (gamma.sim.vector) drive it.

Action, a (3 + n_arm + 1,) float array in [-1, 1] (values outside are clipped):
- ``[0:3]`` base velocity (forward, lateral, yaw rate) as fractions of the robot's
  max_lin_vel / max_ang_vel, integrated over ``control_dt``; a differential-drive robot
  (Fetch) ignores the lateral component. The base never passes through walls, receptacles,
  obstacles or objects: a blocked move is retried sliding along the world x or y axis only,
  then as a pure rotation, else the base stays; every blocked step counts one collision.
- ``[3:3+n_arm]`` residual arm joint increments, fractions of max_joint_step, added to the
  current joint targets and clipped to the joint limits; an arm move that would collide is
  undone (and counted).
- ``[-1]`` the gripper switch: > 0 calls the grasp, which ends the episode; the success
  metrics are measured at that moment, before any motion of that step (as in the paper). A
  call made with the grasp point ``grasp_call_max_distance`` (15 cm, the paper's D_ee) or
  more from p_goal does nothing (the step runs as if the switch were off and
  ``info["grasp_call_ignored"]`` is True), as Habitat's pick action: ending an episode
  anywhere is not an action a policy can use to escape the step penalty.
Episodes also end (truncate) after ``max_steps`` steps, with every success flag False.

Modes:
- ``"kinematic"`` (default, fast): base and arm joints are written to qpos directly, contacts
  come from ``mj_collision``; no dynamics. Contacts of the robot with the *target* neither block
  nor count (the gripper must reach it); objects do not move.
- ``"physics"``: velocity servos drive the base and position servos the arm (gravity
  compensated) for ``control_dt`` per step; objects are dynamic and settle at reset. At the grasp
  call the fingers close, the gripper rises LIFT_HEIGHT by damped least-squares IK and holds
  for LIFT_HOLD_S, and LiftSR is measured (gamma.sim.tasks.success.lift_success).

Observations (dict of float32 arrays, world frame unless stated):
``head_depth``, ``gripper_depth`` (H, W) z-depth in metres (0 = no return);
``head_intrinsics``, ``gripper_intrinsics`` (3, 3); ``head_camera_pose``,
``gripper_camera_pose`` (4, 4) ``T_world_camera`` of the OpenCV optical frames (for
gamma.geometry.camera.depth_to_world_points); ``arm_joints`` (n_arm,) rad; ``base_pose`` (3,)
the base's (x, y, yaw) in the world (odometry), m and rad; ``goal_world`` (3,) p_goal, m (the
target's known location); ``step`` (1,) int32 steps taken so far; ``goal_base`` (3,)
p_goal in the base frame (x forward, z up, origin on the floor under the base joint);
``goal_gripper`` (3,) p_goal in the grasp frame; ``gripper_pose`` (4, 4) ``T_world_grasp``.
``perception_image()`` renders, on request, the gripper camera at a real wrist camera's
resolution for a grasp detector (``PickConfig.perception_size``; the observations' images stay
small for the policy).
Privileged data (object names, target pose, annotated grasps, contacts) is only in ``info``.

Success flags (``info`` of the step that ends an episode): ``gaze_success``,
``grasp_success`` (against the target's feasible grasps, ``feasible_grasps``),
``lift_success`` (physics mode), ``grasp_called``, and ``grasp_match_distance`` (m) and
``grasp_match_angle_deg``, the gripper's errors to the grasp GraspSR matched at the call
(``success.grasp_match``; NaN when it failed), ``gaze_distance`` (m) and ``gaze_angle_deg``,
the gripper camera's errors of the gaze test at the call (NaN without a call), and
``goal_in_gripper``, p_goal in the grasp frame at the call ((3,) m; None without a call), from
which the gaze test of any camera fixed to the gripper follows; every step also reports
``collided``, the running ``collisions`` and ``contact_force`` (physics mode: the largest sum
of the normal forces between the robot and the scene, the target left out, over the step's
physics steps, N; None in kinematic mode, which has no forces, and at the grasp call), and a
truncated episode ``truncated_by_limit``.

Reward: the sparse terms of the paper's Sec. V-B, computed by gamma.rewards.task_reward from
those flags (``PickConfig.reward``: r_success at a call that meets GraspSR by default, r_slack
every step); the observe-to-grasp shaping needs the graspability pipeline's output and is
computed beside it (gamma.rewards.observe_to_grasp_reward), never here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from gamma.geometry.camera import DepthView
from gamma.geometry.rotations import matrix_to_quat
from gamma.geometry.transforms import make_pose
from gamma.rewards import RewardConfig, task_reward
from gamma.sim.depth import DepthConfig, make_cameras
from gamma.sim.model import PHYSICS_TIMESTEP, build_model
from gamma.sim.robot_controller import RobotController
from gamma.sim.robots.base import RobotSpec
from gamma.sim.scenes.types import Episode
from gamma.sim.tasks import success
from gamma.sim.tasks.grasps import GraspSource, lowest_point, mesh_annotation_source, world_grasps
from gamma.sim.tasks.solvable import support_clear

MODES = ("kinematic", "physics")
#: Penetration beyond which a contact counts as a collision, m (MuJoCo contacts start at the
#: geom margins, so tiny positive and negative distances are normal touching).
PENETRATION_TOL = 1e-3


@dataclass(frozen=True)
class PickConfig:
    """Task settings.

    Attributes:
        mode: ``"kinematic"`` (fast default) or ``"physics"``.
        max_steps: step limit per episode; None takes the robot's ``episode_steps``
            (RobotSpec), which is what the evaluation uses.
        control_dt: simulated time per step, s.
        depth: resolution and range of both depth cameras.
        gaze_max_distance: GazeSR distance threshold, m.
        gaze_max_angle_deg: GazeSR angle threshold, degrees.
        grasp_max_distance: GraspSR distance threshold, m.
        grasp_max_angle_deg: GraspSR angle threshold, degrees.
        grasp_symmetric: GraspSR honours the parallel-jaw half-turn symmetry about approach.
        reward: the sparse reward terms (gamma.rewards.RewardConfig; its shaping weights are
            not used here).
        settle_s: physics mode: objects settle this long at reset, s.
        close_s: physics mode: time to close the fingers at the grasp call, s.
        lift_height: physics mode: how far the gripper rises, m.
        lift_s: physics mode: duration of the rise, s.
        hold_s: physics mode: hold time after the rise, s.
        lift_min_gain: LiftSR: least object height gain through the hold, m.
        grasps_in_info: put the target's world-frame annotated grasps in ``info`` at reset.
        grasp_call_max_distance: a grasp call farther than this from p_goal (grasp point to
            target origin, m) is ignored; None lets every call end the episode.
        head_camera: render the head camera; False where nothing reads its image (a policy
            without depth input), which is then all zeros: the rasteriser's cost per step
            halves.
        perception_size: (width, height) of the gripper camera's perception image
            (``PickSim.perception_image``), pixels: the same camera (pose, field of view,
            range) as ``gripper_depth`` at a higher resolution. The default, 448x448 over the
            gripper cameras' 60 degrees, is 0.134 degrees per pixel, close to a RealSense
            D435's depth stream (848x480 over 87x58 degrees: 0.10-0.12): 1.3 mm between
            neighbouring points at 0.5 m, 0.5 mm at 0.2 m (``perception_spacing``).
    """

    mode: str = "kinematic"
    max_steps: int | None = None
    control_dt: float = 0.1
    depth: DepthConfig = field(default_factory=DepthConfig)
    gaze_max_distance: float = success.GAZE_MAX_DISTANCE
    gaze_max_angle_deg: float = success.GAZE_MAX_ANGLE_DEG
    grasp_max_distance: float = success.GRASP_MAX_DISTANCE
    grasp_max_angle_deg: float = success.GRASP_MAX_ANGLE_DEG
    grasp_symmetric: bool = True
    reward: RewardConfig = field(default_factory=RewardConfig)
    settle_s: float = 0.3
    close_s: float = 0.5
    lift_height: float = success.LIFT_HEIGHT
    lift_s: float = 1.0
    hold_s: float = success.LIFT_HOLD_S
    lift_min_gain: float = success.LIFT_MIN_GAIN
    grasps_in_info: bool = False
    grasp_call_max_distance: float | None = 0.15
    head_camera: bool = True
    perception_size: tuple[int, int] = (448, 448)

    def __post_init__(self):
        w, h = self.perception_size
        if w <= 0 or h <= 0:
            raise ValueError(f"perception_size: must be positive, got {w}x{h}")
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {self.mode!r}")
        if self.max_steps is not None and self.max_steps <= 0:
            raise ValueError(f"max_steps: must be positive, got {self.max_steps}")
        if self.control_dt <= 0:
            raise ValueError(f"control_dt: must be positive, got {self.control_dt}")


class PickSim:
    """One robot in one episode at a time.

    Args:
        robot: the robot.
        config: task settings.
        grasp_source: object-frame grasp annotations (default: gamma.perception.annotation).

    Attributes:
        action_dim: 3 + n_arm + 1.
        max_steps: the step limit of an episode (``PickConfig.max_steps`` or the robot's).
        model, data, index: the current episode's MuJoCo model, data and ModelIndex.
        episode: the current Episode.
    """

    def __init__(self, robot: RobotSpec, config: PickConfig | None = None,
                 grasp_source: GraspSource = mesh_annotation_source):
        self.robot = robot
        self.config = config or PickConfig()
        self.grasp_source = grasp_source
        self.action_dim = 3 + robot.n_arm + 1
        self.max_steps = (self.config.max_steps if self.config.max_steps is not None
                          else robot.episode_steps)
        self.episode: Episode | None = None
        self.model = self.data = self.index = None
        #: the reward of a step without a grasp call (r_slack): the same every step
        self._step_reward = float(task_reward(ee_to_goal=[np.inf], grasp_called=[False],
                                              grasp_success=[False], config=self.config.reward)[0])
        self.render_gripper = True
        """Render the gripper camera into the next steps' observations; False leaves their
        ``gripper_depth`` all zeros (for a caller that reads it only on some steps, e.g. a
        grasp detector every 10 steps beside a policy without depth input). A reset's
        observation always renders it."""

    # -- episode ------------------------------------------------------------------------------

    def reset(self, episode: Episode) -> tuple[dict, dict]:
        """Build the episode's model, place the robot at its start, return (obs, info)."""
        self._build(episode)
        if self.config.mode == "physics":
            self.controller.settle(self.config.settle_s)
        self.controller.forward()
        self._start_collision = self._colliding()
        info = self._info()
        if self.config.grasps_in_info:
            info["target_grasps"] = self.target_grasps()
        return self._obs(always_gripper=True), info

    def _build(self, episode: Episode) -> None:
        """The episode's model, data, controller and cameras, the robot at its start, the
        counters at zero (no settling, no kinematics yet)."""
        if episode.robot != self.robot.name:
            raise ValueError(f"episode: generated for robot {episode.robot!r}, "
                             f"this sim runs {self.robot.name!r}")
        self.episode = episode
        self.model, self.index = build_model(self.robot, episode)
        self.data = mujoco.MjData(self.model)
        m, d, ix = self.model, self.data, self.index
        d.qpos[ix.base_qpos] = episode.start
        d.qpos[ix.arm_qpos] = self.robot.arm_home
        d.qpos[ix.fixed_qpos] = ix.fixed_values
        d.qpos[ix.finger_qpos] = self.robot.finger_open
        self.controller = RobotController(self.robot, m, d, ix, self.config.control_dt,
                                          self._colliding, self._scene_contact_force)
        w, h = self.config.perception_size
        grip_cam = (ix.gripper_cam, self.robot.gripper_camera.fovy_deg, ix.gripper_exclude)
        self.head, self.gripper, self._perception = make_cameras(m, [
            (ix.head_cam, self.robot.head_camera.fovy_deg, ix.head_exclude), grip_cam,
            (*grip_cam, replace(self.config.depth, width=w, height=h))], self.config.depth)
        self._raster = self.config.depth.backend == "raster"
        self._target_geoms = ix.object_geom_owner == episode.target
        self._blocking = ix.static_geom | ((ix.object_geom_owner >= 0) & ~self._target_geoms)
        self._gripper_geoms = np.isin(m.geom_bodyid, ix.gripper_bodies)
        self._object_names = tuple(o.name for o in episode.objects)
        f32 = np.float32
        self._intrinsics = (self.head.K.astype(f32), self.gripper.K.astype(f32))
        self._no_image = np.zeros((self.config.depth.height, self.config.depth.width), f32)
        self.steps = 0
        self.collisions = 0
        self.path_length = 0.0
        self._grasps = None
        self._grasps_done = False
        self._feasible = None
        self._infeasible = None
        self.done = False

    def target_grasps(self):
        """World-frame annotated grasps of the target at its current pose (GraspSet or None)."""
        if not self._grasps_done:
            obj = self.episode.target_object
            self._grasps = world_grasps(obj, self.grasp_source, self.target_pose())
            self._grasps_done = True
        return self._grasps

    def feasible_grasps(self):
        """The target's annotated grasps a gripper could execute where it stands: fingers
        clear of its support surface, not approached from below
        (gamma.sim.tasks.solvable.support_clear); world frame, at the pose the target had
        when first asked (GraspSet, possibly empty, or None without annotations). GraspSR is
        measured against these."""
        if self._feasible is None:
            grasps = self.target_grasps()
            if grasps is None:
                return None
            bottom = lowest_point(self.episode.target_object.mesh, self.target_pose())
            self._feasible = grasps[support_clear(grasps, bottom)]
        return self._feasible

    def infeasible_grasps(self):
        """The target's other annotated grasps (``target_grasps`` without ``feasible_grasps``:
        fingers through its support, or approached from below), world frame, at the pose the
        target had when first asked (GraspSet, or None without annotations): what a real
        detector may report on the target but a gripper could not execute."""
        if self._infeasible is None:
            grasps = self.target_grasps()
            if grasps is None:
                return None
            bottom = lowest_point(self.episode.target_object.mesh, self.target_pose())
            self._infeasible = grasps[~support_clear(grasps, bottom)]
        return self._infeasible

    # -- saving and restoring an episode in flight ---------------------------------------------

    def get_state(self) -> dict:
        """What ``set_state`` needs to continue the current episode exactly: MuJoCo's
        integration state (``mj_getState``, mjSTATE_INTEGRATION: time, qpos, qvel, act,
        controls, ...), the arm targets and the episode's counters (plain numpy and Python
        values, picklable; the episode itself is not included)."""
        if self.data is None:
            raise RuntimeError("get_state: call reset() first")
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return {"mujoco": state, "arm_target": self.controller.arm_target.copy(),
                "steps": self.steps, "collisions": self.collisions,
                "path_length": self.path_length, "start_collision": self._start_collision,
                "done": self.done, "render_gripper": self.render_gripper,
                # the target's grasps as first computed (at its pose then)
                "grasps": (self._grasps_done, self._grasps, self._feasible)}

    def set_state(self, episode: Episode, state: dict) -> None:
        """Continue ``episode`` from a ``get_state`` of it: the model is rebuilt from the
        episode (without settling), then its MuJoCo state, the counters and the target's
        grasps as they were computed are restored."""
        self._build(episode)
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        mujoco.mj_setState(self.model, self.data, np.asarray(state["mujoco"]), spec)
        self.controller.arm_target = np.array(state["arm_target"], dtype=np.float64)
        self.steps, self.collisions = int(state["steps"]), int(state["collisions"])
        self.path_length = float(state["path_length"])
        self._start_collision = bool(state["start_collision"])
        self.done = bool(state["done"])
        self.render_gripper = bool(state["render_gripper"])
        if "grasps" in state:  # (a state saved without them: computed again when asked)
            self._grasps_done, self._grasps, self._feasible = state["grasps"]
        self.controller.forward()

    # -- state accessors ----------------------------------------------------------------------

    def base_pose(self) -> np.ndarray:
        """(3,) base (x, y, yaw), world frame, m and rad."""
        return self.data.qpos[self.index.base_qpos].copy()

    def base_frame(self) -> np.ndarray:
        """(4, 4) ``T_world_base`` (origin on the floor under the base joint, x forward)."""
        x, y, yaw = self.data.qpos[self.index.base_qpos].tolist()
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0],
                         [0.0, 0.0, 0.0, 1.0]])

    def gripper_pose(self) -> np.ndarray:
        """(4, 4) ``T_world_grasp`` of the end-effector site (GraspNet axes)."""
        site = self.index.ee_site
        return make_pose(self.data.site_xmat[site].reshape(3, 3), self.data.site_xpos[site])

    def perception_image(self) -> DepthView:
        """The gripper camera's image at ``PickConfig.perception_size`` in the current state:
        the camera of ``gripper_depth`` (same pose and field of view, intrinsics scaled with
        the resolution) at a real wrist camera's density, for a grasp detector.

        Returns:
            DepthView: depth (H, W) float32 z-depth, m (0 = no return); intrinsics (3, 3)
            float32; camera_pose (4, 4) float32 ``T_world_camera`` (OpenCV), as the
            observation's ``gripper_depth``, ``gripper_intrinsics``, ``gripper_camera_pose``.
        """
        if self.data is None:
            raise RuntimeError("perception_image: call reset() first")
        cam, f32 = self._perception, np.float32
        return DepthView(cam.render(self.data), cam.K.astype(f32),
                         cam.pose(self.data).astype(f32))

    def target_pose(self) -> np.ndarray:
        """(4, 4) current ``T_world_object`` of the target."""
        b = self.index.object_body[self.episode.target]
        return make_pose(self.data.xmat[b].reshape(3, 3), self.data.xpos[b])

    def goal(self) -> np.ndarray:
        """(3,) p_goal, the target's current position, world frame, m."""
        return self.data.xpos[self.index.object_body[self.episode.target]].copy()

    def arm_joints(self) -> np.ndarray:
        """(n_arm,) arm joint positions, rad."""
        return self.data.qpos[self.index.arm_qpos].copy()

    def arm_target(self) -> np.ndarray:
        """(n_arm,) current arm joint targets (what the residual actions add to), rad."""
        return self.controller.arm_target.copy()

    def colliding(self) -> bool:
        """Does the robot now penetrate a wall, receptacle, obstacle or non-target object?"""
        return self._colliding()

    # -- stepping -----------------------------------------------------------------------------

    def step(self, action) -> tuple[dict, float, bool, bool, dict]:
        """Advance one control step; returns (obs, reward, terminated, truncated, info)."""
        if self.done:
            raise RuntimeError("step: the episode has ended; call reset first")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (self.action_dim,):
            raise ValueError(f"action: expected shape ({self.action_dim},), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("action: contains NaN or infinite values")
        a = a.clip(-1.0, 1.0)
        self.steps += 1
        goal_body = self.index.object_body[self.episode.target]
        ee_to_goal = float(np.linalg.norm(self.data.site_xpos[self.index.ee_site]
                                          - self.data.xpos[goal_body]))
        limit = self.config.grasp_call_max_distance
        ignored = bool(a[-1] > 0 and limit is not None and ee_to_goal >= limit)
        if a[-1] > 0 and not ignored:
            flags = self._measure_success()
            reward = float(task_reward(ee_to_goal=[ee_to_goal], grasp_called=[True],
                                       grasp_success=[flags["grasp_success"]],
                                       config=self.config.reward)[0])
            self.done = True
            info = self._info()
            info.update(flags, grasp_called=True, truncated_by_limit=False,
                        grasp_call_ignored=False, contact_force=None)
            return self._obs(), reward, True, False, info
        reward = self._step_reward
        bx, by = self.data.qpos[self.index.base_qpos[:2]]
        if self.config.mode == "kinematic":
            collided = self.controller.kinematic_step(a)
        else:
            collided = self.controller.physics_step(a)
        self.collisions += int(collided)
        x, y = self.data.qpos[self.index.base_qpos[:2]]
        self.path_length += float(np.hypot(x - bx, y - by))
        truncated = self.steps >= self.max_steps
        info = self._info()
        info["collided"] = bool(collided)
        info["contact_force"] = (self.controller.step_contact_force
                                 if self.config.mode == "physics" else None)
        info["grasp_call_ignored"] = ignored
        if truncated:
            self.done = True
            info.update(self._failed_flags(), grasp_called=False, truncated_by_limit=True)
        return self._obs(), reward, False, truncated, info

    # -- geometry -----------------------------------------------------------------------------

    def _robot_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(K, 2) geom pairs and (K,) distances of contacts that involve the robot."""
        n = self.data.ncon
        if n == 0:
            return np.zeros((0, 2), int), np.zeros(0)
        geom = self.data.contact.geom[:n]
        dist = self.data.contact.dist[:n]
        rob = self.index.robot_geom[geom]
        keep = rob[:, 0] ^ rob[:, 1]
        return geom[keep], dist[keep]

    def _colliding(self) -> bool:
        """Does the robot penetrate a wall, receptacle, obstacle or non-target object?"""
        n = self.data.ncon
        if n == 0:
            return False
        dist = self.data.contact.dist[:n]
        deep = dist < -PENETRATION_TOL
        if not deep.any():  # touching only: nothing blocks
            return False
        geom = self.data.contact.geom[:n][deep]
        rob = self.index.robot_geom[geom]
        keep = rob[:, 0] ^ rob[:, 1]
        other = np.where(rob[:, 0], geom[:, 1], geom[:, 0])
        return bool((self._blocking[other] & keep).any())

    def _scene_contact_force(self) -> float:
        """Sum of the normal forces of the robot's contacts with the scene (walls,
        receptacles, obstacles, non-target objects; the target is left out: holding it is no
        collision), N (mujoco.mj_contactForce)."""
        n = self.data.ncon
        if n == 0:
            return 0.0
        geom = self.data.contact.geom[:n]
        rob = self.index.robot_geom[geom]
        other = np.where(rob[:, 0], geom[:, 1], geom[:, 0])
        keep = (rob[:, 0] ^ rob[:, 1]) & ~self._target_geoms[other]
        total, force = 0.0, np.zeros(6)
        for i in np.flatnonzero(keep):
            mujoco.mj_contactForce(self.model, self.data, int(i), force)
            total += abs(float(force[0]))
        return total

    def _target_in_gripper_contact(self) -> bool:
        n = self.data.ncon
        if n == 0:
            return False
        geom = self.data.contact.geom[:n]
        grip = self._gripper_geoms[geom]
        tgt = self._target_geoms[geom]
        return bool(((grip[:, 0] & tgt[:, 1]) | (grip[:, 1] & tgt[:, 0])).any())

    # -- success ------------------------------------------------------------------------------

    def _failed_flags(self) -> dict:
        flags = {"gaze_success": False, "grasp_success": False,
                 "grasp_match_distance": math.nan, "grasp_match_angle_deg": math.nan,
                 "gaze_distance": math.nan, "gaze_angle_deg": math.nan,
                 "goal_in_gripper": None}
        if self.config.mode == "physics":
            flags["lift_success"] = False
        flags["grasps_available"] = self._grasps is not None if self._grasps_done else None
        return flags

    def _measure_success(self) -> dict:
        cfg = self.config
        cam = self.gripper.pose(self.data)
        goal = self.goal()
        gaze_d, gaze_a = success.gaze_errors(cam[None, :3, 3], cam[None, :3, 2], goal[None])
        gaze = success.gaze_passes(gaze_d, gaze_a, cfg.gaze_max_distance,
                                   cfg.gaze_max_angle_deg)[0]
        grasps = self.feasible_grasps()
        T = self.gripper_pose()
        distance = angle = math.nan
        if grasps is not None and len(grasps):
            d, a = success.grasp_match(
                T[None, :3, 3], matrix_to_quat(T[:3, :3])[None], grasps.positions[None],
                grasps.quaternions[None], max_distance=cfg.grasp_max_distance,
                max_angle_deg=cfg.grasp_max_angle_deg, symmetric=cfg.grasp_symmetric)
            distance, angle = float(d[0]), float(a[0])
        flags = {"gaze_success": bool(gaze), "grasp_success": not math.isnan(distance),
                 "grasp_match_distance": distance, "grasp_match_angle_deg": angle,
                 "gaze_distance": float(gaze_d[0]),
                 "gaze_angle_deg": math.degrees(float(gaze_a[0])),
                 # p_goal in the grasp frame at the call: the gaze test of any camera fixed
                 # to the gripper follows from it (gamma.sim.tasks.gaze_mounts)
                 "goal_in_gripper": T[:3, :3].T @ (goal - T[:3, 3]),
                 "grasps_available": grasps is not None}
        if cfg.mode == "physics":
            flags["lift_success"] = self._lift_check()
        return flags

    def _lift_check(self) -> bool:
        """Close, rise lift_height, hold; LiftSR over the hold window."""
        m, d, cfg = self.model, self.data, self.config
        z0 = self.goal()[2]
        self.controller.close_and_lift(cfg.close_s, cfg.lift_height, cfg.lift_s)
        gains, contact = [], []
        n_hold = round(cfg.hold_s / PHYSICS_TIMESTEP)
        for i in range(n_hold):
            mujoco.mj_step(m, d)
            if i % 25 == 24:
                gains.append(self.goal()[2] - z0)
                contact.append(self._target_in_gripper_contact())
        self.controller.forward()
        return bool(success.lift_success(np.array([gains]), np.array([contact]),
                                         cfg.lift_min_gain)[0])

    # -- observation --------------------------------------------------------------------------

    def _obs(self, always_gripper: bool = False) -> dict:
        d = self.data
        T_grip = self.gripper_pose()
        goal = self.goal()
        T_base = self.base_frame()
        goal_base = T_base[:3, :3].T @ (goal - T_base[:3, 3])
        goal_grip = T_grip[:3, :3].T @ (goal - T_grip[:3, 3])
        f32 = np.float32
        head = self.head.render(d) if self.config.head_camera else self._no_image.copy()
        if not (self.render_gripper or always_gripper):
            grip = self._no_image.copy()
        elif self.config.head_camera and self._raster:
            grip = self.gripper.render(d, update=False)  # the head's render placed the scene
        else:
            grip = self.gripper.render(d)
        return {
            "head_depth": head,
            "gripper_depth": grip,
            "head_intrinsics": self._intrinsics[0].copy(),
            "gripper_intrinsics": self._intrinsics[1].copy(),
            "head_camera_pose": self.head.pose(d).astype(f32),
            "gripper_camera_pose": self.gripper.pose(d).astype(f32),
            "arm_joints": self.arm_joints().astype(f32),
            "base_pose": self.base_pose().astype(f32),
            "goal_world": goal.astype(f32),
            "step": np.array([self.steps], dtype=np.int32),
            "goal_base": goal_base.astype(f32),
            "goal_gripper": goal_grip.astype(f32),
            "gripper_pose": T_grip.astype(f32),
        }

    def _info(self) -> dict:
        ep = self.episode
        return {
            "seed": ep.seed,
            "cluttered": ep.cluttered,
            "target_name": ep.target_object.name,
            "target_kind": ep.target_object.kind,
            "target_pose": self.target_pose(),
            "base_pose": self.base_pose(),
            "steps": self.steps,
            "collisions": self.collisions,
            "path_length": self.path_length,
            "start_in_collision": self._start_collision,
            "object_names": self._object_names,
            "robot_contacts": len(self._robot_contacts()[1]),
            "target_in_gripper_contact": self._target_in_gripper_contact(),
        }
