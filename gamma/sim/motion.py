"""Robot motion primitives shared by the planners and the episode-solvability filter.

Inverse kinematics of a robot's arm on a scratch copy of a MuJoCo model (damped least squares,
gamma.sim.ik), grasp and pre-grasp solves, the base poses from which a grasp is tried, and
collision tests of straight joint-space moves. Nothing here knows what a collision is: every
test takes a ``free(base, q) -> bool`` callable, so a privileged planner can check against the
simulator's whole scene (``scene_free``) and an observation-only planner against what its
cameras have seen.

Frames and units: world frame, metres and radians; a base pose is (x, y, yaw); grasp poses are
(4, 4) ``T_world_grasp`` in GraspNet axes (x approach, y closing, z height).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from gamma.sim.ik import dls_twists, rotation_error

#: ``free(base, q) -> bool``: is the robot at base pose (3,) with arm joints (n_arm,) clear?
FreeTest = Callable[[np.ndarray, np.ndarray], bool]


@dataclass(frozen=True)
class MotionConfig:
    """Settings of the grasp solves and the base pose search.

    Attributes:
        finger_reach: how far the finger tips reach past the grasp point, m (grasps whose
            fingers would dig into the support are not tried).
        finger_half_span: half the opened fingers' outer span along closing, m.
        finger_half_height: half a finger's extent along the height axis, m.
        support_margin: least height of the fingers above the support surface, m.
        max_approach_up: grasps whose approach axis has a larger upward (+z) component are
            not tried (from below, through the receptacle).
        pregrasp: stand-off along the approach before the final move, m.
        ik_iters: damped least-squares iterations per IK solve.
        ik_pos_tol: accepted IK position error at the grasp, m (twice this at the pre-grasp).
        ik_rot_tol: accepted IK orientation error at the grasp, rad (twice at the pre-grasp).
        reach_scales: base-to-grasp distances tried, as multiples of the robot's reach.
        n_yaws: base headings tried for a top-down grasp.
        line_samples: samples of a straight joint-space move in its collision test.
    """

    finger_reach: float = 0.02
    finger_half_span: float = 0.05
    finger_half_height: float = 0.015
    support_margin: float = 0.003
    max_approach_up: float = 0.3
    pregrasp: float = 0.08
    ik_iters: int = 150
    ik_pos_tol: float = 0.01
    ik_rot_tol: float = math.radians(4.0)
    reach_scales: tuple[float, ...] = (1.0, 0.85, 1.15, 0.7, 1.3)
    n_yaws: int = 8
    line_samples: int = 8


def wrap_angle(a: float) -> float:
    """An angle wrapped to [-pi, pi), rad."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def pregrasp_pose(T: np.ndarray, standoff: float) -> np.ndarray:
    """(4, 4) the pre-grasp of grasp pose T: ``standoff`` m back along its approach (x) axis."""
    T_pre = np.array(T, dtype=np.float64, copy=True)
    T_pre[:3, 3] = T_pre[:3, 3] - standoff * T_pre[:3, 0]
    return T_pre


