"""Property-based tests of the core layers' inputs: GraspSet construction, both fusion maps,
D_gg, the detectors' and the pipeline's inputs.

Two invariants everywhere:

- a rejected call raises ValueError or TypeError whose message names an argument, and leaves
  every observable state (map contents, summaries, counters, caches) as it was;
- an accepted call gives finite outputs (D_gg is +inf exactly when no grasp is valid).

Whether a call must be accepted is known by construction: each input is drawn either valid
or broken in one named way (wrong shape, NaN, zero norm, a reflection, ...), never near the
tolerance boundaries, so the test does not re-implement the checks it tests. The batched map
is also compared with independent single maps fed the same accepted operations.

The default run draws about 2,850 cases in all (``DEFAULTS``) and takes about 10 s. A long
fuzz gives the total number of cases wanted, shared out in the same proportions, e.g. 100,000
(roughly 5-10 minutes on one core)::

    GAMMA_FUZZ_EXAMPLES=100000 python -m pytest -q tests/test_fuzz.py

``GAMMA_FUZZ_SEED=<int>`` fixes hypothesis' seed to replay a run; add
``--hypothesis-show-statistics`` to see how many cases were accepted and rejected.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, seed, settings
from hypothesis import strategies as st

from gamma.fusion import BatchedGraspFusion, FusionConfig, GraspFusion
from gamma.fusion.distance import distance_to_grasps
from gamma.geometry import look_at, quat_normalize, random_quaternions
from gamma.geometry.camera import intrinsics_from_fov
from gamma.geometry.rotations import quat_to_matrix
from gamma.geometry.transforms import check_pose
from gamma.grasps import GraspSet
from gamma.grasps.grasp_set import MAX_SCORE

#: Default max_examples of each test; their sum is the default number of cases of the file.
DEFAULTS = {
    "graspset": 900, "quat": 300, "pose": 300, "single": 250, "batched": 200,
    "dgg": 300, "detector": 200, "adapter": 250, "pipeline": 150,
}
_TOTAL = int(os.environ.get("GAMMA_FUZZ_EXAMPLES", "0") or 0)


def _settings(name: str):
    n = DEFAULTS[name]
    if _TOTAL:
        n = max(1, round(_TOTAL * n / sum(DEFAULTS.values())))
    return settings(max_examples=n, deadline=None, database=None, derandomize=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


def _seeded(fn):
    value = os.environ.get("GAMMA_FUZZ_SEED")
    return seed(int(value))(fn) if value else fn


FIELDS = ("quaternions", "positions", "scores", "widths", "heights", "depths", "object_ids",
          "support")
CENTER = np.array([0.4, -0.2, 0.7])


def _names_an_argument(err: Exception, names) -> bool:
    return any(str(err).startswith(n) or f"{n}:" in str(err) or f"{n}[" in str(err)
               for n in names)


# -- input generators -------------------------------------------------------------------------

def _magnitudes(draw, n):
    """(n,) positive magnitudes spread over 10^-8 .. 10^300 (the overflow range included)."""
    return 10.0 ** np.array(draw(st.lists(st.floats(-8, 300), min_size=n, max_size=n)))


def _quaternions(draw, n, rng):
    """(n, 4) finite quaternions of any norm >= 1e-8 (valid input of every quaternion
    argument)."""
    return random_quaternions(n, rng) * _magnitudes(draw, n)[:, None] * rng.choice([-1, 1], n)[
        :, None]


def _broken(draw, value: np.ndarray, kind: str):
    """``value`` broken in one named way (raises, whichever argument it is)."""
    v = np.array(value, dtype=np.float64)
    if kind == "nan":
        if v.size == 0:
            v = np.full((1, *v.shape[1:]) if v.ndim > 1 else 1, np.nan)
        else:
            v.flat[draw(st.integers(0, v.size - 1))] = draw(st.sampled_from([np.nan, np.inf,
                                                                              -np.inf]))
        return v
    if kind == "shape":  # one row more and one column less, or an extra axis
        return np.zeros((*v.shape, 2)) if v.ndim < 2 else np.zeros((v.shape[0] + 1,
                                                                    v.shape[1] - 1))
    if kind == "text":
        return np.full(v.shape if v.size else (1,), "1")
    if kind == "complex":
        return v + 1j
    if kind == "ragged":
        return [[1.0], [1.0, 2.0]]
    raise AssertionError(kind)


@st.composite
def graspset_inputs(draw):
    """(kwargs, names of the fields that were broken)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(0, 6))
    kwargs = {"quaternions": _quaternions(draw, n, rng),
              "positions": rng.normal(0, 10.0 ** draw(st.floats(-3, 3)), (n, 3)),
              "scores": rng.uniform(0, 1, n) * draw(st.sampled_from([1.0, 1e3, MAX_SCORE]))}
    for name in ("widths", "heights", "depths"):
        if draw(st.booleans()):
            kwargs[name] = rng.uniform(0, 0.1, n)
    if draw(st.booleans()):
        kwargs["object_ids"] = rng.integers(np.iinfo(np.int64).min, np.iinfo(np.int64).max, n,
                                            dtype=np.int64)
        if draw(st.booleans()):
            kwargs["object_ids"] = kwargs["object_ids"] % 1000 * 1.0  # floats from files
    if draw(st.booleans()):
        kwargs["support"] = rng.integers(0, 100, n)
    broken = set()
    for name in draw(st.lists(st.sampled_from(sorted(kwargs)), max_size=2, unique=True)):
        kinds = ["shape", "text", "ragged", "complex"]
        if n:
            kinds.append("nan")
            if name == "quaternions":
                kinds.append("zero")
            if name in ("scores", "widths", "heights", "depths", "support"):
                kinds.append("negative")
            if name == "scores":
                kinds.append("huge")
            if name in ("object_ids", "support"):
                kinds += ["fraction", "int64 range"]
        kind = draw(st.sampled_from(kinds))
        v = np.array(kwargs[name], dtype=np.float64)
        if kind == "zero":
            v[draw(st.integers(0, n - 1))] = 0.0
        elif kind == "negative":
            v[draw(st.integers(0, n - 1))] = -draw(st.floats(1e-6, 1e6))
        elif kind == "huge":
            v[draw(st.integers(0, n - 1))] = draw(st.sampled_from([1e308, 2 * MAX_SCORE]))
        elif kind == "fraction":
            v[draw(st.integers(0, n - 1))] = 0.5
        elif kind == "int64 range":
            v[draw(st.integers(0, n - 1))] = draw(st.sampled_from([2.0**63, 1e30, -1e19]))
        else:
            v = _broken(draw, v, kind)
        kwargs[name] = v
        broken.add(name)
    return kwargs, broken


