"""Gymnasium registration, env_checker, and the batched environment."""

import importlib.util

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gamma.sim  # noqa: F401  (registers the ids)
from gamma.sim.tasks.pick import PickConfig
from gamma.sim.vector import BatchedPickEnv, WorkerDied

IDS = ["gamma/Pick-B1Z1-v0"]
if importlib.util.find_spec("gymnasium_robotics") is not None:
    IDS.append("gamma/Pick-Fetch-v0")


def _no_grasps(obj):
    return None


@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    env = gym.make(env_id, cluttered=True, grasp_source=_no_grasps)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    env.close()


def test_kwargs_and_eval_episodes():
    env = gym.make("gamma/Pick-B1Z1-v0", width=32, height=24, max_steps=3,
                   grasp_source=_no_grasps, render_mode="rgb_array")
    obs, info = env.reset(options={"eval": ("cluttered", 4)})
    assert obs["head_depth"].shape == (24, 32) and info["cluttered"]
    assert info["seed"] == 2_100_000_004
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    for _ in range(3):
        *_, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert trunc
    # training episodes never come from the evaluation seeds
    env.reset(seed=0)
    assert env.unwrapped.sim.episode.seed < 1_000_000_000


def _rollout(num_workers, steps=6):
    env = BatchedPickEnv(3, "b1z1", cluttered=False, num_workers=num_workers, seed=5,
                         grasp_source=_no_grasps,
                         # the grasp call of env 0 is made far from its target: lift the rule
                         config=PickConfig(max_steps=4, grasp_call_max_distance=None))
    try:
        obs = {k: v.copy() for k, v in env.reset().items()}
        rng = np.random.default_rng(0)
        out = []
        for t in range(steps):
            a = rng.uniform(-1, 1, (3, env.action_dim))
            a[:, -1] = -1.0
            a[0, -1] = 1.0 if t == 1 else -1.0  # env 0 calls the grasp at step 1
            step = env.step(a)
            out.append(({k: v.copy() for k, v in step[0].items()}, *step[1:]))
        return obs, out
    finally:
        env.close()


def test_batched_env_autoreset_and_workers_agree():
    obs0, local = _rollout(0)
    assert obs0["head_depth"].shape == (3, 64, 64)
    term, info = local[1][2], local[1][4]
    assert term.tolist() == [True, False, False] and info["grasp_called"][0] == 1
    assert info["steps"][0] == 2 and np.isnan(info["lift_success"][0])  # kinematic: no LiftSR
    # env 0 restarted: its next step is step 1 of a new episode
    assert local[2][4]["steps"][0] == 1
    # step limit 4: envs 1 and 2 truncate at step 4
    assert local[3][3].tolist() == [False, True, True]
    _, workers = _rollout(2)
    for (oa, ra, ta, _, _), (ob, rb, tb, _, _) in zip(local, workers):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(ta, tb)


def test_the_step_contact_force_is_returned_in_physics_mode_only():
    """Kinematic steps have no forces (NaN); physics steps return PickSim's per-step force."""
    a = np.zeros((1, 3 + 6 + 1), np.float32)
    a[:, -1] = -1.0
    with BatchedPickEnv(1, "b1z1", num_workers=0, grasp_source=_no_grasps) as env:
        env.reset(seed=0)
        assert np.isnan(env.step(a)[4]["contact_force"]).all()
    with BatchedPickEnv(1, "b1z1", config=PickConfig(mode="physics"), num_workers=0,
                        grasp_source=_no_grasps) as env:
        env.reset(seed=0)
        force = env.step(a)[4]["contact_force"]
        assert np.isfinite(force).all() and (force >= 0).all()


def test_partial_reset():
    env = BatchedPickEnv(2, "b1z1", num_workers=0, seed=1, grasp_source=_no_grasps)
    try:
        first = env.reset()["goal_base"].copy()
        again = env.reset(mask=[False, True])["goal_base"]
        np.testing.assert_array_equal(again[0], first[0])
        assert not np.allclose(again[1], first[1])
        with pytest.raises(ValueError, match="mask"):
            env.reset(mask=[True])
        with pytest.raises(ValueError, match="actions"):
            env.step(np.zeros((3, env.action_dim)))
    finally:
        env.close()


def test_bad_actions_are_rejected_before_any_environment_steps():
    env = BatchedPickEnv(2, "b1z1", num_workers=0, seed=1, grasp_source=_no_grasps)
    try:
        env.reset()
        before = env.obs["arm_joints"].copy()
        a = np.zeros((2, env.action_dim))
        a[0, 3:-1] = 1.0  # env 0 would move its arm
        a[1, 0] = np.nan
        with pytest.raises(ValueError, match=r"environments \[1\]"):
            env.step(a)
        np.testing.assert_array_equal(env.obs["arm_joints"], before)
        a[1, 0] = 1e39  # finite but beyond float32: clipped to the action box, not inf
        env.step(a)
        assert np.isfinite(env._v["_action"]).all() and env._v["_action"].max() == 1.0
    finally:
        env.close()


@pytest.mark.slow
def test_a_killed_worker_is_named_and_the_others_closed():
    import os
    import signal

    env = BatchedPickEnv(4, "b1z1", num_workers=2, seed=1, grasp_source=_no_grasps)
    try:
        env.reset()
        procs = list(env._procs)
        os.kill(procs[1].pid, signal.SIGKILL)
        with pytest.raises(WorkerDied, match=r"worker 1 .*environments 2\.\.3.*signal 9"):
            env.step(np.zeros((4, env.action_dim)))
        assert not any(p.is_alive() for p in procs)
        with pytest.raises(RuntimeError, match="closed"):
            env.step(np.zeros((4, env.action_dim)))
    finally:
        env.close()


def test_training_pool_limits_the_draws_to_its_first_seeds():
    """training_pool=2: every episode of 3 environments over 4 resets is training seed 0 or 1
    of the pinned pool (their targets' positions); a pool larger than the pinned one, or
    empty, is refused."""
    from gamma.sim.episodes import training_episode, training_pool_size

    goals = np.stack([training_episode("b1z1", s, False).goal for s in (0, 1)])
    with BatchedPickEnv(3, "b1z1", num_workers=0, seed=3, grasp_source=_no_grasps,
                        training_pool=2) as env:
        seen = []
        for k in range(4):
            g = env.reset(seed=k)["goal_world"]
            d = np.linalg.norm(g[:, None, :] - goals[None].astype(np.float32), axis=-1)
            assert (d.min(axis=1) < 1e-6).all()
            seen += d.argmin(axis=1).tolist()
        assert set(seen) == {0, 1}
    size = training_pool_size("b1z1", "noncluttered")
    for bad in (0, size + 1):
        with pytest.raises(ValueError, match="pool"):
            BatchedPickEnv(1, "b1z1", num_workers=0, grasp_source=_no_grasps,
                           training_pool=bad)
