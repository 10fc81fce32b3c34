"""The graspability state of Eq. (4) and the reachability fallback of Eq. (5)."""

import math

import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

from gamma.encoding import GraspStateConfig, GraspStateEncoder, grasp_features, reachability_grasps
from gamma.geometry import from_scipy, make_pose, quat_to_matrix, rot6d_to_matrix
from gamma.grasps import GraspSet


def _grasps(n, seed=0):
    rng = np.random.default_rng(seed)
    return GraspSet(from_scipy(Rotation.random(n, random_state=seed)),
                    rng.uniform(-0.1, 0.1, (n, 3)), rng.uniform(0, 3, n))


def test_features_in_the_gripper_frame():
    g = _grasps(5)
    R_grip = Rotation.random(random_state=9)
    T = make_pose(R_grip.as_matrix(), [0.3, -0.2, 1.0])
    f = grasp_features(g, T)
    assert f.shape == (5, 10) and f.dtype == np.float32
    # invert by hand with scipy: p_g = R^T (p - t), R_rel = R^T R_grasp
    np.testing.assert_allclose(f[:, :3], R_grip.inv().apply(g.positions - [0.3, -0.2, 1.0]),
                               atol=1e-6)
    R_rel = (R_grip.inv() * Rotation.from_matrix(g.rotations)).as_matrix()
    np.testing.assert_allclose(rot6d_to_matrix(f[:, 3:9].astype(np.float64)), R_rel, atol=1e-5)
    np.testing.assert_allclose(f[:, 9], g.scores, rtol=1e-6)
    # a grasp at the gripper pose itself is the zero position and the identity rotation
    at_grip = GraspSet([from_scipy(R_grip)[0]], [[0.3, -0.2, 1.0]], [1.0])
    row = grasp_features(at_grip, T)[0]
    np.testing.assert_allclose(row[:9], [0, 0, 0, 1, 0, 0, 0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(grasp_features(g, None, "log1p")[:, 9], np.log1p(g.scores),
                               rtol=1e-6)


def test_reachability_rows_are_uniform_orientations_at_the_goal():
    r = reachability_grasps([1.0, 2.0, 3.0], 4000, rng=0, score=0.1)
    np.testing.assert_array_equal(r.positions, np.tile([1.0, 2.0, 3.0], (4000, 1)))
    assert np.all(r.scores == 0.1)
    angles = Rotation.from_matrix(quat_to_matrix(r.quaternions)).magnitude()
    cdf = lambda t: (t - np.sin(t)) / math.pi  # noqa: E731  (Haar measure on SO(3))
    assert stats.kstest(angles, cdf).pvalue > 1e-3


def test_sampling_rules_and_stability():
    enc = GraspStateEncoder(GraspStateConfig(n_grasps=8, frame="world"), n_envs=1, seed=0)
    enc.reset(0, [0.0, 0.0, 0.0])
    rows, reach = enc.select(0, GraspSet.empty(), version=0)
    assert reach and len(rows) == 8 and np.all(rows.scores == 0.1)
    few = _grasps(5)
    rows, reach = enc.select(0, few, version=1)
    assert not reach and len(rows) == 8
    # every valid grasp appears at least once: max-pooling sees the whole set
    assert {tuple(p) for p in few.positions} == {tuple(p) for p in rows.positions}
    again, _ = enc.select(0, None, version=1)  # same version: same draw, no set needed
    np.testing.assert_array_equal(again.positions, rows.positions)
    many = _grasps(50, seed=1)
    rows, _ = enc.select(0, many, version=2)
    assert len({tuple(p) for p in rows.positions}) == 8  # without replacement
    with pytest.raises(ValueError, match="valid"):
        enc.select(0, None, version=3)


def test_encode_needs_the_frame_pose():
    enc = GraspStateEncoder(GraspStateConfig(), n_envs=2, seed=0)
    with pytest.raises(ValueError, match="reset"):
        enc.select(1, GraspSet.empty(), 0)
    enc.reset(1, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="gripper_pose"):
        enc.encode(1, GraspSet.empty(), 0)
    state, reach = enc.encode(1, GraspSet.empty(), 0, gripper_pose=np.eye(4))
    assert state.shape == (128, 10) and reach
    with pytest.raises(ValueError, match="frame"):
        GraspStateConfig(frame="camera")


def test_grasp_features_refuse_a_non_rigid_frame():
    g = GraspSet(np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3)), [0.5, 0.5])
    with pytest.raises(ValueError, match=r"frame_pose: .*orthonormal"):
        grasp_features(g, np.diag([2.0, 2.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="score_feature"):
        grasp_features(g, None, "log")


def test_encode_many_equals_encode_per_environment_and_takes_no_environments():
    rng = np.random.default_rng(3)
    cfg = GraspStateConfig(n_grasps=4)
    q = Rotation.random(6, random_state=1).as_quat(scalar_first=True)
    valid = GraspSet(q, rng.normal(0, 0.05, (6, 3)), rng.uniform(0, 1, 6))
    poses = make_pose(Rotation.random(3, random_state=2).as_matrix(), rng.normal(0, 1, (3, 3)))
    one, many = GraspStateEncoder(cfg, 3, seed=5), GraspStateEncoder(cfg, 3, seed=5)
    for e in range(3):
        one.reset(e, np.zeros(3))
        many.reset(e, np.zeros(3))
    sets = [valid, GraspSet.empty(), valid[:2]]
    rows, reach = many.encode_many([0, 1, 2], sets, [1, 1, 1], poses)
    for e in range(3):
        r, flag = one.encode(e, sets[e], 1, gripper_pose=poses[e])
        np.testing.assert_array_equal(rows[e], r)
        assert reach[e] == flag
    assert reach.tolist() == [False, True, False]
    rows, reach = many.encode_many([], [], [], np.zeros((0, 4, 4)))
    assert rows.shape == (0, 4, 10) and reach.shape == (0,)
