"""A small single-view depth renderer (pure numpy ray casting) for tests, benchmarks and demos.

trimesh's own ray casting needs ``rtree`` or ``embree``, which are not installed; with the
camera origin shared by all rays, the Moller-Trumbore terms that involve the origin are per
triangle, so each ray-triangle test is three dot products and the whole image is one matrix
product per chunk of rays. Cameras are OpenCV optical frames (x right, y down, z forward); the
depth image is z-depth in metres, 0 where no surface is hit.
"""

from __future__ import annotations

import numpy as np
import trimesh

from gamma.geometry.camera import (
    depth_to_world_points,
    intrinsics_from_fov,
    look_at,
    pixel_rays,
)
from gamma.geometry.transforms import check_pose

_CHUNK_ELEMS = 4_000_000  # ray x triangle pairs per matrix product (bounds memory to ~100 MB)


def render_depth(meshes, K, camera_pose, width: int, height: int, *,
                 plane_z: float | None = 0.0, noise_std: float = 0.0,
                 rng: np.random.Generator | int | None = None) -> np.ndarray:
    """Ray-cast a z-depth image of world-frame meshes and an optional horizontal plane.

    Args:
        meshes: a ``trimesh.Trimesh`` or a list of them, world frame, metres.
        K: (3, 3) intrinsics, pixels.
        camera_pose: (4, 4) ``T_world_camera`` (OpenCV optical frame).
        width, height: image size, pixels.
        plane_z: height of an infinite support plane z = plane_z (world frame), or None.
        noise_std: standard deviation of Gaussian noise added to valid depths, metres.
        rng: Generator or seed for the noise.

    Returns:
        (height, width) float64 z-depth in metres; 0 where nothing is hit.
    """
    pose = check_pose(camera_pose, "camera_pose")
    if isinstance(meshes, trimesh.Trimesh):
        meshes = [meshes]
    rays = pixel_rays(width, height, K).reshape(-1, 3) @ pose[:3, :3].T  # (P, 3) world dirs
    origin = pose[:3, 3]
    depth = np.full(rays.shape[0], np.inf)
    if plane_z is not None:
        dz = rays[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (plane_z - origin[2]) / dz
        depth = np.where(np.isfinite(t) & (t > 0), t, depth)
    for mesh in meshes:
        tri = np.asarray(mesh.triangles, dtype=np.float64)  # (F, 3, 3)
        if len(tri) == 0:
            continue
        hit_rays = _rays_near(mesh, rays, origin, pose, K, width, height)
        if hit_rays.size:
            t = _cast(origin, rays[hit_rays], tri)
            depth[hit_rays] = np.minimum(depth[hit_rays], t)
    depth[~np.isfinite(depth)] = 0.0
    if noise_std > 0:
        rng = np.random.default_rng(rng)
        valid = depth > 0
        depth[valid] += rng.normal(0.0, noise_std, size=int(valid.sum()))
        depth[depth < 0] = 0.0
    return depth.reshape(height, width)


def _rays_near(mesh, rays, origin, pose, K, width, height) -> np.ndarray:
    """Indices of the rays whose pixels fall in the projected bounding box of ``mesh``."""
    v_cam = (np.asarray(mesh.vertices) - origin) @ pose[:3, :3]
    if np.any(v_cam[:, 2] <= 1e-6):  # mesh crosses the image plane: test every ray
        return np.arange(rays.shape[0])
    u = K[0, 0] * v_cam[:, 0] / v_cam[:, 2] + K[0, 2]
    v = K[1, 1] * v_cam[:, 1] / v_cam[:, 2] + K[1, 2]
    u0, u1 = max(int(np.floor(u.min())) - 1, 0), min(int(np.ceil(u.max())) + 1, width)
    v0, v1 = max(int(np.floor(v.min())) - 1, 0), min(int(np.ceil(v.max())) + 1, height)
    if u0 >= u1 or v0 >= v1:
        return np.zeros(0, dtype=np.int64)
    vv, uu = np.meshgrid(np.arange(v0, v1), np.arange(u0, u1), indexing="ij")
    return (vv * width + uu).ravel()


def _cast(origin, dirs, tri) -> np.ndarray:
    """Nearest hit distance (in units of each ray's direction) of rays from one origin."""
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    s = origin - v0                              # (F, 3)
    q = np.cross(s, e1)                          # (F, 3)
    # Moller-Trumbore with p = d x e2: det = e1.(d x e2) = d.(e2 x e1), u = s.(d x e2) =
    # d.(e2 x s), v = d.q, t = e2.q, so each term is the ray direction dotted with a vector
    # that depends on the triangle only.
    a = np.cross(e2, e1)
    b = np.cross(e2, s)
    t_num = np.einsum("ij,ij->i", e2, q)
    stack = np.concatenate([a, b, q], axis=0).T  # (3, 3F)
    f = tri.shape[0]
    out = np.full(dirs.shape[0], np.inf)
    step = max(1, _CHUNK_ELEMS // max(f, 1))
    for i in range(0, dirs.shape[0], step):
        m = dirs[i:i + step] @ stack             # (R, 3F)
        det, un, vn = m[:, :f], m[:, f:2 * f], m[:, 2 * f:]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            u, v, t = un * inv, vn * inv, t_num * inv
        ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
        out[i:i + step] = np.where(ok, t, np.inf).min(axis=1)
    return out


def render_points(meshes, camera_pose, *, width: int = 160, height: int = 120,
                  fovy_deg: float = 45.0, plane_z: float | None = 0.0, noise_std: float = 0.0,
                  rng: np.random.Generator | int | None = None) -> np.ndarray:
    """World-frame points of one rendered depth view: (M, 3) metres (no-return pixels dropped)."""
    K = intrinsics_from_fov(width, height, fovy_deg)
    depth = render_depth(meshes, K, camera_pose, width, height, plane_z=plane_z,
                         noise_std=noise_std, rng=rng)
    points, _ = depth_to_world_points(depth, K, camera_pose)
    return points


def orbit_poses(target, distance: float, elevations_deg, azimuths_deg) -> np.ndarray:
    """(E*A, 4, 4) camera poses on a sphere around ``target`` looking at it.

    Args:
        target: (3,) world point looked at, metres.
        distance: camera distance from the target, metres.
        elevations_deg: angles above the horizontal plane, degrees (below 90).
        azimuths_deg: angles about the world z axis, degrees.
    """
    target = np.asarray(target, dtype=np.float64)
    poses = []
    for el in np.atleast_1d(elevations_deg):
        for az in np.atleast_1d(azimuths_deg):
            el_r, az_r = np.radians(el), np.radians(az)
            eye = target + distance * np.array([np.cos(el_r) * np.cos(az_r),
                                                np.cos(el_r) * np.sin(az_r), np.sin(el_r)])
            poses.append(look_at(eye, target))
    return np.stack(poses)
