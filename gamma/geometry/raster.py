"""A CPU triangle rasteriser for z-depth images (numba), shared by every renderer of the package.

Triangles come in *groups* (a MuJoCo geom, a mesh), each with a bounding sphere: groups outside
the view frustum are skipped whole, triangles are clipped at the near plane, and the depth
buffer keeps the smallest z-depth per pixel (1/z interpolated linearly in screen space, exact
for planar triangles). Pixel (v, u) samples its centre, the convention of
gamma.geometry.camera; cameras are OpenCV optical frames (x right, y down, z forward).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Near clipping distance, m.
NEAR = 0.01


def rasterize(world, faces, group_start, group_radius, group_center, group_mask, T_world_cam,
              K, width: int, height: int, far: float, zbuf=None, idbuf=None):
    """Z-depth and triangle ids of world-frame triangles seen from one camera.

    Args:
        world: (V, 3) float64 world-frame vertices, m.
        faces: (F, 3) int64 vertex indices; the faces of group g are
            ``group_start[g] .. group_start[g + 1] - 1``.
        group_start: (G + 1,) int64 face ranges.
        group_radius: (G,) bounding radius of each group about ``group_center``, m.
        group_center: (G, 3) world-frame centre of each group's bounding sphere, m.
        group_mask: (G,) bool, groups to draw.
        T_world_cam: (4, 4) camera pose (OpenCV optical frame).
        K: (3, 3) intrinsics, pixels.
        width, height: image size, pixels.
        far: surfaces beyond this z-depth read 0, m.
        zbuf, idbuf: optional (height, width) float64 / int64 buffers to write into.

    Returns:
        (zbuf, idbuf): (height, width) z-depth, m (0 = nothing), and the face index drawn at
        each pixel (-1 = nothing).
    """
    if zbuf is None:
        zbuf = np.empty((height, width))
    if idbuf is None:
        idbuf = np.empty((height, width), np.int64)
    K = np.asarray(K, dtype=np.float64)
    _render(world, faces, group_start, group_radius, group_center, group_mask,
            np.ascontiguousarray(T_world_cam[:3, :3], dtype=np.float64),
            np.ascontiguousarray(T_world_cam[:3, 3], dtype=np.float64), K[0, 0], K[1, 1],
            K[0, 2], K[1, 2], width, height, far, zbuf, idbuf)
    return zbuf, idbuf


#: Pixels a row's span is widened by on each side beyond its analytic ends (which already
#: allow a bound on rounding): every pixel the per-pixel coverage test could accept lies
#: inside the widened span.
_SPAN_MARGIN = 1


@numba.njit(cache=True, inline="always")
def _weights(u0, v0, u1, v1, u2, v2, inv, px, py):
    """Barycentric weights (w0, w1, w2) of pixel centre (px, py) in a triangle of pixel
    vertices (u_k, v_k), ``inv`` = 1 / its signed doubled area."""
    w0 = ((u1 - px) * (v2 - py) - (u2 - px) * (v1 - py)) * inv
    w1 = ((u2 - px) * (v0 - py) - (u0 - px) * (v2 - py)) * inv
    return w0, w1, 1.0 - w0 - w1


@numba.njit(cache=True, inline="always")
def _raster_tri(x0, y0, z0, x1, y1, z1, x2, y2, z2, fx, fy, cx, cy, W, H, zbuf, idbuf,
                tri_id):
    """Rasterise one camera-frame triangle with all z >= NEAR.

    Each row visits only the columns between the analytic ends of the triangle's span in
    that row, widened by ``_SPAN_MARGIN`` pixels and a bound on rounding; every pixel in it
    still passes the exact per-pixel coverage test, so the image is that of testing every
    pixel of the bounding box.
    """
    u0 = fx * x0 / z0 + cx
    v0 = fy * y0 / z0 + cy
    u1 = fx * x1 / z1 + cx
    v1 = fy * y1 / z1 + cy
    u2 = fx * x2 / z2 + cx
    v2 = fy * y2 / z2 + cy
    area = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)
    if abs(area) < 1e-12:
        return
    jmin = max(math.ceil(min(u0, u1, u2) - 0.5), 0)
    jmax = min(math.floor(max(u0, u1, u2) - 0.5), W - 1)
    imin = max(math.ceil(min(v0, v1, v2) - 0.5), 0)
    imax = min(math.floor(max(v0, v1, v2) - 0.5), H - 1)
    if jmin > jmax or imin > imax:
        return
    iz0, iz1, iz2 = 1.0 / z0, 1.0 / z1, 1.0 / z2
    inv = 1.0 / area
    # d w_k / d px along a row, and a bound on the rounding of w_k (generous: the products in
    # w_k are at most (|u| + W) * (|v| + H), rounded a few times)
    s0 = (v1 - v2) * inv
    s1 = (v2 - v0) * inv
    s2 = -(s0 + s1)
    mag = ((max(abs(u0), abs(u1), abs(u2)) + W) * (max(abs(v0), abs(v1), abs(v2)) + H)
           * abs(inv))
    slack = 1e-9 + 1e-9 * mag
    # 1 / slope of each w_k along a row; 0 where w_k is flat across the image (no narrowing)
    r0 = 1.0 / s0 if abs(s0) * W > slack else 0.0
    r1 = 1.0 / s1 if abs(s1) * W > slack else 0.0
    r2 = 1.0 / s2 if abs(s2) * W > slack else 0.0
    px0 = jmin + 0.5
    for i in range(imin, imax + 1):
        py = i + 0.5
        lo = float(jmin)
        hi = float(jmax)
        a0, a1, a2 = _weights(u0, v0, u1, v1, u2, v2, inv, px0, py)  # at the box's first column
        for k in range(3):
            a = a0 if k == 0 else (a1 if k == 1 else a2)
            r = r0 if k == 0 else (r1 if k == 1 else r2)
            if r == 0.0:
                continue
            edge = jmin + (-slack - a) * r  # column where w_k crosses -slack
            if r > 0:
                lo = max(lo, edge - _SPAN_MARGIN)
            else:
                hi = min(hi, edge + _SPAN_MARGIN)
        if lo > hi:
            continue
        for j in range(max(math.floor(lo), jmin), min(math.ceil(hi), jmax) + 1):
            w0, w1, w2 = _weights(u0, v0, u1, v1, u2, v2, inv, j + 0.5, py)
            if w0 < -1e-9 or w1 < -1e-9 or w2 < -1e-9:
                continue
            z = 1.0 / (w0 * iz0 + w1 * iz1 + w2 * iz2)
            if z < zbuf[i, j]:
                zbuf[i, j] = z
                idbuf[i, j] = tri_id


@numba.njit(cache=True)
def _render(world, faces, gstart, gradius, gxpos, gmask, R, t, fx, fy, cx, cy, W, H, far,
            zbuf, idbuf):
    """Depth-buffer every triangle of the masked groups for camera (R, t) = T_world_cam (CV)."""
    zbuf[:, :] = np.inf
    idbuf[:, :] = -1
    # frustum side planes (camera frame), inside when n . p >= 0
    planes = np.empty((4, 3))
    planes[0, 0], planes[0, 1], planes[0, 2] = fx, 0.0, cx
    planes[1, 0], planes[1, 1], planes[1, 2] = -fx, 0.0, W - cx
    planes[2, 0], planes[2, 1], planes[2, 2] = 0.0, fy, cy
    planes[3, 0], planes[3, 1], planes[3, 2] = 0.0, -fy, H - cy
    for k in range(4):
        nrm = math.sqrt(planes[k, 0] ** 2 + planes[k, 1] ** 2 + planes[k, 2] ** 2)
        for c in range(3):
            planes[k, c] /= nrm
    pc = np.empty((3, 3))
    poly = np.empty((4, 3))
    ng = gstart.shape[0] - 1
    for g in range(ng):
        if not gmask[g] or gstart[g] == gstart[g + 1]:
            continue
        # bounding-sphere frustum cull
        d0 = gxpos[g, 0] - t[0]
        d1 = gxpos[g, 1] - t[1]
        d2 = gxpos[g, 2] - t[2]
        cz = R[0, 2] * d0 + R[1, 2] * d1 + R[2, 2] * d2
        r = gradius[g]
        if cz + r < NEAR or cz - r > far:
            continue
        cxg = R[0, 0] * d0 + R[1, 0] * d1 + R[2, 0] * d2
        cyg = R[0, 1] * d0 + R[1, 1] * d1 + R[2, 1] * d2
        out = False
        for k in range(4):
            if planes[k, 0] * cxg + planes[k, 1] * cyg + planes[k, 2] * cz < -r:
                out = True
                break
        if out:
            continue
        for f in range(gstart[g], gstart[g + 1]):
            nbehind = 0
            for a in range(3):
                vi = faces[f, a]
                e0 = world[vi, 0] - t[0]
                e1 = world[vi, 1] - t[1]
                e2 = world[vi, 2] - t[2]
                pc[a, 0] = R[0, 0] * e0 + R[1, 0] * e1 + R[2, 0] * e2
                pc[a, 1] = R[0, 1] * e0 + R[1, 1] * e1 + R[2, 1] * e2
                pc[a, 2] = R[0, 2] * e0 + R[1, 2] * e1 + R[2, 2] * e2
                if pc[a, 2] < NEAR:
                    nbehind += 1
            if nbehind == 3:
                continue
            if nbehind == 0:
                _raster_tri(pc[0, 0], pc[0, 1], pc[0, 2], pc[1, 0], pc[1, 1], pc[1, 2],
                            pc[2, 0], pc[2, 1], pc[2, 2], fx, fy, cx, cy, W, H, zbuf, idbuf, f)
                continue
            # clip the triangle at z = NEAR (Sutherland-Hodgman, one plane): 3 or 4 vertices
            n = 0
            for a in range(3):
                b = (a + 1) % 3
                za, zb = pc[a, 2], pc[b, 2]
                if za >= NEAR:
                    poly[n, :] = pc[a, :]
                    n += 1
                if (za >= NEAR) != (zb >= NEAR):
                    s = (NEAR - za) / (zb - za)
                    for c in range(3):
                        poly[n, c] = pc[a, c] + s * (pc[b, c] - pc[a, c])
                    poly[n, 2] = NEAR
                    n += 1
            for k in range(1, n - 1):
                _raster_tri(poly[0, 0], poly[0, 1], poly[0, 2], poly[k, 0], poly[k, 1],
                            poly[k, 2], poly[k + 1, 0], poly[k + 1, 1], poly[k + 1, 2], fx, fy,
                            cx, cy, W, H, zbuf, idbuf, f)
    for i in range(H):
        for j in range(W):
            if zbuf[i, j] > far:
                zbuf[i, j] = 0.0
                idbuf[i, j] = -1


__all__ = ["NEAR", "rasterize"]
