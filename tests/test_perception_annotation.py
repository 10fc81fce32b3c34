"""Mesh annotation: determinism, cache, ground truth and coverage of graspable sides."""

import numpy as np
import pytest

from gamma.grasps import GripperModel
from gamma.perception import shapes
from gamma.perception.annotation import AnnotationConfig, annotate, default_cache_dir, mesh_key
from gamma.perception.quality import MeshTruth

FAST = AnnotationConfig(n_samples=1500, n_seeds=120, n_approaches=8)


@pytest.fixture(scope="module")
def box():
    # 4 cm x 6 cm graspable across x and y; 10 cm tall: too wide to close along z.
    return shapes.box([0.04, 0.06, 0.10])


@pytest.fixture(scope="module")
def box_grasps(box, tmp_path_factory):
    return annotate(box, seed=0, cache_dir=tmp_path_factory.mktemp("ann"), config=FAST)


def test_deterministic_and_seeded(box, box_grasps):
    again = annotate(box, seed=0, cache_dir=False, config=FAST)
    np.testing.assert_array_equal(again.positions, box_grasps.positions)
    other = annotate(box, seed=1, cache_dir=False, config=FAST)
    assert len(other) > 0 and not np.array_equal(other.positions[:10], box_grasps.positions[:10])


def test_cache_roundtrip(box, tmp_path, monkeypatch):
    import gamma.perception.annotation as annotation

    g = annotate(box, seed=0, cache_dir=tmp_path, config=FAST)
    assert len(list(tmp_path.glob("*.npz"))) == 1

    def fail(*args):
        raise AssertionError("recomputed instead of reading the cache")

    monkeypatch.setattr(annotation, "_annotate", fail)
    h = annotate(box, seed=0, cache_dir=tmp_path, config=FAST)
    np.testing.assert_array_equal(h.quaternions, g.quaternions)
    np.testing.assert_array_equal(h.widths, g.widths)


def test_cache_key_follows_content():
    a, b = shapes.box([0.04, 0.05, 0.06]), shapes.box([0.04, 0.05, 0.061])
    grip = GripperModel()
    assert mesh_key(a, grip, 0, FAST) == mesh_key(a.copy(), grip, 0, FAST)
    assert mesh_key(a, grip, 0, FAST) != mesh_key(b, grip, 0, FAST)
    assert mesh_key(a, grip, 0, FAST) != mesh_key(a, grip, 1, FAST)


def test_default_cache_dir_env(monkeypatch, tmp_path):
    monkeypatch.setenv("GAMMA_CACHE", str(tmp_path))
    assert default_cache_dir() == tmp_path / "annotations"
    monkeypatch.delenv("GAMMA_CACHE")
    assert ".cache" in str(default_cache_dir())


def test_grasps_are_true_and_cover_both_narrow_sides(box, box_grasps):
    assert len(box_grasps) > 100
    # An independent truth test (other surface samples): all antipodal, collision-free.
    truth = MeshTruth(box, seed=7, plane_z=None).check(box_grasps)
    assert truth.antipodal.mean() > 0.97 and truth.collision_free.mean() > 0.97
    closing = np.abs(box_grasps.closing)
    along_x = closing[:, 0] > 0.95
    along_y = closing[:, 1] > 0.95
    assert along_x.sum() > 20 and along_y.sum() > 20
    assert np.all(closing[:, 2] < 0.5)       # nothing closes across the 10 cm height
    # Approaches from every side of the box (+-x, +-y, +-z).
    a = box_grasps.approach
    for axis in range(3):
        assert (a[:, axis] > 0.9).any() and (a[:, axis] < -0.9).any()
    assert np.all(box_grasps.widths <= GripperModel().max_width + 1e-9)


def test_too_big_object_has_no_grasps():
    assert len(annotate(shapes.box([0.12, 0.12, 0.12]), cache_dir=False, config=FAST)) == 0


def test_bad_mesh_raises():
    with pytest.raises(ValueError, match="mesh"):
        annotate("not a mesh", cache_dir=False)
