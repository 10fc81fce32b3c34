"""The gripper camera's perception image: the same camera as the policy's 64x64 image at a
higher resolution, and the evaluation rendering it only where the detector reads it."""

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from gamma.geometry.camera import DepthView, depth_to_world_points, point_spacing
from gamma.sim.depth import DepthConfig, make_cameras
from gamma.sim.episodes import eval_episode
from gamma.sim.robots import get_robot
from gamma.sim.tasks.pick import PickConfig, PickSim


def _sim(size):
    sim = PickSim(get_robot("b1z1"), replace(PickConfig(), perception_size=size))
    obs, _ = sim.reset(eval_episode("b1z1", "cluttered", 2))
    action = np.zeros(sim.action_dim)
    action[0], action[3] = 0.4, 0.3
    for _ in range(4):
        obs = sim.step(action)[0]
    return sim, obs


def test_perception_image_is_the_gripper_camera_at_five_times_the_resolution():
    """At 5x64 pixels the perception pixel (5v + 2, 5u + 2) has its centre on the ray of the
    64x64 pixel (v, u): same pose, intrinsics scaled by 5 about the pixel-centre convention,
    and the same depth there."""
    sim, obs = _sim((320, 320))
    view = sim.perception_image()
    assert isinstance(view, DepthView) and view.depth.shape == (320, 320)
    assert view.depth.dtype == np.float32
    np.testing.assert_array_equal(view.camera_pose, obs["gripper_camera_pose"])
    scaled = np.diag([5.0, 5.0, 1.0]) @ obs["gripper_intrinsics"]
    np.testing.assert_allclose(view.intrinsics, scaled, rtol=1e-6)
    small = obs["gripper_depth"]
    assert (small > 0).mean() > 0.5 and np.ptp(small[small > 0]) > 0.05  # a real view
    np.testing.assert_allclose(view.depth[2::5, 2::5], small, atol=1e-6)


@pytest.mark.parametrize("size", [(448, 448), (300, 200)])
def test_perception_image_keeps_the_field_of_view(size):
    """Any size: the vertical field of view is the gripper camera's, the principal point at the
    image centre, square pixels."""
    sim, _ = _sim(size)
    view = sim.perception_image()
    w, h = size
    K = view.intrinsics.astype(float)
    assert view.depth.shape == (h, w)
    fovy = math.degrees(2 * math.atan(h / 2 / K[1, 1]))
    assert fovy == pytest.approx(sim.robot.gripper_camera.fovy_deg, abs=1e-4)
    assert K[0, 0] == pytest.approx(K[1, 1]) and (K[0, 2], K[1, 2]) == (w / 2, h / 2)


def test_default_perception_image_is_denser_than_1_5_mm_at_half_a_metre():
    """The default density against the point spacing it produces on a fronto-parallel wall
    (back-projected, independent of point_spacing's formula)."""
    w, h = PickConfig().perception_size
    xml = """<mujoco><worldbody><geom type="box" size="0.05 3 3" pos="0.55 0 0"/>
    <camera name="c" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="60"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    (cam,) = make_cameras(model, [(0, 60.0, -1)], DepthConfig(width=w, height=h))
    pts, _ = depth_to_world_points(cam.render(data), cam.K, cam.pose(data))
    grid = pts.reshape(h, w, 3)
    measured = np.linalg.norm(grid[h // 2, w // 2 + 1] - grid[h // 2, w // 2])
    assert measured == pytest.approx(point_spacing(0.5, h, 60.0), rel=1e-4)
    for robot in ("fetch", "b1z1"):
        assert point_spacing(0.5, h, get_robot(robot).gripper_camera.fovy_deg) <= 1.5e-3


def test_make_cameras_refuses_cameras_that_cannot_share_a_scene():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><camera name="c" pos="0 0 0"/></worldbody></mujoco>')
    with pytest.raises(ValueError, match="share backend and see_robot"):
        make_cameras(model, [(0, 60.0, -1), (0, 60.0, -1, DepthConfig(backend="raycast"))],
                     DepthConfig())


def test_perception_image_before_reset_is_refused():
    with pytest.raises(RuntimeError, match="reset"):
        PickSim(get_robot("b1z1")).perception_image()
    with pytest.raises(ValueError, match="perception_size"):
        PickConfig(perception_size=(0, 64))
