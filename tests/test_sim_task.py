"""PickSim: actions, collisions, episode end, observations, success at the grasp call."""

import math

import numpy as np
import pytest

from gamma.geometry.camera import depth_to_world_points
from gamma.grasps import GraspSet
from gamma.sim.robots import get_robot
from gamma.sim.scenes.generator import generate_episode
from gamma.sim.tasks.pick import PickConfig, PickSim

B1Z1 = get_robot("b1z1")


#: Most tests call the grasp from where the robot starts, far from the target: they lift the
#: distance rule of the grasp switch (tested on its own below).
ANYWHERE = {"grasp_call_max_distance": None}


def _sim(config=None, source=lambda obj: None, seed=2, robot=B1Z1, cluttered=False):
    sim = PickSim(robot, config or PickConfig(**ANYWHERE), grasp_source=source)
    obs, info = sim.reset(generate_episode(seed, robot.name, robot.base_radius, cluttered))
    return sim, obs, info


def _action(sim, base=(0, 0, 0), arm=None, grip=-1.0):
    a = np.zeros(sim.action_dim)
    a[:3] = base
    if arm is not None:
        a[3:3 + sim.robot.n_arm] = arm
    a[-1] = grip
    return a


def test_base_velocity_integration_holonomic():
    sim, _, info = _sim()
    assert not info["start_in_collision"]
    x, y, yaw = sim.base_pose()
    dt, v = sim.config.control_dt, B1Z1.max_lin_vel
    _, _, _, _, info = sim.step(_action(sim, base=(0, 0.5, 0)))
    if not info["collided"]:
        expected = [x - math.sin(yaw) * 0.5 * v * dt, y + math.cos(yaw) * 0.5 * v * dt, yaw]
        np.testing.assert_allclose(sim.base_pose(), expected, atol=1e-9)
    x, y, yaw = sim.base_pose()
    info = sim.step(_action(sim, base=(0, 0, 1.0)))[4]
    if not info["collided"]:
        np.testing.assert_allclose(sim.base_pose(), [x, y, yaw + B1Z1.max_ang_vel * dt])


def test_differential_drive_ignores_lateral():
    import importlib.util

    if importlib.util.find_spec("gymnasium_robotics") is None:
        pytest.skip("gymnasium-robotics (Fetch assets) not installed")
    fetch = get_robot("fetch")
    sim, _, _ = _sim(robot=fetch)
    before = sim.base_pose()
    sim.step(_action(sim, base=(0, 1.0, 0)))
    np.testing.assert_allclose(sim.base_pose(), before, atol=1e-12)


def test_arm_increments_are_clipped_per_step_and_to_limits():
    sim, obs, _ = _sim()
    q0 = obs["arm_joints"].astype(float)
    obs = sim.step(_action(sim, arm=np.full(B1Z1.n_arm, 5.0)))[0]  # clipped to 1 step
    moved = obs["arm_joints"] - q0
    hi = np.asarray(B1Z1.arm_upper)
    # each joint moved by max_joint_step, or less where the limit (or a collision) stopped it
    assert np.all(moved <= B1Z1.max_joint_step + 1e-6)
    for _ in range(300):
        obs = sim.step(_action(sim, arm=np.ones(B1Z1.n_arm)))[0]
        if sim.done:
            break
    assert np.all(obs["arm_joints"] <= hi + 1e-6)


def test_base_never_passes_through_walls_and_collisions_count():
    sim, _, _ = _sim()
    room = sim.episode.room_size
    collided = 0
    for _ in range(120):  # drive straight ahead, turning slightly: a wall comes eventually
        info = sim.step(_action(sim, base=(1.0, 0.0, 0.05)))[4]
        collided += info["collided"]
        x, y, _ = sim.base_pose()
        assert 0 < x < room[0] and 0 < y < room[1]
        assert not sim.colliding()
    assert collided > 0 and info["collisions"] == collided
    assert info["path_length"] > 1.0


