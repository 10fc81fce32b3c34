"""The built-in antipodal detector: interface behaviour and quality on fixed shapes, checked
against the true meshes (MeshTruth)."""

import numpy as np
import pytest
import torch
import trimesh

from gamma.geometry.camera import roi_mask
from gamma.grasps import GraspSet
from gamma.perception import GraspDetector, render, shapes
from gamma.perception.candidates import pair_frames, single_view_frames
from gamma.perception.collision import OcclusionGrid
from gamma.perception.detector import (
    FULL_CLOUD,
    AntipodalConfig,
    AntipodalDetector,
    deep_unseen_wall,
)
from gamma.perception.quality import MeshTruth

POSE = render.look_at([0.3, 0.2, 0.35], [0, 0, 0.03])


def _single_view(mesh, elevation, azimuth, size=(200, 150)):
    centre = np.array([0, 0, mesh.bounds[1, 2] / 2])
    pose = render.orbit_poses(centre, 0.45, elevation, azimuth)[0]
    pts = render.render_points(mesh, pose, width=size[0], height=size[1])
    inside = roi_mask(pts, centre, 0.10)
    return pts[inside], pts[~inside], pose


def _full_cloud(mesh, n=6000, seed=0):
    """Complete object surface plus the table around it (no single camera)."""
    obj, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    g = np.arange(-0.1, 0.1, 0.004)
    a, b = np.meshgrid(g, g)
    table = np.c_[a.ravel(), b.ravel(), np.zeros(a.size)]
    centre = np.array([0, 0, mesh.bounds[1, 2] / 2])
    pts = np.r_[np.asarray(obj), table]
    return pts[roi_mask(pts, centre, 0.10)]


def test_is_a_grasp_detector():
    assert isinstance(AntipodalDetector(), GraspDetector)


def test_empty_tiny_and_nonfinite_clouds():
    det = AntipodalDetector()
    assert len(det.detect(np.zeros((0, 3)), POSE)) == 0
    assert len(det.detect(np.random.default_rng(0).uniform(size=(5, 3)), POSE)) == 0
    pts = np.full((40, 3), np.nan)
    assert len(det.detect(pts, POSE)) == 0
    assert det.last_info.n_nonfinite == 40


def test_bad_inputs_raise():
    det = AntipodalDetector()
    with pytest.raises(ValueError, match="points"):
        det.detect(np.zeros((10, 2)), POSE)
    with pytest.raises(ValueError, match="camera_pose"):
        det.detect(np.zeros((100, 3)), np.eye(3))
    with pytest.raises(ValueError, match="depths"):
        AntipodalDetector(AntipodalConfig(depths=(0.1,)))
    with pytest.raises(ValueError, match="normal_orientation"):
        AntipodalConfig(normal_orientation="up")
    with pytest.raises(ValueError, match="min_planarity"):
        AntipodalConfig(min_planarity=1.5)
    with pytest.raises(ValueError, match="hidden_view_max"):
        AntipodalConfig(hidden_view_max=-0.1)
    with pytest.raises(ValueError, match="probe_tol"):
        AntipodalConfig(probe_tol=-0.001)


def test_deep_unseen_wall_analytic():
    # Camera at the origin looking along +z at grasps at z = 1: a closing axis at angle t to
    # the ray has |cos| = |cos t|.
    t = np.radians([0.0, 60.0, 80.0, 90.0, 120.0, 0.0])
    closing = torch.as_tensor(np.c_[np.sin(t), np.zeros(6), np.cos(t)])
    pos = torch.as_tensor(np.tile([0.0, 0.0, 1.0], (6, 1)))
    hidden = torch.as_tensor([1, 2, 1, 1, 1, 0])
    out = deep_unseen_wall(pos, closing, hidden, torch.zeros(3, dtype=torch.float64), 0.3)
    # cos: 1, 0.5, 0.17, 0, 0.5 (sign ignored); the last has both walls seen.
    assert out.tolist() == [True, True, False, False, True, False]


