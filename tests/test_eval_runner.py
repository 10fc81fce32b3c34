"""The evaluation harness on a couple of short episodes (B1Z1, the fastest robot)."""

import math

import pytest

from gamma.baselines.scripted import FAILURE_CAUSES
from gamma.eval.runner import METHODS, EvalConfig, episode_failure_cause, evaluate, run_episode
from gamma.eval.tables import format_table
from gamma.sim.robots import get_robot


@pytest.fixture(scope="module")
def records():
    return [run_episode(EvalConfig(method=m, robot="b1z1", kind="noncluttered"), 0)
            for m in ("servo", "spa-reach")]


def test_records_are_consistent(records):
    for r in records:
        assert r["steps"] == len(r["trace_n_valid"]) == len(r["trace_dgg"])
        assert 1 <= r["steps"] <= get_robot("b1z1").episode_steps
        assert r["clutter"] == "non-cluttered" and r["robot"] == "b1z1"
        # D_gg is defined exactly when some grasp is valid
        for n, d in zip(r["trace_n_valid"], r["trace_dgg"]):
            assert (d is None) == (n == 0)
            assert d is None or (math.isfinite(d) and d >= 0)
        assert set(r["pipeline_seconds_per_step"]) == {"backproject", "detect", "fuse", "encode"}
        # a cause exactly for a failed episode, and one of the documented causes
        assert (r["failure_cause"] is None) == r["grasp_success"]
        # the matched grasp's errors exactly for a passed GraspSR test, within its tolerances
        assert (r["grasp_match_distance"] is not None) == r["grasp_success"] == \
            (r["grasp_match_angle_deg"] is not None)
        assert r["grasp_match_distance"] is None or (
            0 <= r["grasp_match_distance"] < 0.1 and 0 <= r["grasp_match_angle_deg"] < 10)
        assert r["failure_cause"] in (None, *FAILURE_CAUSES)
        assert r["detect_views"] == 1
        # the record names its target's instance, the episode's own
        from gamma.sim.episodes import eval_episode

        target = eval_episode(r["robot"], r["set"], r["episode"]).target_object
        assert (r["target_kind"], r["target_instance"]) == (target.kind, target.instance)
        assert 0 <= r["target_instance"]
    assert "| servo |" in format_table(records)


def test_failure_cause_of_a_policy_without_outcome():
    class Learned:  # a policy that reports no outcome of its own
        pass

    assert episode_failure_cause(Learned(), {"grasp_success": True}, called=True) is None
    assert episode_failure_cause(Learned(), {"grasp_success": False}, True) == "grasp-missed"
    assert episode_failure_cause(Learned(), {"grasp_success": False}, False) == "time"


def test_evaluate_rejects_unknown_methods():
    with pytest.raises(ValueError, match="method"):
        evaluate(EvalConfig(method="nope", n_episodes=1), progress=False)
    assert {"scripted", "spa-fused", "spa-frame", "spa-reach"} <= set(METHODS)


def test_planned_grasp_error_against_known_grasps():
    from types import SimpleNamespace

    import numpy as np
    from scipy.spatial.transform import Rotation

    from gamma.eval.runner import planned_grasp_error
    from gamma.grasps import GraspSet

    R0 = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    far = Rotation.from_euler("z", 90, degrees=True).as_matrix() @ R0
    grasps = GraspSet.from_matrices(np.stack([R0, far]), [[0, 0, 0], [0.5, 0, 0]], [1, 1])
    sim = SimpleNamespace(target_grasps=lambda: grasps,
                          config=SimpleNamespace(grasp_max_distance=0.1))
    T = np.eye(4)
    # 7 degrees off the near grasp, turned half about its approach (the twin counts the same)
    T[:3, :3] = R0 @ Rotation.from_euler("xy", [180, 7], degrees=True).as_matrix()
    T[:3, 3] = [0.02, 0, 0]
    policy = SimpleNamespace(plan_ok=True, T_grasp=T)
    assert planned_grasp_error(policy, sim) == pytest.approx(7.0, abs=1e-6)
    T[:3, 3] = [0.3, 0, 0]  # no annotated grasp within 10 cm
    assert planned_grasp_error(policy, sim) is None
    assert planned_grasp_error(SimpleNamespace(plan_ok=False, T_grasp=None), sim) is None


