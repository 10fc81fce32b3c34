"""The Gymnasium ids: the single environments pass Gymnasium's checker, the vector ones keep
their observations in their spaces, autoreset in the step that ends an episode with the last
observation in ``final_obs``, and work under Gymnasium's vector wrappers."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import gamma.rl
import gamma.sim  # noqa: F401  (registers the gamma/Pick-* ids)


@pytest.mark.parametrize("env_id, kwargs", [
    ("gamma/Graspability-Fetch-v0", {"method": "gamma"}),
    ("gamma/Graspability-B1Z1-v0", {"method": "hb"}),
])
def test_the_learning_environment_passes_gymnasiums_checker(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded Box warnings: grasp rows are unbounded
        check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    env.close()


def _steps(env, n, rng):
    out = []
    for _ in range(n):
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        a[:, -1] = -1.0  # no grasp call: episodes end at the step limit
        out.append(env.step(a))
    return out


@pytest.mark.parametrize("workers", [0, 2])
def test_the_pick_vector_env_autoresets_in_the_ending_step(workers):
    env = gym.make_vec("gamma/Pick-Fetch-v0", num_envs=3, vectorization_mode="vector_entry_point",
                       num_workers=workers, max_steps=3)
    assert isinstance(env.unwrapped, gym.vector.VectorEnv)
    obs, info = env.reset(seed=5)
    assert env.observation_space.contains(obs) and info == {}
    steps = _steps(env, 4, np.random.default_rng(0))
    for t, (obs, reward, term, trunc, info) in enumerate(steps, start=1):
        assert env.observation_space.contains(obs) and reward.shape == (3,)
        assert (trunc == (t == 3)).all() and not term.any()
        assert ("final_obs" in info) == (t == 3)
        np.testing.assert_array_equal(obs["step"][:, 0], [t % 3] * 3)
    final = steps[2][4]
    assert final["_final_obs"].all() and final["_final_info"].all()
    for o in final["final_obs"]:
        assert env.single_observation_space.contains(o) and o["step"][0] == 3
    np.testing.assert_array_equal(final["final_info"]["steps"], [3, 3, 3])
    assert final["final_info"]["_steps"].all()
    env.close()


def test_the_pick_vector_env_is_the_same_with_or_without_workers():
    runs = []
    for workers in (0, 2):
        env = gym.make_vec("gamma/Pick-Fetch-v0", num_envs=2, num_workers=workers,
                           vectorization_mode="vector_entry_point", max_steps=2)
        obs, _ = env.reset(seed=11)
        runs.append([obs, *(s[0] for s in _steps(env, 3, np.random.default_rng(1)))])
        env.close()
    for a, b in zip(*runs):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])


def test_the_vector_envs_work_under_gymnasiums_wrappers():
    env = RecordEpisodeStatistics(gym.make_vec(
        "gamma/Graspability-Fetch-v0", num_envs=2, vectorization_mode="vector_entry_point",
        num_workers=0, method="gamma-nofusion", preset="cpu"))
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"grasps", "state"} and obs["grasps"].shape == (2, 32, 10)
    for obs, reward, term, _, _ in _steps(env, 3, np.random.default_rng(2)):
        assert reward.dtype == np.float32 and term.dtype == np.bool_
        assert env.observation_space.contains(obs)
    env.close()


def test_the_single_learning_env_plays_the_vector_envs_episodes_in_order():
    from gamma.rl.gym_env import GraspabilityEnv, GraspabilityVecEnv

    single, vec = GraspabilityEnv(), GraspabilityVecEnv(num_envs=1)
    first, _ = single.reset(seed=4)
    vobs, _ = vec.reset(seed=4)
    for k in first:
        np.testing.assert_array_equal(first[k], vobs[k][0])
    a = np.zeros(single.action_space.shape, np.float32)
    a[-1] = -1.0
    done = False
    while not done:  # the step limit ends the episode
        _, _, term, trunc, _ = single.step(a)
        vobs, _, vterm, vtrunc, _ = vec.step(a[None])
        done = term or trunc
        assert (term, trunc) == (bool(vterm[0]), bool(vtrunc[0]))
    nxt, _ = single.reset()  # the episode the vector env began, not one more draw
    for k in nxt:
        np.testing.assert_array_equal(nxt[k], vobs[k][0])
    single.close()
    vec.close()
