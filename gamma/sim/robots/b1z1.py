"""Unitree B1 quadruped with a Unitree Z1 arm: holonomic base, legs fixed, simple geometry.

No model of either robot ships with a PyPI package, so this one is built from published
numbers, with boxes and capsules instead of meshes (the paper's Habitat setup also keeps
the legs fixed and moves the base holonomically).

Sources of the numbers:
- B1 body: Unitree's B1 product specification, standing size 1126 x 467 x 636 mm
  (length x width x height) and about 50 kg. The trunk here is a 0.90 x 0.32 x 0.16 m box
  whose top is at 0.58 m; the legs are fixed bent capsules (thigh and calf 0.35 m each, the
  lengths of Unitree's b1_description URDF) ending on the floor, so the overall size matches
  the specification. The legs are not actuated.
- Z1 arm: the joint offsets, axes and limits of Unitree's ``z1_description`` URDF (unitree_ros,
  also in MuJoCo Menagerie's ``unitree_z1``): link01 +0.0585 z, link02 +0.045 z, link03
  -0.35 x, link04 (+0.218 x, +0.057 z), link05 +0.07 x, link06 +0.0492 x, gripper stator
  +0.051 x; axes z, y, y, y, z, x; limits +-150 deg, [0, 170] deg, [-165, 0] deg, +-87 deg,
  +-77 deg, +-160 deg. Home pose: Menagerie's ``home`` keyframe (0, 0.785, -0.261, -0.523,
  0, 0) rad. The Z1 weighs 4.3 kg and reaches 0.74 m (Unitree Z1 specification).
- Gripper: Unitree's Z1 gripper has one moving jaw; this model uses a symmetric parallel
  jaw (two slides, 8 cm maximal opening) so that the grasp frame is centred like GraspNet's.
  Pads span 0.09 to 0.14 m beyond link06's origin; the grasp point lies between them 2 cm
  behind the tips (GraspNet's default grasp depth), at 0.12 m.
- Cameras: a head camera at the front of the trunk tilted 25 deg down (B1 carries front
  depth cameras there) and a gripper camera 5 cm above the wrist whose optical axis passes
  through the grasp point (30 deg below the approach axis).
The Z1 is mounted on the trunk top, 0.2 m ahead of its centre.
"""

from __future__ import annotations

import functools
import math

from gamma.sim.robots.base import CameraSpec, RobotSpec, planar_base_joints_xml

#: Trunk half sizes (x, y, z), m, and trunk centre height, m.
B1_TRUNK_HALF = (0.45, 0.16, 0.08)
B1_TRUNK_Z = 0.50
#: Thigh and calf length, m.
B1_LEG = 0.35
#: Z1 mount on the trunk top, base frame, m.
Z1_MOUNT = (0.20, 0.0, B1_TRUNK_Z + B1_TRUNK_HALF[2])
Z1_JOINTS = tuple(f"z1_joint{i}" for i in range(1, 7))
Z1_LOWER = (-2.6179939, 0.0, -2.8797933, -1.5184364, -1.3439035, -2.7925268)
Z1_UPPER = (2.6179939, 2.9670597, 0.0, 1.5184364, 1.3439035, 2.7925268)
Z1_HOME = (0.0, 0.785, -0.261, -0.523, 0.0, 0.0)
#: Grasp point on link06's x axis, m (finger tips at 0.14).
Z1_GRASP_X = 0.12
#: Head camera tilt below the horizon, rad.
B1_HEAD_TILT = math.radians(25.0)


def _leg_xml(sx: int, sy: int) -> str:
    hx, hy = 0.33 * sx, (B1_TRUNK_HALF[1] + 0.03) * sy
    hip_z = B1_TRUNK_Z - 0.02
    # a knee behind the hip, foot under the hip: a bent standing leg
    foot_z = 0.025
    dz = hip_z - foot_z
    knee_x = hx - 0.5 * math.sqrt(max(4 * B1_LEG**2 - dz**2, 0.0)) * 0.9
    knee_z = foot_z + dz / 2
    return (f'<geom type="capsule" size="0.035" fromto="{hx} {hy} {hip_z} {knee_x} {hy} '
            f'{knee_z}" rgba="0.15 0.15 0.15 1"/>'
            f'<geom type="capsule" size="0.025" fromto="{knee_x} {hy} {knee_z} {hx} {hy} '
            f'{foot_z}" rgba="0.15 0.15 0.15 1"/>')