def test_grasp_call_ends_episode_and_step_limit_truncates():
    sim, _, _ = _sim(PickConfig(max_steps=5, **ANYWHERE))
    for _ in range(5):
        _, r, term, trunc, info = sim.step(_action(sim))
        assert not term and r == pytest.approx(-0.01)
    assert trunc and not info["grasp_success"] and not info["grasp_called"]
    assert np.isnan(info["grasp_match_distance"]) and np.isnan(info["grasp_match_angle_deg"])
    assert np.isnan(info["gaze_distance"]) and info["goal_in_gripper"] is None
    with pytest.raises(RuntimeError, match="reset"):
        sim.step(_action(sim))
    sim, _, _ = _sim()
    _, _, term, trunc, info = sim.step(_action(sim, base=(1, 0, 0), grip=1.0))
    assert term and not trunc and info["grasp_called"] and info["steps"] == 1
    assert info["grasps_available"] is False  # this source has no grasps


def _source_at(T_world_grasp):
    """A hand-made grasp source: one grasp at the given world pose, in the object frame."""
    def source(obj):
        T_obj = obj.pose
        T = np.linalg.inv(T_obj) @ T_world_grasp
        return GraspSet.from_matrices(T[None, :3, :3], T[None, :3, 3], [1.0])
    return source


def test_grasp_success_at_the_call_with_hand_made_grasps():
    # seed 3: the gripper at home holds its fingers above the target's support, so a grasp
    # there is feasible (GraspSR matches feasible grasps only, see the next test)
    sim, _, _ = _sim(seed=3)
    T = sim.gripper_pose()
    sim2, _, _ = _sim(seed=3, source=_source_at(T))  # the same episode, a grasp at the gripper pose
    _, r, _, _, info = sim2.step(_action(sim2, grip=1.0))
    assert info["grasp_success"] and r == pytest.approx(10.0 - 0.01)
    # the matched grasp's errors: the gripper stands on it
    assert info["grasp_match_distance"] < 1e-6 and info["grasp_match_angle_deg"] < 1e-3
    T_near = T.copy()
    T_near[:3, 3] += [0.0, 0.0, 0.04]
    sim_near, _, _ = _sim(seed=3, source=_source_at(T_near))
    info = sim_near.step(_action(sim_near, grip=1.0))[4]
    assert info["grasp_success"] and info["grasp_match_distance"] == pytest.approx(0.04)
    T_far = T.copy()
    T_far[:3, 3] += [0.0, 0.0, 0.12]
    sim3, _, _ = _sim(seed=3, source=_source_at(T_far))
    info = sim3.step(_action(sim3, grip=1.0))[4]
    assert not info["grasp_success"] and np.isnan(info["grasp_match_distance"])
    # rotated 180 degrees about the approach axis: still the same parallel-jaw grasp
    T_flip = T @ np.diag([1.0, -1.0, -1.0, 1.0])
    sim4, _, _ = _sim(seed=3, source=_source_at(T_flip))
    assert sim4.step(_action(sim4, grip=1.0))[4]["grasp_success"]
    sim5, _, _ = _sim(PickConfig(grasp_symmetric=False, **ANYWHERE), seed=3,
                      source=_source_at(T_flip))
    assert not sim5.step(_action(sim5, grip=1.0))[4]["grasp_success"]


def test_grasp_success_ignores_grasps_whose_fingers_pass_through_the_support():
    # seed 2: the target stands 6 mm above the gripper at home, so a grasp at the gripper pose
    # would put the lower finger 2 cm into the table: annotated, but not feasible
    sim, _, _ = _sim()
    T = sim.gripper_pose()
    sim2, _, _ = _sim(source=_source_at(T))
    assert len(sim2.target_grasps()) == 1 and len(sim2.feasible_grasps()) == 0
    np.testing.assert_array_equal(sim2.infeasible_grasps().positions,
                                  sim2.target_grasps().positions)
    info = sim2.step(_action(sim2, grip=1.0))[4]
    assert info["grasp_called"] and not info["grasp_success"]
    # the same grasp 5 cm higher clears the support and counts
    T_up = T.copy()
    T_up[2, 3] += 0.05
    sim3, _, _ = _sim(source=_source_at(T_up))
    assert len(sim3.feasible_grasps()) == 1 and len(sim3.infeasible_grasps()) == 0


