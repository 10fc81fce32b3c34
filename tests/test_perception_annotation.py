"""Mesh annotation: determinism, cache, ground truth and coverage of graspable sides."""

import warnings

import numpy as np
import pytest

from gamma.grasps import GraspSet, GripperModel
from gamma.perception import shapes
from gamma.perception.annotation import (
    AnnotationConfig,
    annotate,
    default_cache_dir,
    load_cached,
    mesh_key,
)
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


def _damage(kind, path):
    data = path.read_bytes()
    if kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "bit-flipped":
        i = len(data) // 3
        path.write_bytes(data[:i] + bytes([data[i] ^ 0x10]) + data[i + 1:])
    elif kind == "replaced":  # a valid file of other grasps
        GraspSet.load(path)[:3].save(path)
    elif kind == "empty":  # a valid file with no grasps and no checksum
        GraspSet.empty().save(path)
        path.with_name(path.name + ".sha256").unlink()


@pytest.mark.parametrize("kind", ["truncated", "bit-flipped", "replaced", "empty"])
def test_damaged_cache_entry_is_reported_and_recomputed(box, tmp_path, kind):
    g = annotate(box, seed=0, cache_dir=tmp_path, config=FAST)
    (path,) = tmp_path.glob("*.npz")
    _damage(kind, path)
    with pytest.warns(UserWarning, match=str(path)):
        h = annotate(box, seed=0, cache_dir=tmp_path, config=FAST)
    np.testing.assert_array_equal(h.quaternions, g.quaternions)
    # replaced in place: the next call reads it without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(load_cached(path).positions, g.positions)


def test_cache_entry_without_checksum_is_adopted(box, tmp_path, monkeypatch):
    import gamma.perception.annotation as annotation

    g = annotate(box, seed=0, cache_dir=tmp_path, config=FAST)
    (path,) = tmp_path.glob("*.npz")
    side = path.with_name(path.name + ".sha256")
    side.unlink()
    monkeypatch.setattr(annotation, "_annotate", lambda *a: pytest.fail("recomputed"))
    assert len(annotate(box, seed=0, cache_dir=tmp_path, config=FAST)) == len(g)
    assert side.exists()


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


def test_two_concurrent_callers_compute_an_entry_once(box, tmp_path, monkeypatch):
    import threading
    import time

    import gamma.perception.annotation as annotation

    calls = []

    def slow(mesh, grip, seed, cfg):
        calls.append(seed)
        time.sleep(0.3)
        return GraspSet(quaternions=[[1.0, 0, 0, 0]], positions=[[0.0, 0, 0]], scores=[0.5])

    monkeypatch.setattr(annotation, "_annotate", slow)
    results = []
    threads = [threading.Thread(target=lambda: results.append(
        annotate(box, seed=7, cache_dir=tmp_path, config=FAST))) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert calls == [7] and [len(r) for r in results] == [1, 1]
