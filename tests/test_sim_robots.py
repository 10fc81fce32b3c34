"""Robot models: limits, grasp frame convention, cameras (gamma.sim.robots)."""

import importlib.util

import mujoco
import numpy as np
import pytest

from gamma.sim.model import build_model
from gamma.sim.robots import ROBOTS, get_robot
from gamma.sim.scenes.generator import generate_episode

HAVE_FETCH = importlib.util.find_spec("gymnasium_robotics") is not None
ROBOT_NAMES = [n if n != "fetch" or HAVE_FETCH else pytest.param(
    n, marks=pytest.mark.skip(reason="gymnasium-robotics (Fetch assets) not installed"))
    for n in ROBOTS]


def _home(name):
    robot = get_robot(name)
    episode = generate_episode(0, name, robot.base_radius, False)
    model, ix = build_model(robot, episode)
    data = mujoco.MjData(model)
    data.qpos[ix.base_qpos] = [1.0, 2.0, 0.3]
    data.qpos[ix.arm_qpos] = robot.arm_home
    data.qpos[ix.fixed_qpos] = ix.fixed_values
    data.qpos[ix.finger_qpos] = robot.finger_open
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    return robot, model, ix, data


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_limits_and_home(name):
    robot, model, _, _ = _home(name)
    lo, hi = np.array(robot.arm_lower), np.array(robot.arm_upper)
    assert np.all(lo < hi) and np.all((robot.arm_home >= lo) & (robot.arm_home <= hi))
    # the model's joint ranges are the spec's limits
    jr = model.jnt_range[[model.joint(j).id for j in robot.arm_joints]]
    np.testing.assert_allclose(jr[:, 0], lo, atol=1e-6)
    np.testing.assert_allclose(jr[:, 1], hi, atol=1e-6)
    assert robot.drive == {"fetch": "differential", "b1z1": "holonomic"}[name]


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_grasp_frame_follows_graspnet_axes(name):
    """x = approach (wrist towards fingers), y = closing (finger to finger), origin between."""
    robot, model, ix, d = _home(name)
    R = d.site_xmat[ix.ee_site].reshape(3, 3)
    p = d.site_xpos[ix.ee_site]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) > 0
    fingers = [model.body(model.jnt_bodyid[model.joint(j).id]).id for j in robot.finger_joints]
    pads = np.array([d.geom_xpos[model.body_geomadr[b]] for b in fingers])
    between = pads.mean(axis=0)
    off = R.T @ (p - between)  # grasp point in the grasp frame, relative to the pads' middle
    assert abs(off[1]) < 1e-3 and abs(off[2]) < 1e-3 and 0 <= off[0] < 0.025
    # the finger tips reach 2 cm (GraspNet's default depth) past the grasp point
    tip = max(model.geom_size[model.body_geomadr[b]][0] for b in fingers)
    assert abs((between @ R[:, 0] + tip) - p @ R[:, 0] - 0.02) < 1e-3
    closing = pads[0] - pads[1]
    assert abs(closing @ R[:, 1]) / np.linalg.norm(closing) > 0.99
    wrist = d.xpos[model.body_parentid[model.body(robot.gripper_body).id]]
    assert (p - wrist) @ R[:, 0] > 0.02  # the approach axis points from the wrist outwards
    # opening the fingers moves them apart along +-closing
    gap = np.linalg.norm(closing)
    d.qpos[ix.finger_qpos] = robot.finger_closed
    mujoco.mj_kinematics(model, d)
    pads2 = np.array([d.geom_xpos[model.body_geomadr[b]] for b in fingers])
    assert np.linalg.norm(pads2[0] - pads2[1]) < gap - 0.05


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_cameras_look_forward_and_at_the_grasp_point(name):
    robot, _, ix, d = _home(name)
    yaw = 0.3
    fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    head_axis = -d.cam_xmat[ix.head_cam].reshape(3, 3)[:, 2]  # MuJoCo cameras look along -z
    assert head_axis @ fwd > 0.5 and head_axis[2] < 0  # forward and down
    grip_axis = -d.cam_xmat[ix.gripper_cam].reshape(3, 3)[:, 2]
    approach = d.site_xmat[ix.ee_site].reshape(3, 3)[:, 0]
    assert grip_axis @ approach > np.cos(np.radians(35))  # looking ahead along the approach
    # ... with the optical axis through the grasp point, so a grasp pose also gazes at it
    ray = d.site_xpos[ix.ee_site] - d.cam_xpos[ix.gripper_cam]
    assert np.linalg.norm(np.cross(ray, grip_axis)) / np.linalg.norm(ray) < 1e-6
    assert np.linalg.norm(ray) < 0.15
    for cam in (robot.head_camera, robot.gripper_camera):
        assert 30 < cam.fovy_deg < 90


def test_unknown_robot():
    with pytest.raises(ValueError, match="robot"):
        get_robot("spot")
