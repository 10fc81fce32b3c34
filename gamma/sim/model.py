"""Compile a robot (RobotSpec) and an Episode into one MuJoCo model, and index it.

The model holds: a floor, the episode's static geoms (walls, receptacles, obstacles), one free
body per object, the robot, a third-person camera, and actuators for physics mode (velocity
servos on the planar base joints, position servos on arm, fixed and finger joints). Kinematic
mode ignores the actuators and writes qpos directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from gamma.sim.robots.base import (
    BASE_JOINTS,
    FLOOR_CONAFFINITY,
    FLOOR_CONTYPE,
    OBJECT_CONAFFINITY,
    OBJECT_CONTYPE,
    SCENE_GROUP,
    STATIC_CONAFFINITY,
    STATIC_CONTYPE,
    RobotSpec,
)
from gamma.sim.scenes.types import Episode, StaticGeom

#: Physics time step, s.
PHYSICS_TIMESTEP = 0.002


def _f(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.ravel(values))


def _yaw_quat_str(yaw: float) -> str:
    return _f([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _static_xml(g: StaticGeom, name: str) -> str:
    size = g.size if g.type == "box" else g.size[:2]
    return (f'<geom name="{name}" type="{g.type}" pos="{_f(g.pos)}" size="{_f(size)}" '
            f'quat="{_yaw_quat_str(g.yaw)}" rgba="{_f(g.rgba)}" contype="{STATIC_CONTYPE}" '
            f'conaffinity="{STATIC_CONAFFINITY}" group="{SCENE_GROUP}"/>')


def episode_xml(robot: RobotSpec, episode: Episode) -> str:
    """The MJCF text of ``robot`` in ``episode`` (robot at its start pose via qpos, not here)."""
    assets, objects = [robot.assets_xml], []
    for o in episode.objects:
        geoms = []
        for j, p in enumerate(o.parts):
            common = (f'name="{o.name}_g{j}" pos="{_f(p.pos)}" quat="{_f(p.quat)}" '
                      f'rgba="{_f(o.rgba)}" contype="{OBJECT_CONTYPE}" '
                      f'conaffinity="{OBJECT_CONAFFINITY}" group="{SCENE_GROUP}" '
                      'friction="1.0 0.01 0.001" condim="4"')
            if p.type == "mesh":
                assets.append(f'<mesh name="{o.name}_m{j}" vertex="{_f(p.vertices)}"/>')
                geoms.append(f'<geom type="mesh" mesh="{o.name}_m{j}" {common}/>')
            else:
                n = {"box": 3, "cylinder": 2, "capsule": 2, "sphere": 1}[p.type]
                geoms.append(f'<geom type="{p.type}" size="{_f(p.size[:n])}" {common}/>')
        objects.append(f'<body name="{o.name}" pos="{_f(o.pos)}" quat="{_f(o.quat)}">'
                       f'<freejoint name="{o.name}_joint"/>'
                       f'<inertial pos="0 0 0" mass="{o.mass:.6g}" '
                       f'diaginertia="{_f([o.mass * 2e-3] * 3)}"/>{"".join(geoms)}</body>')
    static = [_static_xml(g, f"static{i}") for i, g in enumerate(episode.all_static())]
    X, Y = episode.room_size
    acts = [f'<velocity name="act_{j}" joint="{j}" kv="{kv}"/>'
            for j, kv in zip(BASE_JOINTS, (2000, 2000, 500))]
    for j in (*robot.arm_joints, *robot.fixed_joints):
        acts.append(f'<position name="act_{j}" joint="{j}" kp="{robot.arm_kp}" '
                    f'kv="{robot.arm_kp / 20}"/>')
    for j in robot.finger_joints:
        acts.append(f'<position name="act_{j}" joint="{j}" kp="{robot.finger_kp}" '
                    f'forcerange="-60 60"/>')
    meshdir = f'meshdir="{robot.meshdir}"' if robot.meshdir else ""
    # the fingers move together, as a parallel-jaw gripper's linkage makes them
    f0 = robot.finger_joints[0]
    equality = "".join(f'<joint joint1="{f}" joint2="{f0}" polycoef="0 1 0 0 0"/>'
                       for f in robot.finger_joints[1:])
    return f"""<mujoco model="gamma_pick_{robot.name}">
<compiler angle="radian" autolimits="true" {meshdir}/>
<option timestep="{PHYSICS_TIMESTEP}" integrator="implicitfast" cone="elliptic" impratio="10"
 noslip_iterations="4"/>
