"""The stand-in detector: what it reports of the annotation, its off-target grasps, and the
scoring of detector calls against the annotation (gamma.sim.tasks.detector_stats)."""

from dataclasses import replace

import numpy as np
import pytest

from gamma.grasps import GraspSet
from gamma.perception import GraspDetector
from gamma.perception.oracle import OracleDetector
from gamma.perception.standin import StandInConfig, StandInDetector
from gamma.sim.tasks.detector_stats import (
    recurrence_share,
    score_call,
    score_fused,
    summarize,
    summarize_fused,
)

POSE = np.eye(4)
QUIET = dict(position_std=0.0, rotation_std_deg=0.0, infeasible_per_call=0.0,
             off_per_call=0.0, score_true=(0.8, 0.0), max_grasps=10_000,
             report_probability=(1.0,), report_distance_edges=(), detectable=1.0,
             true_approach_std_deg=None)


def _grasps(n, x0=0.0, z=0.05):
    """n top-down grasps along a line at x0 + 10i cm (contacts farther apart than the visibility
    radius), width 4 cm, depth 2 cm."""
    R = np.array([[0.0, 1, 0], [0, 0, -1], [-1, 0, 0]])   # approach -z, closing +x
    pos = np.c_[x0 + 0.1 * np.arange(n), np.zeros(n), np.full(n, z)]
    return GraspSet.from_matrices(np.tile(R, (n, 1, 1)), pos, np.linspace(0.5, 0.9, n),
                                  widths=np.full(n, 0.04), depths=np.full(n, 0.02))


def _seen(g):
    """Observed points at the +closing contact of every grasp in g."""
    return g.positions + 0.01 * g.approach + 0.02 * g.closing


def test_with_full_recall_and_no_noise_it_reports_exactly_the_visible_feasible_grasps():
    feasible = _grasps(4)
    hidden = _grasps(3, x0=5.0)
    det = StandInDetector(feasible, hidden, StandInConfig(recall=1.0, **QUIET))
    assert isinstance(det, GraspDetector)
    pts = _seen(feasible[:3])
    out = det.detect(pts, POSE)
    expect = OracleDetector(feasible, visibility_radius=det.config.visibility_radius)
    assert len(out) == int(expect.visible(pts).sum()) == 3
    np.testing.assert_allclose(np.sort(out.positions[:, 0]), feasible.positions[:3, 0])
    assert np.all(out.scores == 0.8)
    assert len(det.detect(np.zeros((0, 3)), POSE)) == 0
    assert len(StandInDetector(feasible, hidden, StandInConfig(recall=0.0, **QUIET))
               .detect(pts, POSE)) == 0


def test_recall_is_the_share_of_visible_grasps_reported():
    feasible = _grasps(2000)
    det = StandInDetector(feasible, None, StandInConfig(recall=0.3, **QUIET), seed=4)
    counts = [len(det.detect(_seen(feasible), POSE)) for _ in range(5)]
    assert np.mean(counts) == pytest.approx(600, rel=0.05)


def test_infeasible_grasps_come_from_the_targets_infeasible_annotation():
    feasible = _grasps(5)
    infeasible = _grasps(5, x0=5.0, z=-0.01)
    target = GraspSet.concatenate([feasible, infeasible])
    cfg = StandInConfig(recall=0.0, **{**QUIET, "infeasible_per_call": 3.0})
    det = StandInDetector(feasible, infeasible, cfg, seed=1)
    pts = _seen(target)
    n = []
    for _ in range(400):
        out = det.detect(pts, POSE)
        assert np.all(out.positions[:, 2] == -0.01)   # never a feasible one
        assert len(np.unique(out.positions[:, 0])) == len(out)  # each at most once per call
        n.append(len(out))
    assert np.mean(n) == pytest.approx(3.0 * 0.97, rel=0.1)   # Poisson(3), at most 5


