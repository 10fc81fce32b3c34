"""Single-view depth images of trimesh meshes on a support plane, for tests, benchmarks and
demos.

The meshes are drawn by the package's rasteriser (gamma.geometry.raster, the one that renders
the simulator's cameras), one group per mesh; the infinite support plane is intersected with
each pixel's ray exactly. Cameras are OpenCV optical frames (x right, y down, z forward); the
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
from gamma.geometry.raster import rasterize
from gamma.geometry.transforms import check_pose

#: Surfaces farther than this from the camera are not drawn, m.
FAR = 1e3


def render_depth(meshes, K, camera_pose, width: int, height: int, *,
                 plane_z: float | None = 0.0, noise_std: float = 0.0,
                 rng: np.random.Generator | int | None = None) -> np.ndarray:
    """Z-depth image of world-frame meshes and an optional horizontal plane.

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
    meshes = [m for m in meshes if len(m.faces)]
    depth = np.full((height, width), np.inf)
    if plane_z is not None:
        # pixel_rays have unit z in the camera frame, so the ray parameter is the z-depth
        dz = (pixel_rays(width, height, K) @ pose[:3, :3].T)[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (plane_z - pose[2, 3]) / dz
        depth = np.where(np.isfinite(t) & (t > 0), t, depth)
    if meshes:
        verts = [np.asarray(m.vertices, dtype=np.float64) for m in meshes]
        offsets = np.cumsum([0] + [len(v) for v in verts])
        faces = np.concatenate([np.asarray(m.faces, dtype=np.int64) + o
                                for m, o in zip(meshes, offsets)])
        start = np.cumsum([0] + [len(m.faces) for m in meshes]).astype(np.int64)
        lo = np.stack([v.min(axis=0) for v in verts])
        hi = np.stack([v.max(axis=0) for v in verts])
        center = 0.5 * (lo + hi)
        radius = np.array([np.linalg.norm(v - c, axis=1).max() for v, c in zip(verts, center)])
        zbuf, _ = rasterize(np.concatenate(verts), faces, start, radius, center,
                            np.ones(len(meshes), np.bool_), pose, K, width, height, FAR)
        depth = np.where(zbuf > 0, np.minimum(depth, zbuf), depth)
    depth[~np.isfinite(depth)] = 0.0
    if noise_std > 0:
        rng = np.random.default_rng(rng)
        valid = depth > 0
        depth[valid] += rng.normal(0.0, noise_std, size=int(valid.sum()))
        depth[depth < 0] = 0.0
    return depth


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
