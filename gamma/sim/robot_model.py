"""The robot alone on an empty floor: the model a planner may hold of its own body.

An observation-only planner knows its robot (kinematics, collision geometry, cameras) but not
the scene. ``build_robot_model`` compiles the same RobotSpec that gamma.sim.model compiles into
an episode, into a model with nothing else but the floor, indexed the same way (ModelIndex),
so that gamma.sim.motion.ArmKinematics and camera poses work on it unchanged.

``robot_qpos`` is the state the robot holds apart from its base and arm joints (fixed joints at
their values, fingers open), which is what every planning state of that model starts from.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gamma.sim.model import ModelIndex, build_model
from gamma.sim.robots.base import RobotSpec
from gamma.sim.scenes.types import Episode

#: Side of the empty floor, m (the floor plane is the only geom besides the robot, and the
#: robot never collides with it; the size only bounds the third-person view).
EMPTY_ROOM = 20.0


def empty_episode(robot: RobotSpec) -> Episode:
    """An Episode with no walls, receptacles, obstacles or objects, the robot at the origin."""
    return Episode(seed=0, robot=robot.name, cluttered=False,
                   room_size=np.array([EMPTY_ROOM, EMPTY_ROOM]), static=(), receptacles=(),
                   objects=(), target=-1, start=np.zeros(3))


def build_robot_model(robot: RobotSpec) -> tuple[mujoco.MjModel, ModelIndex]:
    """Compile ``robot`` on an empty floor; returns the model and its ModelIndex (whose object
    arrays are empty and whose ``static_geom`` is all False)."""
    return build_model(robot, empty_episode(robot))


def robot_qpos(model: mujoco.MjModel, index: ModelIndex, robot: RobotSpec, base=None,
               q=None) -> np.ndarray:
    """(nq,) the robot at base pose ``base`` (x, y, yaw; default the origin) with arm joints
    ``q`` (default home), fixed joints at their values and the fingers open."""
    qpos = np.array(model.qpos0, dtype=np.float64)
    qpos[index.base_qpos] = np.zeros(3) if base is None else base
    qpos[index.arm_qpos] = robot.arm_home if q is None else q
    qpos[index.fixed_qpos] = index.fixed_values
    qpos[index.finger_qpos] = robot.finger_open
    return qpos


__all__ = ["EMPTY_ROOM", "build_robot_model", "empty_episode", "robot_qpos"]