def test_off_grasps_sit_on_observed_points_and_approach_along_the_ray():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.05, 0.05, (300, 3)) + [0.0, 0.0, 0.4]
    cfg = StandInConfig(recall=0.0, **{**QUIET, "off_per_call": 6.0,
                                       "off_approach_std_deg": 0.0})
    det = StandInDetector(GraspSet.empty(), None, cfg, seed=2)
    counts = []
    for _ in range(300):
        out = det.detect(pts, POSE)
        counts.append(len(out))
        if not len(out):
            continue
        # every position is an observed point; the approach is the camera ray to it
        d = np.linalg.norm(out.positions[:, None] - pts[None], axis=-1).min(axis=1)
        assert np.all(d < 1e-12)
        ray = out.positions / np.linalg.norm(out.positions, axis=1, keepdims=True)
        np.testing.assert_allclose(out.approach, ray, atol=1e-9)
        R = out.rotations
        np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.tile(np.eye(3),
                                   (len(R), 1, 1)), atol=1e-9)
        assert np.all(np.diff(out.scores) <= 0) and np.all((out.scores >= 0)
                                                           & (out.scores <= 1))
    assert np.mean(counts) == pytest.approx(6.0, rel=0.08)
    tilted = StandInDetector(GraspSet.empty(), None, StandInConfig(
        recall=0.0, **{**QUIET, "off_per_call": 50.0, "off_approach_std_deg": 20.0}), seed=3)
    out = tilted.detect(pts, POSE)
    ray = out.positions / np.linalg.norm(out.positions, axis=1, keepdims=True)
    angle = np.degrees(np.arccos(np.clip(np.sum(ray * out.approach, axis=1), -1, 1)))
    assert np.sqrt(np.mean(angle ** 2)) == pytest.approx(20.0, rel=0.25)


def test_the_cap_and_the_bad_settings():
    feasible = _grasps(100)
    det = StandInDetector(feasible, None, StandInConfig(recall=1.0, **{**QUIET,
                                                                       "max_grasps": 7}))
    assert len(det.detect(_seen(feasible), POSE)) == 7
    for bad in ({"recall": 1.5}, {"off_per_call": -1.0}, {"max_grasps": 0},
                {"width": 0.0}, {"position_std": float("nan")}):
        with pytest.raises(ValueError, match="StandInConfig"):
            StandInConfig(**bad)
    with pytest.raises(ValueError, match="unknown StandInConfig fields"):
        StandInDetector(feasible, bogus=1)
    with pytest.raises(ValueError, match="camera_pose"):
        det.detect(_seen(feasible), np.zeros((4, 4)))


def test_a_call_is_scored_true_infeasible_or_off():
    feasible = _grasps(3)
    infeasible = _grasps(3, x0=5.0, z=-0.01)
    target = GraspSet.concatenate([feasible, infeasible])
    shifted = GraspSet(feasible.quaternions[:1], feasible.positions[:1] + [0.005, 0, 0],
                       np.array([0.9]), widths=feasible.widths[:1], depths=feasible.depths[:1])
    far = GraspSet(feasible.quaternions[:1], np.array([[1.0, 1.0, 1.0]]), np.array([0.2]),
                   widths=feasible.widths[:1], depths=feasible.depths[:1])
    reported = GraspSet.concatenate([shifted, infeasible[1:2], far])
    camera = np.eye(4)
    camera[:3, 3] = [0.0, 0.0, 0.5]
    c = score_call(reported, feasible, target, camera, np.zeros(3), n_visible=3)
    assert c.classes.tolist() == ["true", "infeasible", "off"]
    np.testing.assert_allclose(c.position_error[0], [0.005, 0, 0], atol=1e-12)
    assert c.angle_error_deg[0] == pytest.approx(0.0, abs=1e-6)
    assert np.isnan(c.position_error[1:]).all() and c.n_true_unique == 1
    assert c.camera_distance == pytest.approx(0.5)
    # the approach (-z) and the ray from the camera at z = 0.5 down to z = 0.05: parallel
    assert c.approach_to_ray_deg[0] == pytest.approx(np.degrees(np.arccos(
        0.45 / np.linalg.norm([0.005, 0, -0.45]))), abs=1e-6)
    s = summarize([c, score_call(GraspSet.empty(), feasible, target, camera, np.zeros(3), 2)])
    assert s["calls"] == 2 and s["calls_with_any"] == 0.5
    assert s["per_call"] == {"true": 0.5, "infeasible": 0.5, "off": 0.5}
    assert s["recall"] == pytest.approx(1 / 5)
    assert s["score_mean"]["off"] == pytest.approx(0.2)
    with pytest.raises(ValueError, match="at least one"):
        summarize([])