def _rigid(rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(random_quaternions(1, rng))[0]
    T[:3, 3] = rng.uniform(-2, 2, 3)
    return T


@st.composite
def rotations(draw):
    """(3x3 matrix, whether it is a rotation): a rotation up to 1e-7 noise, or broken far
    past the tolerance (scale, shear, reflection, zero)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    R = quat_to_matrix(random_quaternions(1, rng))[0]
    kind = draw(st.sampled_from(["rotation", "rotation", "scale", "shear", "reflection",
                                 "zero"]))
    if kind == "rotation":
        R = R + rng.uniform(-1e-7, 1e-7, (3, 3))
    elif kind == "scale":
        R = R * draw(st.sampled_from([0.0, 0.5, 0.98, 1.02, 2.0, 1e30]))
    elif kind == "shear":
        R = R @ np.array([[1.0, draw(st.floats(0.01, 10)), 0], [0, 1, 0], [0, 0, 1]])
    elif kind == "reflection":
        R[:, draw(st.integers(0, 2))] *= -1.0
    else:
        R = np.zeros((3, 3))
    return R, kind == "rotation"


@st.composite
def poses(draw):
    """(pose, whether it is rigid): ``rotations`` with a translation, or a rigid pose with a
    wrong last row, a NaN or a wrong shape."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    T = _rigid(rng)
    R, rigid = draw(rotations())
    T[:3, :3] = R
    kind = draw(st.sampled_from(["rotation"] * 3 + ["last row", "nan", "shape"]))
    if kind == "rotation":
        return T, rigid
    T[:3, :3] = _rigid(rng)[:3, :3]
    if kind == "last row":
        T[3, draw(st.integers(0, 3))] += draw(st.sampled_from([0.5, -1.0, 1e-3]))
    elif kind == "nan":
        T[draw(st.integers(0, 3)), draw(st.integers(0, 3))] = np.nan
    else:
        T = T[:3]
    return T, False


# -- GraspSet ---------------------------------------------------------------------------------

@_seeded
@_settings("graspset")
@given(graspset_inputs())
def test_graspset_accepts_exactly_the_valid_inputs(case):
    kwargs, broken = case
    try:
        g = GraspSet(**kwargs)
    except (ValueError, TypeError) as err:
        event("rejected")
        assert broken, f"valid input refused: {err}"
        assert _names_an_argument(err, FIELDS), err
        return
    event("accepted")
    assert not broken, f"broken {broken} accepted"
    n = len(g)
    assert np.all(np.abs(np.linalg.norm(g.quaternions, axis=1) - 1) < 1e-12)
    for name in FIELDS:
        a = getattr(g, name)
        if a is None:
            continue
        assert a.shape[0] == n and not a.flags.writeable
        assert np.all(np.isfinite(a))
        if name in ("object_ids", "support"):
            assert a.dtype == np.int64
            np.testing.assert_array_equal(a, np.asarray(kwargs[name]).astype(np.int64))
    assert np.all((g.scores >= 0) & (g.scores <= MAX_SCORE))
    # Rotations are proper and the quaternion's direction is the input's.
    if n:
        np.testing.assert_allclose(np.linalg.det(g.rotations), 1.0, atol=1e-9)
        q = np.asarray(kwargs["quaternions"], dtype=np.float64)
        scale = np.max(np.abs(q), axis=1, keepdims=True)
        ref = q / scale / np.linalg.norm(q / scale, axis=1, keepdims=True)
        np.testing.assert_allclose(g.quaternions, ref, atol=1e-12)


@_seeded
@_settings("quat")
@given(st.integers(0, 2**32 - 1), st.data())
def test_quat_normalize_is_scale_invariant_and_names_its_argument(s, data):
    rng = np.random.default_rng(s)
    n = data.draw(st.integers(1, 5))
    unit = random_quaternions(n, rng)
    q = unit * _magnitudes(data.draw, n)[:, None]
    np.testing.assert_allclose(quat_normalize(q), unit, atol=1e-12)
    bad = q.copy()
    bad[data.draw(st.integers(0, n - 1))] = data.draw(st.sampled_from([0.0, np.nan, np.inf]))
    with pytest.raises(ValueError, match="my_q"):
        quat_normalize(bad, name="my_q")


@_seeded
@_settings("pose")
@given(poses())
def test_check_pose_accepts_exactly_the_rigid_poses(case):
    T, rigid = case
    if rigid:
        np.testing.assert_array_equal(check_pose(T, "camera_pose"), T)
    else:
        with pytest.raises(ValueError, match="camera_pose"):
            check_pose(T, "camera_pose")


# -- fusion maps ------------------------------------------------------------------------------

def _single_state(f: GraspFusion):
    sm = f.summary()
    g = f.all()
    return (len(f), f.out_of_grid, f.center.tolist(), sm.n_valid, sm.score_sum,
            sm.mean_score_sum, g.quaternions.tolist(), g.positions.tolist(), g.scores.tolist(),
            g.support.tolist(), None if g.widths is None else g.widths.tolist(),
            f._maps.frames.tolist(), len(f.valid()))


def _frame(draw, rng, n, center, spread=0.1):
    """A frame of n valid predictions around ``center`` (some outside the grid)."""
    q = _quaternions(draw, n, rng)
    p = center + rng.normal(0, spread, (n, 3)) * draw(st.sampled_from([1.0, 1.0, 30.0]))
    s = rng.uniform(0, 1, n) * draw(st.sampled_from([1.0, 1.0, MAX_SCORE]))
    w = rng.uniform(0, 0.1, n) if draw(st.booleans()) else None
    return q, p, s, w


def _check_outputs(summary, dgg):
    for field in ("n_valid", "score_sum", "n_fused", "mean_score_sum"):
        assert np.all(np.isfinite(getattr(summary, field))), field
    assert np.all(np.asarray(summary.score_sum) <= np.asarray(summary.n_valid) * MAX_SCORE)
    dgg = np.atleast_1d(dgg)
    has = np.atleast_1d(summary.n_valid) > 0
    assert np.all(np.isfinite(dgg[has])) and np.all(dgg[has] >= 0)
    assert np.all(np.isinf(dgg[~has]))


@_seeded
@_settings("single")
@given(st.integers(0, 2**32 - 1), st.data())
def test_single_map_rejections_change_nothing(s, data):
    rng = np.random.default_rng(s)
    cfg = FusionConfig(min_support=data.draw(st.integers(1, 2)),
                       min_cluster_size=data.draw(st.integers(1, 3)), initial_capacity=2)
    f = GraspFusion(cfg, center=CENTER)
    for _ in range(data.draw(st.integers(1, 6))):
        op = data.draw(st.sampled_from(["update", "update", "bad update", "dgg", "bad dgg",
                                        "reset", "bad reset"]))
        before = _single_state(f)
        n = data.draw(st.integers(0, 12))
        try:
            if op == "update":
                q, p, sc, w = _frame(data.draw, rng, n, f.center, spread=0.03)
                f.update(GraspSet(q, p, sc, widths=w))
            elif op == "bad update":
                f.update(data.draw(st.sampled_from([None, [1.0], "grasps", np.zeros((3, 17))])))
            elif op == "dgg":
                q = _quaternions(data.draw, 1, rng)[0]
                d = f.distance_to_grasps(q, f.center + rng.normal(0, 0.1, 3))
                _check_outputs(f.summary(), d)
            elif op == "bad dgg":
                gq, gp = _quaternions(data.draw, 1, rng)[0], rng.normal(size=3)
                which = data.draw(st.sampled_from(["gripper_q", "gripper_p"]))
                kind = data.draw(st.sampled_from(["nan", "shape", "text"]
                                                 + (["zero"] if which == "gripper_q" else [])))
                bad = np.zeros(4) if kind == "zero" else _broken(
                    data.draw, gq if which == "gripper_q" else gp, kind)
                f.distance_to_grasps(*((bad, gp) if which == "gripper_q" else (gq, bad)))
            elif op == "reset":
                f.reset(CENTER + rng.normal(0, 0.2, 3) if data.draw(st.booleans()) else None)
            else:
                f.reset(_broken(data.draw, CENTER, data.draw(st.sampled_from(["nan", "shape",
                                                                              "text"]))))
        except (ValueError, TypeError) as err:
            event(f"rejected {op}")
            assert op.startswith("bad"), f"{op} refused: {err}"
            assert _names_an_argument(err, ("grasps", "gripper_q", "gripper_p", "center")), err
            assert _single_state(f) == before
            continue
        assert not op.startswith("bad"), f"{op} accepted"
        g = f.all()
        assert np.all(np.isfinite(g.positions)) and np.all(g.scores <= MAX_SCORE)
        assert np.all(np.abs(np.linalg.norm(g.quaternions, axis=1) - 1) < 1e-9)
    _check_outputs(f.summary(), f.distance_to_grasps([1.0, 0, 0, 0], f.center))


def _batched_state(maps: BatchedGraspFusion):
    sm = maps.summary()
    return (maps.counts.tolist(), maps.frames.tolist(), maps.out_of_grid.tolist(),
            maps.centers.tolist(), sm.n_valid.tolist(), sm.score_sum.tolist(),
            [maps.grasps(e, valid_only=False).positions.tolist() for e in range(maps.n_envs)],
            maps.valid_mask().tolist())


def _canonical(g: GraspSet):
    order = np.lexsort(np.c_[g.positions, g.scores].T)
    return g.positions[order], g.scores[order], g.support[order]


@_seeded
@_settings("batched")
@given(st.integers(0, 2**32 - 1), st.data())
def test_batched_map_rejections_change_nothing_and_it_equals_single_maps(s, data):
    rng = np.random.default_rng(s)
    E = data.draw(st.integers(1, 5))
    cfg = FusionConfig(min_support=data.draw(st.integers(1, 2)), min_cluster_size=2,
                       initial_capacity=data.draw(st.sampled_from([1, 2, 64])))
    centers = CENTER + rng.normal(0, 0.1, (E, 3))
    maps = BatchedGraspFusion(cfg, centers)
    singles = [GraspFusion(cfg, center=c) for c in centers]
    for _ in range(data.draw(st.integers(1, 6))):
        op = data.draw(st.sampled_from(["arrays", "arrays", "list", "bad arrays", "bad list",
                                        "reset", "bad reset", "dgg", "bad dgg"]))
        before = _batched_state(maps)
        m = data.draw(st.integers(0, 30))
        try:
            if op in ("arrays", "bad arrays"):
                env = rng.integers(0, E, m)
                q, p, sc, w = _frame(data.draw, rng, m, CENTER, spread=0.05)
                args = [env, q, p, sc, w]
                if op == "bad arrays":
                    k = data.draw(st.integers(0, 4))
                    if args[k] is None:
                        args[k] = np.zeros(m)
                    kind = data.draw(st.sampled_from(["shape", "text", "nan"] if m else
                                                     ["shape", "text"]))
                    if k == 0:
                        args[0] = (env + 0.5 if kind == "nan" else env + E) if m else \
                            np.array([0.5])
                    else:
                        args[k] = _broken(data.draw, args[k], kind)
                maps.update_arrays(*args)
                for e in range(E):
                    sel = env == e
                    if sel.any():
                        singles[e].update(GraspSet(q[sel], p[sel], sc[sel],
                                                   widths=None if w is None else w[sel]))
            elif op in ("list", "bad list"):
                frames = []
                for e in range(E):
                    k = data.draw(st.integers(0, 6))
                    if data.draw(st.booleans()):
                        q, p, sc, w = _frame(data.draw, rng, k, centers[e], spread=0.03)
                        frames.append(GraspSet(q, p, sc, widths=w))
                    else:
                        frames.append(None)
                if op == "bad list":
                    bad = data.draw(st.sampled_from(["length", "entry", "bare"]))
                    if bad == "length":
                        frames = [*frames, None]
                    elif bad == "entry":
                        frames[data.draw(st.integers(0, E - 1))] = np.zeros((1, 17))
                    else:
                        frames = GraspSet.empty()
                maps.update(frames)
                for e, fr in enumerate(frames):
                    if fr is not None:
                        singles[e].update(fr)
            elif op == "reset":
                ids = rng.permutation(E)[: data.draw(st.integers(0, E))]
                new = CENTER + rng.normal(0, 0.1, (len(ids), 3))
                move = data.draw(st.booleans())
                maps.reset(ids, new if move else None)
                for k, e in enumerate(ids):
                    singles[e].reset(new[k] if move else None)
            elif op == "bad reset":
                ids = data.draw(st.sampled_from([[0.5], [E], [-1], [0, 0], [[0]], ["0"]]))
                maps.reset(ids)
            elif op == "dgg":
                gq = _quaternions(data.draw, E, rng)
                gp = centers + rng.normal(0, 0.1, (E, 3))
                d = maps.distance_to_grasps(gq, gp)
                _check_outputs(maps.summary(), d)
                np.testing.assert_allclose(
                    d, [sg.distance_to_grasps(a, b) for sg, a, b in zip(singles, gq, gp)],
                    rtol=1e-12)
            else:
                gq = _quaternions(data.draw, E, rng)
                gq[data.draw(st.integers(0, E - 1))] = data.draw(st.sampled_from(
                    [0.0, np.nan]))
                maps.distance_to_grasps(gq, np.zeros((E, 3)))
        except (ValueError, TypeError) as err:
            event(f"rejected {op}")
            assert op.startswith("bad"), f"{op} refused: {err}"
            assert _names_an_argument(err, ("env", "env_ids", "quaternions", "positions",
                                            "scores", "widths", "grasps", "gripper_q")), err
            assert _batched_state(maps) == before
            continue
        assert not op.startswith("bad"), f"{op} accepted"
    assert maps.memory_bytes() <= 2 * 121 * maps.capacities.sum() + 2**20
    summary = maps.summary()
    for e, single in enumerate(singles):
        for a, b in zip(_canonical(maps.grasps(e, valid_only=False)), _canonical(single.all())):
            np.testing.assert_allclose(a, b, atol=1e-12)
        assert summary.n_valid[e] == len(single.valid())


# -- D_gg -------------------------------------------------------------------------------------

@_seeded
@_settings("dgg")
@given(st.integers(0, 2**32 - 1), st.data())
def test_dgg_is_finite_scale_invariant_and_names_its_arguments(s, data):
    rng = np.random.default_rng(s)
    n = data.draw(st.integers(0, 8))
    g = GraspSet(_quaternions(data.draw, n, rng), rng.normal(0, 1, (n, 3)),
                 rng.uniform(0, 1, n) * data.draw(st.sampled_from([1.0, MAX_SCORE])))
    unit = random_quaternions(1, rng)[0]
    gp = rng.normal(0, 1, 3)
    d = distance_to_grasps(g, unit, gp)
    if n == 0:
        assert d == math.inf
    else:
        assert math.isfinite(d) and d >= 0
        assert distance_to_grasps(g, unit * _magnitudes(data.draw, 1)[0], gp) == \
            pytest.approx(d, rel=1e-12, abs=1e-300)
    which = data.draw(st.sampled_from(["gripper_q", "gripper_p"]))
    kind = data.draw(st.sampled_from(["nan", "shape", "text"]))
    bad = _broken(data.draw, unit if which == "gripper_q" else gp, kind)
    with pytest.raises((ValueError, TypeError), match=which):
        distance_to_grasps(g, *((bad, gp) if which == "gripper_q" else (unit, bad)))


# -- detectors --------------------------------------------------------------------------------

@_seeded
@_settings("detector")
@given(poses(), st.integers(0, 2**32 - 1), st.data())
def test_antipodal_detector_checks_its_inputs_before_anything_changes(case, s, data):
    from gamma.perception.detector import AntipodalDetector

    T, rigid = case
    rng = np.random.default_rng(s)
    det = _DETECTOR.setdefault("antipodal", AntipodalDetector())
    info = det.last_info
    # Fewer points than min_points: an accepted call stops right after the checks.
    pts = rng.normal(0, 0.05, (data.draw(st.integers(0, 20)), 3))
    points_ok = data.draw(st.booleans())
    if not points_ok:
        pts = _broken(data.draw, pts, data.draw(st.sampled_from(["shape", "text"])))
    try:
        out = det.detect(pts, T)
    except (ValueError, TypeError) as err:
        event("rejected")
        assert not (rigid and points_ok), err
        assert _names_an_argument(err, ("points", "camera_pose")), err
        assert det.last_info is info
        return
    event("accepted")
    assert rigid and points_ok
    assert len(out) == 0 and det.last_info is not info


_DETECTOR: dict = {}


@_seeded
@_settings("adapter")
@given(poses(), st.integers(0, 2**32 - 1), st.data())
def test_graspnet_adapter_accepts_exactly_rigid_poses_and_rotations(case, s, data):
    from gamma.perception.adapters import GraspNetArrayDetector

    T, rigid = case
    rng = np.random.default_rng(s)
    m = data.draw(st.integers(0, 5))
    rows = np.zeros((m, 17))
    rows[:, 0] = rng.uniform(0, 1, m)
    rows[:, 1:4] = rng.uniform(0.01, 0.1, (m, 3))
    rows[:, 4:13] = quat_to_matrix(random_quaternions(m, rng)).reshape(m, 9) if m else 0.0
    rows[:, 13:16] = rng.normal(0, 0.1, (m, 3))
    rows[:, 16] = rng.integers(-1, 90, m)
    rows_ok = True
    if m and data.draw(st.booleans()):
        R, rows_ok = data.draw(rotations())
        rows[data.draw(st.integers(0, m - 1)), 4:13] = R.ravel()
    top_k = data.draw(st.sampled_from([None, 1, 3]))
    det = GraspNetArrayDetector(lambda p: rows, top_k=top_k)
    pts = rng.normal(0, 0.05, (40, 3))
    try:
        g = det.detect(pts, T)
    except (ValueError, TypeError) as err:
        event("rejected")
        assert not (rigid and rows_ok), err
        assert _names_an_argument(err, ("camera_pose", "array")), err
        return
    event("accepted")
    assert rigid and rows_ok
    assert len(g) == (m if top_k is None else min(m, top_k))
    assert np.all(np.isfinite(g.positions)) and np.all(np.isfinite(g.quaternions))
    if len(g):
        np.testing.assert_allclose(np.linalg.det(g.rotations), 1.0, atol=1e-6)
        assert np.all(np.diff(g.scores) <= 0)


# -- pipeline ---------------------------------------------------------------------------------

class _Detector:
    """A line of three grasps through the RoI centroid, random scores; counts its calls."""

    def __init__(self, rng, returns_none=False):
        self.rng, self.calls, self.returns_none = rng, 0, returns_none

    def detect(self, points, camera_pose, *, scene_points=None):
        self.calls += 1
        if self.returns_none:
            return None
        c = points.mean(axis=0)
        pos = c + np.array([[-0.02, 0, 0], [0.01, 0, 0], [0.035, 0, 0]])
        return GraspSet(random_quaternions(3, self.rng), pos, self.rng.uniform(0, 1, 3))


_K = intrinsics_from_fov(16, 16, fovy_deg=60.0)
_GOAL = np.array([0.5, 0.0, 0.4])
_CAM = look_at(_GOAL + [0.0, 0.0, 0.3], _GOAL, up=(0.0, 1.0, 0.0))


def _pipe_state(pipe):
    return (pipe.maps.counts.tolist(), pipe.maps.frames.tolist(), pipe._steps.tolist(),
            pipe.total_steps, pipe.goals.tolist(),
            [pipe.maps.grasps(e, valid_only=False).positions.tolist()
             for e in range(pipe.n_envs)])


@_seeded
@_settings("pipeline")
@given(st.integers(0, 2**32 - 1), st.data())
def test_pipeline_step_validates_everything_before_any_state_changes(s, data):
    from gamma.pipeline import GraspabilityPipeline, PipelineConfig

    rng = np.random.default_rng(s)
    E = data.draw(st.integers(1, 2))
    dets = [_Detector(rng) for _ in range(E)]
    pipe = GraspabilityPipeline(dets, n_envs=E, config=PipelineConfig(detect_every=1))
    pipe.reset(np.arange(E), np.tile(_GOAL, (E, 1)))
    depth = np.full((E, 16, 16), 0.3)
    for _ in range(data.draw(st.integers(1, 4))):
        cams = np.tile(_CAM, (E, 1, 1))
        grips = np.stack([_rigid(rng) for _ in range(E)])
        K = _K.copy()
        args = {"depth": depth, "intrinsics": K, "camera_poses": cams, "gripper_poses": grips}
        broken = data.draw(st.sampled_from([None, None, "depth", "intrinsics", "camera_poses",
                                            "gripper_poses", "detector"]))
        if broken in ("camera_poses", "gripper_poses"):
            T, rigid = data.draw(poses())
            if not rigid and T.shape == (4, 4):
                args[broken] = args[broken].copy()
                args[broken][data.draw(st.integers(0, E - 1))] = T
            else:
                broken = None
        elif broken == "depth":
            args["depth"] = depth[:, :, :, None]
        elif broken == "intrinsics":
            K[data.draw(st.sampled_from([0, 1])), data.draw(st.sampled_from([0, 1]))] = \
                data.draw(st.sampled_from([0.0, -1.0, np.nan]))
            if np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0:
                broken = None  # an off-diagonal entry: still a valid camera
        elif broken == "detector":
            dets[data.draw(st.integers(0, E - 1))].returns_none = True
        before, calls = _pipe_state(pipe), [d.calls for d in dets]
        try:
            out = pipe.step(**args)
        except (ValueError, TypeError) as err:
            event(f"rejected {broken}")
            assert broken is not None, err
            assert _names_an_argument(err, (broken,)), err
            assert _pipe_state(pipe) == before
            if broken != "detector":
                assert [d.calls for d in dets] == calls
            for d in dets:
                d.returns_none = False
            continue
        event("accepted step")
        assert broken is None, f"{broken} accepted"
        assert np.all(np.isfinite(out.state))
        _check_outputs(pipe.maps.summary(), out.dgg)
        assert out.detected.all() and np.all(out.n_roi_points >= 30)
