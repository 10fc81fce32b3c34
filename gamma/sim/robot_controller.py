"""How the pick task's action moves a robot in one episode's MuJoCo model.

``RobotController`` owns the robot's actuation: the kinematic base model (``integrate_base``,
also the planners' model of the base), the collision-resolved kinematic step, the servo step of
physics mode, and the close-and-lift motion of the grasp test. It knows nothing of the task:
what counts as a collision is the task's ``colliding()`` callable, evaluated on the same
``MjData``.

Action layout (gamma.sim.tasks.pick): ``[0:3]`` base (forward, lateral, yaw rate) as fractions
of the robot's max_lin_vel / max_ang_vel; ``[3:3+n_arm]`` arm joint increments as fractions of
max_joint_step; the gripper switch is the task's. Frames and units: world frame, metres,
radians, seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

from gamma.sim.ik import dls_step
from gamma.sim.model import PHYSICS_TIMESTEP, ModelIndex
from gamma.sim.robots.base import RobotSpec

#: Physics steps between IK updates of the lift (50 Hz at PHYSICS_TIMESTEP = 2 ms).
LIFT_IK_EVERY = 10


def base_velocity(action, robot: RobotSpec) -> tuple[float, float, float]:
    """(forward, lateral, yaw rate) in the base frame, m/s and rad/s, of an action whose first
    three entries are the base command as fractions of the robot's speed limits (in [-1, 1]);
    a differential drive has no lateral velocity."""
    v_fwd = action[0] * robot.max_lin_vel
    v_lat = 0.0 if robot.drive == "differential" else action[1] * robot.max_lin_vel
    return v_fwd, v_lat, action[2] * robot.max_ang_vel


def integrate_base(pose, action, robot: RobotSpec, dt: float) -> np.ndarray:
    """The base pose after one control step of the kinematic base model.

    Args:
        pose: (3,) base (x, y, yaw), world frame, m and rad.
        action: (>= 3,) action whose first three entries are the base command (forward,
            lateral, yaw rate) as fractions of the robot's max_lin_vel / max_ang_vel, clipped
            to [-1, 1]; a differential drive ignores the lateral one.
        robot: the RobotSpec (drive, speed limits).
        dt: control step, s.

    Returns:
        (3,) the new pose; the heading is not wrapped. The displacement is taken along the
        midpoint heading (exact for constant-curvature arcs to O(dt^3)).
    """
    # on Python floats: the same values as numpy's clip and products, at a tenth of the cost
    v_fwd, v_lat, w = base_velocity([min(max(float(v), -1.0), 1.0) for v in action[:3]],
                                    robot)
    x, y, yaw = (float(v) for v in pose)
    mid = yaw + 0.5 * w * dt
    c, s = math.cos(mid), math.sin(mid)
    return np.array([x + (v_fwd * c - v_lat * s) * dt, y + (v_fwd * s + v_lat * c) * dt,
                     yaw + w * dt])


class RobotController:
    """Moves one robot in one episode's model.

    Args:
        robot: the RobotSpec.
        model, data, index: the episode's MuJoCo model, data and ModelIndex.
        control_dt: simulated time per control step, s.
        colliding: ``() -> bool``, the task's test of the robot against the scene on ``data``
            as it stands (after ``forward``).

    Attributes:
        arm_target: (n_arm,) current arm joint targets, rad (what arm actions add to, and the
            arm servos' set points in physics mode).
    """

    def __init__(self, robot: RobotSpec, model: mujoco.MjModel, data: mujoco.MjData,
                 index: ModelIndex, control_dt: float, colliding: Callable[[], bool],
                 contact_force: Callable[[], float] | None = None):
        self.robot, self.model, self.data, self.index = robot, model, data, index
        self.control_dt = control_dt
        self.colliding = colliding
        self.contact_force = contact_force
        self.step_contact_force = math.nan
        """Physics mode: the largest ``contact_force()`` over the physics steps of the last
        ``physics_step``, N (NaN before one, or without ``contact_force``)."""
        self.arm_target = np.array(robot.arm_home, dtype=np.float64)
        self._lo = np.asarray(robot.arm_lower)
        self._hi = np.asarray(robot.arm_upper)

    def forward(self) -> None:
        """Positions, camera poses and contacts of the current qpos (no dynamics)."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        mujoco.mj_collision(m, d)

    def _arm_step(self, a: np.ndarray) -> np.ndarray:
        # minimum / maximum: np.clip's values, without its dispatch (a third of the step's
        # Python time)
        step = np.minimum(np.maximum(a[3:3 + self.robot.n_arm], -1.0), 1.0)
        return np.minimum(np.maximum(self.arm_target + step * self.robot.max_joint_step,
                                     self._lo), self._hi)

    def kinematic_step(self, a: np.ndarray) -> bool:
        """Write the base and arm of action ``a`` (clipped to [-1, 1]) into qpos; returns
        whether the move was blocked.

        A move that collides is resolved base first: the base slides along world x or y only,
        then turns in place, else stays; then the arm move is tried and undone if it collides.
        """
        d, ix = self.data, self.index
        old_base = d.qpos[ix.base_qpos].copy()
        old_arm = self.arm_target.copy()
        new_base = integrate_base(old_base, a, self.robot, self.control_dt)
        new_arm = self._arm_step(a)
        d.qpos[ix.base_qpos] = new_base
        d.qpos[ix.arm_qpos] = new_arm
        self.forward()
        if not self.colliding():
            self.arm_target = new_arm
            return False
        d.qpos[ix.arm_qpos] = old_arm
        candidates = ([new_base[0], new_base[1], new_base[2]],
                      [new_base[0], old_base[1], new_base[2]],
                      [old_base[0], new_base[1], new_base[2]],
                      [old_base[0], old_base[1], new_base[2]], old_base)
        for cand in candidates:
            d.qpos[ix.base_qpos] = cand
            self.forward()
            if not self.colliding():
                break
        d.qpos[ix.arm_qpos] = new_arm
        self.forward()
        if self.colliding():
            d.qpos[ix.arm_qpos] = old_arm
            self.forward()
        else:
            self.arm_target = new_arm
        return True

    def set_ctrl(self, base_vel_world, fingers=None) -> None:
        """Servo set points: base velocity (3,) world (vx, vy, yaw rate), m/s and rad/s; the
        arm at ``arm_target``; fingers open unless ``fingers`` (their joint targets)."""
        d, ix = self.data, self.index
        d.ctrl[ix.base_ctrl] = base_vel_world
        d.ctrl[ix.arm_ctrl] = self.arm_target
        d.ctrl[ix.fixed_ctrl] = ix.fixed_values
        d.ctrl[ix.finger_ctrl] = self.robot.finger_open if fingers is None else fingers

    def settle(self, seconds: float) -> None:
        """Physics mode: hold the robot still while the objects settle for ``seconds``."""
        self.set_ctrl(np.zeros(3))
        mujoco.mj_forward(self.model, self.data)
        for _ in range(round(seconds / PHYSICS_TIMESTEP)):
            mujoco.mj_step(self.model, self.data)

    def physics_step(self, a: np.ndarray) -> bool:
        """Drive the servos with action ``a`` for one control step; returns whether the robot
        collided at any physics step of it."""
        self.arm_target = self._arm_step(a)
        yaw = self.data.qpos[self.index.base_qpos[2]]
        v_fwd, v_lat, w = base_velocity(a, self.robot)
        c, s = math.cos(yaw), math.sin(yaw)
        self.set_ctrl(np.array([v_fwd * c - v_lat * s, v_fwd * s + v_lat * c, w]))
        collided, force = False, 0.0
        for _ in range(max(1, round(self.control_dt / PHYSICS_TIMESTEP))):
            mujoco.mj_step(self.model, self.data)
            collided = collided or self.colliding()
            if self.contact_force is not None:
                force = max(force, self.contact_force())
        self.step_contact_force = force if self.contact_force is not None else math.nan
        self.forward()
        return collided

    def close_and_lift(self, close_s: float, lift_height: float, lift_s: float) -> None:
        """Physics mode: close the fingers for ``close_s`` s, then raise the gripper by
        ``lift_height`` m over ``lift_s`` s at its orientation, by damped least-squares IK
        (gamma.sim.ik.dls_step) on the arm servos' targets, the base held."""
        m, d, ix = self.model, self.data, self.index
        hold, closed = np.zeros(3), np.asarray(self.robot.finger_closed)
        for _ in range(round(close_s / PHYSICS_TIMESTEP)):
            self.set_ctrl(hold, closed)
            mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)
        start_p = d.site_xpos[ix.ee_site].copy()
        start_R = d.site_xmat[ix.ee_site].reshape(3, 3).copy()
        n_lift = max(1, round(lift_s / PHYSICS_TIMESTEP))
        for i in range(0, n_lift, LIFT_IK_EVERY):
            frac = min(1.0, (i + LIFT_IK_EVERY) / n_lift)
            target = start_p + np.array([0.0, 0.0, lift_height * frac])
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            dq = dls_step(m, d, ix.ee_site, ix.arm_dof, target, start_R)
            self.arm_target = np.clip(d.qpos[ix.arm_qpos] + dq, self._lo, self._hi)
            for _ in range(LIFT_IK_EVERY):
                self.set_ctrl(hold, closed)
                mujoco.mj_step(m, d)


__all__ = ["LIFT_IK_EVERY", "RobotController", "base_velocity", "integrate_base"]
