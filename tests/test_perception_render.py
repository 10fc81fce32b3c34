"""The numpy ray-casting renderer against analytic depths."""

import numpy as np
import pytest

from gamma.geometry.camera import depth_to_world_points, intrinsics_from_fov
from gamma.perception import render, shapes


def test_look_at_axes():
    pose = render.look_at([0.3, 0.1, 0.4], [0.0, 0.0, 0.05])
    R = pose[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    forward = np.array([-0.3, -0.1, -0.35]) / np.linalg.norm([0.3, 0.1, 0.35])
    np.testing.assert_allclose(R[:, 2], forward, atol=1e-12)
    assert R[2, 1] < 0  # image y (down) points down in the world


def test_box_top_depth_is_analytic():
    box = shapes.box([0.06, 0.04, 0.05])
    eye = np.array([0.0, 0.0, 0.5])
    pose = render.look_at(eye, [0, 0, 0], up=(0, 1, 0))
    K = intrinsics_from_fov(64, 48, 30.0)
    depth = render.render_depth(box, K, pose, 64, 48, plane_z=0.0)
    pts, _ = depth_to_world_points(depth, K, pose)
    on_top = np.abs(pts[:, 0]) < 0.029
    on_top &= np.abs(pts[:, 1]) < 0.019
    assert on_top.sum() > 20
    np.testing.assert_allclose(pts[on_top, 2], 0.05, atol=1e-9)
    off = (np.abs(pts[:, 0]) > 0.031) | (np.abs(pts[:, 1]) > 0.021)
    np.testing.assert_allclose(pts[off, 2], 0.0, atol=1e-9)  # the table plane


def test_sphere_points_on_sphere_and_no_plane():
    s = shapes.sphere(0.03, subdivisions=3)
    pose = render.look_at([0.3, 0.0, 0.2], [0, 0, 0.03])
    pts = render.render_points(s, pose, width=80, height=60, plane_z=None)
    r = np.linalg.norm(pts - [0, 0, 0.03], axis=1)
    assert len(pts) > 100
    assert np.all(np.abs(r - 0.03) < 5e-4)   # icosphere facets are within 0.2 mm


def test_noise_changes_depth():
    box = shapes.box([0.05, 0.05, 0.05])
    pose = render.look_at([0.3, 0.0, 0.3], [0, 0, 0.02])
    K = intrinsics_from_fov(40, 30, 40.0)
    clean = render.render_depth(box, K, pose, 40, 30)
    noisy = render.render_depth(box, K, pose, 40, 30, noise_std=0.001, rng=0)
    diff = (noisy - clean)[clean > 0]
    assert 0.0005 < diff.std() < 0.002
