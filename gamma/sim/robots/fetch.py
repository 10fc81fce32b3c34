"""Fetch (7-DoF arm, torso, head, parallel gripper) as a differential-drive mobile manipulator.

The links, inertias and meshes are the MJCF and STL files that the ``gymnasium-robotics``
PyPI package carries (MIT licence, ``gymnasium_robotics/envs/assets/fetch/robot.xml`` and
``assets/stls/fetch``); the package's Python code is never imported (it pulls rendering
dependencies), only its data directory is located. Changes made here:

- the mocap body, its weld and the three free slides of the base are replaced by the planar
  base joints ``base_x``, ``base_y``, ``base_yaw`` (gamma.sim.robots.base); the base is
  commanded by forward speed and yaw rate only (differential drive, no lateral motion);
- torso lift and head pan/tilt are held fixed (FETCH_TORSO, FETCH_HEAD_TILT);
- the roll joints that have no limit in the MJCF (upper arm, forearm, wrist) are limited to
  +-pi for action clipping; the forearm's passive spring is removed; the finger joints get
  armature 1 and damping 100 (instead of 100 and 1000) so that they close in ~0.2 s;
- an ``ee_site`` is added between the finger pads, FETCH_GRASP_X ahead of the gripper link
  origin, so that the finger tips reach 2 cm (GraspNet's default grasp depth, the convention
  of gamma.grasps.GripperModel) past it; the gripper link's axes already are GraspNet's
  (x forward = approach, y = finger motion = closing, z = height);
- a gripper depth camera is added 10 cm behind and 4.5 cm above the pads, tilted so that its
  optical axis passes through the grasp point (the real Fetch has none; the paper's Habitat
  Fetch carries one on the gripper), and the head camera keeps the model's
  ``head_camera_rgb`` pose.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import xml.etree.ElementTree as ET
from pathlib import Path

from gamma.sim.robots.base import CameraSpec, RobotSpec, finish_robot_body, planar_base_joints_xml

#: Grasp point on the gripper link's x axis, m: the pads span x in [-0.0385, 0.0385].
FETCH_GRASP_X = 0.0385 - 0.02
#: Torso lift height held during the episode, m (joint range 0.0386-0.3861).
FETCH_TORSO = 0.30
#: Head tilt held during the episode, rad (positive looks down; joint range -0.76..1.45).
FETCH_HEAD_TILT = 0.70
#: Arm joints, base to wrist.
FETCH_ARM_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "upperarm_roll_joint",
                    "elbow_flex_joint", "forearm_roll_joint", "wrist_flex_joint",
                    "wrist_roll_joint")
#: Home arm pose, rad: Habitat 2.0's Fetch ``arm_init_params`` (gripper ahead of the base,
#: the gripper camera looking forward and down).
FETCH_ARM_HOME = (-0.45, -1.08, 0.1, 0.935, -0.001, 1.573, 0.005)


def fetch_asset_dir() -> Path:
    """Directory of the Fetch MJCF inside the installed ``gymnasium_robotics`` package.

    Raises:
        ImportError: if ``gymnasium-robotics`` is not installed (``pip install --no-deps
            gymnasium-robotics`` is enough: only its data files are used).
    """
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("the Fetch robot needs the gymnasium-robotics package's MJCF assets: "
                          "pip install --no-deps gymnasium-robotics")
    return Path(next(iter(spec.submodule_search_locations))) / "envs" / "assets"


def _strip_prefix(root: ET.Element) -> None:
    """Drop the ``robot0:`` prefix from every name so task code uses plain names."""
    for el in root.iter():
        for key in ("name", "mesh", "material", "class", "childclass", "body1", "body2"):
            value = el.get(key)
            if value is not None and value.startswith("robot0:"):
                el.set(key, value[len("robot0:"):])


@functools.lru_cache(maxsize=1)
def fetch() -> RobotSpec:
    """The Fetch RobotSpec (built once from the gymnasium-robotics MJCF)."""
    assets = fetch_asset_dir()
    robot = ET.parse(assets / "fetch" / "robot.xml").getroot()
    shared = ET.parse(assets / "fetch" / "shared.xml").getroot()
    _strip_prefix(robot)
    _strip_prefix(shared)

    base = robot.find("./body[@name='base_link']")
    base.set("pos", "0 0 0")
    for joint in base.findall("joint"):
        base.remove(joint)
    for i, joint in enumerate(ET.fromstring(f"<b>{planar_base_joints_xml()}</b>")):
        base.insert(i, joint)
    base.remove(base.find("./body[@name='external_camera_body_0']"))

    joints = {j.get("name"): j for j in base.iter("joint")}
    for name in ("upperarm_roll_joint", "forearm_roll_joint", "wrist_roll_joint"):
        joints[name].set("limited", "true")
        joints[name].set("range", f"{-math.pi} {math.pi}")
    joints["forearm_roll_joint"].set("stiffness", "0")
    for name in ("r_gripper_finger_joint", "l_gripper_finger_joint"):
        # the package's fingers (armature 100, damping 1000) take over a second to close
        joints[name].set("armature", "1")
        joints[name].set("damping", "100")
    joints["head_tilt_joint"].attrib.pop("ref")  # qpos then is the tilt itself

    gripper = next(b for b in base.iter("body") if b.get("name") == "gripper_link")
    ET.SubElement(gripper, "site", name="ee_site", pos=f"{FETCH_GRASP_X} 0 0", size="0.005",
                  rgba="1 0 0 0", group="3")
    # Camera behind and above the pads, its optical axis through the grasp point (tilted
    # down about the closing axis). MuJoCo cameras look along their -z:
    # camera x = -y_gripper, camera y (image up) = (sin t, 0, cos t) in the gripper frame.
    tilt = math.atan2(0.045, 0.10 + FETCH_GRASP_X)
    ET.SubElement(gripper, "camera", name="gripper_depth", pos="-0.10 0 0.045",
                  xyaxes=f"0 -1 0 {math.sin(tilt):.6f} 0 {math.cos(tilt):.6f}", fovy="60")
    head_cam = next(c for c in base.iter("camera") if c.get("name") == "head_camera_rgb")
    head_cam.set("fovy", "50")

    limits = {n: tuple(float(v) for v in joints[n].get("range").split()) for n in FETCH_ARM_JOINTS}
    mesh_assets = [ET.tostring(el, encoding="unicode") for el in shared.find("asset")
                   if el.tag in ("mesh", "material")]
    defaults = "".join(ET.tostring(el, encoding="unicode") for el in shared.find("default"))
    return RobotSpec(
        name="fetch",
        drive="differential",
        body_xml=finish_robot_body(base),
        assets_xml="".join(mesh_assets),
        defaults_xml=defaults,
        contact_xml="",
        meshdir=str(assets / "stls" / "fetch"),
        arm_joints=FETCH_ARM_JOINTS,
        arm_lower=tuple(limits[n][0] for n in FETCH_ARM_JOINTS),
        arm_upper=tuple(limits[n][1] for n in FETCH_ARM_JOINTS),
        arm_home=FETCH_ARM_HOME,
        fixed_joints={"torso_lift_joint": FETCH_TORSO, "head_pan_joint": 0.0,
                      "head_tilt_joint": FETCH_HEAD_TILT},
        finger_joints=("r_gripper_finger_joint", "l_gripper_finger_joint"),
        finger_open=(0.045, 0.045),
        finger_closed=(0.0, 0.0),
        ee_site="ee_site",
        gripper_body="gripper_link",
        head_camera=CameraSpec("head_camera_rgb", 50.0, "head_tilt_link"),
        gripper_camera=CameraSpec("gripper_depth", 60.0, "gripper_link"),
        base_radius=0.72,  # the arm at home reaches 0.68 m from the base centre
        base_height=0.0,
        max_lin_vel=0.5,
        max_ang_vel=1.0,
        max_joint_step=0.025,  # the paper's public code: Fetch 7 joints at +-0.025 rad per step
        arm_kp=3000.0,
        finger_kp=20000.0,
        reach=(0.75, 0.0, 0.85),
        episode_steps=300,
        support_heights=(0.4, 1.1),
    )
