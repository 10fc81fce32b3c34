"""The robot description every robot module fills in, and the conventions it must follow.

A robot module builds its MJCF ``<body>`` tree (one root body carrying three planar joints
``base_x``, ``base_y`` (slide, world axes) and ``base_yaw`` (hinge about world z)) and fills in a
``RobotSpec``: joint names, limits, home pose, end-effector site, two cameras. The task code
(gamma.sim.tasks) only reads the spec, so adding a robot touches no task code.

Conventions a robot must follow:
- the end-effector site ``ee_site`` uses the GraspNet grasp axes of gamma.grasps.GraspSet:
  x = approach (palm towards object), y = closing (finger motion), z = height; its origin is the
  grasp point between the finger pads, 2 cm behind the finger tips (GraspNet's default grasp
  depth, gamma.grasps.GripperModel), so gripper poses compare directly with annotated grasps;
- cameras are MuJoCo cameras (look along -z, y up); the task converts their poses to OpenCV
  optical frames with ``OPENGL_TO_OPENCV``;
- collision classes are set by ``finish_robot_body`` (robot geoms collide with the scene and the
  objects, never with themselves or the floor; all robot geoms are in geom group 1).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

#: Names of the three planar base joints every robot carries (x, y slides; yaw hinge).
BASE_JOINTS = ("base_x", "base_y", "base_yaw")

#: Collision bits. A pair collides when (contype_a & conaffinity_b) or (contype_b & conaffinity_a).
#: static scene (walls, receptacles, obstacles): contype 1, conaffinity 2 -> meets robot, objects;
#: floor: 4/4 -> meets objects only; robot: 2/1 -> meets static and objects, not itself;
#: objects: 7/7 -> meet everything.
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
STATIC_CONTYPE, STATIC_CONAFFINITY = 1, 2
FLOOR_CONTYPE, FLOOR_CONAFFINITY = 4, 4
OBJECT_CONTYPE, OBJECT_CONAFFINITY = 7, 7
#: Geom groups: 0 scene and objects, 1 robot (depth rays can include or skip the robot).
SCENE_GROUP, ROBOT_GROUP = 0, 1


@dataclass(frozen=True)
class CameraSpec:
    """A depth camera mounted on the robot.

    Attributes:
        name: MuJoCo camera name in the robot's MJCF.
        fovy_deg: vertical field of view in degrees (square pixels; see intrinsics_from_fov).
        exclude_body: name of the body the camera sits inside; depth rays skip it (a ray that
            starts inside a mesh would otherwise hit the housing).
    """

    name: str
    fovy_deg: float
    exclude_body: str


@dataclass(frozen=True)
class RobotSpec:
    """Everything the task needs to know about a mobile manipulator.

    Attributes:
        name: short id used in env ids (``fetch``, ``b1z1``).
        drive: ``"differential"`` (no lateral velocity) or ``"holonomic"``.
        body_xml: MJCF of the root body (with BASE_JOINTS), as a string.
        assets_xml: MJCF ``<asset>`` children (meshes, materials).
        defaults_xml: MJCF ``<default>`` children.
        contact_xml: MJCF ``<contact>`` children (exclusions).
        meshdir: directory for mesh files referenced by ``assets_xml``, or None.
        arm_joints: names of the controlled arm joints, base to wrist.
        arm_lower: (n_arm,) lower joint limits, rad (unlimited joints get +-pi).
        arm_upper: (n_arm,) upper joint limits, rad.
        arm_home: (n_arm,) home configuration, rad.
        fixed_joints: joints held at a constant value (torso, head), name -> value (m or rad).
        finger_joints: finger joint names.
        finger_open: qpos of each finger joint when open.
        finger_closed: qpos target of each finger joint when closing (physics mode).
        ee_site: site with the GraspNet grasp frame (see module docstring).
        gripper_body: body of the gripper palm (its contacts count as gripper contacts).
        head_camera: head depth camera.
        gripper_camera: gripper (arm) depth camera.
        base_radius: radius of a disk that covers the robot's footprint in the home pose (arm
            included), m; spawn poses keep it clear of static geometry.
        base_height: height of the planar-joint body origin above the floor, m.
        max_lin_vel: base linear speed at action 1, m/s.
        max_ang_vel: base yaw rate at action 1, rad/s.
        max_joint_step: largest arm joint increment per control step, rad (action 1).
        arm_kp: position-servo stiffness of arm and fixed joints in physics mode, N m/rad.
        finger_kp: position-servo stiffness of finger joints in physics mode, N/m.
        reach: (3,) a comfortable end-effector target in the base frame, m, used by the
            scripted policy to pick a base pose (x forward, z up).
        episode_steps: the pick task's step limit for this robot (PickConfig.max_steps).
        support_heights: (min, max) heights of the receptacle tops that episodes for this
            robot are drawn with, m (within the arm's reach over a receptacle).
    """

    name: str
    drive: str
    body_xml: str
    assets_xml: str
    defaults_xml: str
    contact_xml: str
    meshdir: str | None
    arm_joints: tuple[str, ...]
    arm_lower: tuple[float, ...]
    arm_upper: tuple[float, ...]
    arm_home: tuple[float, ...]
    fixed_joints: dict[str, float]
    finger_joints: tuple[str, ...]
    finger_open: tuple[float, ...]
    finger_closed: tuple[float, ...]
    ee_site: str
    gripper_body: str
    head_camera: CameraSpec
    gripper_camera: CameraSpec
    base_radius: float
    base_height: float
    max_lin_vel: float
    max_ang_vel: float
    max_joint_step: float
    arm_kp: float
    finger_kp: float
    reach: tuple[float, float, float] = field(default=(0.6, 0.0, 0.8))
    episode_steps: int = 300
    support_heights: tuple[float, float] = (0.4, 1.1)

    def __post_init__(self):
        if self.drive not in ("differential", "holonomic"):
            raise ValueError(f"drive: expected 'differential' or 'holonomic', got {self.drive!r}")
        n = len(self.arm_joints)
        for name in ("arm_lower", "arm_upper", "arm_home"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name}: expected {n} values, got {len(getattr(self, name))}")
        lo, hi, home = map(np.asarray, (self.arm_lower, self.arm_upper, self.arm_home))
        if np.any(lo >= hi) or np.any(home < lo) or np.any(home > hi):
            raise ValueError("arm_home: must lie within arm_lower < arm_upper")
        if not (len(self.finger_joints) == len(self.finger_open) == len(self.finger_closed)):
            raise ValueError("finger_open, finger_closed: one value per finger joint")

    @property
    def n_arm(self) -> int:
        """Number of controlled arm joints."""
        return len(self.arm_joints)


def finish_robot_body(root: ET.Element) -> str:
    """Give every geom of a robot body tree the robot collision class and group; serialise.

    Args:
        root: the robot's root ``<body>`` element (modified in place).

    Returns:
        The body as an MJCF string.
    """
    for geom in root.iter("geom"):
        geom.set("contype", str(ROBOT_CONTYPE))
        geom.set("conaffinity", str(ROBOT_CONAFFINITY))
        geom.set("group", str(ROBOT_GROUP))
    for body in root.iter("body"):
        body.set("gravcomp", "1")  # physics mode: servos hold the arm without sagging
    return ET.tostring(root, encoding="unicode")


def planar_base_joints_xml() -> str:
    """The three planar base joints (damping keeps physics-mode velocity servos stable)."""
    return ('<joint name="base_x" type="slide" axis="1 0 0" damping="0" armature="1"/>'
            '<joint name="base_y" type="slide" axis="0 1 0" damping="0" armature="1"/>'
            '<joint name="base_yaw" type="hinge" axis="0 0 1" damping="0" armature="1"/>')
