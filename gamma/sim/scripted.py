"""The privileged scripted policy: drive to a base pose from which an annotated grasp is
reachable, then move the arm there by inverse kinematics and call the grasp.

It reads privileged state (the target's world-frame grasps, the base pose) from the PickSim,
and acts only through the normal action vector, so its GazeSR / GraspSR / LiftSR check the
environment and metrics and give an upper reference for learned policies.

Plan (at reset):
1. candidate grasps: the target's grasps whose approach does not point upwards, best score
   first (at most ``ScriptedConfig.max_candidates``);
2. for each, a base pose that puts the grasp at the robot's comfortable reach (base yaw along
   the approach's horizontal direction; for a top-down grasp several headings, the one facing
   from the start first; a few distances); keep the first whose grasp and pre-grasp
   (``pregrasp`` m back along the approach) IK solve (damped least squares, gamma.sim.ik) to
   within tolerance with the robot clear of everything but the target at the pre-grasp.
Execution: drive (turn then go, differential; straight, holonomic) to a staging pose behind the
base goal, turn there, drive straight to the goal; then move the arm to the pre-grasp and the
grasp along straight joint-space lines (one common scale per step, within the action's joint
step), refining the IK from the current base pose every step (closed loop: the base drifts in
physics mode), wait for the servos to settle (physics mode), call the grasp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from gamma.sim.ik import dls_step, rotation_error
from gamma.sim.tasks.grasps import clear_of_support, lowest_point
from gamma.sim.tasks.pick import PickSim


@dataclass(frozen=True)
class ScriptedConfig:
    """Scripted policy settings.

    Attributes:
        max_candidates: grasps tried when planning.
        finger_reach: how far the finger tips reach past the grasp point, m (prefilter of
            grasps whose fingers would dig into the support).
        finger_half_span: half the opened fingers' outer span along closing, m.
        finger_half_height: half a finger's extent along the height axis, m.
        pregrasp: stand-off along the approach before the final move, m.
        staging: the base first goes up to this far behind its goal pose (less where that
            spot is not free) and turns there, so the final approach is a straight drive (a
            turn next to a receptacle would swing the arm into it), m.
        base_tol: base position tolerance before the arm moves, m.
        yaw_tol: base heading tolerance, rad.
        ik_iters: damped least-squares iterations per IK solve.
        ik_pos_tol: accepted IK position error, m.
        ik_rot_tol: accepted IK orientation error, rad.
        joint_tol: joint-target error at which a waypoint counts as reached, rad.
        settle_tol: largest joint lag behind the target before moving on (physics mode), rad.
        track_iters: IK iterations per step refining the arm goal from the current base pose.
        reach_scales: base-to-grasp distances tried, as multiples of the robot's reach.
        n_yaws: base headings tried for a top-down grasp.
    """

    max_candidates: int = 24
    finger_reach: float = 0.02
    finger_half_span: float = 0.05
    finger_half_height: float = 0.015
    pregrasp: float = 0.08
    staging: float = 0.5
    base_tol: float = 0.04
    yaw_tol: float = 0.05
    ik_iters: int = 150
    ik_pos_tol: float = 0.01
    ik_rot_tol: float = math.radians(4.0)
    joint_tol: float = 2e-3
    settle_tol: float = 0.01
    track_iters: int = 5
    reach_scales: tuple[float, ...] = (1.0, 0.85, 1.15, 0.7, 1.3)
    n_yaws: int = 8


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class ScriptedPolicy:
    """Privileged scripted pick policy for one PickSim.

    Args:
        sim: the simulator (after ``reset``).
        config: settings.

    Attributes:
        plan_ok: True when a reachable grasp and base pose were found.
    """

    def __init__(self, sim: PickSim, config: ScriptedConfig | None = None, plan: bool = True):
        self.sim, self.cfg = sim, config or ScriptedConfig()
        self._ik_data = mujoco.MjData(sim.model)
        # plan=False: a subclass plans later, from grasps of its own (gamma.baselines)
        self.plan_ok = self._plan() if plan else False
        self.phase = "drive"
        self._staged = False

    # -- IK on a scratch copy ---------------------------------------------------------------

    def _solve(self, base, T_target, q0, iters: int | None = None):
        """Arm joints reaching T_target (4, 4) from base (x, y, yaw); (q, pos_err, rot_err)."""
        sim, m, d = self.sim, self.sim.model, self._ik_data
        ix = sim.index
        d.qpos[:] = sim.data.qpos
        d.qpos[ix.base_qpos] = base
        q = np.array(q0, float)
        lo, hi = np.asarray(sim.robot.arm_lower), np.asarray(sim.robot.arm_upper)
        for _ in range(self.cfg.ik_iters if iters is None else iters):
            d.qpos[ix.arm_qpos] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            dq = dls_step(m, d, ix.ee_site, ix.arm_dof, T_target[:3, 3], T_target[:3, :3],
                          damping=0.05, rot_weight=0.3)
            if np.abs(dq).max() < 1e-5:
                break
            q = np.clip(q + np.clip(dq, -0.3, 0.3), lo, hi)
        d.qpos[ix.arm_qpos] = q
        mujoco.mj_kinematics(m, d)
        pos_err = float(np.linalg.norm(T_target[:3, 3] - d.site_xpos[ix.ee_site]))
        rot_err = float(np.linalg.norm(rotation_error(T_target[:3, :3],
                                                      d.site_xmat[ix.ee_site].reshape(3, 3))))
        return q, pos_err, rot_err

    def _scratch(self, base, q) -> mujoco.MjData:
        """The scratch MjData with the current state, the base at (x, y, yaw) ``base`` and the
        arm at joints ``q``, kinematics computed."""
        sim, d = self.sim, self._ik_data
        d.qpos[:] = sim.data.qpos
        d.qpos[sim.index.base_qpos] = base
        d.qpos[sim.index.arm_qpos] = q
        mujoco.mj_kinematics(sim.model, d)
        return d

    def _free(self, base, q) -> bool:
        """Is the robot at base (x, y, yaw) with arm joints q clear of everything but the
        target?"""
        sim, d = self.sim, self._scratch(base, q)
        mujoco.mj_collision(sim.model, d)
        saved = sim.data
        sim.data = d  # reuse the task's collision test on the scratch state
        try:
            return not sim.colliding()
        finally:
            sim.data = saved

    # -- planning ---------------------------------------------------------------------------

    def _plan(self, grasps=None) -> bool:
        """Choose a grasp of ``grasps`` (world frame; default: the target's annotated grasps)
        and a base pose from which it is reachable."""
        sim, cfg = self.sim, self.cfg
        grasps = sim.target_grasps() if grasps is None else grasps
        self.target_q = self.pre_q = None
        if grasps is None or len(grasps) == 0:
            return False
        R = grasps.rotations
        start = sim.base_pose()
        # not from below (unreachable over a receptacle), fingers clear of the support; best
        # scores first, then a spread over the rest so that the candidates differ
        ok = np.flatnonzero((R[:, 2, 0] <= 0.3) & self._clear_of_support(grasps))
        ok = ok[np.argsort(-grasps.scores[ok], kind="stable")]
        half = cfg.max_candidates // 2
        rest = ok[half:]
        spread = rest[np.linspace(0, len(rest) - 1, min(len(rest), cfg.max_candidates - half))
                      .astype(int)] if len(rest) else rest
        fallback = None
        for k in [*ok[:half], *spread]:
            approach = R[k][:, 0]
            p = grasps.positions[k]
            horiz = approach[:2]
            if np.linalg.norm(horiz) > 0.3:
                yaws = [math.atan2(horiz[1], horiz[0])]
            else:  # top-down: any heading; try the one facing from the start first
                y0 = math.atan2(p[1] - start[1], p[0] - start[0])
                yaws = [y0 + j * 2 * math.pi / cfg.n_yaws for j in range(cfg.n_yaws)]
                yaws.sort(key=lambda y: abs(_wrap(y - y0)))
            T = np.eye(4)
            T[:3, :3] = R[k]
            T[:3, 3] = p
            plan = self._try_grasp(T, yaws)
            if plan is None:
                continue
            fallback = fallback or plan
            if self._path_free(plan[0], sim.base_pose()):
                self._adopt(plan)
                return True
        if fallback is not None:  # reachable, but the straight drive there bumps into things
            self._adopt(fallback)
            return True
        return False

    def _adopt(self, plan) -> None:
        (self.staging_pose, self.base_goal, self.T_grasp, self.T_pre, self.target_q,
         self.pre_q) = plan

    def _path_free(self, stage, start) -> bool:
        """Is the straight drive (turn, go, turn) from ``start`` to ``stage`` collision-free
        with the arm at home? Sampled every 10 cm and every ~0.3 rad."""
        home = self.sim.robot.arm_home
        d = stage[:2] - start[:2]
        heading = math.atan2(d[1], d[0]) if np.linalg.norm(d) > 1e-6 else start[2]
        for y0, y1 in ((start[2], heading),):
            for y in np.linspace(y0, y0 + _wrap(y1 - y0), 6):
                if not self._free(np.array([start[0], start[1], y]), home):
                    return False
        n = max(2, int(np.linalg.norm(d) / 0.1) + 1)
        for t in np.linspace(0.0, 1.0, n):
            xy = start[:2] + t * d
            if not self._free(np.array([xy[0], xy[1], heading]), home):
                return False
        for y in np.linspace(heading, heading + _wrap(stage[2] - heading), 6):
            if not self._free(np.array([stage[0], stage[1], y]), home):
                return False
        return True

    def _clear_of_support(self, grasps) -> np.ndarray:
        """(N,) bool: the lowest finger corner of each grasp stays above the target's bottom
        (its support surface), for fingers of ScriptedConfig.finger_* size."""
        cfg = self.cfg
        bottom = lowest_point(self.sim.episode.target_object.mesh, self.sim.target_pose())
        return clear_of_support(grasps, bottom, 0.003, cfg.finger_reach, cfg.finger_half_span,
                                cfg.finger_half_height)

    def _ik_seed(self) -> np.ndarray:
        """Arm joints the grasp IK starts from (the home pose; subclasses that plan with the
        arm elsewhere start from where it is, for a solution near it)."""
        return np.asarray(self.sim.robot.arm_home, dtype=np.float64)

    def _pregrasp_pose(self, T: np.ndarray) -> np.ndarray:
        """(4, 4) the pre-grasp of grasp pose T: ``pregrasp`` m back along its approach."""
        T_pre = T.copy()
        T_pre[:3, 3] = T[:3, 3] - self.cfg.pregrasp * T[:3, 0]
        return T_pre

    def _solve_grasp(self, base, T: np.ndarray, T_pre: np.ndarray):
        """Arm joints (q, q_pre) reaching grasp T and pre-grasp T_pre from ``base`` within the
        IK tolerances (twice as loose for the pre-grasp), or None. No collision check."""
        cfg = self.cfg
        q, pe, re = self._solve(base, T, self._ik_seed())
        if pe > cfg.ik_pos_tol or re > cfg.ik_rot_tol:
            return None
        q_pre, pe2, re2 = self._solve(base, T_pre, q)
        if pe2 > 2 * cfg.ik_pos_tol or re2 > 2 * cfg.ik_rot_tol:
            return None
        return q, q_pre

    def _try_grasp(self, T: np.ndarray, yaws):
        """A base pose (one of ``yaws``, a few distances) from which grasp T is reachable:
        (staging pose, base goal, T_grasp, T_pre, q_grasp, q_pre), or None."""
        sim, cfg = self.sim, self.cfg
        reach = np.asarray(sim.robot.reach)
        p = T[:3, 3]
        T_pre = self._pregrasp_pose(T)
        for yaw in yaws:
            c, s = math.cos(yaw), math.sin(yaw)
            for dist in reach[0] * np.asarray(cfg.reach_scales):
                base = np.array([p[0] - (c * dist - s * reach[1]),
                                 p[1] - (s * dist + c * reach[1]), _wrap(yaw)])
                solved = self._solve_grasp(base, T, T_pre)
                if solved is None:
                    continue
                q, q_pre = solved
                # the robot at the pre-grasp and at the grasp must be collision-free (the
                # target may be touched)
                if not (self._free(base, q_pre) and self._free(base, q)):
                    continue
                # the longest staging run-up whose start is free (robot in its home pose)
                heading = np.array([c, s])
                for run_up in (cfg.staging, cfg.staging / 2, 0.0):
                    stage = np.array([*(base[:2] - run_up * heading), base[2]])
                    if run_up == 0.0 or self._free(stage, sim.robot.arm_home):
                        break
                return stage, base, T, T_pre, q, q_pre
        return None

    # -- acting -----------------------------------------------------------------------------

    def _drive(self) -> np.ndarray:
        """Towards the staging pose, then the base goal; None once the goal is reached."""
        gx, gy, gyaw = self.base_goal
        if self._staged:
            return self._drive_to(gx, gy, gyaw)
        sx, sy, _ = self.staging_pose
        a = self._drive_to(sx, sy, gyaw, tol_scale=2.0)
        if a is None:
            self._staged = True
            return self._drive_to(gx, gy, gyaw)
        return a

    def _drive_to(self, gx, gy, gyaw, tol_scale: float = 1.0) -> np.ndarray:
        sim, cfg, r = self.sim, self.cfg, self.sim.robot
        x, y, yaw = sim.base_pose()
        dt = sim.config.control_dt
        a = np.zeros(sim.action_dim)
        a[-1] = -1.0
        dx, dy = gx - x, gy - y
        dist = math.hypot(dx, dy)
        if dist < cfg.base_tol * tol_scale and abs(_wrap(gyaw - yaw)) < cfg.yaw_tol * tol_scale:
            return None
        lin = r.max_lin_vel * dt
        ang = r.max_ang_vel * dt
        if r.drive == "holonomic":
            c, s = math.cos(yaw), math.sin(yaw)
            k = 1.0 / max(dist, lin)  # full speed far away, proportional within one step
            a[0], a[1] = (c * dx + s * dy) * k, (-s * dx + c * dy) * k
            a[2] = np.clip(_wrap(gyaw - yaw) / ang, -1, 1)
            return a
        # differential: turn towards the goal point, drive, then turn to the final heading
        if dist >= cfg.base_tol * tol_scale:
            heading = math.atan2(dy, dx)
            err = _wrap(heading - yaw)
            if abs(err) > 0.15:
                a[2] = np.clip(err / ang, -1, 1)
            else:
                a[0] = np.clip(dist / lin, 0, 1)
                a[2] = np.clip(err / ang, -1, 1)
        else:
            a[2] = np.clip(_wrap(gyaw - yaw) / ang, -1, 1)
        return a

    def _arm_towards(self, q_goal) -> tuple[np.ndarray, bool]:
        sim = self.sim
        err = q_goal - sim.arm_target()
        a = np.zeros(sim.action_dim)
        a[-1] = -1.0
        # one common scale for all joints: a straight line in joint space, not per-joint
        # clipping (which bends the path and can sweep the gripper into the support)
        scaled = err / sim.robot.max_joint_step
        a[3:3 + sim.robot.n_arm] = scaled / max(1.0, float(np.abs(scaled).max()))
        # physics mode: the servos lag behind their targets; wait until the joints settle
        lag = np.abs(q_goal - sim.arm_joints()).max()
        return a, bool(np.abs(err).max() < self.cfg.joint_tol and lag < self.cfg.settle_tol)

    def act(self) -> np.ndarray:
        """The next (A,) action."""
        sim = self.sim
        if not self.plan_ok:
            a = np.zeros(sim.action_dim)
            a[-1] = 1.0  # nothing reachable: end the episode at once
            return a
        if self.phase == "drive":
            a = self._drive()
            if a is not None:
                return a
            base = sim.base_pose()  # re-solve where the base actually stopped
            self.pre_q, _, _ = self._solve(base, self.T_pre, self.pre_q)
            self.target_q, _, _ = self._solve(base, self.T_grasp, self.pre_q)
            self.phase = "pregrasp"
        # closed loop: refine the IK from the base pose as it is now (physics-mode drift)
        base = sim.base_pose()
        if self.phase == "pregrasp":
            self.pre_q, _, _ = self._solve(base, self.T_pre, self.pre_q, self.cfg.track_iters)
            a, done = self._arm_towards(self.pre_q)
            if not done:
                return a
            self.phase = "grasp"
        self.target_q, _, _ = self._solve(base, self.T_grasp, self.target_q, self.cfg.track_iters)
        a, done = self._arm_towards(self.target_q)
        if done or sim.steps >= sim.max_steps - 2:
            a[:] = 0.0
            a[-1] = 1.0
        return a


def run_scripted_episode(sim: PickSim, episode, config: ScriptedConfig | None = None,
                         frames: list | None = None) -> dict:
    """Run one episode with the scripted policy; returns the final info dict (with ``plan_ok``).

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
            return info


def evaluate(robot: str, kind: str, n: int, mode: str = "kinematic",
             grasps: str = "annotation") -> dict:
    """The scripted policy on the first ``n`` episodes of an evaluation set.

    Args:
        robot: ``"fetch"`` or ``"b1z1"``.
        kind: ``"noncluttered"`` or ``"cluttered"``.
        n: number of episodes (from the start of the set).
        mode: ``"kinematic"`` or ``"physics"`` (LiftSR only in physics mode).
        grasps: ``"annotation"`` (gamma.perception.annotation) or ``"analytic"`` (the
            analytic stand-in, gamma.sim.tasks.grasps.analytic_grasps).

    Returns:
        dict with the set name, n, GazeSR, GraspSR, LiftSR (or None), plan rate, mean steps,
        mean collisions, mean path length, and the episodes that raised (counted as failures).
    """
    from gamma.sim.episodes import eval_episode, eval_set_name
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.grasps import analytic_grasps, mesh_annotation_source
    from gamma.sim.tasks.pick import PickConfig

    source = {"annotation": mesh_annotation_source, "analytic": analytic_grasps}[grasps]
    sim = PickSim(get_robot(robot), PickConfig(mode=mode), source)
    rows, errors = [], []
    for i in range(n):
        try:
            rows.append(run_scripted_episode(sim, eval_episode(robot, kind, i)))
        except (MemoryError, RuntimeError) as err:  # e.g. an annotation that ran out of memory
            errors.append(f"episode {i}: {type(err).__name__}: {err}")
            rows.append({"steps": 0, "collisions": 0, "path_length": 0.0})  # counts as failed

    def rate(key):
        return float(np.mean([bool(r.get(key)) for r in rows]))

    return {
        "set": eval_set_name(robot, kind, n), "mode": mode, "grasps": grasps, "n": n,
        "GazeSR": rate("gaze_success"), "GraspSR": rate("grasp_success"),
        "LiftSR": rate("lift_success") if mode == "physics" else None,
        "planned": rate("plan_ok"),
        "steps": float(np.mean([r["steps"] for r in rows])),
        "collisions": float(np.mean([r["collisions"] for r in rows])),
        "path_length": float(np.mean([r["path_length"] for r in rows])),
        "errors": errors,
    }


if __name__ == "__main__":
    import argparse
    import json

    parser = argparse.ArgumentParser(description="scripted policy on an evaluation subset")
    parser.add_argument("--robot", default="b1z1", choices=["fetch", "b1z1"])
    parser.add_argument("--kind", default="noncluttered", choices=["noncluttered", "cluttered"])
    parser.add_argument("--n", type=int, default=50)
    parser.add_argument("--mode", default="kinematic", choices=["kinematic", "physics"])
    parser.add_argument("--grasps", default="annotation", choices=["annotation", "analytic"])
    a = parser.parse_args()
    print(json.dumps(evaluate(a.robot, a.kind, a.n, a.mode, a.grasps)), flush=True)
