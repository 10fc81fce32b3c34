"""Single-view candidates with an unseen contact wall: the cues that decide whether the
assumed wall (along the approach axis) is supported by what the camera sees. Analytic cases
for the cue functions, the true meshes (MeshTruth) for the detector's behaviour."""

import math

import numpy as np
import pytest
import torch

from gamma.geometry.camera import roi_mask
from gamma.grasps.gripper import GripperModel
from gamma.perception import render, shapes
from gamma.perception.detector import (
    AntipodalConfig,
    AntipodalDetector,
    ComputeConfig,
    HiddenWallConfig,
    contact_sides,
    oblique_fraction,
)
from gamma.perception.quality import MeshTruth

# Grasp frame = world frame: columns approach x, closing y, height z.
EYE = torch.eye(3, dtype=torch.float64)
FLOAT64 = AntipodalConfig(compute=ComputeConfig(dtype="float64"))


def _tilted(deg, axis=1):
    """A unit normal tilted ``deg`` from the approach axis (x) towards ``axis``."""
    n = np.zeros(3)
    n[0], n[axis] = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return n


def test_oblique_fraction_counts_in_plane_tilts():
    normals = torch.as_tensor(np.stack([
        _tilted(0), _tilted(90), _tilted(40), _tilted(-50),  # facing, wall, 2 oblique
        _tilted(40, axis=2),              # tilted about the closing axis only: not oblique
        _tilted(20), _tilted(70),         # just outside (25, 65)
        _tilted(45),                      # oblique but unreliable: not counted at all
    ]))
    ok = torch.tensor([True] * 7 + [False])
    nb = torch.arange(8)[None]
    frac = oblique_fraction(normals, nb, EYE[None], ok, (25.0, 65.0))
    assert frac.shape == (1,)
    assert frac.item() == pytest.approx(2 / 7)
    # Turning the grasp a quarter turn about its approach axis swaps closing and height:
    # the tilts about the old closing axis become in-plane and vice versa.
    quarter = torch.as_tensor([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=torch.float64)
    assert oblique_fraction(normals, nb, quarter[None], ok, (25.0, 65.0)).item() == \
        pytest.approx(1 / 7)
    # Every normal unreliable: 0, not NaN.
    assert oblique_fraction(normals, nb, EYE[None], torch.zeros(8, dtype=torch.bool),
                            (25.0, 65.0)).item() == 0.0


def _patch(seen_wall_deg, far_side):
    """Points of a face at x = 0 (normal along the approach), y in [-20, 20] mm, with a
    seen wall at y = -20 mm (normal ``seen_wall_deg`` from the closing axis) and, on the
    +y side, either a crease (the face just ends: 'crease') or a surface turning towards
    the approach (reliable normals tilted 60 degrees 3 to 5 mm before an unreliable
    extreme: 'smooth')."""
    g = np.arange(-0.008, 0.0081, 0.002)
    pts, nrm, ok = [], [], []
    for y in np.arange(-0.020, 0.0201, 0.002):
        for z in g:
            pts.append([0.0, y, z])
            nrm.append([1.0, 0, 0])
            ok.append(not (far_side == "smooth" and y > 0.0135))
    t = math.radians(seen_wall_deg)
    for x in np.arange(0.002, 0.0181, 0.002):
        for z in g:
            pts.append([x, -0.020, z])
            nrm.append([math.sin(t), -math.cos(t), 0])
            ok.append(True)
    if far_side == "smooth":
        for z in g:
            pts.append([0.0, 0.016, z])
            nrm.append(_tilted(60))
            ok.append(True)
    return (torch.as_tensor(np.array(pts)), torch.as_tensor(np.array(nrm)),
            torch.as_tensor(ok))


@pytest.mark.parametrize("far_side, smooth", [("crease", False), ("smooth", True)])
def test_contact_sides_seen_angle_and_silhouette(far_side, smooth):
    pts, nrm, ok = _patch(8.0, far_side)
    cfg = FLOAT64
    seen, is_smooth = contact_sides(
        pts, nrm, ok, torch.zeros(1, 3, dtype=torch.float64), EYE[None],
        torch.tensor([0.054], dtype=torch.float64), torch.tensor([0.02], dtype=torch.float64),
        torch.arange(pts.shape[0])[None], GripperModel(), cfg)
    assert math.degrees(seen.item()) == pytest.approx(8.0, abs=1e-6)
    assert bool(is_smooth.item()) is smooth


def test_contact_sides_no_seen_wall():
    pts, nrm, ok = _patch(0.0, "crease")
    keep = pts[:, 0] == 0          # the face only: both sides unseen
    seen, is_smooth = contact_sides(
        pts[keep], nrm[keep], ok[keep], torch.zeros(1, 3, dtype=torch.float64), EYE[None],
        torch.tensor([0.054], dtype=torch.float64), torch.tensor([0.02], dtype=torch.float64),
        torch.arange(int(keep.sum()))[None], GripperModel(), FLOAT64)
    assert seen.item() == -1.0 and not bool(is_smooth.item())


def test_bad_settings_raise():
    with pytest.raises(ValueError, match="hidden_oblique_max"):
        HiddenWallConfig(hidden_oblique_max=1.5)
    with pytest.raises(ValueError, match="oblique_range_deg"):
        HiddenWallConfig(oblique_range_deg=(60.0, 30.0))
    with pytest.raises(ValueError, match="silhouette_turn_deg"):
        HiddenWallConfig(silhouette_turn_deg=120.0)
    with pytest.raises(ValueError, match="prismatic_view_max"):
        HiddenWallConfig(prismatic_view_max=-0.1)


def _views(family, seed, n):
    """n random single views (RoI, rest, pose) and meshes of one family, as the benchmark
    draws them."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        mesh = shapes.random_shape(family, rng)
        centre = np.array([0.0, 0.0, mesh.bounds[1, 2] / 2])
        pose = render.orbit_poses(centre, 0.45, rng.uniform(30, 70), rng.uniform(0, 360))[0]
        pts = render.render_points(mesh, pose, width=200, height=150)
        inside = roi_mask(pts, centre, 0.10)
        out.append((mesh, pts[inside], pts[~inside], pose))
    return out


def _pooled(det, views):
    good = total = 0
    for mesh, roi, rest, pose in views:
        g = det.detect(roi, pose, scene_points=rest)[:20]
        good += int(MeshTruth(mesh).check(g).good.sum())
        total += len(g)
    return good, total


def test_unsupported_hidden_walls_are_dropped_on_polyhedra():
    # Random convex hulls: the oblique-normal test drops grasps whose assumed wall is a
    # guess, well below the precision of the rest (measured on these 24 views: 70/104 good
    # without the test, 50/64 with it; of the 40 dropped, 20 were good; on 180 hulls of the
    # benchmark 46 % of the dropped grasps were good, 87 % of the kept ones).
    views = _views("convex", 5, 24)
    off = AntipodalDetector(AntipodalConfig(hidden_walls=HiddenWallConfig(hidden_oblique_max=1.0)))
    g_off, n_off = _pooled(off, views)
    g_on, n_on = _pooled(AntipodalDetector(), views)
    assert n_on < n_off
    assert g_on / n_on > g_off / n_off + 0.05
    assert (g_off - g_on) / (n_off - n_on) < g_on / n_on - 0.2


def test_prismatic_exception_adds_good_box_grasps():
    # Boxes: a deep shadow behind a box's unseen wall is no reason to drop the grasp when
    # the seen opposite wall is square and nothing around is oblique: more grasps, the
    # extra ones right (measured on these 8 views: 50/52 good without the exception, 69/71
    # with it).
    views = _views("box", 3, 8)
    strict = AntipodalDetector(
        AntipodalConfig(hidden_walls=HiddenWallConfig(prismatic_view_max=0.45)))
    g_s, n_s = _pooled(strict, views)
    g_d, n_d = _pooled(AntipodalDetector(), views)
    assert n_d >= n_s + 15
    assert (g_d - g_s) / (n_d - n_s) >= 0.9
    assert g_d / n_d >= 0.9
