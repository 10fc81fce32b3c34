"""The start-distance curriculum: its schedule, the redrawn starts (in range, clear of the
scene, the scene unchanged) and the batched environments' clock, state and resume."""

import math

import numpy as np
import pytest

from gamma.sim.curriculum import StartCurriculum
from gamma.sim.episodes import training_episode
from gamma.sim.robots import get_robot
from gamma.sim.scenes.generator import SceneConfig, resample_start


def test_the_range_widens_linearly_to_the_benchmarks():
    c = StartCurriculum(near=(0.8, 1.2), steps=1000)
    assert c.distance_range(0) == (0.8, 1.2)
    lo, hi = c.distance_range(250)
    assert math.isclose(lo, 0.8 + 0.25 * 0.2) and math.isclose(hi, 1.2 + 0.25 * 1.3)
    assert c.distance_range(1000) is None and c.distance_range(10**9) is None
    assert StartCurriculum.FAR == SceneConfig().start_distance == (1.0, 2.5)
    for bad in [dict(near=(0.0, 1.0)), dict(near=(1.2, 0.8)), dict(steps=0)]:
        with pytest.raises(ValueError):
            StartCurriculum(**bad)


def _min_rect_distance(p, geom, n=60):
    """Brute force: the least distance from p (2,) to a grid over a geom's floor footprint."""
    if geom.type == "box":
        hx, hy = geom.size[:2]
        u, v = np.meshgrid(np.linspace(-hx, hx, n), np.linspace(-hy, hy, n))
        c, s = math.cos(geom.yaw), math.sin(geom.yaw)
        pts = np.stack([c * u - s * v, s * u + c * v], -1).reshape(-1, 2) + geom.pos[:2]
        return float(np.min(np.linalg.norm(pts - p, axis=1)))
    return max(0.0, float(np.linalg.norm(p - geom.pos[:2]) - geom.size[0]))


def test_a_redrawn_start_lies_in_range_clear_of_the_scene_and_keeps_the_scene():
    robot = get_robot("fetch")
    clear = robot.base_radius + SceneConfig().start_clearance
    rng = np.random.default_rng(0)
    moved = 0
    for seed in range(12):
        ep = training_episode("fetch", seed, seed % 2 == 1)
        new = resample_start(ep, rng, (0.9, 1.5), robot.base_radius)
        if new is None:
            continue
        moved += 1
        d = np.linalg.norm(new.start[:2] - ep.target_object.pos[:2])
        assert 0.9 <= d <= 1.5
        assert -math.pi <= new.start[2] <= math.pi
        static = list(ep.static) + [g for r in ep.receptacles for g in r.geoms]
        # the grid misses the exact boundary by up to a cell: 2 cm of slack
        assert min(_min_rect_distance(new.start[:2], g) for g in static) > clear - 0.02
        assert np.all(new.start[:2] > clear) and np.all(new.start[:2] < ep.room_size - clear)
        assert new.objects is ep.objects and new.receptacles is ep.receptacles
    assert moved >= 6
    with pytest.raises(ValueError, match="start_distance"):
        resample_start(ep, rng, (1.5, 0.9), robot.base_radius)
    # no clear pose that near: None (the curriculum then keeps the drawn start)
    assert resample_start(ep, rng, (0.05, 0.1), robot.base_radius) is None
    c = StartCurriculum(near=(0.05, 0.1))
    assert c.start(ep, rng, 0) is ep


def _start_distances(env):
    return [float(np.linalg.norm(sim.episode.start[:2] - sim.episode.target_object.pos[:2]))
            for sim in env._local.sims]


def test_batched_envs_start_near_then_far_and_restore_moved_starts():
    from gamma.sim.vector import BatchedPickEnv

    c = StartCurriculum(near=(0.8, 1.2), steps=4 * 10)  # widened after 10 steps of E = 4
    env = BatchedPickEnv(4, "fetch", num_workers=0, seed=1, start_curriculum=c)
    try:
        env.reset()
        near = _start_distances(env)
        moved = [s is not None for s in env._local.starts]
        assert any(moved)
        for d, m in zip(near, moved):
            assert (0.8 <= d <= 1.2) if m else (1.0 <= d <= 2.5)
        state = env.get_state()
        obs = {k: v.copy() for k, v in env.obs.items()}
        env.set_steps_taken(10)  # the clock past the ramp: drawn starts from now on
        env.reset()
        assert all(s is None for s in env._local.starts)
        assert all(1.0 <= d <= 2.5 for d in _start_distances(env))
        env.set_state(state)  # the moved starts come back with their episodes
        assert _start_distances(env) == near and env._local.steps == 0
        for k, v in obs.items():
            np.testing.assert_array_equal(env.obs[k], v)
        with pytest.raises(ValueError, match="steps"):
            env.set_steps_taken(-1)
    finally:
        env.close()


def test_a_training_run_logs_its_curriculum_and_resumes_on_its_clock(tmp_path, monkeypatch):
    import json

    import torch

    from gamma.rl.policy import PolicyConfig
    from gamma.rl.presets import PPOConfig, TrainPreset
    from gamma.rl.train import CHECKPOINT, ENV_STATE, TrainConfig, train

    preset = TrainPreset(ppo=PPOConfig(rollouts=8), policy=PolicyConfig(
        pointnet=(8, 8, 8), state_features=8, trunk=(16,)), num_envs=2, num_workers=0,
        n_grasps=4, use_depth=False, checkpoint_every=1,
        start_curriculum=StartCurriculum(near=(0.8, 1.2), steps=64))

    def run(out, updates, resume=False):
        train(TrainConfig(method="gamma", robot="fetch", steps=64, preset=preset, seed=2,
                          out=str(out)), progress=False, max_updates=updates, resume=resume)
        return [json.loads(x) for x in (out / "train_log.jsonl").read_text().splitlines()]

    rows = run(tmp_path / "a", 4)
    # the range of the episodes begun after each update of 16 steps: a quarter of the way on
    for r in rows:
        frac = min(r["env_steps"] / 64, 1.0)
        np.testing.assert_allclose(r["start_distance"],
                                   [0.8 + frac * 0.2, 1.2 + frac * 1.3], atol=1e-12)
    run(tmp_path / "b", 2)
    (tmp_path / "b" / ENV_STATE).unlink()  # a resume without the episodes in flight
    from gamma.sim.vector import BatchedPickEnv

    clock, setter = [], BatchedPickEnv.set_steps_taken
    monkeypatch.setattr(BatchedPickEnv, "set_steps_taken",
                        lambda self, n: (clock.append(n), setter(self, n)))
    run(tmp_path / "b", 4, resume=True)
    assert clock == [16]  # 2 updates x 8 steps x 2 envs = 32 env steps = 16 per environment
    ckpt = torch.load(tmp_path / "b" / CHECKPOINT, weights_only=False)
    assert ckpt["env_steps"] == 64
