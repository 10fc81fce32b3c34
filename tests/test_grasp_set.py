"""gamma.grasps.GraspSet: validation, GraspNet-1Billion arrays, transforms, files.

Truth: scipy's Rotation for orientations, GraspNet's documented (N, 17) layout
``[score, width, height, depth, R (3x3 row-major), t (3), object_id]`` with R's columns the
approach, closing and height axes, and round trips.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gamma.geometry import conventions as conv
from gamma.geometry.rotations import quat_angle
from gamma.grasps import GraspSet
from gamma.grasps import grasp_set as gs_module


def _grasps(n: int = 6, seed: int = 0, full: bool = True) -> GraspSet:
    rng = np.random.default_rng(seed)
    optional = {}
    if full:
        optional = dict(widths=rng.uniform(0.01, 0.1, n), heights=rng.uniform(0.01, 0.03, n),
                        depths=rng.uniform(0.01, 0.04, n), object_ids=rng.integers(0, 88, n),
                        support=rng.integers(1, 10, n))
    return GraspSet(conv.from_scipy(Rotation.random(n, random_state=seed)),
                    rng.normal(size=(n, 3)), rng.uniform(0, 1, n), **optional)


def _pose(seed: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=100 + seed).as_matrix()
    T[:3, 3] = np.random.default_rng(seed).uniform(-1, 1, 3)
    return T


def _assert_same_grasps(a: GraspSet, b: GraspSet, atol: float = 1e-12) -> None:
    """Same grasps: rotations up to the q/-q sign, every other field equal."""
    assert len(a) == len(b)
    if len(a):
        np.testing.assert_allclose(quat_angle(a.quaternions, b.quaternions), 0.0, atol=1e-7)
        np.testing.assert_allclose(a.rotations, b.rotations, atol=atol)
    np.testing.assert_allclose(a.positions, b.positions, atol=atol)
    np.testing.assert_allclose(a.scores, b.scores, atol=atol)
    for name in gs_module._OPTIONAL:
        va, vb = getattr(a, name), getattr(b, name)
        assert (va is None) == (vb is None), name
        if va is not None:
            assert va.dtype == vb.dtype, name
            np.testing.assert_allclose(va, vb, atol=atol, err_msg=name)


# -- construction and validation --------------------------------------------------------------


def test_construction_normalizes_copies_and_types():
    q = np.array([[2.0, 0, 0, 0], [0, 0, 3, 4]])
    p = np.zeros((2, 3))
    s = [0.5, 0.25]
    g = GraspSet(q, p, s, widths=[0.04, 0.05], object_ids=[3, 4], support=[1, 2])
    np.testing.assert_allclose(g.quaternions, [[1, 0, 0, 0], [0, 0, 0.6, 0.8]])
    assert g.quaternions.dtype == np.float64 and g.scores.dtype == np.float64
    assert g.object_ids.dtype == np.int64 and g.support.dtype == np.int64
    assert g.heights is None and g.depths is None
    p[0] = 7.0  # the set holds copies, not views of the caller's arrays
    assert np.all(g.positions == 0)
    assert len(g) == 2 and "n=2" in repr(g)


def test_empty_sets():
    e = GraspSet.empty()
    assert len(e) == 0 and e.quaternions.shape == (0, 4) and e.positions.shape == (0, 3)
    assert e.rotations.shape == (0, 3, 3)
    assert GraspSet([], [], []).quaternions.shape == (0, 4)
    assert e.to_graspnet_array().shape == (0, 17)
    assert len(GraspSet.from_graspnet_array(np.zeros((0, 17)))) == 0
    assert len(e.transform(_pose(0))) == 0
    assert len(GraspSet.from_matrices(np.zeros((0, 3, 3)), np.zeros((0, 3)), [])) == 0


def _valid_kwargs(n: int = 3) -> dict:
    return dict(quaternions=np.tile([1.0, 0, 0, 0], (n, 1)), positions=np.zeros((n, 3)),
                scores=np.ones(n))


@pytest.mark.parametrize("name, value, match", [
    ("quaternions", np.ones((3, 3)), r"quaternions: expected shape \(N, 4\)"),
    ("quaternions", np.ones(4), "quaternions"),
    ("positions", np.zeros((2, 3)), r"positions: expected shape \(3, 3\)"),
    ("positions", np.zeros((3, 2)), "positions"),
    ("scores", np.ones(4), r"scores: expected shape \(3,\)"),
    ("scores", np.ones((3, 1)), "scores"),
    ("widths", np.ones(2), "widths"),
    ("heights", np.ones((3, 1)), "heights"),
    ("depths", np.ones(4), "depths"),
    ("object_ids", np.ones(2, dtype=int), "object_ids"),
    ("support", np.ones(5, dtype=int), "support"),
])
def test_mismatched_shapes_name_the_argument(name, value, match):
    kwargs = _valid_kwargs()
    kwargs[name] = value
    with pytest.raises(ValueError, match=match):
        GraspSet(**kwargs)


@pytest.mark.parametrize("name", ["quaternions", "positions", "scores", "widths", "heights",
                                  "depths", "object_ids", "support"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values_name_the_argument(name, bad):
    kwargs = _valid_kwargs()
    value = np.array(kwargs.get(name, np.ones(3) if name != "quaternions" else None),
                     dtype=np.float64)
    value[1] = bad  # for quaternions this sets a whole row
    kwargs[name] = value
    with pytest.raises(ValueError, match=name):
        GraspSet(**kwargs)


def test_zero_norm_quaternion():
    kwargs = _valid_kwargs()
    kwargs["quaternions"][2] = 0.0
    with pytest.raises(ValueError, match=r"quaternions: .*zero-norm"):
        GraspSet(**kwargs)


@pytest.mark.parametrize("name", ["scores", "widths", "heights", "depths", "support"])
def test_negative_values_name_the_argument(name):
    kwargs = _valid_kwargs()
    kwargs[name] = np.array([1, -1, 2])
    with pytest.raises(ValueError, match=f"{name}: must be non-negative"):
        GraspSet(**kwargs)
    kwargs[name] = np.array([1, 0, 2])  # zero is allowed
    GraspSet(**kwargs)


def test_object_ids_may_be_negative_but_integer_fields_must_be_integers():
    g = GraspSet(**_valid_kwargs(), object_ids=[-1, 0, 5])  # -1 = unknown, GraspNet style
    np.testing.assert_array_equal(g.object_ids, [-1, 0, 5])
    g = GraspSet(**_valid_kwargs(), object_ids=np.array([1.0, 2.0, 3.0]))  # floats from files
    assert g.object_ids.dtype == np.int64
    for name in ("object_ids", "support"):
        with pytest.raises(ValueError, match=f"{name}: must be finite integers"):
            GraspSet(**_valid_kwargs(), **{name: [1.0, 2.5, 3.0]})


def test_huge_quaternion_norms_normalize_exactly():
    """Norms above ~1.3e154 overflowed in the norm and were stored as (0, 0, 0, 0), which the
    fusion map then carried as a grasp with no rotation. Truth: the 3-4-5 triangle."""
    g = GraspSet([[1e200, 0, 0, 0], [0, 3e300, 4e300, 0]], np.zeros((2, 3)), [1.0, 1.0])
    np.testing.assert_array_equal(g.quaternions, [[1, 0, 0, 0], [0, 0.6, 0.8, 0]])
    with pytest.raises(ValueError, match="quaternions: contains zero-norm"):
        GraspSet([[1e-10, 0, 0, 0]], np.zeros((1, 3)), [1.0])


@pytest.mark.parametrize("score", [1e308, gs_module.MAX_SCORE * (1 + 1e-12), np.inf])
def test_scores_are_bounded(score):
    with pytest.raises(ValueError, match="scores"):
        GraspSet(**{**_valid_kwargs(), "scores": [1.0, score, 0.0]})
    g = GraspSet(**{**_valid_kwargs(), "scores": [0.0, gs_module.MAX_SCORE, 1.0]})
    assert g.scores[1] == gs_module.MAX_SCORE


@pytest.mark.parametrize("value, error, match", [
    ([0, 1e30, 2], ValueError, "object_ids: must be in the int64 range"),
    ([0, 2.0**63, 2], ValueError, "object_ids: must be in the int64 range"),
    ([0, 2**63, 2], ValueError, "object_ids: must be in the int64 range"),
    ([0, 2**64, 2], TypeError, "object_ids: expected integers"),
    (["0", "1", "2"], TypeError, "object_ids: expected integers"),
    (np.array(["2020", "2021", "2022"], dtype="datetime64[Y]"), TypeError, "object_ids"),
    ([1 + 2j, 0, 1], TypeError, "object_ids"),
    ([True, False, True], TypeError, "object_ids"),
    ([[1], [2, 3], [4]], ValueError, "object_ids: expected a rectangular array"),
])
def test_object_ids_refuse_what_int64_cannot_hold(value, error, match):
    """1e30 and 2**63 used to be stored as INT64_MIN; strings, dates and complex numbers were
    coerced; a ragged list gave numpy's error without the argument's name."""
    with pytest.raises(error, match=match):
        GraspSet(**_valid_kwargs(), object_ids=value)


def test_object_ids_keep_the_whole_int64_range():
    ids = [np.iinfo(np.int64).min, -1, np.iinfo(np.int64).max]
    np.testing.assert_array_equal(GraspSet(**_valid_kwargs(), object_ids=ids).object_ids, ids)
    big = 2.0**62  # floats holding integers (files) are read exactly
    assert GraspSet(**_valid_kwargs(), object_ids=[big, 0.0, -big]).object_ids[0] == 2**62


@pytest.mark.parametrize("name", ["quaternions", "positions", "scores", "widths", "support"])
def test_non_numeric_and_ragged_inputs_name_the_argument(name):
    kwargs = _valid_kwargs()
    width = {"quaternions": 4, "positions": 3}.get(name)
    text = np.full((3, width) if width else 3, "1")
    with pytest.raises(TypeError, match=f"{name}: expected"):
        GraspSet(**{**kwargs, name: text})
    ragged = [[1.0] * width, [1.0], [1.0] * width] if width else [[1.0], [], [2.0]]
    with pytest.raises(ValueError, match=name):
        GraspSet(**{**kwargs, name: ragged})


def test_arrays_are_read_only_copies_everywhere():
    """Fusion trusts a GraspSet's arrays; a caller writing into them afterwards (or into the
    arrays it passed) must not change the set."""
    src = {k: np.array(v) for k, v in _valid_kwargs().items()}
    g = GraspSet(**src, widths=np.full(3, 0.05), object_ids=[1, 2, 3], support=[1, 1, 2])
    src["positions"][0, 0] = 5.0
    assert g.positions[0, 0] == 0.0
    import pickle

    derived = [g, g[:2], g[np.array([True, False, True])], g.transform(_pose(1)),
               g.sorted_by_score(), GraspSet.concatenate([g, g]),
               pickle.loads(pickle.dumps(g))]
    for d in derived:
        for name in ("quaternions", "positions", "scores", *gs_module._OPTIONAL):
            a = getattr(d, name)
            if a is None:
                continue
            assert not a.flags.writeable, name
            with pytest.raises(ValueError, match="read-only"):
                a[...] = 0
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(g)).support, [1, 1, 2])


@pytest.mark.parametrize("R, match", [
    (np.zeros((3, 3)), "orthonormal"),
    (2 * np.eye(3), "orthonormal"),
    (np.diag([1.0, -1.0, 1.0]), "reflection"),
])
def test_rotations_that_are_not_rotations_are_refused(R, match):
    """Zero, 2I and reflection matrices used to come out as the identity (or some other
    rotation) through Shepperd's method."""
    arr = _grasps(2, seed=5).to_graspnet_array()
    arr[1, 4:13] = R.ravel()
    with pytest.raises(ValueError, match=f"array .*{match}"):
        GraspSet.from_graspnet_array(arr)
    with pytest.raises(ValueError, match=f"rotations: .*{match}"):
        GraspSet.from_matrices(np.stack([np.eye(3), R]), np.zeros((2, 3)), [1.0, 1.0])