def test_a_grasp_call_far_from_the_target_does_nothing():
    # the robot starts 1-2.5 m from the target: the call is ignored, the step runs as a normal
    # one (the base moves), and the episode goes on
    sim, _, _ = _sim(PickConfig())
    d = np.linalg.norm(sim.gripper_pose()[:3, 3] - sim.goal())
    assert d > 0.15
    before = sim.base_pose()
    _, r, term, trunc, info = sim.step(_action(sim, base=(0.0, 0.0, 1.0), grip=1.0))
    assert not term and not trunc and info["grasp_call_ignored"] and r == pytest.approx(-0.01)
    assert sim.base_pose()[2] != before[2] and not sim.done
    # with the gripper within 15 cm of p_goal the call ends the episode: place the target's
    # grasp point there by moving the limit instead of the arm
    sim2, _, _ = _sim(PickConfig(grasp_call_max_distance=d + 0.01))
    _, _, term, _, info = sim2.step(_action(sim2, grip=1.0))
    assert term and info["grasp_called"]


def test_observations_are_consistent():
    sim, obs, _ = _sim(cluttered=True)
    goal = sim.goal()
    x, y, yaw = sim.base_pose()
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    np.testing.assert_allclose(obs["goal_base"][:2], R.T @ (goal[:2] - [x, y]), atol=1e-5)
    T = obs["gripper_pose"].astype(float)
    np.testing.assert_allclose(obs["goal_gripper"], T[:3, :3].T @ (goal - T[:3, 3]), atol=1e-4)
    for cam in ("head", "gripper"):
        depth = obs[f"{cam}_depth"]
        assert depth.shape == (64, 64) and depth.dtype == np.float32 and depth.max() > 0
        pts, _ = depth_to_world_points(depth, obs[f"{cam}_intrinsics"].astype(float),
                                       obs[f"{cam}_camera_pose"].astype(float))
        # back-projected points lie inside the room, on or above the floor
        room = sim.episode.room_size
        assert pts[:, 2].min() > -1e-3 and pts[:, 2].max() < 1.5
        assert np.all(pts[:, :2] > -0.15) and np.all(pts[:, :2] < room + 0.15)
    assert "target_pose" not in obs  # privileged data stays in info


def test_physics_mode_runs_and_objects_rest():
    sim, obs, _ = _sim(PickConfig(mode="physics", settle_s=0.2, **ANYWHERE), cluttered=True)
    z0 = sim.goal()[2]
    for _ in range(3):
        obs, _, _, _, info = sim.step(_action(sim, base=(0.3, 0.0, 0.2), arm=np.full(6, 0.5)))
    assert all(np.all(np.isfinite(v)) for v in obs.values())
    assert abs(sim.goal()[2] - z0) < 0.01  # the target did not fall through its receptacle
    _, _, term, _, info = sim.step(_action(sim, grip=1.0))
    assert term and info["lift_success"] is False  # nothing between the fingers


def test_clear_of_support_analytic():
    from gamma.geometry import quat_from_axis_angle
    from gamma.grasps import GraspSet
    from gamma.sim.tasks.grasps import clear_of_support

    # top-down grasp (approach -z), closing along x: lowest point is the finger tip
    down = quat_from_axis_angle([0, 1.0, 0], np.pi / 2)  # body x -> world -z
    side = np.array([1.0, 0, 0, 0])  # approach +x, closing +y, height +z
    g = GraspSet([down, side], [[0, 0, 0.05], [0, 0, 0.05]], [1.0, 1.0])
    keep = clear_of_support(g, 0.0, 0.003, finger_reach=0.02, finger_half_span=0.05,
                            finger_half_height=0.01)
    # lowest corners: top-down 0.05 - 0.02 (finger tip) = 0.03; side 0.05 - 0.01 = 0.04
    assert keep.tolist() == [True, True]
    low = clear_of_support(g, 0.035, 0.0, 0.02, 0.05, 0.01)
    assert low.tolist() == [False, True]  # tip at 0.03 < 0.035; side fingers bottom at 0.04


