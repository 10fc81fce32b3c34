"""The privileged scripted planner: its collision checks on hand-built scenes, whole episodes,
and the render-episode command."""

import math

import numpy as np
import pytest
from PIL import Image

from gamma.baselines.planner import GraspPlan, GraspPlanner, Leg, PlanExecutor, PlannerConfig
from gamma.baselines.scripted import ScriptedPolicy, failure_cause, run_scripted_episode
from gamma.cli import main
from gamma.sim.episodes import eval_episode
from gamma.sim.motion import ArmKinematics, pregrasp_pose, scene_free
from gamma.sim.robots import get_robot
from gamma.sim.scenes.types import Episode, ObjectPart, SceneObject, StaticGeom
from gamma.sim.tasks.grasps import analytic_grasps
from gamma.sim.tasks.pick import PickSim


def _scene(robot: str, boxes, start=(1.0, 1.0, 0.0)) -> Episode:
    """A 6 x 6 m room without walls holding static boxes ``(centre (3,), half sizes (3,))``
    and one small box object (the target) far in a corner, the robot at ``start``."""
    static = tuple(StaticGeom("box", np.asarray(c, float), np.asarray(h, float))
                   for c, h in boxes)
    part = ObjectPart("box", np.full(3, 0.02), np.zeros(3), np.array([1.0, 0, 0, 0]))
    target = SceneObject("obj0", "box", (part,), np.array([5.8, 5.8, 0.02]),
                         np.array([1.0, 0, 0, 0]), 0.1)
    return Episode(0, robot, False, np.array([6.0, 6.0]), static, (), (target,), 0,
                   np.asarray(start, float))


def _planner(sim):
    kin = ArmKinematics(sim.model, sim.index, sim.robot, qpos=sim.data.qpos)
    return GraspPlanner(kin, lambda base, q: scene_free(sim, kin.scratch(base, q)), sim.robot,
                        PlannerConfig(), sim.config.control_dt), kin


def _grip(kin, base, q) -> np.ndarray:
    """(3,) grasp point of the arm at joints q from ``base``."""
    d = kin.scratch(base, q)
    return d.site_xpos[kin.index.ee_site].copy()


def test_joint_path_check_rejects_a_sweep_through_an_obstacle():
    """B1Z1: the arm turns its base joint by 1.2 rad; a box sits where the grasp point passes
    half-way. Both end poses are clear (what the old check tested), the straight joint move
    is not, and a plan that needs that move is rejected; without the box it is accepted."""
    robot = get_robot("b1z1")
    base = np.array([1.0, 1.0, 0.0])
    q0 = np.asarray(robot.arm_home, float)
    q1 = q0.copy()
    q1[0] += 1.2
    sim = PickSim(robot)
    sim.reset(_scene("b1z1", []))
    planner, kin = _planner(sim)
    mid = _grip(kin, base, 0.5 * (q0 + q1))
    sim.reset(_scene("b1z1", [(mid, [0.05, 0.05, 0.05])]))
    planner, kin = _planner(sim)
    assert planner.free(base, q0) and planner.free(base, q1)
    assert not planner.line_free(base, q0, q1)
    # a "grasp" at the arm's pose at q1 planned from where the base stands, the arm at q0:
    # the IK solves, the pre-grasp and the grasp are clear, the move there is not
    d = kin.scratch(base, q1)
    T = np.eye(4)
    T[:3, :3] = d.site_xmat[kin.index.ee_site].reshape(3, 3)
    T[:3, 3] = d.site_xpos[kin.index.ee_site]
    solved = kin.solve_grasp(base, T, pregrasp_pose(T, planner.config.motion.pregrasp), q0)
    assert solved is not None and planner.free(base, solved[0]) and planner.free(base, solved[1])
    blocked = planner.plan([T], base, q0, q0, 400, search=False)
    assert blocked.plan is None and blocked.status == "none"
    sim.reset(_scene("b1z1", []))
    planner, kin = _planner(sim)
    clear = planner.plan([T], base, q0, q0, 400, search=False)
    assert clear.status == "clear" and clear.plan.route == ()


