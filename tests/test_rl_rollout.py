"""The rollout shared by DAgger and PPO (gamma.rl.rollout): episode statistics that count every
episode, and the training log and TensorBoard scalars it feeds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gamma.rl.rollout import EpisodeStats


def _info(success, gaze, called, r_a):
    return {"grasp_success": np.array(success, float), "gaze_success": np.array(gaze, float),
            "grasp_called": np.array(called, float), "terms": {"a": np.array(r_a, float)}}


def test_episode_stats_count_ended_episodes_and_cut_ones_apart():
    s = EpisodeStats(3)
    s.add(np.array([1.0, 2.0, 3.0]), np.array([False, False, False]),
          _info([0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 2, 3]))
    s.add(np.array([1.0, 1.0, 1.0]), np.array([True, False, True]),
          _info([1, 0, 0], [1, 0, 0], [1, 0, 0], [3, 3, 3]))
    row = s.row()
    # env 0: called and grasped after 2 steps (return 2); env 2: timed out (return 4)
    assert row["episodes"] == 2 and row["episodes_cut"] == 0
    assert row["grasp_sr"] == 0.5 and row["called"] == 0.5 and row["gaze_sr"] == 0.5
    assert row["return"] == pytest.approx(3.0) and row["episode_length"] == 2.0
    assert row["term/a"] == pytest.approx(2.5)
    # env 1 is 2 steps into its episode, envs 0 and 2 have just begun theirs
    np.testing.assert_array_equal(s.length, [0, 2, 0])
    running = s.running()
    s.cut()
    assert s.cut_episodes == 1  # only the episode in flight, not the two that had not begun
    s.restore(running)
    np.testing.assert_array_equal(s.ret, [0.0, 3.0, 0.0])
    s.clear()
    assert s.row()["episodes"] == 0 and s.row()["grasp_sr"] is None
    np.testing.assert_array_equal(s.length, [0, 2, 0])  # clearing keeps the episodes running


def test_the_training_log_and_tensorboard_hold_the_update_scalars(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from test_rl import _tiny

    from gamma.rl.train import train

    train(_tiny(tmp_path / "run", steps=48), progress=False)
    rows = [json.loads(x) for x in (tmp_path / "run" / "train_log.jsonl").read_text()
            .splitlines()]
    assert [r["env_steps"] for r in rows] == [16, 32, 48]
    for r in rows:  # skrl's losses of each update reach the log
        assert np.isfinite(r["policy_loss"]) and np.isfinite(r["value_loss"])
        assert r["standard_deviation"] > 0 and r["episodes_cut"] == 0
    events = EventAccumulator(str(next((tmp_path / "run" / "tb").rglob("events.*")).parent))
    events.Reload()
    tags = events.Tags()["scalars"]
    assert "Loss / Policy loss" in tags and "gamma/grasp_sr" not in tags  # none ended yet
    steps = [e.step for e in events.Scalars("Loss / Policy loss")]
    assert steps == [16, 32, 48]  # at the env step count, once per update
    logged = [e.value for e in events.Scalars("gamma/policy_loss")]
    np.testing.assert_allclose(logged, [r["policy_loss"] for r in rows], rtol=1e-6)