def test_support_backoff_is_the_shortest_retreat_that_clears():
    """Analytic cases (vertical and 60-degree approaches, a horizontal one, a clear grasp)
    and, on random grasps, the round trip: retreated by the back-off a grasp is clear, a
    little less and it is not."""
    from gamma.geometry import quat_from_axis_angle
    from gamma.grasps import GraspSet
    from gamma.sim.tasks.grasps import clear_of_support, support_backoff

    dims = dict(finger_reach=0.02, finger_half_span=0.05, finger_half_height=0.01)
    down = quat_from_axis_angle([0, 1.0, 0], np.pi / 2)  # approach -z, closing +y
    tilt = quat_from_axis_angle([0, 1.0, 0], np.pi / 3)  # approach 60 degrees below horizontal
    side = np.array([1.0, 0, 0, 0])
    g = GraspSet([down, tilt, side, down], [[0, 0, 0.03], [0, 0, 0.03], [0, 0, 0.005],
                                            [0, 0, 0.2]], np.ones(4))
    d = support_backoff(g, 0.0, 0.02, **dims)
    s60, c60 = np.sin(np.pi / 3), np.cos(np.pi / 3)
    # top-down: tip at 0.01, 1 cm short of 0.02; tilted: lowest corner 0.03 - 0.02 s60 -
    # 0.01 c60 (tip, then the finger's height), lifted s60 per metre of retreat
    low60 = 0.03 - 0.02 * s60 - 0.01 * c60
    np.testing.assert_allclose(d[:2], [0.01, (0.02 - low60) / s60], rtol=1e-6)
    assert d[2] == np.inf and d[3] == 0.0

    rng = np.random.default_rng(3)
    q = rng.normal(size=(200, 4))
    g = GraspSet(q, rng.uniform(-0.05, 0.05, (200, 3)), np.ones(200))
    d = support_backoff(g, 0.0, 0.003, **dims)
    finite = np.isfinite(d)
    assert finite.sum() > 50 and np.all(g.rotations[~finite, 2, 0] >= 0)
    a = g.approach[finite]

    def moved(t):
        return GraspSet(g.quaternions[finite], g.positions[finite] - t[:, None] * a,
                        g.scores[finite])

    assert clear_of_support(moved(d[finite]), 0.0, 0.003, **dims).all()
    short = d[finite] > 1e-6
    assert not clear_of_support(moved(d[finite] * 0.999), 0.0, 0.003, **dims)[short].any()


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_a_saved_state_continues_the_episode_exactly(mode):
    """get_state mid-episode, set_state on another PickSim: the same steps follow, to the
    step limit, with the target's grasps as they were first computed."""
    from gamma.sim.tasks.grasps import mesh_annotation_source

    cfg = PickConfig(mode=mode, max_steps=12, **ANYWHERE)
    sim, _, _ = _sim(cfg, source=mesh_annotation_source, robot=get_robot("fetch"), seed=4)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (12, sim.action_dim))
    actions[:, -1] = -1.0
    for a in actions[:5]:
        sim.step(a)
    feasible = sim.feasible_grasps()
    assert feasible is not None and len(feasible)
    state = sim.get_state()
    first = [sim.step(a) for a in actions[5:]]
    other = PickSim(sim.robot, cfg, grasp_source=mesh_annotation_source)
    other.set_state(sim.episode, state)
    assert other.feasible_grasps() is not None
    np.testing.assert_array_equal(other.feasible_grasps().positions, feasible.positions)
    for (o1, r1, te1, tr1, i1), a in zip(first, actions[5:]):
        o2, r2, te2, tr2, i2 = other.step(a)
        for k in o1:
            np.testing.assert_array_equal(o2[k], o1[k], err_msg=k)
        assert (r2, te2, tr2) == (r1, te1, tr1)
        for k in ("steps", "collisions", "path_length", "grasps_available", "grasp_success"):
            assert i2.get(k) == i1.get(k), k
    assert tr1 and i1["grasps_available"] is True  # the limit, with the grasps known
    # a state saved without the grasps (an older file): they are computed again when asked
    older = PickSim(sim.robot, cfg, grasp_source=mesh_annotation_source)
    older.set_state(sim.episode, {k: v for k, v in state.items() if k != "grasps"})
    assert len(older.feasible_grasps()) == len(feasible)


