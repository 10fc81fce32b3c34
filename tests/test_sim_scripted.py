"""The scripted policy end to end, and the render-episode command."""

import importlib.util

import numpy as np
import pytest
from PIL import Image

from gamma.cli import main
from gamma.sim.episodes import eval_episode
from gamma.sim.robots import get_robot
from gamma.sim.scripted import ScriptedPolicy, run_scripted_episode
from gamma.sim.tasks.grasps import analytic_grasps
from gamma.sim.tasks.pick import PickSim

needs_fetch = pytest.mark.skipif(importlib.util.find_spec("gymnasium_robotics") is None,
                                 reason="gymnasium-robotics (Fetch assets) not installed")


def test_analytic_grasps_fit_the_gripper():
    ep = eval_episode("b1z1", "noncluttered", 0)
    g = analytic_grasps(ep.target_object)
    assert len(g) > 0
    R = g.rotations
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    top = np.isclose(g.approach[:, 2], -1.0)
    side = np.abs(g.approach[:, 2]) < 1e-12
    assert np.all(top | side) and top.any() and side.any()
    np.testing.assert_allclose(R[side][:, :, 2], np.tile([0, 0, 1.0], (side.sum(), 1)),
                               atol=1e-12)  # side grasps keep their height axis up
    v = np.asarray(ep.target_object.mesh.vertices)
    assert np.all(np.ptp(v @ g.closing.T, axis=0) <= 0.075)


def test_scripted_policy_reaches_a_grasp():
    """B1Z1, evaluation episode 1, analytic grasps (the mesh annotation takes seconds per
    object on a cold cache): the plan succeeds and the grasp call meets GraspSR; the gripper
    then really sits at one of the target's grasps (independent distance check)."""
    sim = PickSim(get_robot("b1z1"), grasp_source=analytic_grasps)
    info = run_scripted_episode(sim, eval_episode("b1z1", "noncluttered", 1))
    assert info["plan_ok"] and info["grasp_called"] and info["grasp_success"]
    grasps = sim.target_grasps()
    d = np.linalg.norm(grasps.positions - sim.gripper_pose()[:3, 3], axis=1)
    assert d.min() < 0.02
    assert info["collisions"] == 0 and info["steps"] < 300


def test_scripted_policy_without_grasps_gives_up_at_once():
    sim = PickSim(get_robot("b1z1"), grasp_source=lambda obj: None)
    sim.reset(eval_episode("b1z1", "noncluttered", 0))
    policy = ScriptedPolicy(sim)
    assert not policy.plan_ok and policy.act()[-1] > 0


@needs_fetch
def test_render_episode_command(tmp_path, capsys):
    out = tmp_path / "strip.png"
    assert main(["render-episode", "--robot", "fetch", "--policy", "random", "--max-steps", "4",
                 "--frames", "2", "--out", str(out)]) == 0
    img = np.asarray(Image.open(out))
    assert img.shape == (2 * 240, 3 * 240, 3)
    assert "4 steps" in capsys.readouterr().out