def test_a_call_reports_nothing_with_the_distance_bins_probability():
    feasible = _grasps(50)
    cfg = StandInConfig(recall=1.0, **{**QUIET, "report_probability": (0.0, 1.0),
                                       "report_distance_edges": (0.3,)})
    det = StandInDetector(feasible, None, cfg)
    pts = _seen(feasible)
    near, far = np.eye(4), np.eye(4)
    near[:3, 3] = pts.mean(axis=0) + [0.0, 0.0, 0.2]
    far[:3, 3] = pts.mean(axis=0) + [0.0, 0.0, 0.5]
    assert all(len(det.detect(pts, near)) == 0 for _ in range(20))
    assert all(len(det.detect(pts, far)) == 50 for _ in range(20))
    half = StandInDetector(feasible, None, StandInConfig(
        recall=1.0, **{**QUIET, "report_probability": (0.5,)}), seed=5)
    assert np.mean([len(half.detect(pts, far)) > 0 for _ in range(400)]) == pytest.approx(
        0.5, abs=0.08)
    for bad in ({"report_probability": (0.5, 0.5, 0.5)}, {"report_probability": (1.2, 1.0)},
                {"report_probability": (1, 1, 1), "report_distance_edges": (0.4, 0.3)}):
        with pytest.raises(ValueError, match="report_probability"):
            StandInConfig(**bad)


def test_only_the_episodes_detectable_share_is_ever_reported():
    feasible = _grasps(1000)
    pts = _seen(feasible)
    det = StandInDetector(feasible, None, StandInConfig(
        recall=0.2, **{**QUIET, "detectable": 0.2}), seed=6)
    first = np.sort(det.detect(pts, POSE).positions[:, 0])
    assert len(first) == pytest.approx(200, abs=40)
    for _ in range(3):   # at recall = detectable, every call reports the same grasps
        np.testing.assert_array_equal(np.sort(det.detect(pts, POSE).positions[:, 0]), first)
    half = StandInDetector(feasible, None, StandInConfig(
        recall=0.1, **{**QUIET, "detectable": 0.2}), seed=7)
    calls = [set(half.detect(pts, POSE).positions[:, 0].round(6)) for _ in range(20)]
    union = set().union(*calls)
    assert np.mean([len(c) for c in calls]) == pytest.approx(100, rel=0.15)
    assert len(union) == pytest.approx(200, abs=40)   # the same subset, half of it each call
    with pytest.raises(ValueError, match="recall"):
        StandInConfig(detectable=0.1, recall=0.2)


def test_grasps_approaching_along_the_camera_ray_are_preferred_at_the_same_recall():
    # 400 grasps far below a camera: half approach along the ray (-z, straight down), half
    # sideways (+x, 90 degrees off it)
    down = _grasps(200, z=-0.4)
    side_R = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1]])   # approach +x
    side = GraspSet.from_matrices(np.tile(side_R, (200, 1, 1)), down.positions + [0, 2.0, 0],
                                  np.full(200, 0.5), widths=np.full(200, 0.04),
                                  depths=np.full(200, 0.02))
    feasible = GraspSet.concatenate([down, side])
    pts = np.concatenate([_seen(down), _seen(side)])
    uniform = StandInDetector(feasible, None, StandInConfig(recall=0.1, **QUIET), seed=8)
    aligned = StandInDetector(feasible, None, StandInConfig(
        recall=0.1, **{**QUIET, "true_approach_std_deg": 20.0}), seed=8)
    above = np.eye(4)
    above[:3, 3] = [10.0, 1.0, 100.0]
    n_u, n_a, down_share = [], [], []
    for _ in range(50):
        u, a = uniform.detect(pts, above), aligned.detect(pts, above)
        n_u.append(len(u))
        n_a.append(len(a))
        if len(a):
            down_share.append(np.mean(a.approach[:, 2] < -0.99))
    assert np.mean(n_u) == pytest.approx(40, rel=0.1)
    assert np.mean(n_a) == pytest.approx(40, rel=0.1)   # the same expected count ...
    assert np.mean(down_share) > 0.99                    # ... all of them along the ray


def test_each_robot_has_its_stand_in_settings_fetch_the_defaults():
    """B1Z1's stand-in reports by its own distance profile and is blind in some episodes,
    more often on packages than on cans (as the built-in detector there); Fetch and unknown
    names take the defaults, never blind, their wrong grasps drawn afresh."""
    from gamma.perception.standin import ROBOT_CONFIGS, StandInConfig, standin_config

    assert standin_config("fetch") == StandInConfig() == standin_config("another")
    b1z1 = standin_config("b1z1")
    assert b1z1 is ROBOT_CONFIGS["b1z1"]
    assert len(b1z1.report_probability) == len(b1z1.report_distance_edges) + 1
    shares = dict(b1z1.blind_share_by_kind)
    assert 0 < b1z1.blind_share < 1 and shares["package"] > b1z1.blind_share > shares["can"]
    fetch = standin_config("fetch")
    assert fetch.blind_share == fetch.wrong_repeat == fetch.persistent_position_std == 0