@pytest.mark.parametrize("robot", ["fetch", "b1z1"])
def test_route_check_follows_the_drive_and_rejects_a_blocked_path(robot):
    """The rollout is the path the executor drives (same poses, step for step, in the
    kinematic simulator), for the differential (Fetch) and the holonomic (B1Z1) drive, turns
    included; a pillar on that path makes the route blocked, one beside it does not."""
    spec = get_robot(robot)
    home = np.asarray(spec.arm_home, float)
    start = np.array([1.0, 1.0, 0.0])
    goal = np.array([4.0, 2.0, math.pi / 2])  # turn while (holonomic) or after moving
    route = (Leg(goal, home),)
    sim = PickSim(spec)
    sim.reset(_scene(robot, [], start))
    planner, _ = _planner(sim)
    poses, _, reached = planner.drive_rollout(start, home, route, 200)
    assert reached and len(poses) > 10
    ex = PlanExecutor(planner, GraspPlan(np.eye(4), np.eye(4), goal, home, home, route, 0))
    driven = []
    while ex.phase == "drive" and len(driven) < len(poses):
        a = np.zeros(sim.action_dim)
        a[:] = ex.act(sim.base_pose(), sim.arm_target(), sim.arm_joints(), 100)
        if ex.phase != "drive":
            break
        sim.step(a)
        driven.append(sim.base_pose())
    np.testing.assert_allclose(np.array(driven), poses[:len(driven)], atol=1e-9)
    assert len(driven) == len(poses)
    n, clear, _ = planner.route_check(start, home, route, 200)
    assert clear and n == len(poses)
    # a pillar on the path, half way along it; another one 1.5 m beside the path
    mid = poses[len(poses) // 2]
    sim.reset(_scene(robot, [([mid[0], mid[1], 0.5], [0.1, 0.1, 0.5])], start))
    planner, _ = _planner(sim)
    assert planner.free(start, home) and planner.free(goal, home)
    _, clear, _ = planner.route_check(start, home, route, 200)
    assert not clear
    sim.reset(_scene(robot, [([mid[0] - 1.0, mid[1] + 1.2, 0.5], [0.1, 0.1, 0.5])], start))
    planner, _ = _planner(sim)
    _, clear, _ = planner.route_check(start, home, route, 200)
    assert clear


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
    object on a cold cache): the plan is clear and the grasp call meets GraspSR; the gripper
    then really sits at one of the target's grasps (independent distance check)."""
    sim = PickSim(get_robot("b1z1"), grasp_source=analytic_grasps)
    info = run_scripted_episode(sim, eval_episode("b1z1", "noncluttered", 1))
    assert info["plan_ok"] and info["grasp_called"] and info["grasp_success"]
    assert info["outcome"] == "called" and info["failure_cause"] is None
    grasps = sim.feasible_grasps()
    d = np.linalg.norm(grasps.positions - sim.gripper_pose()[:3, 3], axis=1)
    assert d.min() < 0.02
    assert info["collisions"] == 0 and info["steps"] < sim.max_steps


def test_scripted_policy_without_grasps_does_nothing():
    """No annotation: no plan, and the policy holds still (a grasp call this far from the
    target would be ignored by the simulator, so there is nothing to end the episode with)."""
    sim = PickSim(get_robot("b1z1"), grasp_source=lambda obj: None)
    sim.reset(eval_episode("b1z1", "noncluttered", 0))
    policy = ScriptedPolicy(sim)
    assert not policy.plan_ok and policy.outcome == "no-plan"
    a = policy.act()
    assert a.shape == (sim.action_dim,) and not np.any(a[:-1]) and a[-1] <= 0


def test_failure_causes():
    assert failure_cause("called", {"grasp_success": True}) is None
    assert failure_cause("called", {"grasp_success": False}) == "grasp-missed"
    assert failure_cause("called", {"grasp_success": True, "lift_success": False}) == \
        "lift-failed"
    assert failure_cause("planned", {"grasp_success": False}) == "time"
    assert failure_cause("path-blocked", {"grasp_success": False}) == "path-blocked"
    assert failure_cause("no-plan", {}) == "no-plan"


@pytest.mark.slow
def test_render_episode_command(tmp_path, capsys):
    out = tmp_path / "strip.png"
    assert main(["render-episode", "--robot", "fetch", "--method", "scripted", "--max-steps",
                 "4", "--frames", "2", "--out", str(out)]) == 0
    img = np.asarray(Image.open(out))
    assert img.shape == (2 * (32 + 240), 4 * 240, 3)
    assert "4 steps (stopped at --max-steps 4)" in capsys.readouterr().out
