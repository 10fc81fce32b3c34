"""The learning environment with worker processes: each worker's pipeline is batched over its
environments, so the number of workers must not change any result (spawns workers: ~20 s)."""

from dataclasses import replace

import numpy as np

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
        nearest_grasp_state=True, pick=PickConfig(head_camera=False, max_steps=45)))
    teacher, out = ServoTeacher("fetch"), []
    try:
        obs, _ = env.reset(seed=2)
        for _ in range(steps):
            obs, reward, term, trunc, info = env.step(teacher.act(obs["state"].numpy()))
            out.append({"grasps": obs["grasps"], "state": obs["state"], "reward": reward,
                        "term": term, "trunc": trunc, "n_valid": info["n_valid"],
                        **{f"final_{k}": v for k, v in info["final_obs"].items()},
                        **{f"term_{k}": v for k, v in info["terms"].items()}})
    finally:
        env.close()
    return out


def test_the_workers_batched_pipelines_give_the_same_steps_for_any_number_of_workers():
    """One worker's pipeline serves all of its environments: 3 in one process and 2 + 1 in two
    workers must give the same observations, rewards, flags and final observations."""
    a, b = _teacher_rollout(0), _teacher_rollout(2)
    assert sum(float(np.sum(s["n_valid"] > 0)) for s in a) > 10  # grasps were fused
    assert sum(int((s["trunc"] | s["term"]).sum()) for s in a) >= 6  # resets in every env
    for sa, sb in zip(a, b):
        assert sa.keys() == sb.keys()
        for k in sa:
            np.testing.assert_array_equal(np.asarray(sa[k]), np.asarray(sb[k]), err_msg=k)