def test_the_privileged_stand_in_of_a_b1z1_episode_uses_b1z1_s_settings():
    from gamma.perception.standin import standin_config
    from gamma.sim.episodes import eval_episode
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.grasps import privileged_detector
    from gamma.sim.tasks.pick import PickSim

    for robot in ("b1z1", "fetch"):
        sim = PickSim(get_robot(robot))
        sim.reset(eval_episode(robot, "noncluttered", 0))
        assert privileged_detector("standin", sim, seed=1).config == standin_config(robot)


def test_recurrence_counts_wrong_grasps_reported_again_near_an_earlier_one():
    feasible = _grasps(3)
    target = GraspSet.concatenate([feasible, _grasps(3, x0=5.0, z=-0.01)])
    camera = np.eye(4)
    camera[:3, 3] = [0.0, 0.0, 0.5]

    def off_at(x, turn_deg=0.0):
        from gamma.geometry.rotations import quat_from_axis_angle, quat_multiply
        q = quat_multiply(quat_from_axis_angle(np.array([[1.0, 0, 0]]),
                                               np.radians([turn_deg])), feasible.quaternions[:1])
        return GraspSet(q, np.array([[x, 1.0, 0.0]]), np.array([0.5]),
                        widths=feasible.widths[:1], depths=feasible.depths[:1])

    calls = [score_call(g, feasible, target, camera, np.zeros(3), 0) for g in (
        off_at(0.0),                                    # new
        GraspSet.concatenate([off_at(0.015, 15.0),      # within 2 cm and 20 deg of call 1's
                              feasible[:1]]),           # a true grasp: not counted
        off_at(0.0, -25.0),                             # turned too far: new
        off_at(0.5))]                                   # far away: new
    assert recurrence_share(calls) == (1, 4)
    assert recurrence_share(calls, ("true",)) == (0, 1)
    assert recurrence_share(calls[:1]) == (0, 1)


def test_wrong_repeat_brings_the_episodes_earlier_wrong_grasps_back():
    rng = np.random.default_rng(3)
    feasible = _grasps(5)
    infeasible = _grasps(40, x0=1.0, z=-0.01)
    target = GraspSet.concatenate([feasible, infeasible])
    pts = np.concatenate([_seen(infeasible), rng.uniform(-0.05, 0.05, (400, 3)) + [0, 0, 0.4]])
    camera = np.eye(4)
    shares = {}
    for repeat in (0.0, 1.0):
        cfg = StandInConfig(recall=0.0, **{**QUIET, "infeasible_per_call": 2.0,
                                           "off_per_call": 2.0, "wrong_repeat": repeat,
                                           "position_std": 0.002, "rotation_std_deg": 3.0})
        det = StandInDetector(feasible, infeasible, cfg, seed=5)
        calls = [score_call(det.detect(pts, camera), feasible, target, camera, np.zeros(3), 0)
                 for _ in range(30)]
        per_call = summarize(calls)["per_call"]
        assert per_call["infeasible"] == pytest.approx(2.0, rel=0.35)   # amounts unchanged
        assert per_call["off"] == pytest.approx(2.0, rel=0.35)
        again, total = recurrence_share(calls)
        shares[repeat] = again / total
    # afresh: off grasps at random points of 400 and 2 of 40 infeasible ones rarely recur;
    # with wrong_repeat 1 every wrong grasp after the first call is an earlier one
    assert shares[0.0] < 0.4 and shares[1.0] > 0.9
    # an earlier off grasp no longer seen (its points gone) is not reported again
    cfg = StandInConfig(recall=0.0, **{**QUIET, "off_per_call": 3.0, "wrong_repeat": 1.0})
    det = StandInDetector(feasible, None, cfg, seed=6)
    first = det.detect(pts[-400:], camera)
    moved = det.detect(pts[-400:] + [1.0, 0, 0], camera)
    assert len(first) and len(moved)
    assert np.all(moved.positions[:, 0] > 0.9)
    with pytest.raises(ValueError, match="wrong_repeat"):
        StandInConfig(wrong_repeat=1.5)