def test_depth_size_sets_both_cameras():
    from gamma.eval.runner import start_episode

    with pytest.raises(ValueError, match="depth_size"):
        EvalConfig(depth_size=(0, 64))
    config = EvalConfig(method="spa-frame", robot="b1z1", depth_size=(96, 72))
    _, _, _, _, obs = start_episode(config, 0)
    assert obs["gripper_depth"].shape == (72, 96)
    assert obs["head_depth"].shape == (72, 96)
    # The principal point sits at the image centre of the requested size.
    assert obs["gripper_intrinsics"][0, 2] == pytest.approx(48.0)
    assert obs["gripper_intrinsics"][1, 2] == pytest.approx(36.0)


def test_only_a_privileged_method_is_given_the_simulator(monkeypatch):
    from gamma.eval import runner
    from gamma.eval.methods import Method, privileged

    seen = {}

    def plain(robot, pipeline, config, sim=None):
        seen["plain"] = sim
        return object()

    @privileged
    def ceiling(robot, pipeline, config, sim=None):
        seen["ceiling"] = sim
        return object()

    monkeypatch.setitem(runner.METHODS, "plain", Method(plain))
    monkeypatch.setitem(runner.METHODS, "ceiling", Method(ceiling))
    sim, *_ = runner.start_episode(EvalConfig(method="ceiling", robot="b1z1"), 0)
    runner.start_episode(EvalConfig(method="plain", robot="b1z1"), 0)
    assert seen["ceiling"] is sim and seen["plain"] is None


def test_the_detector_reads_the_perception_image_on_its_steps_only(monkeypatch):
    """With the perception image the pipeline's detection steps (every 10th from the first)
    get the 448x448 image, rendered then only; every other step passes the policy's image,
    which the pipeline does not read."""
    from gamma.eval.runner import detector_view, start_episode

    config = EvalConfig(method="spa-frame", robot="b1z1", detector_image="perception")
    sim, _, pipeline, policy, obs = start_episode(config, 0)
    rendered, render = [], sim.perception_image
    monkeypatch.setattr(sim, "perception_image", lambda: rendered.append(sim.steps) or render())
    for t in range(21):
        view = detector_view(sim, obs, pipeline, config.perception_image)
        assert view.depth.shape == ((448, 448) if t % 10 == 0 else (64, 64))
        out = pipeline.step(view.depth[None], view.intrinsics, view.camera_pose[None],
                            obs["gripper_pose"][None])
        obs = sim.step(policy.act(obs, out))[0]
    assert rendered == [0, 10, 20]


def test_detector_image_resolves_by_detector_and_names_the_digest():
    from gamma.eval.runner import config_digest

    auto = {d: EvalConfig(detector=d) for d in ("oracle", "antipodal")}
    assert not auto["oracle"].perception_image and auto["antipodal"].perception_image
    assert EvalConfig(detector="cgn").perception_image
    assert EvalConfig(detector="antipodal-prior").perception_image
    assert config_digest(EvalConfig(detector="antipodal-prior")) != config_digest(
        auto["antipodal"])
    assert EvalConfig(detector="oracle", detector_image="perception").perception_image
    assert not EvalConfig(detector="antipodal", detector_image="policy").perception_image
    # the digest follows the image the detector reads, not how it was asked for
    assert config_digest(auto["oracle"]) == config_digest(
        EvalConfig(detector="oracle", detector_image="policy"))
    assert config_digest(auto["antipodal"]) == config_digest(
        EvalConfig(detector="antipodal", detector_image="perception"))
    assert config_digest(auto["antipodal"]) != config_digest(
        EvalConfig(detector="antipodal", detector_image="policy"))


def test_a_learned_method_runs_with_its_checkpoints_fusion_settings():
    """The shipped Fetch `gamma` was trained with a 45-degree merge angle: its episodes fuse
    with that whatever the evaluation's pipeline says, and its records' digest follows the
    settings it ran with; a planner takes the evaluation's."""
    from dataclasses import replace

    from gamma.eval.runner import config_digest, method_pipeline
    from gamma.fusion import FusionConfig
    from gamma.pipeline import PipelineConfig

    other = PipelineConfig(fusion=FusionConfig(angle_threshold=math.radians(20)))
    learned = EvalConfig(method="gamma", robot="fetch")
    assert method_pipeline(learned).fusion.angle_threshold == pytest.approx(math.pi / 4)
    assert method_pipeline(replace(learned, pipeline=other)).fusion == \
        method_pipeline(learned).fusion
    assert config_digest(replace(learned, pipeline=other)) == config_digest(learned)
    planner = EvalConfig(method="spa-fused", robot="fetch")
    assert method_pipeline(planner).fusion == FusionConfig()
    assert method_pipeline(replace(planner, pipeline=other)).fusion == other.fusion
    assert config_digest(replace(planner, pipeline=other)) != config_digest(planner)
    assert method_pipeline(EvalConfig(method="spa-frame")).use_fusion is False
    # unless told to fuse with the evaluation's settings: then those, and another digest
    own = replace(learned, pipeline=other, pipeline_from_checkpoint=False)
    assert method_pipeline(own).fusion == other.fusion
    assert config_digest(own) != config_digest(learned)
    # the switch changes nothing for a method without fusion settings of its own
    assert config_digest(replace(planner, pipeline_from_checkpoint=False)) == \
        config_digest(planner)


