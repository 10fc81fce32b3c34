"""The fusion map of Sec. IV-B against hand-computed cases, its invariants and a plain-Python
reference implementation of the same algorithm."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gamma.fusion import BatchedGraspFusion, FusionConfig, GraspFusion
from gamma.fusion.reference import ReferenceGraspFusion
from gamma.geometry import from_scipy, quat_from_axis_angle, quat_multiply, random_quaternions
from gamma.grasps import GraspSet

CENTER = np.array([1.0, -2.0, 0.5])
FLIP = np.array([0.0, 1.0, 0.0, 0.0])


def rot_z(deg):
    return quat_from_axis_angle([0.0, 0.0, 1.0], math.radians(deg))


def gs(quats, positions, scores, **kw):
    return GraspSet(np.atleast_2d(quats), np.atleast_2d(positions), np.atleast_1d(scores), **kw)


def voxel_center(ix, iy, iz, voxel_size=0.03):
    """World position of the centre of voxel (ix, iy, iz) relative to the grid index 32."""
    return CENTER + (np.array([ix, iy, iz]) + 0.5) * voxel_size


def scipy_angle(q1, q2):
    r1 = Rotation.from_quat(np.roll(q1, -1))
    r2 = Rotation.from_quat(np.roll(q2, -1))
    return (r1.inv() * r2).magnitude()


def open_map(**cfg):
    return GraspFusion(FusionConfig(**cfg), center=CENTER)


#: tau_angle of Sec. IV-B (the default merges within 30 degrees).
PAPER_TAU = math.pi / 4


def test_the_default_merge_angle_keeps_two_frames_outliers_apart():
    """Two wrong grasps of different frames 40 degrees apart in one voxel: within the
    paper's 45 degrees they merge into one grasp supported by two frames, which passes
    ``min_support=2``; within the default 30 degrees they stay two single-frame grasps,
    neither valid. ``paper()`` keeps pi/4."""
    assert FusionConfig().angle_threshold == pytest.approx(math.radians(30))
    assert FusionConfig.paper().angle_threshold == pytest.approx(PAPER_TAU)
    p = voxel_center(0, 0, 0)
    for tau, n_valid in ((PAPER_TAU, 1), (FusionConfig().angle_threshold, 0)):
        f = open_map(min_cluster_size=1, angle_threshold=tau)
        f.update(gs(rot_z(0), p, 1.0))
        f.update(gs(rot_z(40), p, 1.0))
        assert len(f.valid()) == n_valid, tau


# -- Eq. (3): merging ---------------------------------------------------------------------------

def test_merge_follows_eq3():
    f = open_map(min_support=1, min_cluster_size=1, angle_threshold=PAPER_TAU)
    p1 = voxel_center(0, 0, 0) + [-0.005, 0.0, 0.0]
    p2 = voxel_center(0, 0, 0) + [0.007, 0.004, -0.002]
    f.update(gs(rot_z(0), p1, 1.0))
    st = f.update(gs(rot_z(30), p2, 3.0))
    assert (st.n_merged, st.n_added) == (1, 0)
    g = f.all()
    assert len(g) == 1
    w = 3.0 / 4.0
    np.testing.assert_allclose(g.positions[0], (1 - w) * p1 + w * p2, atol=1e-12)
    assert scipy_angle(g.quaternions[0], rot_z(0)) == pytest.approx(math.radians(30 * w))
    assert scipy_angle(g.quaternions[0], rot_z(30 * w)) < 1e-9
    assert g.scores[0] == pytest.approx(4.0)
    assert g.support[0] == 2


def test_angle_at_or_above_threshold_adds_a_grasp():
    f = open_map(min_support=1)
    p = voxel_center(1, 1, 1)
    f.update(gs(rot_z(0), p, 1.0))
    st = f.update(gs(rot_z(46), p, 1.0))
    assert (st.n_added, st.n_merged) == (1, 0)
    assert len(f) == 2


def test_merges_into_the_nearest_fused_grasp_of_the_voxel():
    f = open_map(min_support=1, angle_threshold=PAPER_TAU)
    p = voxel_center(2, 0, -3)
    f.update(gs([rot_z(0), rot_z(90)], [p, p], [1.0, 1.0]))
    f.update(gs(rot_z(60), p, 1.0))  # 60 deg from A, 30 from B -> B
    g = f.all()
    angles = sorted(scipy_angle(q, rot_z(0)) for q in g.quaternions)
    assert len(g) == 2
    assert angles[0] == pytest.approx(0.0, abs=1e-9)
    assert angles[1] == pytest.approx(math.radians(75.0))


def test_recursive_remerge_keeps_voxel_grasps_apart():
    f = open_map(min_support=1, angle_threshold=PAPER_TAU)
    p = voxel_center(0, 0, 0)
    f.update(gs([rot_z(0), rot_z(50)], [p, p], [1.0, 1.0]))
    assert len(f) == 2
    # nearest is B (20 deg); B moves to ~30 deg, within 45 of A -> A is merged too
    st = f.update(gs(rot_z(30), p, 1000.0))
    assert (st.n_merged, st.n_remerged) == (1, 1)
    g = f.all()
    assert len(g) == 1
    assert g.scores[0] == pytest.approx(1002.0)


def test_duplicates_in_one_frame_do_not_add_support():
    f = open_map(min_support=1)
    p = voxel_center(0, 0, 0)
    f.update(gs([rot_z(0), rot_z(5), rot_z(-5)], [p, p, p], [1.0, 1.0, 1.0]))
    assert f.all().support.tolist() == [1]
    f.update(gs(rot_z(2), p, 1.0))
    assert f.all().support.tolist() == [2]


def test_zero_scores_average_equally():
    f = open_map(min_support=1)
    p1, p2 = voxel_center(0, 0, 0), voxel_center(0, 0, 0) + 0.01
    f.update(gs(rot_z(0), p1, 0.0))
    f.update(gs(rot_z(20), p2, 0.0))
    g = f.all()
    np.testing.assert_allclose(g.positions[0], (p1 + p2) / 2)
    assert scipy_angle(g.quaternions[0], rot_z(10)) < 1e-9


# -- voxels and the grid ------------------------------------------------------------------------

def test_voxel_boundaries_and_grid_extent():
    cfg = FusionConfig(min_support=1)
    f = GraspFusion(cfg, center=CENTER)
    half = cfg.grid_size * cfg.voxel_size / 2  # 0.96 m
    q = rot_z(0)
    st = f.update(gs([q, q, q, q], [CENTER + [0.001, 0, 0], CENTER + [-0.001, 0, 0],
                                    CENTER + [-half + 1e-9, 0, 0], CENTER + [half, 0, 0]],
                     [1, 1, 1, 1]))
    assert st.n_added == 3  # +-1 mm are in different voxels; +half is outside
    assert st.n_out_of_grid == 1
    assert f.out_of_grid == 1
    f.update(gs(q, CENTER + [0, 0, 5.0], 1.0))
    assert f.out_of_grid == 2
    assert len(f) == 3


def test_grasps_of_a_voxel_end_at_least_threshold_apart():
    cfg = FusionConfig(symmetric=False)
    f = GraspFusion(cfg, center=CENTER)
    rng = np.random.default_rng(3)
    for _ in range(15):
        n = 300
        f.update(GraspSet(random_quaternions(n, rng), CENTER + rng.uniform(-0.05, 0.05, (n, 3)),
                          rng.uniform(0, 1, n)))
    g = f.all()
    keys = np.floor((g.positions - CENTER) / cfg.voxel_size).astype(int)
    checked = 0
    for key in np.unique(keys, axis=0):
        idx = np.flatnonzero((keys == key).all(axis=1))
        for a in idx:
            for b in idx[idx > a]:
                assert scipy_angle(g.quaternions[a], g.quaternions[b]) >= cfg.angle_threshold
                checked += 1
    assert checked > 100


# -- valid grasp identification -----------------------------------------------------------------

def _observe_twice(f, quats, positions):
    for _ in range(2):
        f.update(gs(quats, positions, np.ones(len(positions))))


def test_clusters_need_min_cluster_size_members():
    f = open_map(min_cluster_size=3, min_support=1)
    q = rot_z(0)
    line3 = [voxel_center(i, 0, 0) for i in range(3)]
    line2 = [voxel_center(i, 10, 0) for i in range(2)]
    lone = [voxel_center(-10, -10, -10)]
    f.update(gs([q] * 6, line3 + line2 + lone, np.ones(6)))
    valid = f.valid()
    assert len(valid) == 3
    np.testing.assert_allclose(np.sort(valid.positions[:, 0]), np.sort(np.array(line3)[:, 0]))


def test_cluster_links_need_adjacent_voxels_and_close_angles():
    q = rot_z(0)
    # diagonal neighbours (1, 1, 1) are adjacent
    f = open_map(min_cluster_size=2, min_support=1)
    f.update(gs([q, q], [voxel_center(0, 0, 0), voxel_center(1, 1, 1)], [1, 1]))
    assert len(f.valid()) == 2
    # two voxels apart: not adjacent
    f = open_map(min_cluster_size=2, min_support=1)
    f.update(gs([q, q], [voxel_center(0, 0, 0), voxel_center(2, 0, 0)], [1, 1]))
    assert len(f.valid()) == 0
    # adjacent, 60 deg < 1.5 * 45 = 67.5 deg: linked; 70 deg: not linked
    for deg, expected in ((60, 2), (70, 0)):
        f = open_map(min_cluster_size=2, min_support=1, angle_threshold=PAPER_TAU)
        f.update(gs([q, rot_z(deg)], [voxel_center(0, 0, 0), voxel_center(1, 0, 0)], [1, 1]))
        assert len(f.valid()) == expected, deg


def test_min_support_drops_single_frame_grasps():
    q = rot_z(0)
    line = [voxel_center(i, 0, 0) for i in range(3)]
    f = open_map(min_cluster_size=3, min_support=2)
    f.update(gs([q] * 3, line, np.ones(3)))
    assert len(f.valid()) == 0
    assert f.summary().n_valid == 0
    f.update(gs([q] * 3, line, np.ones(3)))
    assert len(f.valid()) == 3
    assert f.summary().score_sum == pytest.approx(6.0)
    assert f.summary().mean_score_sum == pytest.approx(3.0)  # three grasps of mean score 1


# -- parallel-jaw symmetry ----------------------------------------------------------------------

def test_symmetric_option_merges_flipped_grasps():
    q = rot_z(20)
    flipped = quat_multiply(q, FLIP)
    p = voxel_center(0, 0, 0)
    assert scipy_angle(q, flipped) == pytest.approx(math.pi)
    f = open_map(symmetric=False, min_support=1)
    f.update(gs([q, flipped], [p, p], [1, 1]))
    assert len(f) == 2
    f = open_map(symmetric=True, min_support=1)
    f.update(gs(q, p, 1.0))
    f.update(gs(quat_multiply(rot_z(10), flipped), p, 1.0))  # flipped and 10 deg off
    g = f.all()
    assert len(g) == 1
    # the average of q and (10 deg off q), not of q and its flip
    r = min(scipy_angle(g.quaternions[0], rot_z(25)),
            scipy_angle(quat_multiply(g.quaternions[0], FLIP), rot_z(25)))
    assert r < 1e-9


# -- D_gg (Eq. (7)) -----------------------------------------------------------------------------

def test_distance_to_grasps_matches_eq7():
    for dgg_score in ("fused", "mean"):
        f = open_map(min_cluster_size=1, min_support=1, dgg_score=dgg_score)
        assert f.distance_to_grasps(rot_z(0), CENTER) == math.inf
        pa, pb = voxel_center(0, 0, 0), voxel_center(5, 0, 0)
        f.update(gs([rot_z(0), rot_z(0)], [pa, pb], [0.5, 0.9]))
        f.update(gs([rot_z(0)], [pa], [0.7]))  # A: fused 1.2 over 2 predictions
        grip_q, grip_p = rot_z(30), CENTER + [0.3, 0.1, 0.0]
        s = {"fused": (1.2, 0.9), "mean": (0.6, 0.9)}[dgg_score]
        expect = min(
            math.exp(-s[0]) * (0.3 * np.linalg.norm(grip_p - pa) + 0.2 * math.radians(30)),
            math.exp(-s[1]) * (0.3 * np.linalg.norm(grip_p - pb) + 0.2 * math.radians(30)))
        assert f.distance_to_grasps(grip_q, grip_p) == pytest.approx(expect, rel=1e-12)


def test_distance_to_grasps_honours_symmetry():
    f = open_map(min_cluster_size=1, min_support=1, symmetric=True)
    p = voxel_center(0, 0, 0)
    f.update(gs(rot_z(0), p, 1.0))
    d_same = f.distance_to_grasps(rot_z(0), p + 0.1)
    d_flip = f.distance_to_grasps(quat_multiply(rot_z(0), FLIP), p + 0.1)
    assert d_flip == pytest.approx(d_same)


# -- bad input, empty updates, reset ------------------------------------------------------------

def test_bad_input_raises_and_leaves_the_map_intact():
    maps = BatchedGraspFusion(FusionConfig(min_support=1), np.zeros((2, 3)))
    maps.update_arrays([0, 1], random_quaternions(2, 0), np.zeros((2, 3)), [0.5, 0.5])
    before = maps.grasps(0, valid_only=False).positions.copy()
    q = random_quaternions(2, 1)
    with pytest.raises(ValueError, match="positions"):
        maps.update_arrays([0, 1], q, [[0, 0, 0], [np.nan, 0, 0]], [1, 1])
    with pytest.raises(ValueError, match="quaternions"):
        maps.update_arrays([0, 1], [[0, 0, 0, 0], [1, 0, 0, 0]], np.zeros((2, 3)), [1, 1])
    with pytest.raises(ValueError, match="scores"):
        maps.update_arrays([0, 1], q, np.zeros((2, 3)), [1, -1])
    with pytest.raises(ValueError, match="env"):
        maps.update_arrays([0, 2], q, np.zeros((2, 3)), [1, 1])
    with pytest.raises(ValueError, match="positions"):
        maps.update_arrays([0, 1], q, np.zeros((3, 3)), [1, 1])
    with pytest.raises(ValueError, match="grasps"):
        maps.update([GraspSet.empty()])
    with pytest.raises(ValueError, match="center"):
        GraspFusion(FusionConfig(), center=[0, 0])
    with pytest.raises(ValueError, match="angle_threshold"):
        FusionConfig(angle_threshold=0.0)
    np.testing.assert_array_equal(maps.grasps(0, valid_only=False).positions, before)
    assert maps.counts.tolist() == [1, 1]


def _state(maps: BatchedGraspFusion):
    """Everything observable about a batched map, for before/after comparisons."""
    sm = maps.summary()
    return (maps.counts.tolist(), maps.frames.tolist(), maps.out_of_grid.tolist(),
            maps.centers.tolist(), sm.n_valid.tolist(), sm.score_sum.tolist(),
            [maps.grasps(e, valid_only=False).positions.tolist() for e in range(maps.n_envs)])


@pytest.mark.parametrize("env_ids, error, match", [
    ([0.7], TypeError, "env_ids: expected integer indices"),
    ([1.0], TypeError, "env_ids: expected integer indices"),
    ([True, False], TypeError, "env_ids: expected integer indices"),
    ([2], ValueError, r"env_ids: indices must be in \[0, 2\)"),
    ([-1], ValueError, "env_ids: indices must be in"),
    ([1, 1], ValueError, "env_ids: repeated"),
    ([[0, 1]], ValueError, r"env_ids: expected shape \(K,\)"),
])
def test_reset_refuses_bad_ids_and_changes_nothing(env_ids, error, match):
    """reset(env_ids=[0.7]) used to truncate to map 0 and empty it."""
    maps = BatchedGraspFusion(FusionConfig(min_support=1, min_cluster_size=1), np.zeros((2, 3)))
    maps.update_arrays([0, 1], random_quaternions(2, 0), np.zeros((2, 3)), [0.5, 0.5])
    before = _state(maps)
    with pytest.raises(error, match=match):
        maps.reset(env_ids)
    with pytest.raises(ValueError, match="centers"):
        maps.reset([0], centers=[[0.0, 0.0, np.nan]])
    with pytest.raises(ValueError, match="centers"):
        maps.reset([0, 1], centers=[[0.0, 0.0, 0.0]])
    assert _state(maps) == before
    maps.reset(np.array([1], dtype=np.uint8))  # any integer dtype is fine
    assert maps.counts.tolist() == [1, 0]


def test_update_refuses_a_bare_graspset_and_non_graspsets():
    maps = BatchedGraspFusion(FusionConfig(), np.zeros((2, 3)))
    g = gs([rot_z(0), rot_z(90)], np.zeros((2, 3)), [1.0, 1.0])
    with pytest.raises(TypeError, match="grasps: expected a sequence"):
        maps.update(g)  # len(g) == E: it used to be read as one grasp per map
    with pytest.raises(TypeError, match=r"grasps\[1\]: expected a GraspSet"):
        maps.update([g, "not a grasp set"])
    with pytest.raises(TypeError, match="env: expected integer"):
        maps.update_arrays([0.0, 1.0], g.quaternions, g.positions, g.scores)
    assert maps.counts.tolist() == [0, 0] and maps.frames.tolist() == [0, 0]
    with pytest.raises(TypeError, match="grasps: expected a GraspSet"):
        open_map().update([g])


def test_gripper_pose_errors_name_the_callers_arguments():
    f = open_map(min_support=1, min_cluster_size=1)
    f.update(gs(rot_z(0), voxel_center(0, 0, 0), 1.0))
    for bad, match in (([0.0, 0, 0, 0], "gripper_q: zero-norm"),
                       ([np.nan, 0, 0, 1], "gripper_q: must be finite"),
                       ([1.0, 0, 0], r"gripper_q: expected shape \(4,\)"),
                       (["1", "0", "0", "0"], "gripper_q: expected real numbers")):
        with pytest.raises((ValueError, TypeError), match=match):
            f.distance_to_grasps(bad, CENTER)
    with pytest.raises(ValueError, match="gripper_p: must be finite"):
        f.distance_to_grasps(rot_z(0), [np.inf, 0, 0])
    maps = f._maps
    with pytest.raises(ValueError, match=r"gripper_q: expected shape \(1, 4\)"):
        maps.distance_to_grasps(np.zeros((2, 4)), np.zeros((1, 3)))
    from gamma.fusion.distance import distance_to_grasps

    with pytest.raises(ValueError, match="gripper_q: zero-norm"):
        distance_to_grasps(f.valid(), [0.0, 0, 0, 0], CENTER)
    with pytest.raises(ValueError, match="gripper_p"):
        distance_to_grasps(GraspSet.empty(), rot_z(0), [0.0, 0.0])


def test_huge_gripper_quaternion_gives_the_right_dgg():
    """A gripper quaternion of norm 1e200 used to normalize to (0, 0, 0, 0), theta = pi, and a
    wrong D_gg. Truth: Eq. (7) by hand, same rotation as the unit quaternion."""
    f = open_map(min_support=1, min_cluster_size=1, dgg_score="fused")
    p = voxel_center(0, 0, 0)
    f.update(gs(rot_z(0), p, 0.5))
    q = rot_z(20)
    d_big = f.distance_to_grasps(q * 1e200, p + [0.1, 0, 0])
    expect = math.exp(-0.5) * (0.3 * 0.1 + 0.2 * math.radians(20))
    assert d_big == pytest.approx(expect, rel=1e-12)
    maps = BatchedGraspFusion(f.config, CENTER[None])
    maps.update([gs(rot_z(0), p, 0.5)])
    assert maps.distance_to_grasps(q[None] * 1e200, (p + [0.1, 0, 0])[None])[0] == \
        pytest.approx(expect, rel=1e-12)
    from gamma.fusion.distance import distance_to_grasps

    assert distance_to_grasps(f.valid(), q * 1e200, p + [0.1, 0, 0]) == \
        pytest.approx(expect, rel=1e-12)


def test_fused_scores_saturate_at_max_score_and_are_counted():
    """A score of 1e308 merged twice made score_sum inf and poisoned the map. Scores are now
    bounded by MAX_SCORE and fused sums are held there."""
    from gamma.grasps.grasp_set import MAX_SCORE

    with pytest.raises(ValueError, match="scores"):
        gs(rot_z(0), voxel_center(0, 0, 0), 1e308)
    f = open_map(min_support=1, min_cluster_size=1)
    ref = ReferenceGraspFusion(f.config, CENTER)
    p = voxel_center(0, 0, 0)
    stats = []
    for k, s in enumerate([MAX_SCORE, MAX_SCORE, 1.0]):
        frame = gs(rot_z(k), p, s)
        stats.append(f.update(frame))
        ref.update(frame)
    assert [st.n_saturated for st in stats] == [0, 1, 1]
    g = f.valid()
    assert g.scores.tolist() == [MAX_SCORE] and g.support.tolist() == [3]
    assert ref.valid().scores.tolist() == [MAX_SCORE]
    sm = f.summary()
    assert sm.score_sum == MAX_SCORE and sm.mean_score_sum == pytest.approx(MAX_SCORE / 3)
    assert math.isfinite(f.distance_to_grasps(rot_z(0), p))
    # Eq. (3) weights still use the unsaturated total: the second merge pulled halfway.
    assert scipy_angle(g.quaternions[0], rot_z(0.5)) < 1e-6


def test_empty_update_changes_nothing():
    f = open_map(min_support=1)
    p = voxel_center(0, 0, 0)
    f.update(gs(rot_z(0), p, 1.0))
    st = f.update(GraspSet.empty())
    assert st.n_input == 0
    f.update(gs(rot_z(1), p, 1.0))  # the empty update was not a frame: same support as
    assert f.all().support.tolist() == [2]  # two consecutive frames


def test_reset_clears_and_moves_the_grid():
    f = open_map(min_support=1, min_cluster_size=1)
    f.update(gs(rot_z(0), voxel_center(0, 0, 0), 1.0))
    f.update(gs(rot_z(0), CENTER + 10.0, 1.0))
    assert (len(f), f.out_of_grid) == (1, 1)
    f.reset(center=CENTER + 10.0)
    assert (len(f), f.out_of_grid, len(f.valid())) == (0, 0, 0)
    f.update(gs(rot_z(0), CENTER + 10.0, 1.0))
    assert len(f.valid()) == 1
    np.testing.assert_allclose(f.center, CENTER + 10.0)


def test_widths_are_fused_and_dropped_honestly():
    f = open_map(min_support=1, min_cluster_size=1)
    p = voxel_center(0, 0, 0)
    f.update(gs(rot_z(0), p, 1.0, widths=[0.04]))
    f.update(gs(rot_z(0), p, 3.0, widths=[0.08]))
    assert f.all().widths[0] == pytest.approx(0.07)
    f.update(gs(rot_z(0), p, 1.0))  # no width: fused widths are no longer known
    assert f.all().widths is None


# -- equivalence with the reference, batching, growth -------------------------------------------

def _random_frames(seed, n_frames=12, n=150, spread=0.12):
    rng = np.random.default_rng(seed)
    return [GraspSet(random_quaternions(n, rng), CENTER + rng.uniform(-spread, spread, (n, 3)),
                     rng.uniform(0, 1, n)) for _ in range(n_frames)]


def _canonical(g: GraspSet):
    order = np.lexsort(g.positions.T)
    return g.positions[order], g.scores[order], g.support[order]


@pytest.mark.parametrize("config", [FusionConfig(), FusionConfig.paper(),
                                    FusionConfig(min_support=3, min_cluster_size=2)])
def test_matches_plain_python_reference(config):
    f = GraspFusion(config, center=CENTER)
    ref = ReferenceGraspFusion(config, CENTER)
    for frame in _random_frames(7, spread=0.05):
        f.update(frame)
        ref.update(frame)
    for ours, theirs in ((f.all(), ref.all()), (f.valid(), ref.valid())):
        assert len(ours) == len(theirs) > 0
        for a, b in zip(_canonical(ours), _canonical(theirs)):
            np.testing.assert_allclose(a, b, atol=1e-12)


def test_batched_equals_independent_maps_with_partial_reset():
    cfg = FusionConfig(initial_capacity=4)  # forces slab and hash growth
    centers = np.array([CENTER, CENTER + 0.05, CENTER - 0.05])
    maps = BatchedGraspFusion(cfg, centers)
    singles = [GraspFusion(cfg, center=c) for c in centers]
    streams = [_random_frames(s, n_frames=8) for s in range(3)]
    for t in range(8):
        if t == 4:
            maps.reset([1], centers=[CENTER])
            singles[1].reset(CENTER)
        frames = [streams[e][t] if (e + t) % 3 else None for e in range(3)]
        maps.update(frames)
        for e, fr in enumerate(frames):
            if fr is not None:
                singles[e].update(fr)
    summary = maps.summary()
    for e, single in enumerate(singles):
        for a, b in zip(_canonical(maps.grasps(e)), _canonical(single.valid())):
            np.testing.assert_allclose(a, b, atol=1e-12)
        assert summary.n_valid[e] == len(single.valid())
        assert summary.score_sum[e] == pytest.approx(single.valid().scores.sum())
    gq = random_quaternions(3, 5)
    gp = centers + 0.2
    d = maps.distance_to_grasps(gq, gp)
    np.testing.assert_allclose(d, [s.distance_to_grasps(q, p) for s, q, p in zip(singles, gq, gp)])


def test_capacity_growth_does_not_change_results():
    frames = _random_frames(11)
    small = GraspFusion(FusionConfig(initial_capacity=1), center=CENTER)
    big = GraspFusion(FusionConfig(initial_capacity=8192), center=CENTER)
    for fr in frames:
        small.update(fr)
        big.update(fr)
    for a, b in zip(_canonical(small.valid()), _canonical(big.valid())):
        np.testing.assert_array_equal(a, b)


def test_memory_follows_what_is_observed():
    f = open_map()
    empty = f.memory_bytes()
    assert empty < 64 * 1024
    rng = np.random.default_rng(0)
    q = from_scipy(Rotation.random(2000, random_state=1))
    f.update(GraspSet(q, CENTER + rng.uniform(-0.15, 0.15, (2000, 3)), np.ones(2000)))
    assert len(f) > 1500
    assert f.memory_bytes() < 1_000_000


def test_memory_follows_each_maps_own_content():
    """All maps used to grow to the fullest map's capacity: 20,000 predictions into one of 256
    maps took 1.2 GB. Each map now has its own block (gamma.fusion.pool)."""
    E, n = 256, 20_000
    cfg = FusionConfig()
    maps = BatchedGraspFusion(cfg, np.zeros((E, 3)))
    empty = maps.memory_bytes()
    rng = np.random.default_rng(0)
    maps.update_arrays(np.zeros(n, dtype=np.int64), random_quaternions(n, rng),
                       rng.uniform(-0.5, 0.5, (n, 3)), np.ones(n))
    caps = maps.capacities
    assert caps[0] >= maps.counts[0] > 15_000
    assert np.all(caps[1:] == cfg.initial_capacity)
    row = 4 * 8 + 3 * 8 + 7 * 8 + 1  # bytes per grasp slot: q, p, 7 scalars, valid
    # pool bound: <= 2 x the blocks' rows; hash tables: 16 bytes a slot, < 4 slots a voxel
    assert maps.memory_bytes() <= empty + 2 * caps.sum() * row + 16 * 4 * n + 2 ** 20
    assert maps.memory_bytes() < 40 * 2 ** 20  # was 1.2 GB
    assert maps.summary().n_fused[1:].sum() == 0
    # A reset keeps what the last episode needed; the next reset gives it back.
    maps.reset([0])
    assert maps.capacities[0] == caps[0]
    maps.update_arrays([0, 0], random_quaternions(2, rng), np.zeros((2, 3)), [1.0, 1.0])
    maps.reset([0])
    assert maps.capacities[0] == cfg.initial_capacity
    assert maps.memory_bytes() < 1.5 * empty + 2 ** 16


def test_block_pool_keeps_every_blocks_rows_and_its_memory_bound():
    """Random grow / shrink sequences against a dict-of-arrays model of the blocks."""
    from gamma.fusion.pool import BlockPool

    rng = np.random.default_rng(3)
    B, initial = 7, 4
    pool = BlockPool(B, initial, {"x": ((2,), np.int64, -1), "y": ((), np.float64, None)})
    model = {k: np.full((initial, 2), -1) for k in range(B)}
    used = np.zeros(B, dtype=np.int64)
    for step in range(400):
        k = int(rng.integers(B))
        if rng.random() < 0.8:  # write a row, growing the block when it is full
            if used[k] == pool.cap[k]:
                rows = 2 * int(pool.cap[k])
                pool.grow(k, rows, int(used[k]), used)
                model[k] = np.concatenate([model[k], np.full((rows - len(model[k]), 2), -1)])
            value = [step, k]
            pool.arrays["x"][pool.base[k] + used[k]] = value
            model[k][used[k]] = value
            used[k] += 1
        else:  # a reset: drop the block's data, keep at most `initial` rows
            used[k] = 0
            pool.shrink([k], initial, used)
            model[k] = np.full((min(len(model[k]), initial), 2), -1)
        assert pool.size <= max(2 * pool.cap.sum(), B * initial)
        ends = np.sort(pool.base + pool.cap)
        starts = np.sort(pool.base)
        assert np.all(starts[1:] >= ends[:-1]) and ends[-1] <= pool.size  # blocks disjoint
        for j in range(B):
            b = pool.base[j]
            np.testing.assert_array_equal(pool.arrays["x"][b:b + used[j]], model[j][:used[j]])
            assert len(model[j]) == pool.cap[j]
    # fresh rows of a filled column hold the fill value
    for j in range(B):
        b = pool.base[j]
        assert np.all(pool.arrays["x"][b + used[j]:b + pool.cap[j]] == -1)


def test_paper_preset_is_sec_iv_b():
    cfg = FusionConfig.paper()
    assert (cfg.voxel_size, cfg.grid_size, cfg.angle_threshold, cfg.cluster_angle_factor) == (
        0.03, 64, math.pi / 4, 1.5)
    assert (cfg.min_support, cfg.symmetric, cfg.dgg_score) == (1, False, "fused")
    assert (cfg.beta1, cfg.beta2) == (0.3, 0.2)


@pytest.mark.parametrize("config", [FusionConfig(), FusionConfig.paper()])
def test_kernel_dgg_matches_the_numpy_formula(config):
    from gamma.fusion.distance import distance_to_grasps

    f = GraspFusion(config, center=CENTER)
    for frame in _random_frames(2, spread=0.05):
        f.update(frame)
    valid = f.valid()
    assert len(valid) > 10
    maps = f._maps
    scores = valid.scores if config.dgg_score == "fused" else \
        maps.mean_scores()[0, : len(f)][maps.valid_mask()[0, : len(f)]]
    for q, p in zip(random_quaternions(5, 3), CENTER + np.random.default_rng(1).normal(
            scale=0.1, size=(5, 3))):
        expect = distance_to_grasps(valid, q, p, symmetric=config.symmetric, scores=scores)
        assert f.distance_to_grasps(q, p) == pytest.approx(expect, rel=1e-9)


def test_unconfirmed_grasps_are_the_map_minus_its_valid_ones():
    """With min_support=2, a grasp seen in one frame is unconfirmed until a second frame
    supports it; the valid and unconfirmed grasps partition the map, in its order."""
    f = open_map(min_support=2, min_cluster_size=1)
    a, b = voxel_center(0, 0, 0), voxel_center(3, 0, 0)
    f.update(gs(np.tile(rot_z(0), (2, 1)), np.stack([a, b]), [1.0, 0.8]))
    assert len(f.valid()) == 0
    np.testing.assert_array_equal(f.unconfirmed().positions, f.all().positions)
    f.update(gs(rot_z(5), a, 1.0))                # a second frame supports the first grasp
    valid, unconfirmed, every = f.valid(), f.unconfirmed(), f.all()
    assert len(valid) == 1 and len(unconfirmed) == 1 and len(every) == 2
    np.testing.assert_allclose(unconfirmed.positions, [b])
    assert unconfirmed.support.tolist() == [1]
    rows = {tuple(r) for r in np.hstack([every.quaternions, every.positions])}
    assert rows == {tuple(r) for g in (valid, unconfirmed)
                    for r in np.hstack([g.quaternions, g.positions])}
    f.reset()
    assert len(f.unconfirmed()) == 0


def test_the_latest_predictions_are_never_unconfirmed():
    from gamma.fusion.latest import LatestGrasps

    maps = LatestGrasps(FusionConfig(), np.zeros((2, 3)))
    maps.update([gs(rot_z(0), [0.01, 0, 0], 0.5), None])
    assert len(maps.grasps(0)) == 1 and len(maps.unconfirmed_grasps(0)) == 0
    with pytest.raises(ValueError, match="env"):
        maps.unconfirmed_grasps(2)
