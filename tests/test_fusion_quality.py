"""The synthetic multi-view streams, the precision/recall measure, and the fusion quality
the defaults reach."""

import math

import numpy as np
import pytest

from gamma.fusion import FusionConfig, GraspFusion
from gamma.fusion.quality import fusion_quality, grasp_angles, match_matrix
from gamma.fusion.synthetic import StreamConfig, generate_stream
from gamma.geometry import quat_multiply
from gamma.grasps import GraspSet

FLIP = np.array([0.0, 1.0, 0.0, 0.0])


def test_stream_is_deterministic_and_has_the_asked_statistics():
    a, b = generate_stream(seed=4), generate_stream(seed=4)
    assert all(np.array_equal(x.positions, y.positions) for x, y in zip(a.frames, b.frames))
    pos_err, rot_err, n_out = [], [], []
    for seed in range(5):
        st = generate_stream(seed=seed)
        fam = np.unique(np.round(st.truth.quaternions, 9), axis=0)
        ang = grasp_angles(fam, fam)
        np.fill_diagonal(ang, np.pi)
        assert ang.min() >= math.radians(90) - 1e-9
        for frame, src in zip(st.frames, st.source):
            n_out.append((src < 0).sum())
            rep, true = frame[src >= 0], st.truth[src[src >= 0]]
            pos_err.extend(np.linalg.norm(rep.positions - true.positions, axis=1))
            rot_err.extend(np.diag(grasp_angles(rep.quaternions, true.quaternions)))
    assert np.sqrt(np.mean(np.square(pos_err))) == pytest.approx(0.004, rel=0.1)
    assert math.degrees(np.sqrt(np.mean(np.square(rot_err)))) == pytest.approx(5.0, rel=0.1)
    assert set(n_out) <= {1, 2, 3} and len(set(n_out)) == 3


def test_dropout_rate():
    cfg = StreamConfig(duplicate_prob=0.0, outliers=(0, 0), visibility_deg=180.0)
    st = generate_stream(cfg, seed=1)
    reported = sum(len(f) for f in st.frames)
    assert reported / (len(st.truth) * cfg.n_frames) == pytest.approx(0.7, abs=0.05)


def test_single_report_streams_report_each_grasp_once_in_its_true_pose():
    st = generate_stream(StreamConfig.single_report(), seed=2)
    flips = 0
    for frame, src in zip(st.frames, st.source):
        true_src = src[src >= 0]
        assert len(np.unique(true_src)) == len(true_src)  # no second report
        assert 1 <= (src < 0).sum() <= 3  # the outliers stay
        rep, true = frame[src >= 0], st.truth[true_src]
        plain = np.diag(grasp_angles(rep.quaternions, true.quaternions, symmetric=False))
        flips += int((plain > math.radians(90)).sum())  # a half-turn would be ~180 degrees
    assert flips == 0
    # the project's streams do both
    st = generate_stream(seed=2)
    assert any(len(np.unique(s[s >= 0])) < (s >= 0).sum() for s in st.source)


def test_quality_measure_analytic_cases():
    st = generate_stream(seed=0)
    truth = st.truth
    q = fusion_quality(truth, truth)
    assert (q.precision, q.recall, q.per_true) == (1.0, 1.0, 1.0)
    # 2.5 cm along the approach axis, across the lines (3 cm spacing along the height axis)
    shifted = GraspSet(truth.quaternions, truth.positions + 0.025 * truth.approach, truth.scores)
    assert not match_matrix(shifted, truth).any()
    flipped = GraspSet(quat_multiply(truth.quaternions, FLIP), truth.positions, truth.scores)
    assert fusion_quality(flipped, truth).precision == 1.0
    assert fusion_quality(flipped, truth, symmetric=False).precision == 0.0
    half = np.zeros(len(truth), dtype=bool)
    half[: len(truth) // 2] = True
    q = fusion_quality(truth[half], truth)
    assert q.recall == pytest.approx(half.mean())
    assert math.isnan(fusion_quality(GraspSet.empty(), truth).precision)


def _pooled(config, seeds):
    tp = out = found = observed = 0
    for seed in seeds:
        st = generate_stream(seed=seed)
        f = GraspFusion(config, center=st.center)
        for frame in st.frames:
            f.update(frame)
        valid = f.valid()
        m = match_matrix(valid, st.truth)
        tp += m.any(axis=1).sum()
        out += len(valid)
        found += m[:, st.observed].any(axis=0).sum()
        observed += st.observed.sum()
    return tp / out, found / observed, out / observed


def test_default_preset_meets_the_quality_targets():
    precision, recall, per_true = _pooled(FusionConfig(), range(10))
    assert precision >= 0.95
    assert recall >= 0.95
    assert per_true <= 1.5


def test_paper_preset_keeps_outliers_that_temporal_support_removes():
    precision_paper, recall_paper, _ = _pooled(FusionConfig.paper(), range(6))
    precision_support, _, _ = _pooled(FusionConfig.paper(min_support=2), range(6))
    assert recall_paper >= 0.95
    assert precision_paper < 0.8  # the literal rule keeps many one-frame outliers...
    assert precision_support >= 0.95  # ...which min_support=2 removes
