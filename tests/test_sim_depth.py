"""Depth cameras: rasteriser vs MuJoCo ray casting, analytic planes, back-projection."""

import importlib.util

import mujoco
import numpy as np
import pytest

from gamma.geometry.camera import OPENGL_TO_OPENCV, depth_to_world_points
from gamma.sim.depth import DepthCamera, DepthConfig, make_cameras
from gamma.sim.robots import get_robot
from gamma.sim.scenes.generator import generate_episode
from gamma.sim.tasks.pick import PickConfig, PickSim

WALL_XML = """<mujoco><worldbody>
<geom type="box" size="0.05 3 3" pos="2.05 0 0"/>
<geom type="sphere" size="0.3" pos="1.0 0.0 0.0"/>
<camera name="c" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="60"/>
</worldbody></mujoco>"""


@pytest.mark.parametrize("backend", ["raster", "raycast"])
def test_plane_reads_constant_z_depth_and_backprojects_onto_it(backend):
    """A camera looking along +x at a wall 2 m away: every wall pixel reads z = 2 (z-depth,
    not ray length), and back-projection puts the points on the wall plane x = 2."""
    model = mujoco.MjModel.from_xml_string(WALL_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cfg = DepthConfig(width=40, height=30, backend=backend)
    (cam,) = make_cameras(model, [(0, 60.0, -1)], cfg)
    depth = cam.render(data)
    assert depth.shape == (30, 40) and depth.dtype == np.float32
    pose = cam.pose(data)
    np.testing.assert_allclose(pose[:3, 2], [1, 0, 0], atol=1e-9)  # optical axis = +x
    pts, valid = depth_to_world_points(depth, cam.K, pose)
    wall = np.abs(pts[:, 0] - 2.0) < 1e-4
    # the raster sphere is an inscribed icosphere (1.3 mm sagitta at r = 0.3 m)
    sphere = np.abs(np.linalg.norm(pts - [1.0, 0, 0], axis=1) - 0.3) < 2e-3
    assert valid.all() and np.all(wall | sphere) and wall.sum() > 0.5 * len(pts)
    assert sphere.sum() > 20
    flat = depth.ravel()[valid.ravel()][wall]
    np.testing.assert_allclose(flat, 2.0, atol=1e-5)


ROUND_XML = """<mujoco><worldbody>
<geom type="{type}" size="{size}" pos="0.3 0 0" euler="{euler}"/>
<camera name="c" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="30"/>
</worldbody></mujoco>"""


@pytest.mark.parametrize("geom", [("capsule", "0.03 0.04", "0 90 0"),
                                  ("capsule", "0.03 0.04", "90 0 0"),
                                  ("capsule", "0.03 0.04", "0 45 0"),
                                  ("cylinder", "0.03 0.04", "90 0 0")])
def test_round_geoms_render_as_their_analytic_surface(geom):
    """A capsule (end-on, side-on, at 45 degrees) and a cylinder, rasterised, against MuJoCo's
    analytic ray casting: the 24-sided tessellation lies within 0.32 mm of the surface (r =
    3 cm); the depths differ by that and by the slope across half a pixel near silhouettes.
    A hexagonal capsule (6 sides) reads 1.3-3.7 mm too deep at the median."""
    kind, size, euler = geom
    model = mujoco.MjModel.from_xml_string(ROUND_XML.format(type=kind, size=size, euler=euler))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    depths = [make_cameras(model, [(0, 30.0, -1)], DepthConfig(160, 160, backend=b))[0]
              .render(data) for b in ("raster", "raycast")]
    both = (depths[0] > 0) & (depths[1] > 0)
    assert both.sum() > 1000
    err = np.abs(depths[0] - depths[1])[both]
    assert np.median(err) < 4e-4 and np.percentile(err, 90) < 1e-3


def test_max_depth_reads_zero():
    model = mujoco.MjModel.from_xml_string(WALL_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for backend in ("raster", "raycast"):
        (cam,) = make_cameras(model, [(0, 60.0, -1)], DepthConfig(8, 8, 1.5, backend=backend))
        depth = cam.render(data)
        assert (depth == 0).any() and np.all((depth == 0) | (depth < 1.5))


@pytest.mark.parametrize("name", ["b1z1", "fetch"])
def test_raster_matches_raycast_in_generated_scenes(name):
    if name == "fetch" and importlib.util.find_spec("gymnasium_robotics") is None:
        pytest.skip("gymnasium-robotics (Fetch assets) not installed")
    robot = get_robot(name)
    sim = PickSim(robot, PickConfig())
    sim.reset(generate_episode(5, name, robot.base_radius, True))
    rng = np.random.default_rng(0)
    ix = sim.index
    ray = [DepthCamera(sim.model, ix.head_cam, robot.head_camera.fovy_deg, ix.head_exclude,
                       DepthConfig()),
           DepthCamera(sim.model, ix.gripper_cam, robot.gripper_camera.fovy_deg,
                       ix.gripper_exclude, DepthConfig())]
    for _ in range(3):
        a = rng.uniform(-1, 1, sim.action_dim)
        a[-1] = -1
        for _ in range(4):
            obs = sim.step(a)[0]
        for key, rc in zip(("head_depth", "gripper_depth"), ray):
            z_r, z_c = obs[key], rc.render(sim.data)
            assert np.mean((z_r > 0) == (z_c > 0)) > 0.995
            both = (z_r > 0) & (z_c > 0)
            err = np.abs(z_r - z_c)[both]
            # planar surfaces agree exactly; cylinders differ by their tessellation and a few
            # pixels on silhouette edges may take the other surface
            assert np.mean(err < 1e-3) > 0.97
            assert np.median(err) < 1e-5


def test_camera_pose_matches_mujoco_convention():
    model = mujoco.MjModel.from_xml_string(WALL_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    (cam,) = make_cameras(model, [(0, 60.0, -1)], DepthConfig())
    T_gl = np.eye(4)
    T_gl[:3, :3] = data.cam_xmat[0].reshape(3, 3)
    np.testing.assert_allclose(cam.pose(data), T_gl @ OPENGL_TO_OPENCV)
    with pytest.raises(ValueError, match="backend"):
        DepthConfig(backend="egl")


def test_without_the_head_camera_its_image_is_zeros_and_the_gripper_image_unchanged():
    from dataclasses import replace

    from gamma.sim.episodes import eval_episode
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickConfig, PickSim

    robot, episode = get_robot("fetch"), eval_episode("fetch", "noncluttered", 0)
    both, grip = PickSim(robot), PickSim(robot, replace(PickConfig(), head_camera=False))
    (a, _), (b, _) = both.reset(episode), grip.reset(episode)
    action = np.zeros(both.action_dim)
    action[0], action[3] = 0.5, 0.5
    for _ in range(3):
        np.testing.assert_array_equal(a["gripper_depth"], b["gripper_depth"])
        assert a["head_depth"].max() > 0 and not b["head_depth"].any()
        a, b = both.step(action)[0], grip.step(action)[0]


@pytest.mark.parametrize("head_camera", [True, False])
def test_a_sim_told_not_to_render_the_gripper_leaves_its_image_zeros_but_at_reset(head_camera):
    from dataclasses import replace

    from gamma.sim.episodes import eval_episode
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickConfig, PickSim

    robot, episode = get_robot("fetch"), eval_episode("fetch", "noncluttered", 0)
    config = replace(PickConfig(), head_camera=head_camera)
    every, some = PickSim(robot, config), PickSim(robot, config)
    some.render_gripper = False
    (a, _), (b, _) = every.reset(episode), some.reset(episode)
    np.testing.assert_array_equal(a["gripper_depth"], b["gripper_depth"])  # a reset renders
    assert a["gripper_depth"].max() > 0
    action = np.zeros(every.action_dim)
    action[0], action[3] = 0.5, 0.5
    for t in range(4):
        some.render_gripper = t == 2
        a, b = every.step(action)[0], some.step(action)[0]
        np.testing.assert_array_equal(a["head_depth"], b["head_depth"])
        if t == 2:
            np.testing.assert_array_equal(a["gripper_depth"], b["gripper_depth"])
        else:
            assert not b["gripper_depth"].any() and a["gripper_depth"].max() > 0