def test_contact_probe_rejects_hidden_space_beyond_a_contact():
    # A camera above an observed horizontal patch at z = 0, grasps approaching straight down
    # with fingertips 5 mm under the patch: within the fingers' occlusion tolerance (1 cm),
    # so the fingers pass, but beyond the probes' (3 mm): with probes the grasp is dropped.
    # Tips 2 mm above the patch pass either way.
    det = AntipodalDetector(AntipodalConfig(dtype="float64"))
    g = np.arange(-0.05, 0.05, 0.002)
    a, b = np.meshgrid(g, g)
    patch = torch.as_tensor(np.c_[a.ravel(), b.ravel(), np.zeros(a.size)])
    pose = torch.as_tensor(render.look_at([0.0, 0.0, 0.5], [0.0, 0.0, 0.0], up=[0, 1, 0]))
    grid = OcclusionGrid(patch, pose, 0.002 / 0.5)
    # Columns approach (down), closing (x), height (y).
    rot = torch.as_tensor([[0.0, 1, 0], [0, 0, -1], [-1, 0, 0]], dtype=torch.float64)
    rots = rot.expand(2, 3, 3)
    pos = torch.as_tensor([[0.0, 0.0, 0.005], [0.0, 0.0, 0.012]], dtype=torch.float64)
    widths = torch.full((2,), 0.04, dtype=torch.float64)
    depths = torch.full((2,), 0.01, dtype=torch.float64)
    off = torch.zeros(2, dtype=torch.bool)
    on = torch.ones(2, dtype=torch.bool)
    assert det._fingers_visible(grid, pos, rots, widths, depths, off).tolist() == [True, True]
    assert det._fingers_visible(grid, pos, rots, widths, depths, on).tolist() == [False, True]


