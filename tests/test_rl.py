"""Policy learning: encoders, the learning environment, rewards, PPO updates and resume."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from gamma.rl.env import GammaVecEnv, LearningEnvConfig
from gamma.rl.policy import DepthEncoder, GraspEncoder, PolicyConfig
from gamma.rl.presets import PPOConfig, TrainPreset
from gamma.rl.state import state_size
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


def _tiny(out, steps=64, arm_control="joint"):
    from gamma.rl.train import TrainConfig

    preset = TrainPreset(ppo=PPOConfig(rollouts=8), policy=PolicyConfig(
        pointnet=(8, 8, 8), state_features=8, trunk=(16,)), num_envs=2, num_workers=0,
        n_grasps=4, use_depth=False, checkpoint_every=1, arm_control=arm_control,
        nearest_grasp_state=arm_control == "ee")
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


def test_checkpoints_leave_the_episodes_running_and_a_resume_without_their_state_cuts_them(
        tmp_path, monkeypatch):
    from gamma.rl import train as rl_train
    from gamma.rl.env import GammaVecEnv

    resets = []
    reset = GammaVecEnv.reset

    def counted(self, **kwargs):
        resets.append(kwargs.get("seed"))
        return reset(self, **kwargs)

    monkeypatch.setattr(GammaVecEnv, "reset", counted)
    run = _tiny(tmp_path / "run", steps=80)  # 5 updates, a checkpoint after each
    rl_train.train(run, progress=False, max_updates=3)
    assert len(resets) == 1  # at the start only: the checkpoints did not restart episodes
    rows = [json.loads(x) for x in (tmp_path / "run" / "train_log.jsonl").read_text()
            .splitlines()]
    assert [r["episodes_cut"] for r in rows] == [0, 0, 0]
    rl_train.train(run, resume=True, progress=False, max_updates=4)
    assert len(resets) == 1  # resumed from the saved environments
    (tmp_path / "run" / rl_train.ENV_STATE).unlink()
    rl_train.train(run, resume=True, progress=False, max_updates=5)
    assert len(resets) == 2  # restarted explicitly, and the log says what was lost
    rows = [json.loads(x) for x in (tmp_path / "run" / "train_log.jsonl").read_text()
            .splitlines()]
    assert [r["episodes_cut"] for r in rows] == [0, 0, 0, 0, 2]


@pytest.mark.parametrize("arm_control", ["joint", "ee"])
def test_learned_policy_acts_from_a_saved_checkpoint(tmp_path, arm_control):
    from gamma.rl.agent import LearnedPolicy
    from gamma.rl.train import POLICY, train

    train(_tiny(tmp_path, arm_control=arm_control), progress=False, max_updates=1)
    sim, obs, pipe = first_evaluation_step()
    policy = LearnedPolicy(tmp_path / POLICY, pipe)
    a1 = policy.act(obs)
    # PickSim's joint action either way (a twist policy's twist converted by its controller)
    assert a1.shape == (sim.action_dim,) and np.all(np.abs(a1) <= 1.0)
    assert (policy.controller is not None) == (arm_control == "ee")
    np.testing.assert_array_equal(a1, policy.act(obs))  # deterministic
    with pytest.raises(FileNotFoundError):
        LearnedPolicy(tmp_path / "missing.pt", pipe)


def first_evaluation_step():
    """(sim, first observation, a reset pipeline whose detector finds nothing) of Fetch
    non-cluttered evaluation episode 0: what a learned policy acts on in gamma eval."""
    from gamma.pipeline import GraspabilityPipeline
    from gamma.sim.episodes import eval_episode
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickSim

    sim = PickSim(get_robot("fetch"))
    obs, _ = sim.reset(eval_episode("fetch", "noncluttered", 0))
    pipe = GraspabilityPipeline(_NoGrasps(), 1)
    pipe.reset([0], [sim.goal()])
    return sim, obs, pipe


class _NoGrasps:
    def detect(self, points, camera_pose, *, scene_points=None):
        from gamma.grasps import GraspSet

        return GraspSet.empty()


@pytest.mark.slow
def test_gamma_eval_runs_the_shipped_checkpoint(tmp_path, capsys, monkeypatch):
    from gamma import cli
    from gamma.rl import agent

    out = tmp_path / "eval"
    # every learned method, each with its shipped Fetch checkpoint, on an episode past 500
    learned = ("gamma", "gamma-nofusion", "reachmm", "hb")
    assert cli.main(["eval", "--methods", *learned, "--robots",
                     "fetch", "--sets", "noncluttered", "--episodes", "519:520", "--workers",
                     "1", "--no-progress", "--out", str(out)]) == 0
    text = (out / "table.md").read_text()
    assert "fetch/noncluttered@v2[519:520]@" in text
    assert all(f"| {m} |" in text for m in learned)
    # a checkpoint that does not exist, or none shipped for the pair: one-line error
    assert cli.main(["eval", "--methods", "gamma", "--robots", "fetch", "-n", "1",
                     "--checkpoint", str(tmp_path / "none.pt"), "--out", str(out)]) == 2
    monkeypatch.setattr(agent, "CHECKPOINT_DIR", tmp_path / "no-checkpoints")
    assert cli.main(["eval", "--methods", "hb", "--robots", "fetch", "-n", "1",
                     "--out", str(out)]) == 2
    assert "no shipped checkpoint for hb on fetch" in capsys.readouterr().err


def test_nearest_grasp_takes_the_closer_twin_and_the_goal_without_grasps():
    from scipy.spatial.transform import Rotation

    from gamma.geometry.rot6d import matrix_to_rot6d, rot6d_to_matrix
    from gamma.rl.state import nearest_grasp

    def row(p, R, score=1.0):
        return np.concatenate([p, matrix_to_rot6d(R), [score]])

    # a grasp 3 cm ahead turned 170 degrees about the approach axis is 10 degrees from the
    # gripper's pose through its twin; another 20 cm away at identity is farther by Eq. (7)'s
    # weights (0.3 * 0.2 = 0.06 against 0.3 * 0.03 + 0.2 * 0.175 = 0.044)
    turned = Rotation.from_rotvec([np.radians(170), 0, 0]).as_matrix()
    rows = np.stack([row([0.20, 0, 0], np.eye(3)), row([0.03, 0, 0], turned)])
    out = nearest_grasp(rows, reachability=False)
    np.testing.assert_allclose(out[:3], [0.03, 0, 0])
    R = rot6d_to_matrix(out[3:9])
    np.testing.assert_allclose(np.degrees(Rotation.from_matrix(R).magnitude()), 10.0, atol=1e-6)
    np.testing.assert_allclose(out[9:], [0.03, np.radians(10)], atol=1e-9)
    # order of the rows does not matter
    np.testing.assert_allclose(nearest_grasp(rows[::-1], False), out)
    # reachability rows: p_goal, identity rotation, angle 0
    reach = np.stack([row([0.4, 0.1, 0], turned), row([0.4, 0.1, 0], np.eye(3))])
    out = nearest_grasp(reach, reachability=True)
    np.testing.assert_allclose(out, np.concatenate([[0.4, 0.1, 0], matrix_to_rot6d(np.eye(3)),
                                                    [np.hypot(0.4, 0.1), 0.0]]))


def test_state_with_the_nearest_grasp_has_its_size():
    env = _env(nearest_grasp_state=True, arm_control="ee")
    try:
        obs, _ = env.reset(seed=0)
        assert obs["state"].shape == (2, state_size("fetch", True))
        assert state_size("fetch", True) == state_size("fetch") + 11
        # no grasps at the start: the nearest "grasp" is p_goal in the gripper frame
        torch.testing.assert_close(obs["state"][:, -11:-8], obs["state"][:, 10:13])
    finally:
        env.close()


def test_pooled_rate_pools_episodes_and_the_run_figures_are_written(tmp_path):
    from gamma.rl.curves import plot_runs, plot_training, pooled_rate

    rows = [{"env_steps": 100 * (i + 1), "episodes": n, "grasp_sr": sr, "return": 1.0,
             "episode_length": 10.0, "term/r_gg": 0.0, "term/total": 0.0}
            for i, (n, sr) in enumerate([(1, 1.0), (3, 0.0), (0, None), (4, 0.5)])]
    # window 3 around row 1: rows 0-2, 1 success of 4 episodes (not the mean of the rates)
    rate = pooled_rate(rows, window=3)
    assert rate[1] == pytest.approx(25.0)
    assert rate[3] == pytest.approx(100 * 2 / 4)  # rows 2-3 (the window's end)
    assert plot_runs({"a": rows, "b": rows[:2]}, tmp_path / "runs.png").stat().st_size > 1000
    assert plot_training(rows, tmp_path / "one.png").stat().st_size > 1000
    warm = [{"round": i, "actor": "student", "samples": 50 * (i + 1), "episodes": 3,
             "grasp_sr": 0.5} for i in range(2)] + [{"value_fit_r2": 0.5}]
    assert plot_training(rows, tmp_path / "w.png", warm_start=warm).stat().st_size > 1000
    with pytest.raises(ValueError, match="no rows"):
        plot_runs({"empty": []}, tmp_path / "x.png")


def test_a_checkpoint_from_before_the_arm_and_state_options_resumes(tmp_path):
    from gamma.rl.train import CHECKPOINT, ENV_STATE, train

    cfg = _tiny(tmp_path)
    train(cfg, progress=False, max_updates=1)
    path = tmp_path / CHECKPOINT
    ckpt = torch.load(path, weights_only=False)
    for key in ("arm_control", "nearest_grasp_state", "warm_start", "reward", "update_threads"):
        del ckpt["config"]["train"]["preset"][key]
    torch.save(ckpt, path)
    (tmp_path / ENV_STATE).unlink()  # written before the environments were saved
    train(cfg, resume=True, progress=False, max_updates=2)  # joint actions, no nearest grasp
    resumed = torch.load(path, weights_only=False)
    assert resumed["updates"] == 2
    # such a run's updates ran on one thread, and so the resumed ones do
    assert resumed["config"]["train"]["preset"]["update_threads"] == 1
    # the same checkpoint does not resume a run with twist actions
    with pytest.raises(ValueError, match="another configuration"):
        train(_tiny(tmp_path, arm_control="ee"), resume=True, progress=False, max_updates=3)


def test_the_paper_reward_preset_trains_on_the_reward_as_written():
    from gamma.rewards import RewardConfig
    from gamma.rl.train import TrainConfig

    paper = TrainConfig(preset="cpu-paper").env_config().reward_config
    assert paper == RewardConfig.paper()
    assert (paper.approach_weight, paper.gg_weight, paper.graspability_cap) == (0.0, 1.0, None)
    assert (paper.graspability, paper.success_on) == ("score_sum", "distance")
    assert TrainConfig(preset="cpu").env_config().reward_config == RewardConfig()


def test_the_training_pipeline_settings_reach_the_checkpoint_and_name_the_run(tmp_path):
    from gamma.fusion import FusionConfig
    from gamma.pipeline import PipelineConfig
    from gamma.rl.agent import checkpoint_fusion, read_policy_file
    from gamma.rl.command import TrainRequest, resolve, train_config
    from gamma.rl.train import POLICY, train

    fusion = FusionConfig(angle_threshold=0.7, min_support=3)
    pipeline = PipelineConfig(detect_every=5, fusion=fusion)
    cfg = replace(_tiny(tmp_path / "run"), pipeline=pipeline)
    train(cfg, progress=False, max_updates=1)
    assert checkpoint_fusion(tmp_path / "run" / POLICY) == fusion  # what gamma eval runs
    env = read_policy_file(tmp_path / "run" / POLICY)["config"]["env"]
    assert env["pipeline"]["detect_every"] == 5
    assert env["pipeline"]["state"]["n_grasps"] == 4  # the preset's K
    with pytest.raises(ValueError, match="another configuration"):
        train(replace(cfg, pipeline=None), resume=True, progress=False, max_updates=2)
    # the command line's options: PipelineConfig's fields, the defaults giving None
    from gamma.cli import parse

    _, args = parse("train", ["--angle-threshold", "0.7", "--min-support", "3",
                              "--detect-every", "5"])
    assert train_config(resolve(args)).pipeline == pipeline
    assert train_config(resolve(TrainRequest())).pipeline is None
    for argv, says in ((["--n-grasps", "64"], "the preset's n_grasps"),
                       (["--no-use-fusion"], "drop --no-use-fusion")):
        with pytest.raises(ValueError, match=says):
            train_config(resolve(parse("train", argv)[1]))


def test_only_long_runs_annotate_the_whole_pool_before_they_start(monkeypatch):
    import gamma.sim.tasks.grasps as grasps
    from gamma.rl.train import EAGER_ANNOTATION_STEPS, prepare

    calls = []
    monkeypatch.setattr(grasps, "annotate_pool", lambda **kw: calls.append(kw))
    prepare(progress=False, workers=2, annotate=False)
    assert calls == []
    prepare(progress=False, workers=2, annotate=True)
    assert calls == [{"workers": 2, "progress": False, "missing_only": True}]
    assert EAGER_ANNOTATION_STEPS <= 600_000   # the shipped recipe's runs annotate first


def test_a_run_records_its_training_pool_and_resumes_only_on_it(tmp_path):
    """training_pool=3 is what the run records (the whole pinned pool without it); a resume
    asking for another pool is refused."""
    import json

    from gamma.rl.train import train
    from gamma.sim.episodes import training_pool_size

    train(replace(_tiny(tmp_path / "three"), training_pool=3), progress=False, max_updates=1)
    assert json.loads((tmp_path / "three" / "config.json").read_text())["train"][
        "training_pool"] == 3
    with pytest.raises(ValueError, match="training_pool"):
        train(replace(_tiny(tmp_path / "three"), training_pool=4), resume=True, progress=False,
              max_updates=2)
    train(_tiny(tmp_path / "all"), progress=False, max_updates=1)
    assert json.loads((tmp_path / "all" / "config.json").read_text())["train"][
        "training_pool"] == training_pool_size("fetch", "noncluttered")
    with pytest.raises(ValueError, match="training_pool"):
        replace(_tiny(tmp_path / "x"), training_pool=0)


def test_a_run_started_from_a_policy_file_starts_from_its_weights(tmp_path):
    """init_policy: the new run's network and scaler before its first update (kept as its
    warm-start policy) are the file's (no critic fit asked for), no DAgger runs, the file's
    digest is recorded; a file of another network is refused."""
    import hashlib
    import json

    from gamma.rl.train import WARM_START_LOG, WARM_START_POLICY, train

    train(_tiny(tmp_path / "a"), progress=False, max_updates=2)
    source = tmp_path / "a" / "policy.pt"
    cfg = replace(_tiny(tmp_path / "b"), init_policy=str(source), init_critic_steps=0)
    train(cfg, progress=False, max_updates=0)
    a, b = (torch.load(p, weights_only=True) for p in (source, tmp_path / "b" / WARM_START_POLICY))
    assert b["env_steps"] == 0 and not (tmp_path / "b" / WARM_START_LOG).exists()
    for part in ("model", "observation_scaler"):
        for k in a[part]:
            torch.testing.assert_close(a[part][k], b[part][k], rtol=0, atol=0)
    train_cfg = json.loads((tmp_path / "b" / "config.json").read_text())["train"]
    assert train_cfg["init_policy_sha256"] == hashlib.sha256(source.read_bytes()).hexdigest()
    other = replace(_tiny(tmp_path / "d"), init_policy=str(source), init_critic_steps=0)
    other = replace(other, preset=replace(other.preset, policy=replace(
        other.preset.policy, pointnet=(8, 8, 16))))
    with pytest.raises(ValueError, match="another network"):
        train(other, progress=False, max_updates=0)
    with pytest.raises(ValueError, match="init_policy"):
        replace(_tiny(tmp_path / "e"), init_policy=str(tmp_path / "missing.pt"))


def test_the_critic_fit_moves_only_the_value_head_towards_the_returns(tmp_path):
    """fit_critic on 3-step episodes: the value head alone changes, fitted to the rollout's
    discounted returns with R^2 > 0 (a constant would give 0), on every ended episode."""
    from gamma.rl.bc import fit_critic
    from gamma.rl.train import make_agent

    env = _env(pick=PickConfig(max_steps=3))
    try:
        preset = _tiny(tmp_path).preset
        agent, model = make_agent(env, preset, "cpu", 64, tmp_path)
        before = {k: v.clone() for k, v in model.state_dict().items()}
        row = fit_critic(env, agent, model, 60, seed=1, progress=False,
                         log_path=tmp_path / "log.jsonl")
        after = model.state_dict()
        for k in before:
            assert torch.equal(before[k], after[k]) != k.startswith("value_head"), k
        assert row["episodes"] >= 18 and row["critic_fit_steps"] == 60
        assert row["value_fit_r2"] is not None and row["value_fit_r2"] > 0
    finally:
        env.close()
