"""The rasteriser against its definition: every pixel centre of the image tested against every
triangle (numpy, the same coverage test and depth interpolation), bit for bit."""

import numpy as np
import pytest

from gamma.geometry.raster import NEAR, rasterize


def _reference(cam_tris, K, W, H, far):
    """(H, W) z-depth (0 = none) and triangle ids of camera-frame triangles (T, 3, 3), all
    z >= NEAR, by testing every pixel centre against every triangle."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    zbuf = np.full((H, W), np.inf)
    ids = np.full((H, W), -1, np.int64)
    px, py = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    for f, p in enumerate(cam_tris):
        u = fx * p[:, 0] / p[:, 2] + cx
        v = fy * p[:, 1] / p[:, 2] + cy
        area = (u[1] - u[0]) * (v[2] - v[0]) - (u[2] - u[0]) * (v[1] - v[0])
        if abs(area) < 1e-12:
            continue
        inv = 1.0 / area
        w0 = ((u[1] - px) * (v[2] - py) - (u[2] - px) * (v[1] - py)) * inv
        w1 = ((u[2] - px) * (v[0] - py) - (u[0] - px) * (v[2] - py)) * inv
        w2 = 1.0 - w0 - w1
        inside = (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = 1.0 / (w0 * (1.0 / p[0, 2]) + w1 * (1.0 / p[1, 2]) + w2 * (1.0 / p[2, 2]))
        closer = inside & (z < zbuf)
        zbuf[closer], ids[closer] = z[closer], f
    far_px = zbuf > far
    zbuf[far_px], ids[far_px] = 0.0, -1
    return zbuf, ids


def _triangles(rng, n, kind):
    """(n, 3, 3) camera-frame triangles in front of the near plane, of one shape family."""
    centre = np.column_stack([rng.uniform(-0.6, 0.6, n), rng.uniform(-0.5, 0.5, n),
                              rng.uniform(0.3, 2.0, n)])
    if kind == "small":
        offsets = rng.normal(0, 0.05, (n, 3, 3))
    elif kind == "large":  # larger than the view: walls, floors
        offsets = rng.normal(0, 2.0, (n, 3, 3))
    elif kind == "sliver":  # long and thin, at every angle: the cylinder caps' fans
        direction = rng.normal(size=(n, 1, 3))
        offsets = (rng.uniform(-1, 1, (n, 3, 1)) * direction
                   + rng.normal(0, 1e-3, (n, 3, 3)))
    else:  # nearly degenerate: three almost collinear points
        direction = rng.normal(size=(n, 1, 3))
        offsets = rng.uniform(-0.3, 0.3, (n, 3, 1)) * direction + rng.normal(0, 1e-6, (n, 3, 3))
    tris = centre[:, None, :] + offsets
    tris[..., 2] = np.maximum(tris[..., 2], NEAR + 1e-3)  # the reference does not clip
    return tris


KINDS = ["small", "large", "sliver", "degenerate"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("size", [(64, 64), (97, 61)])
def test_rasterize_equals_testing_every_pixel(kind, size):
    rng = np.random.default_rng([KINDS.index(kind), *size])
    W, H = size
    K = np.array([[0.8 * W, 0, W / 2], [0, 0.8 * W, H / 2], [0, 0, 1.0]])
    tris = _triangles(rng, 150, kind)
    world = tris.reshape(-1, 3)
    faces = np.arange(len(world), dtype=np.int64).reshape(-1, 3)
    one_group = dict(group_start=np.array([0, len(faces)], np.int64),
                     group_radius=np.array([1e3]), group_center=np.zeros((1, 3)),
                     group_mask=np.array([True]))
    zbuf, ids = rasterize(world, faces, T_world_cam=np.eye(4), K=K, width=W, height=H,
                          far=5.0, **one_group)
    ref_z, ref_ids = _reference(tris, K, W, H, far=5.0)
    if kind != "degenerate":
        assert (ref_ids >= 0).sum() > 0.05 * W * H  # the case draws something
    np.testing.assert_array_equal(ids, ref_ids)
    np.testing.assert_array_equal(zbuf, ref_z)