def test_detect_views_reaches_the_pipeline_and_names_the_digest():
    from gamma.eval.runner import config_digest, method_pipeline
    from gamma.pipeline import PipelineConfig

    one = EvalConfig(detector="antipodal", set_version="v1")
    seven = EvalConfig(detector="antipodal", set_version="v1",
                       pipeline=PipelineConfig(detect_views=7))
    assert method_pipeline(one).detect_views == 1
    assert method_pipeline(seven).detect_views == 7
    # one view is what ran before the setting existed: the digests of those records (as
    # computed before it) stay valid for --resume
    assert config_digest(one) == "6138e8e7af7aaa83"
    assert config_digest(EvalConfig(method="gamma", set_version="v1")) == "cdfb26c074068d3a"
    assert config_digest(seven) != config_digest(one)
    for bad in (0, -2, 2.0, True):
        with pytest.raises(ValueError, match="detect_views"):
            PipelineConfig(detect_views=bad)


def test_the_prior_detector_is_the_built_in_one_with_its_wall_prior():
    from gamma.eval.runner import _make_detector

    plain = _make_detector(EvalConfig(detector="antipodal"), None, 0)
    prior = _make_detector(EvalConfig(detector="antipodal-prior"), None, 0)
    assert not plain.config.wall_prior.learned and plain.wall_prior is None
    assert prior.config.wall_prior.learned and prior.wall_prior is not None
    assert prior.config.scoring == plain.config.scoring


def test_the_set_version_reaches_the_episodes_and_names_the_records(tmp_path, monkeypatch):
    from dataclasses import replace

    from gamma.eval.runner import config_digest, start_episode
    from gamma.sim import episodes

    v1 = EvalConfig(method="servo", robot="fetch", kind="noncluttered", set_version="v1")
    # (v1's digests are pinned above: the setting left them as they were)
    from test_sim_episodes import _without_v2_sets

    _without_v2_sets(tmp_path, monkeypatch)
    try:
        v2 = replace(v1, set_version="v2")
        with pytest.raises(FileNotFoundError, match="--version v2"):
            start_episode(v2, 0)
        calls = []
        monkeypatch.setattr(episodes, "eval_episode",
                            lambda *a: calls.append(a) or episodes.training_episode(
                                "fetch", 0, False))
        start_episode(v2, 3)
        assert calls == [("fetch", "noncluttered", 3, "v2")]
        assert config_digest(v2) != config_digest(v1)
    finally:
        monkeypatch.undo()
        episodes._load_set_file.cache_clear()


def test_a_learned_method_runs_with_its_checkpoints_detector_period_and_roi(tmp_path):
    """A policy trained with another detector period and RoI runs with them (its grasp state
    was made so), and the records' digest says so; the evaluation's apply when told."""
    from dataclasses import replace

    import torch

    from gamma.eval.runner import config_digest, method_pipeline
    from gamma.pipeline import PipelineConfig
    from gamma.rl.agent import default_checkpoint

    blob = torch.load(default_checkpoint("gamma", "fetch"), weights_only=True)
    blob["config"]["env"]["pipeline"].update(detect_every=5, roi_radius=0.08)
    path = tmp_path / "policy.pt"
    torch.save(blob, path)
    cfg = EvalConfig(method="gamma", robot="fetch", checkpoint=str(path))
    ran = method_pipeline(cfg)
    assert (ran.detect_every, ran.roi_radius, ran.min_roi_points) == (5, 0.08, 30)
    assert method_pipeline(replace(cfg, pipeline=PipelineConfig(detect_every=20))) == ran
    own = replace(cfg, pipeline_from_checkpoint=False)
    assert method_pipeline(own).detect_every == 10
    assert config_digest(own) != config_digest(cfg)
    shipped = EvalConfig(method="gamma", robot="fetch")
    assert method_pipeline(shipped).detect_every == 10  # the shipped one: the defaults
