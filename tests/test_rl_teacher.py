"""The servo teacher (analytic cases, closed loop) and the DAgger warm start."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gamma.geometry.rot6d import matrix_to_rot6d
from gamma.rl.bc import WarmStartConfig, _returns
from gamma.rl.state import proprio_state, state_layout, state_size
from gamma.rl.teacher import ServoConfig, ServoTeacher

N_ARM = 7  # Fetch
EE = ServoTeacher("fetch").ee


def _state(goal_base=(0.7, 0.0, 0.8), goal_grip=(0.3, 0.0, 0.0), reach=False,
           near_p=(0.0, 0.0, 0.0), near_R=None, grip_p=(0.4, 0.0, 0.9), grip_R=None):
    s, at = np.zeros(N_ARM + 28), state_layout(N_ARM)
    s[at["goal_base"]], s[at["goal_gripper"]] = goal_base, goal_grip
    s[at["gripper_position"]] = grip_p
    s[at["gripper_rotation"]] = matrix_to_rot6d(np.eye(3) if grip_R is None else grip_R)
    s[at["reachability"]] = float(reach)
    near_R = np.eye(3) if near_R is None else np.asarray(near_R)
    angle = np.arccos(np.clip((np.trace(near_R) - 1) / 2, -1, 1))
    s[at["nearest_position"]], s[at["nearest_rotation"]] = near_p, matrix_to_rot6d(near_R)
    s[at["nearest_distance"]], s[at["nearest_angle"]] = np.linalg.norm(near_p), angle
    return s[None]


def test_state_layout_names_the_parts_proprio_state_writes():
    rng = np.random.default_rng(0)
    R = Rotation.random(2, random_state=1).as_matrix()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R[0], [0.9, 0.2, 0.7]
    obs = {"gripper_pose": T, "base_pose": np.array([0.3, -0.1, 0.4]),
           "arm_joints": rng.normal(size=N_ARM), "goal_base": rng.normal(size=3),
           "goal_gripper": rng.normal(size=3)}
    rows = np.zeros((1, 10))
    rows[0, :3], rows[0, 3:9] = [0.1, 0.02, 0.0], matrix_to_rot6d(np.eye(3))
    s = proprio_state(obs, step=5, max_steps=20, reachability=False, rows=rows)
    at = state_layout(N_ARM)
    assert s.shape == (max(v.stop for v in at.values()),) == (state_size("fetch", True),)
    np.testing.assert_allclose(s[at["arm_joints"]], obs["arm_joints"], rtol=1e-6)
    np.testing.assert_allclose(s[at["goal_gripper"]], obs["goal_gripper"], rtol=1e-6)
    c, si = np.cos(0.4), np.sin(0.4)
    R_base = np.array([[c, -si, 0], [si, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(s[at["gripper_position"]],
                               R_base.T @ (T[:3, 3] - [0.3, -0.1, 0.0]), atol=1e-6)
    assert s[at["time"]][0] == pytest.approx(0.25) and s[at["reachability"]][0] == 0.0
    np.testing.assert_allclose(s[at["nearest_position"]], [0.1, 0.02, 0.0], atol=1e-7)
    assert s[at["nearest_distance"]][0] == pytest.approx(np.hypot(0.1, 0.02), rel=1e-6)


def test_base_turns_towards_the_goal_and_drives_only_when_facing_it():
    t = ServoTeacher("fetch")
    left = t.act(_state(goal_base=(0.0, 2.0, 0.8)))[0]
    assert left[2] > 0 and left[0] == 0  # turn counter-clockwise, no drive at 90 degrees
    right = t.act(_state(goal_base=(0.0, -2.0, 0.8)))[0]
    assert right[2] < 0
    ahead = t.act(_state(goal_base=(2.0, 0.0, 0.8)))[0]
    assert ahead[0] == 1.0 and ahead[2] == 0.0
    there = t.act(_state(goal_base=(ServoConfig().reach, 0.0, 0.8)))[0]
    assert there[0] == 0.0


def test_looks_at_the_goal_while_nothing_is_fused():
    t = ServoTeacher("fetch")
    far = t.act(_state(reach=True, goal_grip=(0.8, 0.0, 0.0)))[0]
    np.testing.assert_allclose(far[3:9], [1, 0, 0, 0, 0, 0])  # forward, no turn
    near = t.act(_state(reach=True, goal_grip=(0.1, 0.0, 0.0)))[0]
    assert near[3] == -1.0  # backs off to the look distance
    side = t.act(_state(reach=True, goal_grip=(0.0, 0.3, 0.0)))[0]
    # the approach axis x turns towards +y: a rotation about +z
    assert side[8] == 1.0 and abs(side[6]) < 1e-9 and abs(side[7]) < 1e-9
    assert side[9] == -1.0  # no grasp call without grasps


def test_goal_approach_descends_onto_the_goal_at_45_degrees_and_calls_there():
    t = ServoTeacher("fetch", config=ServoConfig(goal_approach=True))
    goal = np.array([0.8, 0.0, 0.7])
    x = np.array([np.cos(0.785), 0.0, -np.sin(0.785)])  # descending along +x of the base
    R = np.stack([x, [0.0, 1.0, 0.0], np.cross(x, [0.0, 1.0, 0.0])], axis=1)
    def act(back, grip_R=R):
        return t.act(_state(goal_base=goal, reach=True, grip_p=goal - back * x,
                            grip_R=grip_R))[0]
    on_line = act(0.3)
    np.testing.assert_allclose(on_line[3:9], [1, 0, 0, 0, 0, 0], atol=1e-6)
    assert on_line[9] == -1.0  # onwards along the approach axis, no call yet
    assert act(0.02)[9] == 1.0  # within call_distance, aligned: call
    # rolled by 0.3 rad about the approach axis: rolls back, holds the pre-grasp point
    rolled = act(0.1, R @ Rotation.from_rotvec([0.3, 0, 0]).as_matrix())
    assert rolled[6] < -0.9 and rolled[9] == -1.0
    assert rolled[3] < 0  # backs off to look_distance before p_goal
    # the closing axis's twin is as good: a half turn about the approach axis needs no turn
    twin = act(0.3, R @ np.diag([1.0, -1.0, -1.0]))
    np.testing.assert_allclose(twin[6:9], 0, atol=1e-6)
    # with fused grasps the rule is the grasp servo's, whatever goal_approach says
    grasp = _state(near_p=(0.05, 0.002, 0.0))
    np.testing.assert_array_equal(t.act(grasp), ServoTeacher("fetch").act(grasp))


def test_aligns_behind_the_grasp_then_approaches_and_calls_within_the_thresholds():
    t, c = ServoTeacher("fetch"), ServoConfig()
    # offset sideways: the target is the pre-grasp point 8 cm back along the approach axis
    a = t.act(_state(near_p=(0.05, 0.03, 0.0)))[0]
    expect = np.array([0.05 - c.pregrasp, 0.03, 0.0]) / EE.max_translation
    np.testing.assert_allclose(a[3:6], expect / np.abs(expect).max())
    # on the approach line: straight onto the grasp
    a = t.act(_state(near_p=(0.05, 0.002, 0.0)))[0]
    assert a[3] == 1.0 and abs(a[4]) < 0.5 and a[9] == -1.0
    # turned about z by 0.3 rad: turns back by the rotation's log, no call
    R = Rotation.from_rotvec([0, 0, 0.3]).as_matrix()
    a = t.act(_state(near_p=(0.01, 0.0, 0.0), near_R=R))[0]
    np.testing.assert_allclose(a[6:9], [0, 0, 1], atol=1e-9)
    assert a[9] == -1.0
    # within 3 cm and 0.1 rad: call
    R = Rotation.from_rotvec([0.05, 0, 0]).as_matrix()
    assert t.act(_state(near_p=(0.02, 0.0, 0.0), near_R=R))[0][9] == 1.0
    with pytest.raises(ValueError, match="nearest-grasp"):
        t.act(np.zeros((1, N_ARM + 17)))


def test_the_teacher_grasps_in_the_learning_environment():
    """Closed loop on training episodes, observation only: it must reach and call grasps
    that the environment's GraspSR test accepts."""
    from gamma.rl.env import GammaVecEnv, LearningEnvConfig
    from gamma.sim.tasks.pick import PickConfig

    env = GammaVecEnv(LearningEnvConfig(num_envs=2, num_workers=0, seed=1, use_depth=False,
                                        arm_control="ee", nearest_grasp_state=True,
                                        pick=PickConfig(head_camera=False)))
    t = ServoTeacher("fetch")
    try:
        obs, _ = env.reset()
        ended = success = 0
        for _ in range(env.max_steps):
            obs, _, term, trunc, info = env.step(t.act(obs["state"].numpy()))
            done = (term | trunc).numpy()
            ended += int(done.sum())
            success += int((info["grasp_success"][done] > 0.5).sum())
            if ended >= 2:
                break
    finally:
        env.close()
    assert ended >= 2 and success >= 1


