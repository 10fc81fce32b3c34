"""Policy learning: encoders, the learning environment, rewards, PPO updates and resume."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from gamma.rl.env import GammaVecEnv, LearningEnvConfig, state_size
from gamma.rl.policy import DepthEncoder, GraspEncoder, PolicyConfig
from gamma.rl.presets import PPOConfig, TrainPreset
from gamma.sim.tasks.pick import PickConfig


def test_pointnet_is_invariant_to_row_order():
    torch.manual_seed(0)
    enc = GraspEncoder(PolicyConfig(pointnet=(16, 32, 64)))
    rows = torch.randn(3, 20, 10)
    perm = torch.randperm(20)
    out = enc(rows)
    assert out.shape == (3, 64)
    torch.testing.assert_close(out, enc(rows[:, perm]))
    # and it is not a constant: another set of rows gives other features
    assert not torch.allclose(out, enc(rows + 1.0))
    with pytest.raises(ValueError, match="rows"):
        enc(rows[0])
    assert DepthEncoder(PolicyConfig(), 2, (64, 64))(torch.zeros(2, 2, 64, 64)).shape == (2, 128)


def _env(**kw):
    base = dict(robot="fetch", num_envs=2, num_workers=0, seed=3, use_depth=False,
                pipeline=_small_pipeline(8))
    base.update(kw)
    return GammaVecEnv(LearningEnvConfig(**base))


def _small_pipeline(k):
    from gamma.pipeline import PipelineConfig

    p = PipelineConfig()
    return replace(p, state=replace(p.state, n_grasps=k))


def test_observations_and_reachability_rows_without_grasps():
    env = _env()
    try:
        obs, _ = env.reset(seed=0)
        assert obs["grasps"].shape == (2, 8, 10) and obs["state"].shape == (2, state_size("fetch"))
        assert "depth" not in obs
        assert env.single_observation_space["grasps"].shape == (8, 10)
        # at the start nothing is fused: the rows are Eq. (5)'s reachability rows, p_goal
        # with random orientations (in the gripper frame: p_goal's grasp-frame coordinates)
        goal_gripper = obs["state"][:, 10:13]  # after the 7 arm joints and goal_base
        for e in range(2):
            assert obs["state"][e, -1] == 1.0  # the reachability flag
            torch.testing.assert_close(obs["grasps"][e, :, :3],
                                       goal_gripper[e].expand(8, 3), atol=1e-5, rtol=0)
            assert obs["grasps"][e, :, 3:9].std(dim=0).min() > 0.05  # orientations differ
    finally:
        env.close()


def test_reward_total_is_the_sum_of_its_weighted_terms_and_far_calls_do_nothing():
    env = _env()
    try:
        env.reset(seed=1)
        a = np.zeros((2, env.single_action_space.shape[0]), np.float32)
        a[:, -1] = 1.0  # grasp calls from 1-2.5 m away: ignored
        for _ in range(3):
            _, r, term, trunc, info = env.step(a)
            assert not term.any() and not trunc.any()
            t = info["terms"]
            cfg = env.config.reward_config
            np.testing.assert_allclose(t["total"], cfg.o2g_weight * t["r_o2g"] + t["approach"]
                                       + t["success"] + t["slack"] + t["force"])
            np.testing.assert_allclose(r.numpy(), t["total"], rtol=1e-6)
            np.testing.assert_allclose(t["r_o2g"], (1 - t["sigma"]) * t["r_go"]
                                       + t["sigma"] * t["r_gg"])
    finally:
        env.close()


def test_truncation_gives_final_observation_and_time_out():
    env = _env(pick=PickConfig(max_steps=3))
    try:
        env.reset(seed=2)
        a = torch.zeros(2, env.single_action_space.shape[0])
        a[:, 2] = 0.5  # turn in place
        for _ in range(3):
            obs, _, term, trunc, info = env.step(a)
        assert trunc.all() and not term.any() and info["time_out"].all()
        assert info["_final_obs"].all()
        # the final observation is the ended episode's step 3 of 3, obs the new episode's
        # first step; both are the policy's observation layout
        assert torch.allclose(info["final_obs"]["state"][:, -2], torch.ones(2))
        assert torch.allclose(obs["state"][:, -2], torch.zeros(2))
        assert set(info["final_obs"]) == set(obs)
    finally:
        env.close()


def _tiny(out, steps=64):
    from gamma.rl.train import TrainConfig

    preset = TrainPreset(ppo=PPOConfig(rollouts=8), policy=PolicyConfig(
        pointnet=(8, 8, 8), state_features=8, trunk=(16,)), num_envs=2, num_workers=0,
        n_grasps=4, use_depth=False, checkpoint_every=1)
    return TrainConfig(method="gamma", robot="fetch", steps=steps, preset=preset, seed=5,
                       out=str(out))


def test_ppo_updates_change_parameters_and_resume_exactly(tmp_path):
    from gamma.rl.train import CHECKPOINT, train

    full = _tiny(tmp_path / "full")
    train(full, progress=False, max_updates=3)
    first = _tiny(tmp_path / "resumed")
    train(first, progress=False, max_updates=1)
    w1 = torch.load(tmp_path / "resumed" / CHECKPOINT, weights_only=False)["modules"]
    with pytest.raises(FileExistsError):
        train(first, progress=False, max_updates=1)
    # a run killed after logging update 2 but before checkpointing it, mid-line
    with open(tmp_path / "resumed" / "train_log.jsonl", "a") as fh:
        fh.write('{"update": 2, "lost": true}\n{"update": 3, "env_st')
    train(first, resume=True, progress=False, max_updates=3)
    rows = [json.loads(x) for x in (tmp_path / "resumed" / "train_log.jsonl").read_text()
            .splitlines()]
    assert [r["update"] for r in rows] == [1, 2, 3] and not any("lost" in r for r in rows)
    a = torch.load(tmp_path / "full" / CHECKPOINT, weights_only=False)["modules"]["policy"]
    b = torch.load(tmp_path / "resumed" / CHECKPOINT, weights_only=False)["modules"]["policy"]
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    # the updates moved the weights
    assert any(not torch.equal(w1["policy"][k], a[k]) for k in a)
    # another configuration cannot resume this run
    other = replace(_tiny(tmp_path / "resumed"), seed=6)
    with pytest.raises(ValueError, match="another configuration"):
        train(other, resume=True, progress=False, max_updates=4)
    lines = (tmp_path / "full" / "train_log.jsonl").read_text().splitlines()
    assert len(lines) == 3


def test_learned_policy_acts_from_a_saved_checkpoint(tmp_path):
    from gamma.pipeline import GraspabilityPipeline
    from gamma.rl.agent import LearnedPolicy
    from gamma.rl.train import POLICY, train
    from gamma.sim.episodes import eval_episode
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickSim

    train(_tiny(tmp_path), progress=False, max_updates=1)
    sim = PickSim(get_robot("fetch"))
    obs, _ = sim.reset(eval_episode("fetch", "noncluttered", 0))
    pipe = GraspabilityPipeline(_NoGrasps(), 1)
    pipe.reset([0], [sim.goal()])
    policy = LearnedPolicy(tmp_path / POLICY, pipe)
    a1 = policy.act(obs)
    assert a1.shape == (sim.action_dim,) and np.all(np.abs(a1) <= 1.0)
    np.testing.assert_array_equal(a1, policy.act(obs))  # deterministic
    with pytest.raises(FileNotFoundError):
        LearnedPolicy(tmp_path / "missing.pt", pipe)


class _NoGrasps:
    def detect(self, points, camera_pose, *, scene_points=None):
        from gamma.grasps import GraspSet

        return GraspSet.empty()


def test_gamma_eval_runs_the_shipped_checkpoint(tmp_path, capsys):
    from gamma import cli

    out = tmp_path / "eval"
    assert cli.main(["eval", "--methods", "gamma", "--robots", "fetch", "--sets",
                     "noncluttered", "-n", "1", "--workers", "1", "--no-progress", "--out",
                     str(out)]) == 0
    text = (out / "table.md").read_text()
    assert "| gamma |" in text and "fetch/noncluttered@v1[0:1]@" in text
    # a checkpoint that does not exist, or one for a method not in the run: one-line error
    assert cli.main(["eval", "--methods", "gamma", "--robots", "fetch", "-n", "1",
                     "--checkpoint", str(tmp_path / "none.pt"), "--out", str(out)]) == 2
    assert cli.main(["eval", "--methods", "gamma", "--robots", "b1z1", "-n", "1",
                     "--out", str(out)]) == 2  # no B1Z1 checkpoint ships
    assert "no shipped checkpoint" in capsys.readouterr().out