def test_candidate_frames_are_rotations():
    seeds = torch.zeros(2, 3, dtype=torch.float64)
    normals = torch.tensor([[0, 0, 1.0], [1.0, 0, 0]], dtype=torch.float64)
    tangents = torch.tensor([[1.0, 0, 0], [0, 1.0, 0]], dtype=torch.float64)
    _, rot, dep, _ = single_view_frames(seeds, normals, tangents, 6, (0.01, 0.02))
    assert rot.shape == (2, 12, 3, 3) and dep.shape == (2, 12)
    R = rot.reshape(-1, 3, 3)
    np.testing.assert_allclose((R.transpose(1, 2) @ R).numpy(), np.tile(np.eye(3), (24, 1, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(torch.linalg.det(R).numpy(), 1.0, atol=1e-12)
    np.testing.assert_allclose(R[:12, :, 0].numpy(), np.tile([0, 0, -1.0], (12, 1)))


def test_pair_mode_finds_opposite_faces():
    # Two parallel faces 4 cm apart (x = +-0.02): the closing axis is +-x.
    g = np.linspace(-0.01, 0.01, 6)
    a, b = np.meshgrid(g, g)
    face = np.c_[np.zeros(a.size), a.ravel(), b.ravel()]
    pts = torch.as_tensor(np.r_[face + [0.02, 0, 0], face - [0.02, 0, 0]])
    nrm = torch.as_tensor(np.r_[np.tile([1.0, 0, 0], (36, 1)), np.tile([-1.0, 0, 0], (36, 1))])
    pos, rot, _, mid = pair_frames(pts, nrm, torch.tensor([0, 40]), min_distance=0.002,
                                     max_distance=0.075, friction=0.4, n_approaches=4,
                                     depths=(0.02,))
    assert pos.shape[0] == 2
    np.testing.assert_allclose(np.abs(rot[..., 0, 1].numpy()), 1.0, atol=1e-9)  # b = +-x
    np.testing.assert_allclose(mid[:, 0].numpy(), 0.0, atol=1e-9)


def test_output_is_consistent_and_deterministic():
    mesh = shapes.box([0.05, 0.04, 0.06])
    roi, rest, pose = _single_view(mesh, 50, 30)
    det = AntipodalDetector()
    g1 = det.detect(roi, pose, scene_points=rest)
    g2 = det.detect(roi, pose, scene_points=rest)
    assert len(g1) > 5
    np.testing.assert_array_equal(g1.positions, g2.positions)
    assert np.all(np.diff(g1.scores) <= 1e-12)
    assert np.all((g1.scores >= 0) & (g1.scores <= 1))
    assert np.all(g1.widths <= det.gripper.max_width + 1e-9)
    assert np.all(np.isin(np.round(g1.depths, 6), np.round(det.config.depths, 6)))
    # float64 finds grasps of the same quality (thresholds flip a few candidates).
    g64 = AntipodalDetector(AntipodalConfig(dtype="float64")).detect(roi, pose,
                                                                      scene_points=rest)
    assert len(g64) > 5
    assert abs(g64.scores[:5].mean() - g1.scores[:5].mean()) < 0.1


# Fixed cases (shape, seed, elevation, azimuth); the targets are asserted on the
# pooled top-20 grasps of these views.
CASES = [("box", 11, 45, 20), ("box", 12, 60, 200), ("cylinder", 13, 40, 100),
         ("sphere", 14, 55, 300), ("convex", 15, 50, 45), ("convex", 16, 35, 250)]


@pytest.fixture(scope="module")
def meshes():
    return {c: shapes.random_shape(c[0], c[1]) for c in CASES}


def test_single_view_quality(meshes):
    good = total = with_grasps = 0
    det = AntipodalDetector()
    for case, mesh in meshes.items():
        roi, rest, pose = _single_view(mesh, case[2], case[3])
        g = det.detect(roi, pose, scene_points=rest)[:20]
        with_grasps += len(g) > 0
        t = MeshTruth(mesh).check(g)
        good += int(t.good.sum())
        total += len(g)
    # Precision is the target; recall is low on some convex views (see the benchmark), so
    # only most views must give grasps.
    assert with_grasps >= len(CASES) - 1 and total >= 50
    assert good / total >= 0.8, f"{good}/{total} antipodal and collision-free"


def test_full_cloud_quality(meshes):
    good = total = 0
    det = AntipodalDetector(FULL_CLOUD)
    for case, mesh in meshes.items():
        g = det.detect(_full_cloud(mesh), POSE)[:20]
        assert len(g) >= 10, case
        t = MeshTruth(mesh).check(g)
        good += int(t.good.sum())
        total += len(g)
    assert good / total >= 0.9, f"{good}/{total} antipodal and collision-free"


def test_scene_points_block_grasps():
    # A wall of scene points right above the box blocks every top-down approach.
    mesh = shapes.box([0.04, 0.05, 0.05])
    pts = _full_cloud(mesh)
    det = AntipodalDetector(FULL_CLOUD)
    free = det.detect(pts, POSE)
    g = np.arange(-0.12, 0.12, 0.004)
    a, b = np.meshgrid(g, g)
    lid = np.c_[a.ravel(), b.ravel(), np.full(a.size, 0.075)]
    blocked = det.detect(pts, POSE, scene_points=lid)
    top_down = lambda gs: int(np.sum(gs.approach[:, 2] < -0.9)) if len(gs) else 0  # noqa: E731
    assert top_down(free) > 0
    assert top_down(blocked) == 0
    assert isinstance(blocked, GraspSet)


def test_nms_matches_brute_force_greedy():
    from gamma.perception.detector import nms
    from gamma.perception.quality import grasp_rotation_angle

    rng = np.random.default_rng(0)
    n = 60
    g = GraspSet(rng.normal(size=(n, 4)), rng.uniform(0, 0.03, size=(n, 3)),
                 rng.uniform(size=n))
    R, p = g.rotations, g.positions
    order = np.argsort(-g.scores, kind="stable")
    kept = []
    for i in order:   # independent greedy: numpy distances and the grasp angle of quality.py
        if all(np.linalg.norm(p[i] - p[j]) >= 0.01 or
               grasp_rotation_angle(R[i], R[j]) >= np.radians(30) for j in kept):
            kept.append(i)
    for block in (4, 256):
        got = nms(torch.as_tensor(p), torch.as_tensor(R), torch.as_tensor(g.scores), 0.01,
                  np.radians(30), top_k=100, block=block).numpy()
        np.testing.assert_array_equal(got, kept)
    assert len(kept) < n   # something was suppressed