<visual><global offwidth="640" offheight="480"/><quality shadowsize="0"/></visual>
<default>{robot.defaults_xml}</default>
<asset>{"".join(assets)}</asset>
<worldbody>
<light pos="{X / 2} {Y / 2} 3" dir="0 0 -1" directional="true"/>
<geom name="floor" type="plane" size="{X} {Y} 0.1" pos="{X / 2} {Y / 2} 0" rgba="0.4 0.4 0.42 1"
 contype="{FLOOR_CONTYPE}" conaffinity="{FLOOR_CONAFFINITY}" group="{SCENE_GROUP}"/>
{"".join(static)}
{"".join(objects)}
{robot.body_xml}
</worldbody>
<contact>{robot.contact_xml}</contact>
<equality>{equality}</equality>
<actuator>{"".join(acts)}</actuator>
</mujoco>"""


@dataclass
class ModelIndex:
    """Addresses into a compiled model (all int arrays index qpos/qvel/ctrl/geoms/bodies).

    Attributes:
        base_qpos: (3,) qpos addresses of base_x, base_y, base_yaw.
        base_dof: (3,) dof addresses of the base joints.
        arm_qpos: (n_arm,) qpos addresses of the arm joints.
        arm_dof: (n_arm,) dof addresses of the arm joints.
        fixed_qpos: qpos addresses of the fixed joints; fixed_values their values.
        finger_qpos: qpos addresses of the finger joints.
        base_ctrl, arm_ctrl, fixed_ctrl, finger_ctrl: actuator indices.
        ee_site: site id of the grasp frame.
        head_cam, gripper_cam: camera ids; head_exclude, gripper_exclude: excluded body ids.
        robot_geom: (ngeom,) bool, geom belongs to the robot.
        static_geom: (ngeom,) bool, wall / receptacle / obstacle geom.
        object_geom_owner: (ngeom,) int, object index owning the geom, -1 otherwise.
        object_body: (n_objects,) body ids; object_qpos: (n_objects,) freejoint qpos addresses.
        gripper_bodies: body ids of the gripper palm and fingers.
    """

    base_qpos: np.ndarray
    base_dof: np.ndarray
    arm_qpos: np.ndarray
    arm_dof: np.ndarray
    fixed_qpos: np.ndarray
    fixed_values: np.ndarray
    finger_qpos: np.ndarray
    base_ctrl: np.ndarray
    arm_ctrl: np.ndarray
    fixed_ctrl: np.ndarray
    finger_ctrl: np.ndarray
    ee_site: int
    head_cam: int
    gripper_cam: int
    head_exclude: int
    gripper_exclude: int
    robot_geom: np.ndarray
    static_geom: np.ndarray
    object_geom_owner: np.ndarray
    object_body: np.ndarray
    object_qpos: np.ndarray
    gripper_bodies: np.ndarray


def _id(model, kind, name) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"model has no {kind.name} named {name!r}")
    return i


def index_model(model: mujoco.MjModel, robot: RobotSpec, episode: Episode) -> ModelIndex:
    """Resolve every name the task uses into model addresses."""
    J, A = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR
    jq = lambda names: np.array([model.jnt_qposadr[_id(model, J, n)] for n in names], int)  # noqa: E731
    jd = lambda names: np.array([model.jnt_dofadr[_id(model, J, n)] for n in names], int)  # noqa: E731
    act = lambda names: np.array([_id(model, A, f"act_{n}") for n in names], int)  # noqa: E731
    B = mujoco.mjtObj.mjOBJ_BODY
    root = _id(model, B, model.body(model.jnt_bodyid[_id(model, J, BASE_JOINTS[0])]).name)
    robot_body = np.zeros(model.nbody, bool)
    for b in range(model.nbody):  # bodies are ordered parent-first
        robot_body[b] = b == root or (b > 0 and robot_body[model.body_parentid[b]])
    object_body = np.array([_id(model, B, o.name) for o in episode.objects], int)
    owner = np.full(model.ngeom, -1, int)
    for i, b in enumerate(object_body):
        owner[model.geom_bodyid == b] = i
    static = np.array([model.geom(g).name.startswith("static") for g in range(model.ngeom)])
    gripper_root = _id(model, B, robot.gripper_body)
    gripper = [b for b in range(model.nbody) if b == gripper_root
               or model.body_parentid[b] == gripper_root]
    C = mujoco.mjtObj.mjOBJ_CAMERA
    return ModelIndex(
        base_qpos=jq(BASE_JOINTS), base_dof=jd(BASE_JOINTS),
        arm_qpos=jq(robot.arm_joints), arm_dof=jd(robot.arm_joints),
        fixed_qpos=jq(robot.fixed_joints), fixed_values=np.array(list(robot.fixed_joints.values())),
        finger_qpos=jq(robot.finger_joints),
        base_ctrl=act(BASE_JOINTS), arm_ctrl=act(robot.arm_joints),
        fixed_ctrl=act(robot.fixed_joints), finger_ctrl=act(robot.finger_joints),
        ee_site=_id(model, mujoco.mjtObj.mjOBJ_SITE, robot.ee_site),
        head_cam=_id(model, C, robot.head_camera.name),
        gripper_cam=_id(model, C, robot.gripper_camera.name),
        head_exclude=_id(model, B, robot.head_camera.exclude_body),
        gripper_exclude=_id(model, B, robot.gripper_camera.exclude_body),
        robot_geom=robot_body[model.geom_bodyid], static_geom=static,
        object_geom_owner=owner, object_body=object_body,
        object_qpos=np.array([model.jnt_qposadr[_id(model, J, f"{o.name}_joint")]
                              for o in episode.objects], int),
        gripper_bodies=np.array(gripper, int),
    )


def build_model(robot: RobotSpec, episode: Episode) -> tuple[mujoco.MjModel, ModelIndex]:
    """Compile ``robot`` in ``episode``; returns the model and its index."""
    model = mujoco.MjModel.from_xml_string(episode_xml(robot, episode))
    return model, index_model(model, robot, episode)
