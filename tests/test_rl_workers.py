"""The learning environment with worker processes: each worker's pipeline is batched over its
environments, so the number of workers must not change any result (spawns workers: ~20 s);
and the gripper image, rendered only on the detector's steps, changes none either."""

from dataclasses import replace

import numpy as np
import pytest

from gamma.pipeline import PipelineConfig
from gamma.rl.env import GammaVecEnv, LearningEnvConfig
from gamma.rl.teacher import ServoTeacher
from gamma.sim.tasks.pick import PickConfig


def _teacher_rollout(num_workers: int, steps: int = 95):
    """Everything GammaVecEnv returns along a teacher-driven rollout of 3 environments."""
    p = PipelineConfig()
    env = GammaVecEnv(LearningEnvConfig(
        robot="fetch", num_envs=3, num_workers=num_workers, seed=3, use_depth=False,
        pipeline=replace(p, state=replace(p.state, n_grasps=8)), arm_control="ee",
        nearest_grasp_state=True, pick=PickConfig(head_camera=False, max_steps=45),
        training_pool=2000))  # the episodes it was written on: v1's pool
    teacher, out = ServoTeacher("fetch"), []
    try:
        obs, _ = env.reset(seed=2)
        for _ in range(steps):
            obs, reward, term, trunc, info = env.step(teacher.act(obs["state"].numpy()))
            rendered = np.abs(env.env.obs["gripper_depth"]).reshape(3, -1).max(axis=1) > 0
            out.append({"rendered": rendered, "grasps": obs["grasps"], "state": obs["state"],
                        "reward": reward,
                        "term": term, "trunc": trunc, "n_valid": info["n_valid"],
                        **{f"final_{k}": v for k, v in info["final_obs"].items()},
                        **{f"term_{k}": v for k, v in info["terms"].items()}})
    finally:
        env.close()
    return out


def _same_steps(a, b, skip=()):
    for sa, sb in zip(a, b, strict=True):
        assert sa.keys() == sb.keys()
        for k in sa.keys() - set(skip):
            np.testing.assert_array_equal(np.asarray(sa[k]), np.asarray(sb[k]), err_msg=k)


def test_the_workers_batched_pipelines_give_the_same_steps_for_any_number_of_workers():
    """One worker's pipeline serves all of its environments: 3 in one process and 2 + 1 in two
    workers must give the same observations, rewards, flags and final observations."""
    a, b = _teacher_rollout(0), _teacher_rollout(2)
    assert sum(float(np.sum(s["n_valid"] > 0)) for s in a) > 10  # grasps were fused
    assert sum(int((s["trunc"] | s["term"]).sum()) for s in a) >= 6  # resets in every env
    _same_steps(a, b)


def test_rendering_the_gripper_image_only_for_the_detector_changes_nothing(monkeypatch):
    """Without depth input the workers render the gripper camera only on the pipeline's
    detector steps; rendering it on every step gives the same observations and rewards."""
    from gamma.rl import env as rl_env

    a = _teacher_rollout(0)
    monkeypatch.setattr(rl_env._ExtensionWorker, "_schedule_gripper_images", lambda self: None)
    b = _teacher_rollout(0)
    assert sum(float(np.sum(s["n_valid"] > 0)) for s in a) > 10  # grasps were fused
    drawn = np.mean([s["rendered"] for s in a])
    assert 0.05 < drawn < 0.2  # one step in ten (and the resets' first observations)
    assert np.mean([s["rendered"] for s in b]) > 0.9  # every step (the camera sees something)
    _same_steps(a, b, skip=("rendered",))


@pytest.mark.parametrize("num_workers", [0, 2])
def test_a_saved_state_continues_the_episodes_in_flight_exactly(num_workers):
    """get_state in the middle of episodes (grasps fused, episodes of different ages), pickled,
    set_state on a new environment: the next steps, through resets, are those the first
    environment takes."""
    import pickle

    import torch

    def make():
        p = PipelineConfig()
        return GammaVecEnv(LearningEnvConfig(
            robot="fetch", num_envs=3, num_workers=num_workers, seed=3, use_depth=False,
            pipeline=replace(p, state=replace(p.state, n_grasps=8)), arm_control="ee",
            nearest_grasp_state=True, pick=PickConfig(head_camera=False, max_steps=45),
            training_pool=2000))  # the episodes it was written on: v1's pool

    teacher = ServoTeacher("fetch")
    env = make()
    try:
        obs, _ = env.reset(seed=2)
        for _ in range(38):
            obs, *_ = env.step(teacher.act(obs["state"].numpy()))
        blob = pickle.dumps(env.get_state())
        first = []
        for _ in range(30):  # every environment resets once on the way
            obs, reward, _, _, info = env.step(teacher.act(obs["state"].numpy()))
            first.append((obs, reward, info["n_valid"]))
    finally:
        env.close()
    assert sum(float(np.sum(n > 0)) for _, _, n in first) > 5
    env = make()
    try:
        obs = env.set_state(pickle.loads(blob))
        for o, reward, n_valid in first:
            obs, r, _, _, info = env.step(teacher.act(obs["state"].numpy()))
            for k in o:
                torch.testing.assert_close(obs[k], o[k], rtol=0, atol=0)
            torch.testing.assert_close(r, reward, rtol=0, atol=0)
            np.testing.assert_array_equal(info["n_valid"], n_valid)
        with pytest.raises(ValueError, match="environments"):
            env.set_state({**pickle.loads(blob), "num_envs": 4})
    finally:
        env.close()
