"""Success metrics against analytic cases (gamma.sim.tasks.success)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gamma.geometry.conventions import from_scipy
from gamma.grasps import GraspSet
from gamma.sim.tasks import success as metrics


def _rot(axis, deg):
    return from_scipy(Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, float)))[0]


# -- gaze ----------------------------------------------------------------------------------


def test_gaze_distance_and_angle_analytic():
    cam = np.zeros((3, 3))
    axis = np.tile([0.0, 0.0, 1.0], (3, 1))
    # on axis at 10 cm; 9 deg off axis at 10 cm; on axis at 20 cm
    off = [0.1 * math.sin(math.radians(9)), 0.0, 0.1 * math.cos(math.radians(9))]
    target = np.array([[0, 0, 0.1], off, [0, 0, 0.2]])
    dist, ang = metrics.gaze_errors(cam, axis, target)
    np.testing.assert_allclose(dist, [0.1, 0.1, 0.2], atol=1e-12)
    np.testing.assert_allclose(np.degrees(ang), [0.0, 9.0, 0.0], atol=1e-9)
    assert metrics.gaze_success(cam, axis, target).tolist() == [True, True, False]


def test_gaze_thresholds_are_strict_and_axis_length_free():
    cam = np.zeros((2, 3))
    axis = np.array([[0, 0, 5.0], [0, 0, 0.1]])  # any length
    a11 = math.radians(11)
    target = np.array([[0.1 * math.sin(a11), 0, 0.1 * math.cos(a11)], [0, 0, 0.1499]])
    assert metrics.gaze_success(cam, axis, target).tolist() == [False, True]
    assert not metrics.gaze_success(cam[:1], axis[:1], [[0, 0, 0.15]])[0]  # 15 cm is out
    # looking away from the target fails even when close
    assert not metrics.gaze_success(cam[:1], [[0, 0, -1.0]], [[0, 0, 0.05]])[0]


def test_gaze_bad_input():
    with pytest.raises(ValueError, match="camera_axis"):
        metrics.gaze_errors(np.zeros((1, 3)), np.zeros((1, 3)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="target_pos"):
        metrics.gaze_errors(np.zeros((1, 3)), np.ones((1, 3)), np.ones((2, 3)))


# -- grasp ---------------------------------------------------------------------------------


def test_grasp_success_distance_and_angle():
    q_grasp = _rot([0, 0, 1], 30)
    grasp_pos = np.array([[[0.5, 0.0, 1.0]]])
    grasp_quat = q_grasp[None, None]
    cases = [  # (gripper position offset, extra rotation about a random axis in deg, expected)
        ([0.05, 0, 0], 0.0, True), ([0.099, 0, 0], 9.9, True), ([0.101, 0, 0], 0.0, False),
        ([0, 0, 0], 10.1, False), ([0.06, 0.06, 0.06], 5.0, False)]  # |d| = 10.4 cm
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for offset, deg, expected in cases:
        gq = from_scipy(Rotation.from_rotvec(np.radians(deg) * axis)
                        * Rotation.from_quat(np.r_[q_grasp[1:], q_grasp[0]]))[0]
        got = metrics.grasp_success(grasp_pos[:, 0] + offset, gq[None], grasp_pos, grasp_quat)
        assert got.tolist() == [expected], (offset, deg)


def test_grasp_half_turn_symmetry_about_approach():
    q = _rot([0, 1, 0], 90)  # approach pointing down
    flipped = from_scipy(Rotation.from_quat(np.r_[q[1:], q[0]]) * Rotation.from_rotvec(
        [math.pi, 0, 0]))[0]  # the same grasp turned 180 deg about its own approach (x) axis
    pos = np.zeros((1, 1, 3))
    assert metrics.grasp_success([[0, 0, 0]], flipped[None], pos, q[None, None])[0]
    assert not metrics.grasp_success([[0, 0, 0]], flipped[None], pos, q[None, None],
                                     symmetric=False)[0]
    # a half turn about the closing axis is a different grasp either way
    other = from_scipy(Rotation.from_quat(np.r_[q[1:], q[0]]) * Rotation.from_rotvec(
        [0, math.pi, 0]))[0]
    assert not metrics.grasp_success([[0, 0, 0]], other[None], pos, q[None, None])[0]
    d, a = metrics.grasp_errors([[0, 0, 0]], flipped[None], pos, q[None, None])
    assert a[0, 0] < 1e-7 and d[0, 0] == 0.0


def test_grasp_same_grasp_must_meet_both_thresholds():
    # grasp A is close in position but rotated 90 deg; grasp B has the orientation but is far
    grasps = GraspSet(np.stack([_rot([0, 0, 1], 90), [1.0, 0, 0, 0]]),
                      [[0.0, 0, 0], [0.5, 0, 0]], [1.0, 1.0])
    pos, quat, mask = metrics.pad_grasps([grasps])
    assert not metrics.grasp_success([[0, 0, 0]], [[1.0, 0, 0, 0]], pos, quat, mask)[0]


def test_grasp_padding_mask_and_empty_sets():
    g = GraspSet([[1.0, 0, 0, 0]], [[0.0, 0, 0]], [1.0])
    pos, quat, mask = metrics.pad_grasps([g, GraspSet.empty()])
    assert pos.shape == (2, 1, 3) and mask.tolist() == [[True], [False]]
    # the padding grasp sits exactly at the gripper of env 1 but must not count
    ok = metrics.grasp_success(np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)), pos, quat,
                               mask)
    assert ok.tolist() == [True, False]
    with pytest.raises(ValueError, match="grasp_mask"):
        metrics.grasp_success(np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)), pos, quat,
                              mask[:1])


def test_grasp_match_is_the_nearest_grasp_that_passes_both_tests():
    # four grasps: A near and aligned, B nearer but rotated 30 deg, C aligned and farther,
    # D aligned but padding; the gripper at the origin, identity orientation
    quats = np.stack([_rot([0, 0, 1], 4), _rot([0, 0, 1], 30), [1.0, 0, 0, 0], [1.0, 0, 0, 0]])
    pos = np.array([[0.03, 0, 0], [0.01, 0, 0], [0, 0.06, 0], [0.001, 0, 0]])
    mask = np.array([[True, True, True, False]])
    d, a = metrics.grasp_match([[0, 0, 0]], [[1.0, 0, 0, 0]], pos[None], quats[None], mask)
    np.testing.assert_allclose(d, [0.03], atol=1e-12)
    np.testing.assert_allclose(a, [4.0], atol=1e-6)
    # brute force on random cases: the same grasp as a loop over the passing ones, NaN
    # exactly where grasp_success fails
    rng = np.random.default_rng(3)
    outcomes = set()
    for _ in range(20):
        n = int(rng.integers(1, 6))
        gpos = rng.normal(0, 0.08, (4, n, 3))
        gq = from_scipy(Rotation.from_rotvec(rng.normal(0, 0.15, (4 * n, 3))))
        gq = gq.reshape(4, n, 4)
        m = rng.random((4, n)) < 0.8
        grip_q = np.tile([1.0, 0, 0, 0], (4, 1))
        d, a = metrics.grasp_match(np.zeros((4, 3)), grip_q, gpos, gq, m)
        ok = metrics.grasp_success(np.zeros((4, 3)), grip_q, gpos, gq, m)
        dist, ang = metrics.grasp_errors(np.zeros((4, 3)), grip_q, gpos, gq)
        for e in range(4):
            passing = [k for k in range(n) if m[e, k] and dist[e, k] < 0.1
                       and ang[e, k] < math.radians(10)]
            assert bool(passing) == ok[e] == np.isfinite(d[e]) == np.isfinite(a[e])
            outcomes.add((bool(passing), len(passing) > 1))
            if passing:
                k = min(passing, key=lambda k: dist[e, k])
                assert d[e] == dist[e, k] and a[e] == pytest.approx(np.degrees(ang[e, k]))
    assert outcomes == {(False, False), (True, False), (True, True)}  # every case was drawn
    # no grasps at all: NaN, as grasp_success's False
    d, a = metrics.grasp_match([[0, 0, 0]], [[1.0, 0, 0, 0]], np.zeros((1, 0, 3)),
                               np.zeros((1, 0, 4)))
    assert np.isnan(d).all() and np.isnan(a).all()


def test_grasp_matches_a_transformed_grasp_set():
    """A gripper placed exactly at a world-frame annotated grasp succeeds (GraspSet.transform)."""
    local = GraspSet([_rot([1, 1, 0], 40)], [[0.01, 0.02, 0.03]], [0.5])
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0, 0, 1.2]).as_matrix()
    T[:3, 3] = [2.0, 1.0, 0.8]
    world = local.transform(T)
    pos, quat, mask = metrics.pad_grasps([world])
    assert metrics.grasp_success(world.positions, world.quaternions, pos, quat, mask)[0]
    assert not metrics.grasp_success(local.positions, local.quaternions, pos, quat, mask)[0]


# -- lift, path ----------------------------------------------------------------------------


def test_lift_success():
    gain = np.array([[0.09, 0.095, 0.1], [0.09, 0.07, 0.1], [0.1, 0.1, 0.1]])
    contact = np.array([[True] * 3, [True] * 3, [True, False, True]])
    assert metrics.lift_success(gain, contact).tolist() == [True, False, False]
    assert metrics.lift_success(np.zeros((1, 0)), np.zeros((1, 0), bool)).tolist() == [False]
    with pytest.raises(ValueError, match="in_contact"):
        metrics.lift_success(gain, contact[:, :2])


def test_path_length():
    p = np.array([[[0, 0], [3, 4], [3, 4], [3, 5]]], float)
    np.testing.assert_allclose(metrics.path_length(p), [6.0])
    valid = np.array([[True, True, False, False]])
    np.testing.assert_allclose(metrics.path_length(p, valid), [5.0])