def test_physics_mode_reports_the_robots_contact_force_with_the_scene():
    # driving into a wall: no force while the robot moves freely, a large one once it pushes
    # the wall (the base's velocity servo against a static geom); none in kinematic mode
    sim, _, _ = _sim(PickConfig(mode="physics", settle_s=0.05, **ANYWHERE))
    forces, collided = [], []
    for _ in range(80):
        info = sim.step(_action(sim, base=(1.0, 0.0, 0.05)))[4]
        forces.append(info["contact_force"])
        collided.append(info["collided"])
        if sum(collided) >= 5:
            break
    forces, collided = np.array(forces), np.array(collided)
    assert np.all(np.isfinite(forces)) and np.all(forces >= 0)
    assert collided.any(), "the robot never reached a wall"
    assert forces[~collided][:3].max() < 1.0  # moving freely at the start
    assert forces[collided].max() > 20.0  # the paper's force threshold: pushing a wall
    ksim, _, _ = _sim()
    assert ksim.step(_action(ksim, base=(1.0, 0.0, 0.0)))[4]["contact_force"] is None


def test_the_call_records_the_gaze_errors_and_p_goal_in_the_grasp_frame():
    """At a call: the gripper camera's distance and angle to p_goal (computed here from the
    camera's world pose), and p_goal in the grasp frame, from which the perception mount of
    gamma.sim.tasks.gaze_mounts gives the same errors."""
    from gamma.sim.tasks.gaze_mounts import perception_mount

    sim, _, _ = _sim()
    cam, T, goal = sim.gripper.pose(sim.data), sim.gripper_pose(), sim.goal()
    info = sim.step(_action(sim, grip=1.0))[4]
    ray = goal - cam[:3, 3]
    assert info["gaze_distance"] == pytest.approx(np.linalg.norm(ray), abs=1e-9)
    cos = ray @ cam[:3, 2] / np.linalg.norm(ray)
    assert info["gaze_angle_deg"] == pytest.approx(math.degrees(math.acos(cos)), abs=1e-6)
    assert info["gaze_success"] == (info["gaze_distance"] < 0.15
                                    and info["gaze_angle_deg"] < 10.0)
    g = np.asarray(info["goal_in_gripper"])
    np.testing.assert_allclose(T[:3, :3] @ g + T[:3, 3], goal, atol=1e-9)
    d, a = perception_mount("b1z1").errors(g)
    assert d[0] == pytest.approx(info["gaze_distance"], abs=1e-6)
    assert a[0] == pytest.approx(info["gaze_angle_deg"], abs=1e-4)


def test_feasible_and_infeasible_grasps_split_the_targets_annotation():
    from gamma.sim.episodes import eval_episode

    sim = PickSim(get_robot("fetch"))
    sim.reset(eval_episode("fetch", "cluttered", 3))
    target, feasible, infeasible = (sim.target_grasps(), sim.feasible_grasps(),
                                    sim.infeasible_grasps())
    assert len(feasible) > 0 and len(infeasible) > 0
    assert len(feasible) + len(infeasible) == len(target)
    both = np.concatenate([feasible.positions, infeasible.positions])
    key = np.lexsort(both.T)
    np.testing.assert_array_equal(both[key], target.positions[np.lexsort(target.positions.T)])


def test_the_privileged_detectors_read_the_targets_annotation():
    from gamma.perception.oracle import OracleDetector
    from gamma.perception.standin import StandInDetector
    from gamma.sim.episodes import eval_episode
    from gamma.sim.tasks.grasps import privileged_detector

    sim = PickSim(get_robot("fetch"))
    sim.reset(eval_episode("fetch", "noncluttered", 2))
    oracle = privileged_detector("oracle", sim, 3)
    assert isinstance(oracle, OracleDetector)
    np.testing.assert_array_equal(oracle.annotated.positions, sim.feasible_grasps().positions)
    assert isinstance(privileged_detector("standin", sim, 3), StandInDetector)
    with pytest.raises(ValueError, match="'oracle' or 'standin'"):
        privileged_detector("antipodal", sim, 3)