# -- GraspNet interchange ---------------------------------------------------------------------


def test_graspnet_layout_on_an_analytic_grasp():
    # R = 90 deg about z, written row-major: approach (column 0) = +y, closing (column 1) = -x.
    R = Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix()
    row = np.concatenate([[0.7, 0.05, 0.02, 0.03], R.reshape(9), [0.1, 0.2, 0.3], [12]])
    np.testing.assert_allclose(row[4:13], [0, -1, 0, 1, 0, 0, 0, 0, 1], atol=1e-15)
    g = GraspSet.from_graspnet_array(row[None])
    np.testing.assert_allclose(g.approach, [[0, 1, 0]], atol=1e-15)
    np.testing.assert_allclose(g.closing, [[-1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(g.quaternions, [[np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]],
                               atol=1e-15)
    np.testing.assert_allclose(g.positions, [[0.1, 0.2, 0.3]])
    assert (g.scores[0], g.widths[0], g.heights[0], g.depths[0]) == (0.7, 0.05, 0.02, 0.03)
    assert g.object_ids[0] == 12 and g.object_ids.dtype == np.int64 and g.support is None
    np.testing.assert_allclose(g.to_graspnet_array(), row[None], atol=1e-15)


def test_graspnet_array_round_trip():
    g = _grasps(20, seed=1)
    arr = g.to_graspnet_array()
    assert arr.shape == (20, 17) and arr.dtype == np.float64
    np.testing.assert_allclose(arr[:, 4:13].reshape(20, 3, 3),
                               conv.to_scipy(g.quaternions).as_matrix(), atol=1e-12)
    np.testing.assert_array_equal(arr[:, 0], g.scores)
    np.testing.assert_array_equal(arr[:, 13:16], g.positions)
    np.testing.assert_array_equal(arr[:, 16], g.object_ids)
    back = GraspSet.from_graspnet_array(arr)
    _assert_same_grasps(back, GraspSet(g.quaternions, g.positions, g.scores, widths=g.widths,
                                       heights=g.heights, depths=g.depths,
                                       object_ids=g.object_ids))
    np.testing.assert_allclose(back.to_graspnet_array(), arr, atol=1e-12)


def test_graspnet_array_defaults_for_missing_fields():
    arr = _grasps(4, seed=2, full=False).to_graspnet_array()
    np.testing.assert_array_equal(arr[:, 1], gs_module.GRASPNET_DEFAULT_WIDTH)
    np.testing.assert_array_equal(arr[:, 2], gs_module.GRASPNET_DEFAULT_HEIGHT)
    np.testing.assert_array_equal(arr[:, 3], gs_module.GRASPNET_DEFAULT_DEPTH)
    np.testing.assert_array_equal(arr[:, 16], gs_module.GRASPNET_DEFAULT_OBJECT_ID)


@pytest.mark.parametrize("bad", [np.zeros((3, 16)), np.zeros(17), np.zeros((2, 17, 1))])
def test_graspnet_array_bad_shape(bad):
    with pytest.raises(ValueError, match="array"):
        GraspSet.from_graspnet_array(bad)


def test_graspnet_array_non_finite():
    arr = _grasps(3, seed=3).to_graspnet_array()
    arr[1, 14] = np.nan
    with pytest.raises(ValueError, match="array"):
        GraspSet.from_graspnet_array(arr)


def test_from_matrices_matches_graspnet_reading():
    R = Rotation.random(5, random_state=4).as_matrix()
    g = GraspSet.from_matrices(R, np.zeros((5, 3)), np.ones(5), widths=np.full(5, 0.03))
    np.testing.assert_allclose(g.rotations, R, atol=1e-12)
    np.testing.assert_allclose(g.approach, R[:, :, 0], atol=1e-12)
    np.testing.assert_allclose(g.closing, R[:, :, 1], atol=1e-12)
    assert g.widths is not None


# -- transforms -------------------------------------------------------------------------------


def test_transform_matches_scipy():
    g = _grasps(10, seed=5)
    T = _pose(1)
    t = g.transform(T)
    np.testing.assert_allclose(t.positions, g.positions @ T[:3, :3].T + T[:3, 3], atol=1e-12)
    expected = Rotation.from_matrix(T[:3, :3]) * conv.to_scipy(g.quaternions)
    np.testing.assert_allclose(t.rotations, expected.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(t.approach, g.approach @ T[:3, :3].T, atol=1e-12)
    np.testing.assert_array_equal(t.scores, g.scores)
    np.testing.assert_array_equal(t.support, g.support)
    np.testing.assert_array_equal(t.widths, g.widths)


def test_transform_composition_and_inverse():
    g = _grasps(12, seed=6)
    A, B = _pose(2), _pose(3)
    _assert_same_grasps(g.transform(A).transform(B), g.transform(B @ A))
    _assert_same_grasps(g.transform(A).transform(np.linalg.inv(A)), g)
    _assert_same_grasps(g.transform(np.eye(4)), g)


def test_transform_rejects_bad_poses():
    g = _grasps(3, seed=7)
    for bad in (np.eye(3), np.stack([np.eye(4)] * 2), np.diag([1.0, 1, -1, 1]),
                np.full((4, 4), np.inf)):
        with pytest.raises(ValueError, match="pose"):
            g.transform(bad)


# -- concatenate, index, mask -----------------------------------------------------------------


def test_concatenate_with_and_without_optional_fields():
    a, b = _grasps(3, seed=8), _grasps(4, seed=9)
    c = GraspSet.concatenate([a, b])
    assert len(c) == 7
    _assert_same_grasps(c[:3], a)
    _assert_same_grasps(c[3:], b)
    bare = GraspSet.concatenate([_grasps(2, seed=10, full=False), _grasps(2, seed=11, full=False)])
    assert all(getattr(bare, name) is None for name in gs_module._OPTIONAL)
    # An empty set does not veto fields; an empty list gives an empty set.
    _assert_same_grasps(GraspSet.concatenate([GraspSet.empty(), a]), a)
    assert len(GraspSet.concatenate([])) == 0
    with pytest.raises(ValueError, match="widths"):
        GraspSet.concatenate([a, _grasps(2, seed=12, full=False)])


def test_indexing_and_masks_keep_fields_aligned():
    g = _grasps(8, seed=13)
    mask = g.scores > np.median(g.scores)
    sub = g[mask]
    assert len(sub) == mask.sum() == 4
    np.testing.assert_array_equal(sub.positions, g.positions[mask])
    np.testing.assert_array_equal(sub.support, g.support[mask])
    np.testing.assert_array_equal(sub.object_ids, g.object_ids[mask])
    one = g[-1]
    assert isinstance(one, GraspSet) and len(one) == 1
    np.testing.assert_array_equal(one.widths, g.widths[-1:])
    np.testing.assert_array_equal(g[np.int64(2)].scores, g.scores[2:3])
    np.testing.assert_array_equal(g[np.arange(8)].quaternions, g.quaternions)  # bit-exact
    np.testing.assert_array_equal(g[[5, 0]].positions, g.positions[[5, 0]])
    np.testing.assert_array_equal(g[1:7:2].depths, g.depths[1:7:2])
    assert len(g[np.zeros(8, dtype=bool)]) == 0
    with pytest.raises(ValueError, match="index"):
        g[np.ones(5, dtype=bool)]


def test_sorted_by_score_is_descending_and_stable():
    g = GraspSet(np.tile([1.0, 0, 0, 0], (4, 1)), np.arange(12.0).reshape(4, 3),
                 [0.2, 0.9, 0.2, 0.5])
    s = g.sorted_by_score()
    np.testing.assert_array_equal(s.scores, [0.9, 0.5, 0.2, 0.2])
    np.testing.assert_array_equal(s.positions[:, 0], [3, 9, 0, 6])  # ties keep their order


# -- files ------------------------------------------------------------------------------------


def test_npz_round_trip_is_lossless(tmp_path):
    for g in (_grasps(9, seed=14), _grasps(3, seed=15, full=False), GraspSet.empty()):
        path = g.save(tmp_path / "grasps.npz")
        assert path.exists()
        for back in (GraspSet.load(path), GraspSet(**g.arrays())):
            for name in ("quaternions", "positions", "scores", *gs_module._OPTIONAL):
                va, vb = getattr(g, name), getattr(back, name)
                assert (va is None) == (vb is None)
                if va is not None:
                    np.testing.assert_array_equal(vb, va)  # bit-exact, not just close


def test_graspnet_npy_round_trip(tmp_path):
    g = _grasps(7, seed=16)
    path = g.save(tmp_path / "grasps.npy")
    raw = np.load(path)  # what GraspNet's GraspGroup().from_npy would read
    assert raw.shape == (7, 17)
    np.testing.assert_array_equal(raw, g.to_graspnet_array())
    back = GraspSet.load(path)
    assert back.support is None  # not part of the GraspNet format
    _assert_same_grasps(back, GraspSet(g.quaternions, g.positions, g.scores, widths=g.widths,
                                       heights=g.heights, depths=g.depths,
                                       object_ids=g.object_ids))


def test_load_a_graspnet_array_written_elsewhere(tmp_path):
    R = Rotation.random(2, random_state=17).as_matrix()
    arr = np.zeros((2, 17))
    arr[:, 0] = [0.3, 0.8]
    arr[:, 1:4] = [0.06, 0.02, 0.01]
    arr[:, 4:13] = R.reshape(2, 9)
    arr[:, 13:16] = [[0, 0, 0.5], [0.1, 0, 0.4]]
    arr[:, 16] = [4, 7]
    np.save(tmp_path / "gsnet.npy", arr.astype(np.float32))  # GSNet writes float32
    g = GraspSet.load(tmp_path / "gsnet.npy")
    np.testing.assert_allclose(g.rotations, R, atol=1e-6)
    np.testing.assert_array_equal(g.object_ids, [4, 7])


def test_file_errors_name_the_path(tmp_path):
    g = _grasps(2, seed=18)
    with pytest.raises(ValueError, match="path"):
        g.save(tmp_path / "grasps.txt")
    with pytest.raises(ValueError, match="path"):
        GraspSet.load(tmp_path / "grasps.json")
    np.savez(tmp_path / "other.npz", quaternions=g.quaternions, positions=g.positions,
             scores=g.scores, colours=np.zeros(2))
    with pytest.raises(ValueError, match=r"path: .*colours"):
        GraspSet.load(tmp_path / "other.npz")
    np.savez(tmp_path / "partial.npz", quaternions=g.quaternions, positions=g.positions)
    with pytest.raises(ValueError, match=r"path: .*scores"):
        GraspSet.load(tmp_path / "partial.npz")


def test_half_turn_symmetry_one_definition_three_forms():
    from scipy.spatial.transform import Rotation

    from gamma.geometry.conventions import from_scipy
    from gamma.grasps.symmetry import (
        HALF_TURN_MATRIX,
        grasp_angle,
        grasp_rotation_angle,
        half_turn,
    )

    rng = np.random.default_rng(3)
    ra, rb = Rotation.random(50, rng), Rotation.random(50, rng)
    qa, qb = from_scipy(ra), from_scipy(rb)
    # oracle: scipy's angle to the nearer of b and b turned half about its x axis
    flip = Rotation.from_rotvec([np.pi, 0, 0])
    truth = np.minimum((ra.inv() * rb).magnitude(), (ra.inv() * rb * flip).magnitude())
    np.testing.assert_allclose(grasp_angle(qa, qb), truth, atol=1e-7)
    np.testing.assert_allclose(grasp_rotation_angle(ra.as_matrix(), rb.as_matrix()), truth,
                               atol=1e-6)
    np.testing.assert_allclose(grasp_angle(qa, qb, symmetric=False),
                               (ra.inv() * rb).magnitude(), atol=1e-7)
    # a grasp's twin is the same grasp, and the twin is R @ diag(1, -1, -1)
    np.testing.assert_allclose(grasp_angle(qb, half_turn(qb)), 0.0, atol=1e-7)
    np.testing.assert_allclose(Rotation.from_quat(half_turn(qb)[:, [1, 2, 3, 0]]).as_matrix(),
                               rb.as_matrix() @ HALF_TURN_MATRIX, atol=1e-12)
