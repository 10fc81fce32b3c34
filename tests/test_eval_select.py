"""Choosing a run's policy on validation episodes: the snapshots training keeps, the choice
(the best GraspSR, the earliest of equals), the refusal of reporting slices, the reuse of
rows already measured."""

import json

import pytest

from gamma.eval import select


def _tiny_run(out, updates=2, snapshot_every=1):
    from gamma.rl.policy import PolicyConfig
    from gamma.rl.presets import PPOConfig, TrainPreset
    from gamma.rl.train import TrainConfig, train

    preset = TrainPreset(ppo=PPOConfig(rollouts=8), policy=PolicyConfig(
        pointnet=(8, 8, 8), state_features=8, trunk=(16,)), num_envs=2, num_workers=0,
        n_grasps=4, use_depth=False, checkpoint_every=1)
    cfg = TrainConfig(method="gamma", robot="fetch", steps=64, preset=preset, seed=1,
                      out=str(out), snapshot_every=snapshot_every)
    train(cfg, progress=False, max_updates=updates)
    return cfg


def test_training_keeps_snapshots_and_a_resume_may_keep_others(tmp_path):
    from dataclasses import replace

    from gamma.rl.train import snapshots, train

    cfg = _tiny_run(tmp_path / "run", updates=2)
    assert [s for s, _ in snapshots(tmp_path / "run")] == [16, 32]
    # the snapshots kept change no update: a resume with another period is the same run
    train(replace(cfg, snapshot_every=None), resume=True, progress=False, max_updates=3)
    assert [s for s, _ in snapshots(tmp_path / "run")] == [16, 32]
    # the last policy after the snapshots, unless it is the last snapshot's update
    found = select.candidates(tmp_path / "run")
    assert [s for s, _ in found] == [16, 32, 48] and found[-1][1].name == "policy.pt"


def _fake_evaluate(rates):
    """An evaluate() whose GraspSR is rates[checkpoint file name]."""
    calls = []

    def evaluate(cfg, progress=True):
        from pathlib import Path

        calls.append(cfg)
        rate = rates[Path(cfg.checkpoint).name]
        n = cfg.n_episodes
        k = round(rate * n)
        return [{"grasp_success": i < k, "gaze_success": False} for i in range(n)]

    return evaluate, calls


def test_the_best_policy_is_chosen_and_rows_are_reused(tmp_path, monkeypatch):
    import gamma.eval.runner as runner

    run = tmp_path / "run"
    _tiny_run(run, updates=3)
    names = [p.name for _, p in select.candidates(run)]
    assert names == ["policy-0000000016.pt", "policy-0000000032.pt", "policy-0000000048.pt"]
    rates = dict(zip(names, [0.25, 0.75, 0.75]))
    evaluate, calls = _fake_evaluate(rates)
    monkeypatch.setattr(runner, "evaluate", evaluate)
    rows = select.validate(run, (0, 4), progress=False)
    assert [r["grasp_sr"] for r in rows] == [0.25, 0.75, 0.75]
    assert [r["env_steps"] for r in rows] == [16, 32, 48]
    # the best, the earliest of equals
    assert (run / select.BEST).read_bytes() == (run / "snapshots" / names[1]).read_bytes()
    assert "policy-0000000032.pt (chosen)" in (run / "validation.md").read_text()
    assert all(c.start == 0 and c.n_episodes == 4 and c.method == "gamma" for c in calls)
    # a rerun measures nothing again; other episodes are measured afresh
    calls.clear()
    select.validate(run, (0, 4), progress=False)
    assert calls == []
    select.validate(run, (4, 8), progress=False)
    assert len(calls) == 3
    calls.clear()
    select.validate(run, (4, 8), progress=False, stochastic=True)
    assert len(calls) == 3 and all(c.stochastic for c in calls)
    rows = [json.loads(x) for x in (run / select.ROWS).read_text().splitlines()]
    # every measurement is kept: both slices with the mean action, one sampled, three each
    got = sorted((tuple(r["episodes"]), r["stochastic"]) for r in rows)
    assert got == [((0, 4), False)] * 3 + [((4, 8), False)] * 3 + [((4, 8), True)] * 3


@pytest.mark.parametrize("episodes, says", [((200, 250), "200-999 are for reporting"),
                                            ((150, 201), "validation episodes")])
def test_reporting_slices_are_refused(tmp_path, episodes, says):
    run = tmp_path / "run"
    run.mkdir()
    assert says in select.check(select.SelectArgs(run=run, episodes=episodes))
    assert "holds no policy" in select.check(select.SelectArgs(run=run))
    assert "no such run folder" in select.check(select.SelectArgs(run=tmp_path / "nope"))
    (run / "policy.pt").write_text("not a checkpoint")
    assert "not a policy checkpoint" in select.check(select.SelectArgs(run=run))


def test_the_policy_ppo_started_from_is_a_candidate_first(tmp_path):
    """A fine-tune keeps its start (policy_warm_start.pt, 0 env steps): gamma select measures
    it before the snapshots, so a run whose PPO added nothing ships its start."""
    from dataclasses import replace

    from gamma.rl.train import train

    cfg = _tiny_run(tmp_path / "source", updates=1)
    tuned = replace(cfg, out=str(tmp_path / "tuned"),
                    init_policy=str(tmp_path / "source" / "policy.pt"), init_critic_steps=0)
    train(tuned, progress=False, max_updates=2)
    found = select.candidates(tmp_path / "tuned")
    assert [(s, p.name) for s, p in found] == [
        (0, "policy_warm_start.pt"), (16, "policy-0000000016.pt"), (32, "policy-0000000032.pt")]
