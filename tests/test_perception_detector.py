"""The built-in antipodal detector: interface behaviour and quality on fixed shapes, checked
against the true meshes (MeshTruth)."""

import dataclasses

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
    CandidateConfig,
    ComputeConfig,
    ContactConfig,
    HiddenWallConfig,
    ScoringConfig,
    SurfaceConfig,
    VisibilityConfig,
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


@pytest.mark.parametrize("scale, match", [
    (np.diag([2.0, 2.0, 2.0, 1.0]), "orthonormal"),
    (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
    (np.diag([0.0, 0.0, 0.0, 1.0]), "orthonormal"),
])
def test_non_rigid_camera_poses_are_refused_before_anything_changes(scale, match):
    """The detector used to accept any finite 4x4; the adapters and the pipeline refuse the
    same pose through the one shared check_pose."""
    det = AntipodalDetector()
    det.detect(np.full((40, 3), np.nan), POSE)
    info = det.last_info
    with pytest.raises(ValueError, match=f"camera_pose: .*{match}"):
        det.detect(np.zeros((100, 3)), POSE @ scale)
    bad_row = POSE.copy()
    bad_row[3, 0] = 0.5
    with pytest.raises(ValueError, match="camera_pose: last row"):
        det.detect(np.zeros((100, 3)), bad_row)
    with pytest.raises(ValueError, match="scene_points"):
        det.detect(np.zeros((100, 3)), POSE, scene_points=np.zeros((5, 2)))
    assert det.last_info is info and info.n_nonfinite == 40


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
        AntipodalDetector(AntipodalConfig(candidates=CandidateConfig(depths=(0.1,))))
    with pytest.raises(ValueError, match="normal_orientation"):
        SurfaceConfig(normal_orientation="up")
    with pytest.raises(ValueError, match="min_planarity"):
        SurfaceConfig(min_planarity=1.5)
    with pytest.raises(ValueError, match="hidden_view_max"):
        HiddenWallConfig(hidden_view_max=-0.1)
    with pytest.raises(ValueError, match="probe_tol"):
        VisibilityConfig(probe_tol=-0.001)
    with pytest.raises(ValueError, match="contact_normal"):
        ContactConfig(contact_normal="mean")


def test_contact_normal_extreme_vs_aligned():
    """Analytic contact: on the +y side the outermost wall point's normal is tilted 30 deg
    from the closing axis, a point 1.5 mm further in has one along it (a better-aligned face
    the finger does not reach); the -y side is square. 'extreme' reads tan(30 deg),
    'aligned' reads 0; the unseen-wall count is 0 either way."""
    from gamma.perception.detector import evaluate_groups

    t = np.radians(30.0)
    # x (approach), y (closing), z (height): all inside the jaws of a grasp at the origin.
    pts = np.array([[0.0, 0.02, 0.0], [0.0, 0.0185, 0.004], [0.0, -0.02, 0.0],
                    [0.0, -0.02, 0.004]] + [[0.0, y, -0.004] for y in np.linspace(-0.015,
                                                                                  0.015, 6)])
    nrm = np.array([[-np.sin(t), np.cos(t), 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0],
                    [0.0, -1.0, 0.0]] + [[1.0, 0.0, 0.0]] * 6)   # fillers face the gripper
    P, N = torch.as_tensor(pts), torch.as_tensor(nrm)
    pos, rot = torch.zeros(1, 1, 3, dtype=P.dtype), torch.eye(3, dtype=P.dtype)[None, None]
    dep, nb = torch.full((1, 1), 0.02, dtype=P.dtype), torch.arange(len(P))[None]
    for how, mu in (("extreme", np.tan(t)), ("aligned", 0.0)):
        cfg = AntipodalConfig(contacts=ContactConfig(contact_normal=how, min_inner_points=4),
                              scoring=ScoringConfig(friction_max=1.0))
        res = evaluate_groups(P, N, pos, rot, dep, nb, AntipodalDetector().gripper, cfg)
        assert res["hidden"].tolist() == [0]
        assert float(res["mu"][0]) == pytest.approx(mu, abs=1e-9), how


def test_grid_pitch_of_depth_images():
    """A cloud back-projected from a depth image has the image's pitch 1 / fx (whatever the
    depths, noise included); scattered points and a cloud seen from another pose have none."""
    from gamma.geometry.camera import intrinsics_from_fov
    from gamma.perception.detector import grid_pitch

    mesh = shapes.random_shape("convex", 3)
    centre = np.array([0.0, 0.0, mesh.bounds[1, 2] / 2])
    pose = render.orbit_poses(centre, 0.45, 50, 30)[0]
    for width in (64, 96, 240):
        fx = intrinsics_from_fov(width, width * 3 // 4, 45.0)[0, 0]
        pts = render.render_points(mesh, pose, width=width, height=width * 3 // 4,
                                   noise_std=0.002, rng=0)
        assert grid_pitch(pts, pose) == pytest.approx(1 / fx, rel=1e-6), width
    rng = np.random.default_rng(0)
    assert grid_pitch(rng.normal(0, 0.05, (2000, 3)) + centre, pose) == 0.0
    other = render.orbit_poses(centre, 0.45, 30, 100)[0]
    assert grid_pitch(pts, other) == 0.0


def test_sparse_clouds_get_a_larger_normal_neighbourhood():
    """With ``sparse_spacing`` 2.5 mm, points 5 mm apart (a 96x72 image at 0.45 m) get the
    larger radius and 2 mm apart (240x180) do not; off (the default) never; scattered
    points have no pitch and keep the configured radius."""
    mesh = shapes.random_shape("convex", 3)
    det = AntipodalDetector(AntipodalConfig(surface=SurfaceConfig(sparse_spacing=0.0025)))
    for size, radius in (((240, 180), 2), ((96, 72), 3)):
        roi, rest, pose = _single_view(mesh, 50, 30, size=size)
        det.detect(roi, pose, scene_points=rest)
        assert det.last_info.normal_radius == radius, size
        spacing = det.last_info.pixel_pitch * 0.45
        assert (spacing > det.config.surface.sparse_spacing) == (radius == 3)
    off = AntipodalDetector()
    off.detect(roi, pose, scene_points=rest)
    assert off.last_info.normal_radius == 2 and off.last_info.pixel_pitch > 0
    scattered = roi + np.random.default_rng(0).normal(0, 1e-4, roi.shape)
    det.detect(scattered, pose, scene_points=rest)
    assert det.last_info.pixel_pitch == 0.0 and det.last_info.normal_radius == 2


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
    det = AntipodalDetector(AntipodalConfig(compute=ComputeConfig(dtype="float64")))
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
    assert np.all(np.isin(np.round(g1.depths, 6), np.round(det.config.candidates.depths, 6)))
    # Per-grasp diagnostics line up with the grasps: the score is the friction score times
    # the penalty per unseen wall, and each grasp passed its friction limit.
    info, cfg = det.last_info, det.config
    assert info.mu.shape == info.hidden.shape == info.pair.shape == (len(g1),)
    expected = np.clip(1.1 - info.mu, 0, 1) * cfg.scoring.hidden_penalty ** info.hidden
    np.testing.assert_allclose(g1.scores, expected, atol=1e-6)
    limit = np.where(info.hidden > 0, cfg.scoring.hidden_friction_max,
                     cfg.scoring.friction_max)
    assert np.all(info.mu <= limit + 1e-6) and np.all((info.hidden >= 0) & (info.hidden <= 2))
    # The mode flag: each mode alone on a full cloud, where both find grasps.
    full = _full_cloud(mesh)
    for mode in ("pair", "single_view"):
        d = AntipodalDetector(dataclasses.replace(FULL_CLOUD, candidates=dataclasses.replace(
            FULL_CLOUD.candidates, **{mode: False})))
        assert len(d.detect(full, POSE)) > 5
        assert np.all(d.last_info.pair == (mode == "single_view")), mode
    # float64 finds grasps of the same quality (thresholds flip a few candidates).
    g64 = AntipodalDetector(AntipodalConfig(compute=ComputeConfig(dtype="float64"))).detect(
        roi, pose, scene_points=rest)
    assert len(g64) > 5
    assert abs(g64.scores[:5].mean() - g1.scores[:5].mean()) < 0.1


# Fixed cases (shape, seed, elevation, azimuth); the precision targets are asserted on the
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
    # only most views must give grasps. The floor guards against a collapse of recall: 41
    # grasps at the defaults (51 before ``hidden_friction_max`` 0.3, ``contact_normal``
    # 'extreme' and ``occlusion_pixels`` 1, which trade grasps for precision).
    assert with_grasps >= len(CASES) - 1 and total >= 30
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
    from gamma.grasps.symmetry import grasp_rotation_angle
    from gamma.perception.detector import nms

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
        got = nms(torch.tensor(p), torch.tensor(R), torch.tensor(g.scores), 0.01,
                  np.radians(30), top_k=100, block=block).numpy()
        np.testing.assert_array_equal(got, kept)
    assert len(kept) < n   # something was suppressed
