"""The noisy oracle: visibility, noise statistics, dropout, duplicates and outliers."""

import numpy as np
import pytest

from gamma.geometry.rotations import quat_angle
from gamma.grasps import GraspSet
from gamma.perception import GraspDetector
from gamma.perception.oracle import OracleConfig, OracleDetector

CLEAN = OracleConfig(position_std=0.0, rotation_std_deg=0.0, score_std=0.0, dropout=0.0,
                     duplicate_rate=0.0, outlier_rate=0.0, max_grasps=10_000)
POSE = np.eye(4)


def _grasps(n, x0=0.0):
    """n top-down grasps along a line at x0 + i cm, width 4 cm, depth 2 cm."""
    R = np.array([[0.0, 1, 0], [0, 0, -1], [-1, 0, 0]])   # approach -z, closing +x, height -y
    pos = np.c_[x0 + 0.01 * np.arange(n), np.zeros(n), np.full(n, 0.05)]
    return GraspSet.from_matrices(np.tile(R, (n, 1, 1)), pos, np.linspace(0.5, 0.9, n),
                                  widths=np.full(n, 0.04), depths=np.full(n, 0.02))


def _contact_cloud(g):
    """Observed points exactly at the +closing contact of every grasp in g."""
    return g.positions + 0.01 * g.approach + 0.02 * g.closing


def test_returns_exactly_the_visible_grasps():
    ann = GraspSet.concatenate([_grasps(3), _grasps(3, x0=0.5)])
    det = OracleDetector(ann, CLEAN)
    assert isinstance(det, GraspDetector)
    out = det.detect(_contact_cloud(ann[:3]), POSE)
    assert len(out) == 3
    np.testing.assert_allclose(np.sort(out.positions[:, 0]), ann.positions[:3, 0])
    assert len(det.detect(np.zeros((0, 3)), POSE)) == 0
    two = OracleDetector(ann, OracleConfig(**{**CLEAN.__dict__, "min_visible_contacts": 2}))
    assert len(two.detect(_contact_cloud(ann[:3]), POSE)) == 0   # only one side seen


def test_noise_statistics():
    ann = _grasps(2000)
    cfg = OracleConfig(**{**CLEAN.__dict__, "position_std": 0.005, "rotation_std_deg": 8.0})
    out = OracleDetector(ann, cfg, seed=3).detect(_contact_cloud(ann), POSE)
    assert len(out) == 2000
    order = np.argsort(out.scores)  # distinct, unperturbed scores identify each grasp
    err = out.positions[order] - ann.positions
    assert np.std(err, axis=0) == pytest.approx([0.005] * 3, rel=0.1)
    angles = np.degrees(quat_angle(out.quaternions[order], ann.quaternions))
    assert np.sqrt(np.mean(angles ** 2)) == pytest.approx(8.0, rel=0.1)


def test_dropout_duplicates_outliers_and_cap():
    ann = _grasps(1000)
    pts = _contact_cloud(ann)
    assert len(OracleDetector(ann, OracleConfig(**{**CLEAN.__dict__, "dropout": 1.0}))
               .detect(pts, POSE)) == 0
    half = OracleDetector(ann, OracleConfig(**{**CLEAN.__dict__, "dropout": 0.5}), seed=1)
    assert len(half.detect(pts, POSE)) == pytest.approx(500, abs=60)
    dup = OracleDetector(ann, OracleConfig(**{**CLEAN.__dict__, "duplicate_rate": 0.5}), seed=2)
    assert len(dup.detect(pts, POSE)) == pytest.approx(1500, abs=100)
    out_cfg = OracleConfig(**{**CLEAN.__dict__, "outlier_rate": 0.2})
    out = OracleDetector(ann, out_cfg, seed=4).detect(pts, POSE)
    assert len(out) == pytest.approx(1200, abs=80)
    capped = OracleDetector(ann, OracleConfig(**{**CLEAN.__dict__, "max_grasps": 7}))
    g = capped.detect(pts, POSE)
    assert len(g) == 7 and np.all(np.diff(g.scores) <= 0)


def test_seeded():
    ann = _grasps(50)
    a = OracleDetector(ann, seed=5).detect(_contact_cloud(ann), POSE)
    b = OracleDetector(ann, seed=5).detect(_contact_cloud(ann), POSE)
    np.testing.assert_array_equal(a.positions, b.positions)


def test_keyword_overrides():
    det = OracleDetector(_grasps(3), dropout=1.0)
    assert det.config.dropout == 1.0 and len(det.detect(_contact_cloud(_grasps(3)), POSE)) == 0
    with pytest.raises(ValueError, match="noise"):
        OracleDetector(_grasps(3), jitter=1.0)
    with pytest.raises(ValueError, match="dropout"):
        OracleDetector(_grasps(3), dropout=1.5)


def test_bad_input():
    with pytest.raises(ValueError, match="annotated"):
        OracleDetector(np.zeros((3, 17)))
    with pytest.raises(ValueError, match="camera_pose"):
        OracleDetector(_grasps(2)).detect(np.zeros((4, 3)), np.eye(3))


@pytest.mark.parametrize("max_grasps", [-1, 0, 2.5])
def test_max_grasps_must_be_a_positive_integer(max_grasps):
    """max_grasps=-1 used to drop the last grasp silently ([: -1])."""
    with pytest.raises(ValueError, match="max_grasps"):
        OracleDetector(_grasps(3), max_grasps=max_grasps)
    with pytest.raises(ValueError, match="min_visible_contacts"):
        OracleDetector(_grasps(3), min_visible_contacts=3)


def test_non_rigid_camera_pose_is_refused_before_the_noise_stream_moves():
    det = OracleDetector(_grasps(3), CLEAN)
    state = det.rng.bit_generator.state
    with pytest.raises(ValueError, match=r"camera_pose: .*orthonormal"):
        det.detect(_contact_cloud(_grasps(3)), 2 * np.eye(4))
    assert det.rng.bit_generator.state == state