def grasp_matrix(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(4, 4) pose from a (3, 3) rotation and a (3,) position."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def base_yaws(T: np.ndarray, start: np.ndarray, n_yaws: int) -> list[float]:
    """Base headings to try for grasp T (4, 4) from a robot starting at ``start`` (x, y, yaw):
    along the approach's horizontal direction, or for a top-down grasp ``n_yaws`` headings,
    the one facing the grasp from the start first."""
    approach, p = T[:3, 0], T[:3, 3]
    horiz = approach[:2]
    if np.linalg.norm(horiz) > 0.3:
        return [math.atan2(horiz[1], horiz[0])]
    y0 = math.atan2(p[1] - start[1], p[0] - start[0])
    yaws = [y0 + j * 2 * math.pi / n_yaws for j in range(n_yaws)]
    yaws.sort(key=lambda y: abs(wrap_angle(y - y0)))
    return yaws


def base_poses(p: np.ndarray, yaw: float, reach, scales) -> list[np.ndarray]:
    """Base poses (x, y, yaw) heading ``yaw`` that put the point ``p`` (3,) at the robot's
    reach (3,) (base frame: forward, lateral) times each of ``scales`` ahead."""
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for dist in reach[0] * np.asarray(scales, dtype=float):
        out.append(np.array([p[0] - (c * dist - s * reach[1]), p[1] - (s * dist + c * reach[1]),
                             wrap_angle(yaw)]))
    return out


class ArmKinematics:
    """The arm's IK and forward kinematics on a scratch MjData of a model holding the robot.

    Args:
        model: a MuJoCo model holding the robot (gamma.sim.model.build_model).
        index: its ModelIndex.
        robot: the RobotSpec.
        config: MotionConfig.
        qpos: (nq,) state the scratch data starts from (other bodies stay there).
    """

    def __init__(self, model, index, robot, config: MotionConfig | None = None, qpos=None):
        self.model, self.index, self.robot = model, index, robot
        self.config = config or MotionConfig()
        self.data = mujoco.MjData(model)
        self._qpos = np.array(self.data.qpos if qpos is None else qpos, dtype=np.float64)
        self._lo = np.asarray(robot.arm_lower, dtype=np.float64)
        self._hi = np.asarray(robot.arm_upper, dtype=np.float64)

    def set_state(self, qpos) -> None:
        """(nq,) the state every later solve starts from (objects, fingers, fixed joints)."""
        self._qpos = np.array(qpos, dtype=np.float64)

    def scratch(self, base, q) -> mujoco.MjData:
        """The scratch data at base pose (x, y, yaw) ``base`` with arm joints ``q``, kinematics
        computed."""
        d, ix = self.data, self.index
        d.qpos[:] = self._qpos
        d.qpos[ix.base_qpos] = base
        d.qpos[ix.arm_qpos] = q
        mujoco.mj_kinematics(self.model, d)
        return d

    def solve(self, base, T_target, q0, iters: int | None = None):
        """Arm joints reaching T_target (4, 4) from ``base``; (q, pos_err m, rot_err rad).

        One solve of ``solve_many``."""
        q, pos_err, rot_err = self.solve_many(np.asarray(base, dtype=np.float64)[None],
                                              np.asarray(T_target, dtype=np.float64)[None],
                                              np.asarray(q0, dtype=np.float64)[None], iters)
        return q[0], float(pos_err[0]), float(rot_err[0])

    def solve_many(self, bases: np.ndarray, T_targets: np.ndarray, q0: np.ndarray,
                   iters: int | None = None):
        """B independent IK solves, stepped together (damped least squares, the site
        Jacobians from MuJoCo one solve at a time, the steps solved as one batch): solve i
        reaches ``T_targets[i]`` from base pose ``bases[i]`` starting at joints ``q0[i]``, and
        stops when its step falls below 1e-5.

        Args:
            bases: (B, 3) base poses (x, y, yaw), m and rad.
            T_targets: (B, 4, 4) target poses ``T_world_ee``.
            q0: (B, n_arm) starting arm joints.
            iters: damped least-squares iterations (None: ``config.ik_iters``).

        Returns:
            (q (B, n_arm), pos_err (B,) m, rot_err (B,) rad) at the solves' last joints.
        """
        m, d, ix = self.model, self.data, self.index
        bases = np.asarray(bases, dtype=np.float64).reshape(-1, 3)
        T_targets = np.asarray(T_targets, dtype=np.float64).reshape(-1, 4, 4)
        q = np.array(q0, dtype=np.float64).reshape(len(bases), -1)
        if not len(bases) == len(T_targets) == len(q):
            raise ValueError(f"bases, T_targets, q0: expected one of each per solve, got "
                             f"{len(bases)}, {len(T_targets)}, {len(q)}")
        site, dof, B = ix.ee_site, ix.arm_dof, len(q)
        T_pos = np.ascontiguousarray(T_targets[:, :3, 3])
        T_rot = np.ascontiguousarray(T_targets[:, :3, :3])
        jacp, jacr = np.zeros((2, B, 3, m.nv))
        xpos, R_now = np.empty((B, 3)), np.empty((B, 3, 3))
        # each (3, n) Jacobian column-major, as MuJoCo's (3, nv) rows indexed by dof give
        # them: the products of dls_twists then round as a single solve's always did
        Jp = np.empty((B, len(dof), 3)).swapaxes(1, 2)
        Jr = np.empty((B, len(dof), 3)).swapaxes(1, 2)
        d.qpos[:] = self._qpos
        active = np.arange(B)
        for _ in range(self.config.ik_iters if iters is None else iters):
            if len(active) == 0:
                break
            for i in active.tolist():
                d.qpos[ix.base_qpos] = bases[i]
                d.qpos[ix.arm_qpos] = q[i]
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                mujoco.mj_jacSite(m, d, jacp[i], jacr[i], site)
                xpos[i] = d.site_xpos[site]
                R_now[i] = d.site_xmat[site].reshape(3, 3)
            if len(active) == B:  # every solve still moving: whole arrays, no copies
                np.take(jacp, dof, axis=2, out=Jp)
                np.take(jacr, dof, axis=2, out=Jr)
                Ja, Jb, dp = Jp, Jr, T_pos - xpos
                drot = rotation_error(T_rot, R_now)
            else:
                Ja = np.empty((len(active), len(dof), 3)).swapaxes(1, 2)
                Jb = np.empty((len(active), len(dof), 3)).swapaxes(1, 2)
                Ja[:], Jb[:] = jacp[active][:, :, dof], jacr[active][:, :, dof]
                dp = T_pos[active] - xpos[active]
                drot = rotation_error(T_rot[active], R_now[active])
            dq = dls_twists(Ja, Jb, dp, drot, damping=0.05, rot_weight=0.3)
            moving = np.abs(dq).max(axis=1) >= 1e-5
            if not moving.all():
                active, dq = active[moving], dq[moving]
            np.clip(dq, -0.3, 0.3, out=dq)
            if len(active) == B:
                q += dq
                np.clip(q, self._lo, self._hi, out=q)
            else:
                q[active] = np.clip(q[active] + dq, self._lo, self._hi)
        pos_err, rot_err = np.empty(len(q)), np.empty(len(q))
        for i in range(len(q)):
            self.scratch(bases[i], q[i])
            pos_err[i] = np.linalg.norm(T_targets[i, :3, 3] - d.site_xpos[site])
            rot_err[i] = np.linalg.norm(rotation_error(T_targets[i, :3, :3],
                                                        d.site_xmat[site].reshape(3, 3)))
        return q, pos_err, rot_err

    def solve_grasp(self, base, T: np.ndarray, T_pre: np.ndarray, seed):
        """Arm joints (q, q_pre) reaching grasp T and pre-grasp T_pre from ``base`` within the
        IK tolerances (twice as loose for the pre-grasp), IK started from ``seed``; or None.
        No collision check."""
        return self.solve_grasps(np.asarray(base, dtype=np.float64)[None], T, T_pre, seed)[0]

    def solve_grasps(self, bases: np.ndarray, T: np.ndarray, T_pre: np.ndarray, seed):
        """``solve_grasp`` of one grasp from each of B base poses (B, 3), solved together:
        a list of B (q, q_pre) or None."""
        cfg = self.config
        bases = np.asarray(bases, dtype=np.float64).reshape(-1, 3)
        B = len(bases)
        seeds = np.broadcast_to(np.asarray(seed, dtype=np.float64), (B, len(self._lo)))
        q, pe, re = self.solve_many(bases, np.broadcast_to(T, (B, 4, 4)), seeds)
        ok = np.flatnonzero((pe <= cfg.ik_pos_tol) & (re <= cfg.ik_rot_tol))
        out: list = [None] * B
        if len(ok) == 0:
            return out
        q_pre, pe2, re2 = self.solve_many(bases[ok], np.broadcast_to(T_pre, (len(ok), 4, 4)),
                                          q[ok])
        for j, i in enumerate(ok):
            if pe2[j] <= 2 * cfg.ik_pos_tol and re2[j] <= 2 * cfg.ik_rot_tol:
                out[i] = (q[i], q_pre[j])
        return out


def line_free(free: FreeTest, base, q0, q1, n: int = 8) -> bool:
    """Is the straight joint-space move q0 -> q1 collision-free from ``base``? Sampled at ``n``
    points after q0 (q1 included)."""
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    return all(free(base, q0 + t * (q1 - q0)) for t in np.linspace(0, 1, n + 1)[1:])


def reachable_from(kin: ArmKinematics, free: FreeTest, T: np.ndarray, bases, seed):
    """The first base pose of ``bases`` from which grasp T (4, 4) and its pre-grasp solve by IK
    with the robot clear at the pre-grasp, at the grasp and along the straight joint move
    between them: (base, q_grasp, q_pre), or None. The IK of every base pose is solved
    together (``ArmKinematics.solve_grasps``), the collision tests in order."""
    if len(bases) == 0:
        return None
    T_pre = pregrasp_pose(T, kin.config.pregrasp)
    for base, solved in zip(bases, kin.solve_grasps(np.stack(bases), T, T_pre, seed)):
        if solved is None:
            continue
        q, q_pre = solved
        if free(base, q_pre) and line_free(free, base, q_pre, q, kin.config.line_samples):
            return base, q, q_pre
    return None


def drive_action(pose, goal, robot, dt: float, pos_tol: float, yaw_tol: float,
                 turn_first: float = 0.15) -> np.ndarray | None:
    """The base command (3,) that drives from ``pose`` towards ``goal`` (both (x, y, yaw)),
    or None once within ``pos_tol`` m and ``yaw_tol`` rad of it.

    Holonomic drive: translate straight at full speed (proportional within one step) while
    turning to the goal heading. Differential drive: turn towards the goal point until within
    ``turn_first`` rad of it, drive with the heading corrected on the way, then turn to the
    goal heading. Fractions of the robot's speed limits, as the action's base part.
    """
    x, y, yaw = (float(v) for v in pose)
    gx, gy, gyaw = (float(v) for v in goal)
    dx, dy = gx - x, gy - y
    dist = math.hypot(dx, dy)
    yaw_err = wrap_angle(gyaw - yaw)
    if dist < pos_tol and abs(yaw_err) < yaw_tol:
        return None
    lin, ang = robot.max_lin_vel * dt, robot.max_ang_vel * dt
    a = np.zeros(3)
    if robot.drive == "holonomic":
        c, s = math.cos(yaw), math.sin(yaw)
        k = 1.0 / max(dist, lin)  # full speed far away, proportional within one step
        a[0], a[1] = (c * dx + s * dy) * k, (-s * dx + c * dy) * k
        a[2] = np.clip(yaw_err / ang, -1, 1)
        return a
    if dist >= pos_tol:
        err = wrap_angle(math.atan2(dy, dx) - yaw)
        if abs(err) <= turn_first:
            a[0] = np.clip(dist / lin, 0, 1)
        a[2] = np.clip(err / ang, -1, 1)
    else:
        a[2] = np.clip(yaw_err / ang, -1, 1)
    return a


def scene_free(sim, data: mujoco.MjData) -> bool:
    """Privileged: is the robot in ``data`` (a scratch state of ``sim.model``, kinematics
    computed) clear of every wall, receptacle, obstacle and non-target object of the
    simulator's scene? Uses the task's own collision test."""
    mujoco.mj_collision(sim.model, data)
    saved = sim.data
    sim.data = data
    try:
        return not sim.colliding()
    finally:
        sim.data = saved


__all__ = ["ArmKinematics", "FreeTest", "MotionConfig", "base_poses", "base_yaws",
           "drive_action", "grasp_matrix", "line_free", "pregrasp_pose",
           "reachable_from", "scene_free", "wrap_angle"]