def _z1_xml() -> str:
    grey, dark = 'rgba="0.75 0.75 0.78 1"', 'rgba="0.2 0.2 0.22 1"'
    # the gripper camera's optical axis passes through the grasp point
    tilt = math.atan2(0.05, Z1_GRASP_X - 0.03)
    gs, gc = math.sin(tilt), math.cos(tilt)
    return f"""
<body name="z1_link00" pos="{Z1_MOUNT[0]} {Z1_MOUNT[1]} {Z1_MOUNT[2]}">
 <geom type="cylinder" size="0.045 0.03" pos="0 0 0.03" {dark}/>
 <body name="z1_link01" pos="0 0 0.0585">
  <joint name="z1_joint1" axis="0 0 1" range="{Z1_LOWER[0]} {Z1_UPPER[0]}" damping="5"/>
  <geom type="cylinder" size="0.04 0.025" pos="0 0 0.02" {grey}/>
  <body name="z1_link02" pos="0 0 0.045">
   <joint name="z1_joint2" axis="0 1 0" range="{Z1_LOWER[1]} {Z1_UPPER[1]}" damping="5"/>
   <geom type="capsule" size="0.033" fromto="0 0 0 -0.35 0 0" {grey}/>
   <body name="z1_link03" pos="-0.35 0 0">
    <joint name="z1_joint3" axis="0 1 0" range="{Z1_LOWER[2]} {Z1_UPPER[2]}" damping="5"/>
    <geom type="capsule" size="0.028" fromto="0 0 0 0.218 0 0.057" {grey}/>
    <body name="z1_link04" pos="0.218 0 0.057">
     <joint name="z1_joint4" axis="0 1 0" range="{Z1_LOWER[3]} {Z1_UPPER[3]}" damping="2"/>
     <geom type="capsule" size="0.026" fromto="0 0 0 0.07 0 0" {dark}/>
     <body name="z1_link05" pos="0.07 0 0">
      <joint name="z1_joint5" axis="0 0 1" range="{Z1_LOWER[4]} {Z1_UPPER[4]}" damping="2"/>
      <geom type="cylinder" size="0.026 0.02" pos="0.025 0 0" euler="0 1.5708 0" {grey}/>
      <body name="z1_link06" pos="0.0492 0 0">
       <joint name="z1_joint6" axis="1 0 0" range="{Z1_LOWER[5]} {Z1_UPPER[5]}" damping="2"/>
       <geom type="box" size="0.02 0.045 0.025" pos="0.071 0 0" {dark}/>
       <geom type="box" size="0.015 0.015 0.015" pos="0.03 0 0.05" {dark}/>
       <camera name="z1_gripper_depth" pos="0.03 0 0.05"
        xyaxes="0 -1 0 {gs:.6f} 0 {gc:.6f}" fovy="60"/>
       <site name="ee_site" pos="{Z1_GRASP_X} 0 0" size="0.005" rgba="1 0 0 0" group="3"/>
       <body name="z1_finger_r" pos="0.115 0.0 0">
        <joint name="z1_finger_r_joint" type="slide" axis="0 1 0" range="0 0.045"
         damping="50" armature="1"/>
        <geom type="box" size="0.025 0.006 0.015" pos="0 0.006 0" friction="1 0.05 0.01"
         condim="4" {dark}/>
       </body>
       <body name="z1_finger_l" pos="0.115 0.0 0">
        <joint name="z1_finger_l_joint" type="slide" axis="0 -1 0" range="0 0.045"
         damping="50" armature="1"/>
        <geom type="box" size="0.025 0.006 0.015" pos="0 -0.006 0" friction="1 0.05 0.01"
         condim="4" {dark}/>
       </body>
      </body>
     </body>
    </body>
   </body>
  </body>
 </body>
</body>"""


@functools.lru_cache(maxsize=1)
def b1z1() -> RobotSpec:
    """The Unitree B1 + Z1 RobotSpec."""
    import xml.etree.ElementTree as ET

    from gamma.sim.robots.base import finish_robot_body

    c, s = math.cos(B1_HEAD_TILT), math.sin(B1_HEAD_TILT)
    hx, hy, hz = B1_TRUNK_HALF
    legs = "".join(_leg_xml(sx, sy) for sx in (-1, 1) for sy in (-1, 1))
    body = f"""<body name="b1_base" pos="0 0 0">{planar_base_joints_xml()}
<inertial pos="0 0 {B1_TRUNK_Z}" mass="50" diaginertia="1 3 3"/>
<geom name="b1_trunk" type="box" size="{hx} {hy} {hz}" pos="0 0 {B1_TRUNK_Z}"
 rgba="0.12 0.12 0.13 1"/>
{legs}
<camera name="b1_head_depth" pos="{hx + 0.01} 0 {B1_TRUNK_Z + 0.03}"
 xyaxes="0 -1 0 {s:.6f} 0 {c:.6f}" fovy="58"/>
{_z1_xml()}
</body>"""
    root = ET.fromstring(body)
    return RobotSpec(
        name="b1z1",
        drive="holonomic",
        body_xml=finish_robot_body(root),
        assets_xml="",
        defaults_xml="",
        contact_xml="",
        meshdir=None,
        arm_joints=Z1_JOINTS,
        arm_lower=Z1_LOWER,
        arm_upper=Z1_UPPER,
        arm_home=Z1_HOME,
        fixed_joints={},
        finger_joints=("z1_finger_r_joint", "z1_finger_l_joint"),
        finger_open=(0.04, 0.04),
        finger_closed=(0.0, 0.0),
        ee_site="ee_site",
        gripper_body="z1_link06",
        head_camera=CameraSpec("b1_head_depth", 58.0, "b1_base"),
        gripper_camera=CameraSpec("z1_gripper_depth", 60.0, "z1_link06"),
        base_radius=0.62,
        base_height=0.0,
        max_lin_vel=0.5,
        max_ang_vel=1.0,
        max_joint_step=0.0125,  # the paper's public code: 6 arm joints at +-0.0125 rad per step
        arm_kp=400.0,
        finger_kp=5000.0,
        reach=(0.8, 0.0, 0.75),
        episode_steps=400,
        support_heights=(0.4, 0.85),
    )