def test_a_state_without_rows_shows_the_teacher_what_reachability_rows_do():
    """hb's state (no grasp rows) holds the same proprioception, p_goal and reachability flag
    as reachmm's, so the goal approach drives both alike."""
    from gamma.rl.env import GammaVecEnv, LearningEnvConfig
    from gamma.sim.tasks.pick import PickConfig

    states = {}
    for kind in ("reach", "none"):
        env = GammaVecEnv(LearningEnvConfig(num_envs=1, num_workers=0, seed=3, use_depth=False,
                                            arm_control="ee", nearest_grasp_state=True,
                                            grasp_state=kind, reward="goal_distance",
                                            pick=PickConfig(head_camera=False)))
        try:
            obs, _ = env.reset()
            assert ("grasps" in obs) == (kind == "reach")
            states[kind] = obs["state"].numpy()
        finally:
            env.close()
    np.testing.assert_array_equal(states["none"], states["reach"])
    t = ServoTeacher("fetch", config=ServoConfig(goal_approach=True))
    assert states["none"][0, t._at["reachability"]][0] == 1.0
    np.testing.assert_array_equal(t.act(states["none"]), t.act(states["reach"]))


def test_discounted_returns_stop_at_episode_ends_and_mark_unfinished_ones():
    r = np.array([[1.0], [1.0], [1.0], [1.0]])
    d = np.array([[False], [True], [False], [False]])
    G, known = _returns(r, d, 0.5)
    np.testing.assert_allclose(G[:, 0], [1.5, 1.0, 1.5, 1.0])
    np.testing.assert_array_equal(known[:, 0], [True, True, False, False])