def test_the_fused_map_is_scored_with_its_grasp_nearest_the_gripper():
    feasible = _grasps(3)
    infeasible = _grasps(3, x0=5.0, z=-0.01)
    target = GraspSet.concatenate([feasible, infeasible])
    gripper = np.eye(4)
    gripper[:3, :3] = feasible.rotations[0]
    gripper[:3, 3] = infeasible.positions[1] + [0.0, 0.0, 0.03]   # 3 cm above an infeasible
    valid = GraspSet.concatenate([feasible, infeasible[1:2]])
    f = score_fused(valid, feasible, target, gripper, n_fused=9)
    assert f.n_valid == 4 and f.n_fused == 9 and f.nearest_graspsr is False
    assert f.classes.tolist() == ["true"] * 3 + ["infeasible"]
    assert f.nearest_class == "infeasible"
    gripper[:3, 3] = feasible.positions[2]
    g = score_fused(valid, feasible, target, gripper)
    assert g.nearest_class == "true" and g.nearest_graspsr is True
    # a true grasp turned 15 degrees about its closing axis: within the 20 degrees of "true",
    # beyond GraspSR's 10
    from gamma.geometry.rotations import quat_from_axis_angle, quat_multiply
    turned = GraspSet(quat_multiply(feasible.quaternions[2:3], quat_from_axis_angle(
        np.array([[0.0, 1.0, 0.0]]), np.radians([15.0]))), feasible.positions[2:3],
        np.array([0.9]))
    h = score_fused(turned, feasible, target, gripper)
    assert h.nearest_class == "true" and h.nearest_graspsr is False
    empty = score_fused(GraspSet.empty(), feasible, target, gripper)
    assert empty.n_valid == 0 and empty.nearest_class is None
    s = summarize_fused([f, g, empty])
    assert s["valid_per_call"] == pytest.approx(8 / 3)
    assert s["fused_per_call"] == pytest.approx(3.0)
    assert s["calls_with_valid"] == pytest.approx(2 / 3)
    assert s["valid_share"]["infeasible"] == pytest.approx(2 / 8)
    assert s["nearest_share"] == {"true": 0.5, "infeasible": 0.5, "off": 0.0}
    assert s["nearest_graspsr"] == 0.5
    with pytest.raises(ValueError, match="at least one"):
        summarize_fused([])


def test_a_blind_episode_reports_almost_nothing_and_its_share_is_by_kind():
    feasible = _grasps(20)
    pts = _seen(feasible)
    cfg = StandInConfig(recall=1.0, **{**QUIET, "blind_share": 0.3,
                                       "blind_report_probability": 0.0,
                                       "blind_share_by_kind": (("box", 1.0), ("can", 0.0))})
    blind = [StandInDetector(feasible, None, cfg, seed=s).blind for s in range(1000)]
    assert np.mean(blind) == pytest.approx(0.3, abs=0.045)   # 3.1 binomial sigmas
    for seed in range(20):
        box = StandInDetector(feasible, None, cfg, seed=seed, target_kind="box")
        can = StandInDetector(feasible, None, cfg, seed=seed, target_kind="can")
        assert box.blind and not can.blind
        assert all(len(box.detect(pts, POSE)) == 0 for _ in range(5))
        assert all(len(can.detect(pts, POSE)) == 20 for _ in range(5))
    half = StandInDetector(feasible, None, replace(cfg, blind_report_probability=0.5),
                           target_kind="box")
    assert np.mean([len(half.detect(pts, POSE)) > 0 for _ in range(400)]) == \
        pytest.approx(0.5, abs=0.08)
    for bad in ({"blind_share": 1.2}, {"blind_report_probability": -0.1},
                {"blind_share_by_kind": (("box", 2.0),)}):
        with pytest.raises(ValueError, match="blind"):
            StandInConfig(**bad)


def test_a_persistent_error_stays_with_its_grasp_for_the_episode():
    feasible = _grasps(400)
    pts = _seen(feasible)
    cfg = StandInConfig(recall=1.0, **{**QUIET, "persistent_position_std": 0.004,
                                       "persistent_rotation_std_deg": 8.0})
    det = StandInDetector(feasible, None, cfg, seed=7)
    a, b = det.detect(pts, POSE), det.detect(pts, POSE)
    order_a, order_b = np.lexsort(a.positions.T), np.lexsort(b.positions.T)
    # no per-call noise: every call reports each grasp with the same error
    np.testing.assert_array_equal(a.positions[order_a], b.positions[order_b])
    err = a.positions[np.argsort(a.positions[:, 0])] - feasible.positions
    assert np.std(err, axis=0) == pytest.approx([0.004] * 3, rel=0.15)
    other = StandInDetector(feasible, None, cfg, seed=8).detect(pts, POSE)
    assert not np.allclose(np.sort(other.positions[:, 0]), np.sort(a.positions[:, 0]))
