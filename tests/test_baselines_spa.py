"""The sense-plan-act baseline: its geometry, its observed collision world, its gaze while
observing, and whole episodes driven from observations only."""

import math

import mujoco
import numpy as np
import pytest

from gamma.baselines import SensePlanActPolicy, SPAConfig
from gamma.baselines.occupancy import ObservedWorld, OccupancyConfig, RobotShape
from gamma.baselines.sense_plan_act import reach_grasp
from gamma.grasps import GraspSet
from gamma.sim.motion import ArmKinematics
from gamma.sim.robot_model import build_robot_model, robot_qpos
from gamma.sim.robots import get_robot


def test_reach_grasp_approaches_along_the_view():
    goal, cam = np.array([1.0, 2.0, 0.5]), np.array([0.7, 2.4, 0.9])
    g = reach_grasp(goal, cam)
    R = g.rotations[0]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 0], (goal - cam) / np.linalg.norm(goal - cam), atol=1e-9)
    assert abs(R[2, 1]) < 1e-9  # closing axis horizontal
    np.testing.assert_allclose(g.positions[0], goal)
    # straight down: any horizontal closing axis, still a rotation
    R = reach_grasp(goal, goal + [0, 0, 0.4]).rotations[0]
    np.testing.assert_allclose(R[:, 0], [0, 0, -1], atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.parametrize("field,value", [
    ("grasps", "all"), ("sweep_steps", 0), ("max_observe_steps", 0), ("track_tol", 0.0),
    ("n_rolls", 0), ("gaze_elevation_deg", ()), ("stuck_steps", 0), ("min_grasps", 0),
    ("max_support_backoff", -0.01)])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        SPAConfig(**{field: value})


# -- the observed world ------------------------------------------------------------------------

#: A camera at (0, 0, 0.5) looking along world +x (OpenCV axes: x right = -y, y down = -z).
_CAM = np.array([[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.5],
                 [0.0, 0.0, 0.0, 1.0]])
_K = np.array([[80.0, 0.0, 64.0], [0.0, 80.0, 64.0], [0.0, 0.0, 1.0]])


def _face_depth(x: float, half_y: float, z_lo: float, z_hi: float) -> np.ndarray:
    """(128, 128) z-depth of the camera _CAM seeing only the square face x = ``x``,
    |y| <= half_y, z_lo <= z <= z_hi of a box (the rest reads no return)."""
    u = (np.arange(128) + 0.5 - _K[0, 2]) / _K[0, 0]
    v = (np.arange(128) + 0.5 - _K[1, 2]) / _K[1, 1]
    uu, vv = np.meshgrid(u, v)
    y, z = -uu * x, 0.5 - vv * x
    return np.where((np.abs(y) <= half_y) & (z >= z_lo) & (z <= z_hi), x, 0.0)


@pytest.fixture(scope="module")
def b1z1_world():
    robot = get_robot("b1z1")
    model, index = build_robot_model(robot)
    kin = ArmKinematics(model, index, robot, qpos=robot_qpos(model, index, robot))
    return robot, kin, RobotShape(model, index.robot_geom)


def test_observed_box_blocks_what_intersects_it(b1z1_world):
    """A box 2.0-2.3 m ahead whose front face the camera sees: the B1Z1 (in the face's height
    band it spans x -0.55..0.45 m and y +-0.22 m about its base) placed through the face
    collides, placed short of it or beside it does not. The box's inside was never seen: a
    robot that reaches only into it is free (unobserved space counts as free)."""
    robot, kin, shape = b1z1_world
    home = np.asarray(robot.arm_home, float)
    world = ObservedWorld(shape)
    added = world.add_depth(_face_depth(2.0, 0.3, 0.3, 0.7), _K, _CAM)
    assert added > 100 and np.allclose(world.points[:, 0], 2.0, atol=1e-9)

    def free(x):
        return world.free(kin.scratch(np.array([x, 0.0, 0.0]), home))

    assert not free(2.0)          # x 1.45-2.45: through the face
    assert free(0.9)              # x 0.35-1.35: short of the face
    assert free(2.65)             # x 2.10-3.10: in the unseen inside of the box only
    # beside the face (|y| <= 0.3): y 0.38-0.82 is clear of it, y 0.08-0.52 is not
    assert free_at(world, kin, [2.0, 0.6, 0.0], home)
    assert not free_at(world, kin, [2.0, 0.3, 0.0], home)


def free_at(world, kin, base, q) -> bool:
    return world.free(kin.scratch(np.asarray(base, float), q))


def test_observed_world_rules(b1z1_world):
    """The exempt region (the target) is never an obstacle; a surface seen again from
    nearer shrinks its balls; a camera that sees through a stored point removes it; the
    robot's own points and the floor are dropped."""
    robot, kin, shape = b1z1_world
    home = np.asarray(robot.arm_home, float)
    world = ObservedWorld(shape)
    world.add_depth(_face_depth(2.0, 0.3, 0.3, 0.7), _K, _CAM)
    base = [2.0, 0.0, 0.0]
    assert not free_at(world, kin, base, home)
    world.set_exempt([2.0, 0.0, 0.5], 0.6)  # the whole face lies within 0.6 m of it
    assert free_at(world, kin, base, home)
    world.set_exempt([9.0, 9.0, 9.0], 0.1)
    r_far = world.radii.max()
    assert r_far == pytest.approx(0.75 * 2.0 / 80.0)  # footprint_scale x depth / focal
    # the same face seen from 1 m: its points are seen again, with half the footprint
    near_cam = _CAM.copy()
    near_cam[0, 3] = 1.0
    world.add_depth(_face_depth(1.0, 0.4, 0.2, 0.8), _K, near_cam)  # all old points in view
    old = np.isclose(world.points[:, 0], 2.0)
    assert world.radii[old].max() == pytest.approx(0.75 * 1.0 / 80.0)
    # a wall 3 m away seen straight through the face (the box has gone): points removed
    n = len(world.points)
    world.add_depth(np.full((128, 128), 3.0), _K, _CAM)
    assert not np.isclose(world.points[:, 0], 2.0).any() and len(world.points) > n // 4
    # where the robot stands is free: carving there removes the points inside it and shrinks
    # the balls that reach into it, and leaves the rest
    carved = ObservedWorld(shape)
    carved.add_depth(_face_depth(2.0, 0.3, 0.3, 0.7), _K, _CAM)
    n = len(carved.points)
    here = kin.scratch(np.array([2.0, -0.3, 0.0]), home)  # half the face runs through it
    assert not carved.free(here)
    assert carved.carve(here) > 0
    assert carved.free(kin.scratch(np.array([2.0, -0.3, 0.0]), home))
    assert n // 4 < len(carved.points) < n
    assert not free_at(carved, kin, [2.0, 0.3, 0.0], home)  # the other half is still there
    # the floor and the robot itself
    fresh = ObservedWorld(shape, OccupancyConfig())
    look_down = np.array([[0.0, -1.0, 0.0, 2.0], [-1.0, 0.0, 0.0, 0.0],
                          [0.0, 0.0, -1.0, 2.0], [0.0, 0.0, 0.0, 1.0]])
    assert fresh.add_depth(np.full((16, 16), 2.0), _K / 8 * [[1], [1], [8]], look_down) == 0
    data = kin.scratch(np.array([2.0, 0.0, 0.0]), home)  # the B1's trunk top at 0.58 m
    top = np.zeros((16, 16))
    top[7:9, 7:9] = 2.0 - 0.58  # the four pixels above the trunk's middle
    assert fresh.add_depth(top, _K / 8 * [[1], [1], [8]], look_down, data) == 0
    assert fresh.add_depth(top, _K / 8 * [[1], [1], [8]], look_down) > 0  # not the robot


# -- whole episodes ----------------------------------------------------------------------------


class _Nothing:
    """A detector that never finds a grasp."""

    def detect(self, points, camera_pose, *, scene_points=None):
        return GraspSet.empty()


class _Once:
    """A detector that reports ``grasps`` on its first call with RoI points, then nothing:
    one frame's support, which the fusion map's validity test never confirms
    (FusionConfig.min_support = 2)."""

    def __init__(self):
        self.grasps, self.calls = GraspSet.empty(), 0

    def detect(self, points, camera_pose, *, scene_points=None):
        if len(points) < 100 or self.calls:
            return GraspSet.empty()
        self.calls += 1
        return self.grasps


@pytest.mark.parametrize("fallback", [True, False])
def test_unconfirmed_grasps_are_planned_rather_than_giving_up(fallback):
    """Grasps seen in one frame only (the feasible annotations, reported once) stay invalid in
    the fusion map; rather than give up, the policy plans with them (its executed grasp is one
    of the fused ones, or its half-turn twin, at most retreated along the approach), unless the
    fallback is off (then no plan)."""
    from dataclasses import replace

    from gamma.eval.runner import EvalConfig, start_episode

    once = _Once()
    sim, _, pipe, policy, obs = start_episode(EvalConfig(method="spa-fused", robot="fetch"), 6,
                                              once)
    once.grasps = sim.feasible_grasps()
    policy.spa = replace(policy.spa, unconfirmed_fallback=fallback)
    done = False
    while not done:
        g = pipe.step(obs["gripper_depth"][None], obs["gripper_intrinsics"],
                      obs["gripper_camera_pose"][None], obs["gripper_pose"][None])
        obs, _, term, trunc, _ = sim.step(policy.act(obs, g))
        done = term or trunc
    assert once.calls == 1
    fused = pipe.maps.grasps(0, valid_only=False)
    assert len(pipe.maps.grasps(0)) == 0 and len(fused) > 0
    if not fallback:
        assert not policy.plan_ok and policy.outcome == "no-plan" and policy.phase == "failed"
        return
    assert policy.plan_ok and len(policy.candidates) == len(fused)
    T = policy.T_grasp
    for R, p in zip(fused.rotations, fused.positions):
        back = (p - T[:3, 3]) @ R[:, 0]  # how far it was retreated along its approach
        if ((np.allclose(R, T[:3, :3]) or np.allclose(R @ np.diag([1, -1, -1]), T[:3, :3]))
                and -1e-9 <= back <= policy.spa.max_support_backoff + 1e-9
                and np.allclose(T[:3, 3], p - back * R[:, 0], atol=1e-9)):
            break
    else:
        raise AssertionError("the executed grasp is none of the fused grasps")


def test_each_sweep_back_moves_to_the_next_elevation():
    """The elevations cycle in the configured order from the one in use."""
    from types import SimpleNamespace

    fake = SimpleNamespace(spa=SPAConfig(gaze_elevation_deg=(45.0, 60.0, 30.0)),
                           _elevation=math.radians(60.0))
    seen = []
    for _ in range(4):
        SensePlanActPolicy._next_elevation(fake)
        seen.append(round(math.degrees(fake._elevation), 6))
    assert seen == [30.0, 45.0, 60.0, 30.0]
    fake = SimpleNamespace(spa=SPAConfig(gaze_elevation_deg=(45.0,)),
                           _elevation=math.radians(45.0))
    SensePlanActPolicy._next_elevation(fake)
    assert math.isclose(fake._elevation, math.radians(45.0))


def test_grasps_touching_the_support_are_retreated_along_their_approach():
    """A top-down grasp (approach -z, tips 2 cm past the grasp point) whose tips would sit
    1 cm too low is raised by exactly 1 cm; one 3 cm too low, a side grasp whose fingers touch
    the table, and any grasp with the retreat disabled are rejected; a clear one is kept
    where it is."""
    from types import SimpleNamespace

    from gamma.geometry import quat_from_axis_angle

    down = quat_from_axis_angle([0, 1.0, 0], np.pi / 2)  # approach -z, closing +y
    side = np.array([1.0, 0, 0, 0])  # approach +x, closing +y, height +z
    table, clearance = 0.7, 0.005
    reach = SPAConfig().planner.motion.finger_reach
    z_ok = table + clearance + reach  # tips exactly at the clearance
    g = GraspSet([down, down, down, side],
                 [[0, 0, z_ok + 0.002], [0, 0, z_ok - 0.01], [0, 0, z_ok - 0.03],
                  [0, 0, table + 0.01]], np.ones(4))
    fake = SimpleNamespace(spa=SPAConfig(support_clearance=clearance), _support_z=table)
    lifted, ok, retreat = SensePlanActPolicy._clear_of_support(fake, g)
    assert ok.tolist() == [True, True, False, False]
    np.testing.assert_allclose(retreat, [0.0, 0.01, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(lifted.positions[:2, 2], [z_ok + 0.002, z_ok], atol=1e-9)
    np.testing.assert_allclose(lifted.positions[:, :2], g.positions[:, :2], atol=1e-12)
    np.testing.assert_array_equal(lifted.quaternions, g.quaternions)
    fake.spa = SPAConfig(support_clearance=clearance, max_support_backoff=0.0)
    _, ok, _ = SensePlanActPolicy._clear_of_support(fake, g)
    assert ok.tolist() == [True, False, False, False]


def test_spa_acts_from_observations_only():
    """The policy is built from the robot spec and the pipeline alone (no simulator in
    reach) and driven from here: it approaches, observes, plans and executes a grasp
    (B1Z1, evaluation episode 4, oracle detector as in the evaluation)."""
    from gamma.perception.oracle import in_loop_oracle
    from gamma.pipeline import GraspabilityPipeline
    from gamma.sim.episodes import eval_episode
    from gamma.sim.tasks.pick import PickSim

    robot = get_robot("b1z1")
    sim = PickSim(robot)
    obs, _ = sim.reset(eval_episode("b1z1", "noncluttered", 4))
    detector = in_loop_oracle(sim.feasible_grasps(), seed=0)
    pipe = GraspabilityPipeline(detector, 1)
    pipe.reset([0], [obs["goal_world"]])
    policy = SensePlanActPolicy(robot, pipe)
    assert not _refers_to(policy, (sim, sim.model, sim.data))
    phases, start = [], sim.base_pose()
    done = False
    while not done:
        g = pipe.step(obs["gripper_depth"][None], obs["gripper_intrinsics"],
                      obs["gripper_camera_pose"][None], obs["gripper_pose"][None])
        a = policy.act(obs, g)
        phases.append(policy.phase)
        obs, _, term, trunc, info = sim.step(a)
        done = term or trunc
    assert {"approach", "observe", "execute"} <= set(phases)
    assert policy.plan_ok and policy.T_grasp is not None and len(policy.world.points) > 1000
    assert np.linalg.norm(sim.base_pose()[:2] - start[:2]) > 0.3  # it drove
    assert info["grasp_called"] and policy.outcome == "called" and info["grasp_success"]


def _refers_to(obj, targets, seen=None, depth=0) -> bool:
    """Does ``obj`` reach any of ``targets`` through attributes, lists, dicts (depth 4)?"""
    seen = set() if seen is None else seen
    if any(obj is t for t in targets):
        return True
    if id(obj) in seen or depth > 4 or isinstance(obj, (np.ndarray, str, bytes, int, float)):
        return False
    seen.add(id(obj))
    if isinstance(obj, dict):
        children = list(obj.values())
    elif isinstance(obj, (list, tuple, set)):
        children = list(obj)
    elif hasattr(obj, "__dict__") and not isinstance(obj, (mujoco.MjModel, mujoco.MjData)):
        children = list(vars(obj).values())
    else:
        children = []
    return any(_refers_to(c, targets, seen, depth + 1) for c in children)


def _episode(robot, index, grasps="fused", detector=None, kind="noncluttered"):
    """Run one episode of the v1 sets (the episodes these tests were written on); returns
    (policy, info, per-step (camera pose, goal, phase) list)."""
    from gamma.eval.runner import EvalConfig, start_episode

    config = EvalConfig(method=f"spa-{grasps}", robot=robot, kind=kind, set_version="v1")
    sim, _, pipe, policy, obs = start_episode(config, index, detector)
    assert isinstance(policy, SensePlanActPolicy) and policy.spa.grasps == grasps
    trace, done = [], False
    while not done:
        g = pipe.step(obs["gripper_depth"][None], obs["gripper_intrinsics"],
                      obs["gripper_camera_pose"][None], obs["gripper_pose"][None])
        phase = policy.phase
        obs, _, term, trunc, info = sim.step(policy.act(obs, g))
        trace.append((obs["gripper_camera_pose"].copy(), obs["goal_world"].copy(), phase))
        done = term or trunc
    return policy, info, trace


@pytest.fixture(scope="module")
def fused_episode():
    return _episode("fetch", 6)


def test_camera_stays_on_the_target_while_observing(fused_episode):
    _, _, trace = fused_episode
    angles, azimuths = [], []
    for T, goal, phase in trace:
        if phase != "observe":
            continue
        ray = goal - T[:3, 3]
        angles.append(math.degrees(math.acos(np.clip(ray @ T[:3, 2] / np.linalg.norm(ray),
                                                     -1, 1))))
        azimuths.append(math.atan2(-ray[1], -ray[0]))
    assert len(angles) >= 20
    # once the arm has caught up with the first viewpoint, the target stays well inside the
    # gripper camera's view (fovy 60 degrees: +-30 about the optical axis); the arm lags a
    # little behind the moving viewpoint
    settled = np.array(angles[len(angles) // 2:])
    assert settled.max() < 20.0 and np.median(settled) < 15.0
    sweep = np.degrees(np.ptp(np.unwrap(azimuths)))
    assert sweep > 0.5 * SPAConfig().sweep_deg  # the viewpoint travels along the arc


def test_fused_grasps_pick_the_target(fused_episode):
    policy, info, _ = fused_episode
    assert policy.plan_ok and info["grasp_called"] and info["grasp_success"]
    # the executed grasp is one of the fused grasps offered at planning time (or its half-turn
    # twin), not an annotation
    fused = policy.candidates
    T = policy.T_grasp
    d = np.linalg.norm(fused.positions - T[:3, 3], axis=1)
    k = int(np.argmin(d))
    assert d[k] < 1e-9
    R = fused.rotations[k]
    assert np.allclose(R, T[:3, :3]) or np.allclose(R @ np.diag([1, -1, -1]), T[:3, :3])


def test_nothing_detected_sweeps_again_then_gives_up():
    """With no grasp it sweeps again, then gives up before the step limit: it holds the
    grasp switch on (the simulator ignores a call this far from p_goal, so the episode then
    runs to the limit; before, the call ended it at once)."""
    policy, info, trace = _episode("b1z1", 1, detector=_Nothing())
    assert policy.phase == "failed" and not policy.plan_ok and policy.outcome == "no-plan"
    assert not info["grasp_success"]
    phases = [phase for _, _, phase in trace]
    # looked again (longer than one sweep may take), and gave up before the step limit
    assert phases.count("observe") > SPAConfig().max_observe_steps
    assert phases.index("failed") < get_robot("b1z1").episode_steps - 1
