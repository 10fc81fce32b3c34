"""Normals, neighbourhoods, downsampling and seed sampling against brute force and analytic
surfaces."""

import numpy as np
import torch
from scipy.spatial import cKDTree

from gamma.perception.candidates import farthest_point_sampling, voxel_downsample
from gamma.perception.normals import (
    estimate_normals,
    knn_indices,
    masked_pca,
    masked_pca_normals,
    orient_towards,
    voxel_neighbours,
)


def _t(a):
    return torch.as_tensor(a, dtype=torch.float64)


def test_knn_matches_kdtree():
    pts = np.random.default_rng(0).uniform(size=(300, 3))
    idx = knn_indices(_t(pts[:50]), _t(pts), 8).numpy()
    _, ref = cKDTree(pts).query(pts[:50], k=8)
    np.testing.assert_array_equal(np.sort(idx, 1), np.sort(ref, 1))


def test_plane_normals_oriented_to_viewpoint():
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(-0.05, 0.05, (400, 2)), np.zeros(400)]
    n = estimate_normals(_t(pts), k=12, viewpoint=_t([0.0, 0.0, 1.0])).numpy()
    np.testing.assert_allclose(n, np.tile([0, 0, 1.0], (400, 1)), atol=1e-6)
    n = estimate_normals(_t(pts), k=12, viewpoint=_t([0.0, 0.0, -1.0])).numpy()
    np.testing.assert_allclose(n[:, 2], -1.0, atol=1e-6)


def test_sphere_normals_radial_away_from_centroid():
    rng = np.random.default_rng(2)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n = estimate_normals(_t(0.04 * d), k=16).numpy()
    cos = np.sum(n * d, axis=1)
    assert np.percentile(cos, 5) > 0.99


def test_voxel_downsample_one_point_per_voxel():
    pts = np.random.default_rng(3).uniform(0, 0.05, size=(5000, 3))
    out = voxel_downsample(_t(pts), 0.01).numpy()
    occupied = np.unique(np.floor(pts / 0.01).astype(int), axis=0)
    assert len(out) == len(occupied)


def test_voxel_neighbours_match_brute_force():
    pts = voxel_downsample(_t(np.random.default_rng(4).uniform(0, 0.03, (3000, 3))), 0.003)
    nb = voxel_neighbours(pts, 0.003, radius=2).numpy()
    assert np.all(nb[:, 0] == np.arange(len(pts)))  # each point is its own first neighbour
    keys = np.floor(pts.numpy() / 0.003).astype(int)
    for i in range(0, len(pts), 97):
        d2 = np.sum((keys - keys[i]) ** 2, axis=1)
        expected = set(np.nonzero(d2 <= 4)[0])
        assert set(nb[i][nb[i] >= 0]) == expected


def test_masked_pca_flags_edges():
    # Two faces of a box meeting at an edge: points on the edge see both faces (high
    # surface variation); points far from it see one face (flat).
    g = np.arange(0, 0.03, 0.002)
    a, b = np.meshgrid(g, g)
    top = np.c_[a.ravel(), b.ravel(), np.full(a.size, 0.03)]
    side = np.c_[np.full(a.size, 0.03), b.ravel(), a.ravel()]
    pts = voxel_downsample(_t(np.r_[top, side]), 0.002)
    frames, curvature = masked_pca_normals(pts, voxel_neighbours(pts, 0.002, 2))
    p = pts.numpy()
    near_edge = (np.abs(p[:, 0] - 0.03) < 0.002) & (np.abs(p[:, 2] - 0.03) < 0.002)
    far = (p[:, 0] < 0.02) & (np.abs(p[:, 1] - 0.015) < 0.01)
    assert curvature.numpy()[near_edge].min() > 0.03
    assert curvature.numpy()[far].max() < 1e-6
    np.testing.assert_allclose(np.abs(frames[far][:, :, 2].numpy()[:, 2]), 1.0, atol=1e-6)


def test_masked_pca_matches_numpy_with_padding():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(40, 3))
    nb = rng.integers(0, 40, size=(40, 9))
    nb[:, 6:] = -1                                  # padded slots are ignored
    nb[:, 0] = np.arange(40)
    frames, evals, counts = masked_pca(_t(pts), torch.as_tensor(nb))
    np.testing.assert_array_equal(counts.numpy(), 6)
    for i in range(40):
        q = pts[nb[i, :6]]
        w, v = np.linalg.eigh(np.cov(q.T, bias=True))
        np.testing.assert_allclose(evals[i].numpy(), w[::-1], rtol=1e-9, atol=1e-12)
        assert abs(abs(frames[i, :, 2].numpy() @ v[:, 0]) - 1) < 1e-8
    _, curvature = masked_pca_normals(_t(pts), torch.as_tensor(nb))
    np.testing.assert_allclose(curvature.numpy(), (evals[:, 2] / evals.sum(1)).numpy())


def test_line_neighbourhood_has_flat_variation_but_no_planarity():
    # One scan line along a grazing wall: surface variation ~0 like a plane, so curvature alone
    # passes it as a wall, but its normal is arbitrary about the line; the second variance
    # (what ``AntipodalConfig.min_planarity`` tests) is ~0.
    line = np.c_[np.arange(0, 0.02, 0.004), np.zeros(5), np.zeros(5)]
    pts = voxel_downsample(_t(line), 0.004)
    _, evals, counts = masked_pca(pts, voxel_neighbours(pts, 0.004, 2))
    e = evals.numpy()
    assert np.all(e[:, 2] / e.sum(1) < 1e-9)
    assert np.all(e[:, 1] < 1e-9 * e[:, 0])
    assert counts.numpy().min() >= 3


def test_orient_towards_flips():
    n = orient_towards(_t([[0, 0, 1.0], [0, 0, 1.0]]), _t([[0, 0, 0], [0, 0, 2.0]]),
                       _t([0, 0, 1.0])).numpy()
    np.testing.assert_allclose(n, [[0, 0, 1], [0, 0, -1]])


def test_fps_spreads_and_is_deterministic():
    pts = _t(np.random.default_rng(5).uniform(size=(1000, 3)))
    a = farthest_point_sampling(pts, 20)
    b = farthest_point_sampling(pts, 20)
    assert torch.equal(a, b) and len(set(a.tolist())) == 20
    chosen = pts[a].numpy()
    d = np.linalg.norm(chosen[:, None] - chosen[None], axis=-1) + np.eye(20)
    rand = pts[:20].numpy()
    dr = np.linalg.norm(rand[:, None] - rand[None], axis=-1) + np.eye(20)
    assert d.min() > dr.min()