def test_the_fit_learns_rare_calls_with_their_loss_share():
    """Calls are rare (one state in ~150): with their share of the switch's loss weight the
    fitted mean calls on them, and the other action dimensions follow their labels."""
    import gymnasium as gym

    from gamma.rl.bc import _fit
    from gamma.rl.policy import ActorCritic, PolicyConfig

    obs_space = gym.spaces.Dict({"state": gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)})
    act_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(2000, 4, generator=gen)
    calls = x[:, 0] > 2.4  # 22 of 2,000 states
    y = torch.stack([torch.tanh(x[:, 1]), -torch.tanh(x[:, 2]),
                     torch.where(calls, 1.0, -1.0)], dim=1).clamp(-0.97, 0.97)

    def fitted(share):
        model = ActorCritic(obs_space, act_space, config=PolicyConfig(state_features=32,
                                                                      trunk=(64,)))
        cfg = WarmStartConfig(epochs=10, call_share=share)
        _fit(model, None, x, y, cfg, torch.Generator().manual_seed(1))
        with torch.no_grad():
            return model.compute({"observations": x}, role="policy")[0]

    mean = fitted(0.25)
    assert (mean[calls, 2] > 0).float().mean() > 0.8  # it calls where the teacher did
    assert (mean[~calls, 2] > 0).float().mean() < 0.05  # and rarely elsewhere
    assert ((mean[:, :2] - y[:, :2]) ** 2).mean() < 0.02
    with pytest.raises(ValueError, match="call_share"):
        WarmStartConfig(call_share=1.0)


def test_warm_start_fits_the_teacher_and_checkpoints_before_ppo(tmp_path):
    from test_rl import _tiny

    from gamma.rl.agent import LearnedPolicy
    from gamma.rl.train import CHECKPOINT, WARM_START_LOG, WARM_START_POLICY, train

    cfg = _tiny(tmp_path, arm_control="ee", steps=10_000)
    warm = WarmStartConfig(rounds=2, steps_per_round=60, epochs=1)
    cfg = replace(cfg, preset=replace(cfg.preset, warm_start=warm))
    train(cfg, progress=False, max_updates=0)
    ckpt = torch.load(tmp_path / CHECKPOINT, weights_only=False)
    assert ckpt["updates"] == 0 and ckpt["env_steps"] == warm.env_steps(2) == 120
    rows = [json.loads(x) for x in (tmp_path / WARM_START_LOG).read_text().splitlines()]
    assert [r.get("actor") for r in rows[:2]] == ["teacher", "student"]
    assert [r.get("samples") for r in rows[:2]] == [60, 120] and "value_fit_r2" in rows[2]
    pol = LearnedPolicy(tmp_path / WARM_START_POLICY)
    assert float(pol.model.log_std.detach()[0]) == pytest.approx(warm.log_std)
    # PPO continues from the warm start's checkpoint
    train(cfg, resume=True, progress=False, max_updates=1)
    assert torch.load(tmp_path / CHECKPOINT, weights_only=False)["updates"] == 1
    # a preset that the teacher cannot drive is refused; the methods without grasps in their
    # state are warm-started by its approach to p_goal
    with pytest.raises(ValueError, match="warm start"):
        replace(cfg, preset=replace(cfg.preset, arm_control="joint"))
    assert replace(cfg, method="reachmm").env_config().grasp_state == "reach"
    assert replace(cfg, method="hb").env_config().grasp_state == "none"


def test_servo_method_acts_on_pick_observations_without_the_simulator():
    from test_rl import first_evaluation_step

    from gamma.eval.methods import METHODS
    from gamma.sim.robots import get_robot

    make = METHODS["servo"].make
    assert not getattr(make, "privileged", False)
    sim, obs, pipe = first_evaluation_step()
    policy = make(get_robot("fetch"), pipe, type("C", (), {"seed": 0})())
    a = policy.act(obs)
    assert a.shape == (sim.action_dim,) and np.all(np.abs(a) <= 1.0)
    assert a[-1] == -1.0  # nothing fused: no grasp call
