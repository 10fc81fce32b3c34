"""The gripper switch as a Bernoulli call (PolicyConfig.switch_head="bernoulli"): its
probabilities, log-probabilities and entropy against scipy, its deterministic and sampled
actions, and a PPO run and evaluation through it."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from scipy import stats

from gamma.rl.policy import ActorCritic, PolicyConfig

A = 11  # fetch: base 3, arm 7, switch 1


def _model(prior=0.005, seed=0, **kw):
    torch.manual_seed(seed)
    obs = gym.spaces.Dict({"state": gym.spaces.Box(-np.inf, np.inf, (6,), np.float32)})
    act = gym.spaces.Box(-1.0, 1.0, (A,), np.float32)
    cfg = PolicyConfig(state_features=8, trunk=(16,), switch_head="bernoulli",
                       call_prior=prior, **kw)
    return ActorCritic(obs, act, "cpu", cfg)


def test_the_call_starts_at_its_prior_whatever_the_state():
    model = _model(prior=0.02)
    x = torch.randn(64, 6) * 5
    with torch.no_grad():
        _, out = model.act({"observations": x}, role="policy")
    torch.testing.assert_close(out["call_probability"], torch.full((64,), 0.02), rtol=1e-5,
                               atol=0)
    # the deterministic action does not call below 1/2, and its switch is -1
    mean = model.policy_mean(x)
    assert mean.shape == (64, A) and torch.all(mean[:, -1] == -1.0)
    assert torch.all(mean[:, :-1].abs() <= 1.0)


def test_log_prob_and_entropy_are_the_normal_and_bernoulli_ones():
    model = _model()
    with torch.no_grad():  # a logit that depends on the state, on both sides of 0
        model.mean.weight[-1].normal_(0, 3.0)
        model.mean.bias[-1] = 0.0
    x = torch.randn(32, 6)
    with torch.no_grad():
        actions, out = model.act({"observations": x}, role="policy")
        taken = actions.clone()
        taken[:16, -1] *= -1  # the other switch value for half of them
        _, out2 = model.act({"observations": x, "taken_actions": taken}, role="policy")
        entropy = model.get_entropy(role="policy")
    assert set(np.unique(actions[:, -1].numpy())) <= {-1.0, 1.0}
    mean = out["mean_actions"][:, :-1].numpy()
    std = np.exp(out["log_std"][:, :-1].numpy())
    p = out2["call_probability"].numpy().astype(np.float64)
    called = taken[:, -1].numpy() > 0
    want = (stats.norm.logpdf(taken[:, :-1].numpy(), mean, std).sum(axis=1)
            + np.where(called, np.log(p), np.log1p(-p)))
    np.testing.assert_allclose(out2["log_prob"][:, 0].numpy(), want, rtol=1e-4, atol=1e-4)
    # summed over the dimensions, as skrl's Gaussian's (its PPO takes the batch mean)
    assert entropy.shape == (32, 1)
    want_entropy = stats.norm(mean, std).entropy().sum(axis=1) + stats.bernoulli(p).entropy()
    np.testing.assert_allclose(entropy[:, 0].numpy(), want_entropy, rtol=1e-4, atol=1e-6)
    with torch.no_grad():  # a Gaussian switch's model gives the same shape
        gauss = ActorCritic(model.observation_space, model.action_space, "cpu",
                            PolicyConfig(state_features=8, trunk=(16,)))
        gauss.act({"observations": x}, role="policy")
        assert gauss.get_entropy(role="policy").shape == entropy.shape
    # the deterministic switch calls exactly where the probability exceeds 1/2
    with torch.no_grad():
        det = model.policy_mean(x)[:, -1].numpy()
    np.testing.assert_array_equal(det > 0, out["call_probability"].numpy() > 0.5)


def test_sampled_calls_follow_their_probability():
    prior = 0.3
    model = _model(prior=prior)
    x = torch.zeros(4000, 6)
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        a = model.sample(x, gen)
    calls = int((a[:, -1] > 0).sum())
    # a two-sided binomial test at 1e-6: fails only for a wrong call probability
    assert stats.binomtest(calls, 4000, prior).pvalue > 1e-6
    assert set(np.unique(a[:, -1].numpy())) == {-1.0, 1.0}
    # the same generator state gives the same actions
    again = model.sample(x, torch.Generator().manual_seed(1))
    torch.testing.assert_close(a, again, rtol=0, atol=0)


def test_policy_config_rejects_a_bad_switch():
    with pytest.raises(ValueError, match="switch_head"):
        PolicyConfig(switch_head="beta")
    with pytest.raises(ValueError, match="call_prior"):
        PolicyConfig(call_prior=1.0)
    from gamma.rl.config import WarmStartConfig
    from gamma.rl.presets import TrainPreset

    with pytest.raises(ValueError, match="warm start"):
        TrainPreset(policy=PolicyConfig(switch_head="bernoulli"), arm_control="ee",
                    nearest_grasp_state=True, warm_start=WarmStartConfig())


def test_ppo_trains_and_evaluates_a_bernoulli_switch(tmp_path, monkeypatch):
    import json

    from test_rl import first_evaluation_step

    from gamma.rl.agent import LearnedPolicy
    from gamma.rl.presets import PPOConfig, TrainPreset
    from gamma.rl.train import POLICY, TrainConfig, train

    policy = PolicyConfig(pointnet=(8, 8, 8), state_features=8, trunk=(16,),
                          switch_head="bernoulli", call_prior=0.2)
    preset = TrainPreset(ppo=PPOConfig(rollouts=8), policy=policy, num_envs=2,
                         num_workers=0, n_grasps=4, use_depth=False, checkpoint_every=1)
    out = tmp_path / "run"
    from gamma.rl.env import GammaVecEnv

    switches, step = [], GammaVecEnv.step

    def spy(self, actions):
        switches.extend(np.asarray(actions)[:, -1].tolist())
        return step(self, actions)

    monkeypatch.setattr(GammaVecEnv, "step", spy)
    train(TrainConfig(method="gamma", robot="fetch", steps=32, preset=preset, seed=5,
                      out=str(out)), progress=False, max_updates=2)
    rows = [json.loads(x) for x in (out / "train_log.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(math.isfinite(r["policy_loss"]) for r in rows)
    # the environments receive +-1 switches, calls at about 0.2 of the 32 steps
    assert len(switches) == 32 and set(switches) == {-1.0, 1.0}
    assert stats.binomtest(switches.count(1.0), 32, 0.2).pvalue > 1e-4
    sim, obs, pipe = first_evaluation_step()
    det = LearnedPolicy(out / POLICY, pipe)
    a = det.act(obs)
    assert a.shape == (sim.action_dim,) and a[-1] == -1.0  # p < 1/2: no call
    sampled = LearnedPolicy(out / POLICY, pipe, seed=3, deterministic=False)
    switches = {sampled.act(obs)[-1] for _ in range(40)}
    assert switches == {-1.0, 1.0}  # p near 0.2: both in 40 draws (P(fail) ~ 1e-4)
