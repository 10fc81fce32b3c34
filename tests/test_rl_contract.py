"""The policy's observation/action contract (gamma.rl.contract): the training path (the learning
environment's workers) and the evaluation path (a PickSim, an E = 1 pipeline and the trained
policy's observation wrapper, as ``gamma eval`` runs a learned method) give the network the same
tensors, step for step, on the same episode with the same actions."""

from __future__ import annotations

import json
from dataclasses import asdict, replace

import numpy as np
import pytest
import torch
from skrl.utils.spaces.torch import flatten_tensorized_space

from gamma.encoding.graspability_state import GraspStateConfig
from gamma.pipeline import GraspabilityPipeline, PipelineConfig
from gamma.rl.agent import PolicyObservation
from gamma.rl.contract import GraspStateKind, PolicyIO, grasp_state_kind
from gamma.rl.env import GammaVecEnv, LearningEnvConfig, episode_seed
from gamma.rl.teacher import ServoTeacher
from gamma.sim.tasks.pick import PickConfig, PickSim


def _env_config(grasp_state: str, arm_control: str, use_depth: bool,
                perception: str = "oracle") -> LearningEnvConfig:
    p = PipelineConfig()
    return LearningEnvConfig(perception=perception,
        robot="fetch", num_envs=1, num_workers=0, seed=11, use_depth=use_depth,
        pipeline=replace(p, state=replace(p.state, n_grasps=8)), grasp_state=grasp_state,
        reward="observe_to_grasp" if grasp_state in ("fused", "latest") else "goal_distance",
        arm_control=arm_control, nearest_grasp_state=arm_control == "ee",
        pick=PickConfig(head_camera=use_depth, max_steps=60),
        training_pool=2000)  # the episodes it was written on: v1's pool, the first 2,000


def _as_recorded(config: LearningEnvConfig) -> dict:
    """The environment configuration as a checkpoint records it (JSON)."""
    def default(o):
        return asdict(o) if hasattr(o, "__dataclass_fields__") else str(o)

    return json.loads(json.dumps(asdict(config), default=default))


@pytest.mark.parametrize(("grasp_state", "arm_control", "use_depth", "perception"),
                         [("fused", "ee", False, "oracle"), ("latest", "joint", True, "oracle"),
                          ("reach", "ee", False, "oracle"), ("none", "joint", True, "oracle"),
                          ("fused", "ee", False, "standin")])
def test_training_and_evaluation_feed_the_network_identical_tensors(grasp_state, arm_control,
                                                                    use_depth, perception):
    from gamma.eval.runner import EvalConfig, _make_detector

    config = _env_config(grasp_state, arm_control, use_depth, perception)
    env = GammaVecEnv(config)
    teacher = ServoTeacher("fetch")
    rng = np.random.default_rng(4)
    try:
        obs, _ = env.reset(seed=7)
        sim_train = env.env._local.sims[0]  # the episode the training path drew
        episode = sim_train.episode
        # the evaluation path on the same episode, its seeds those the training path derives
        io = PolicyIO.of_checkpoint(_as_recorded(config))
        assert io == PolicyIO.of_env(config)
        sim = PickSim(sim_train.robot, config.pick)
        pick_obs, _ = sim.reset(episode)
        seed = episode_seed(config.seed, 0, episode.seed)
        pipeline = None
        if io.grasp_state.uses_map:
            # the evaluation's detector of the same name (gamma eval --detector ...)
            detector = _make_detector(EvalConfig(detector=perception), sim, seed)
            pipeline = GraspabilityPipeline([detector], 1,
                                            config.pipeline_config, config.seed * 1_000_003)
            pipeline.reset([0], [sim.goal()], [seed])
        observe = PolicyObservation(pipeline, io, GraspStateConfig(n_grasps=8), seed)
        controller = io.controller()
        valid_steps = predicted_steps = 0
        for t in range(59):  # the episode's steps but the last (the next one starts there)
            if pipeline is not None:
                out = pipeline.step(pick_obs["gripper_depth"][None],
                                    pick_obs["gripper_intrinsics"],
                                    pick_obs["gripper_camera_pose"][None],
                                    pick_obs["gripper_pose"][None])
                valid_steps += int(out.n_valid[0] > 0)
                predicted_steps += int(out.n_predictions[0] > 0)
            evaluated = {k: torch.as_tensor(v) for k, v in observe(pick_obs).items()}
            assert evaluated.keys() == obs.keys() == set(env.single_observation_space.spaces)
            for k in obs:
                torch.testing.assert_close(evaluated[k], obs[k], rtol=0, atol=0,
                                           msg=f"step {t}: {k}")
            torch.testing.assert_close(flatten_tensorized_space(evaluated),
                                       flatten_tensorized_space(obs), rtol=0, atol=0)
            if arm_control == "ee":
                action = teacher.act(obs["state"].numpy())[0]
            else:
                action = rng.uniform(-1, 1, env.single_action_space.shape)
            action[-1] = -1.0  # no call: the episode runs to its limit
            # a network's action is float32, as the learning environment's buffer
            action = action.astype(np.float32).astype(np.float64)
            obs, _, term, trunc, _ = env.step(torch.as_tensor(action[None], dtype=torch.float32))
            assert not (term | trunc).any()
            sim_action = (action if controller is None
                          else controller.joint_action(action, pick_obs["arm_joints"]))
            pick_obs, *_ = sim.step(sim_action)
        if grasp_state == "fused" and perception == "oracle":
            assert valid_steps > 10  # the rows held fused grasps, not only reachability rows
        if perception == "standin":
            assert predicted_steps > 0  # the stand-in reported grasps (that both paths fused)
    finally:
        env.close()


def test_the_grasp_state_kind_is_typed_and_says_what_it_uses():
    assert grasp_state_kind("fused") is GraspStateKind.FUSED
    assert [k.has_rows for k in GraspStateKind] == [True, True, True, False]
    assert [k.uses_map for k in GraspStateKind] == [True, True, False, False]
    assert [k.use_fusion for k in GraspStateKind] == [True, False, True, True]
    with pytest.raises(ValueError, match="grasp_state: expected one of"):
        grasp_state_kind("fusedd")
    with pytest.raises(ValueError, match="grasp_state"):
        LearningEnvConfig(grasp_state="nope")
    # recorded as its name: a checkpoint's JSON says "fused"
    assert json.loads(json.dumps(LearningEnvConfig().grasp_state)) == "fused"


def test_assemble_names_a_missing_or_misshapen_part():
    io = PolicyIO.of_env(_env_config("fused", "ee", False))
    rows, state = np.zeros((2, 8, 10)), np.zeros((2, io.state_size))
    out = io.assemble(rows, None, state)
    assert list(out) == list(io.observation_space.spaces)
    assert out["grasps"].dtype == np.float32
    with pytest.raises(ValueError, match="grasps: required"):
        io.assemble(None, None, state)
    with pytest.raises(ValueError, match=r"state: expected shape \(B, "):
        io.assemble(rows, None, np.zeros((2, 3)))
