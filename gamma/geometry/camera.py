"""Pinhole cameras, depth back-projection and the region of interest of Eq. (1).

Camera frames follow the OpenCV optical convention: x right, y down, z forward (along the
optical axis). A depth image holds z-depth in metres (distance along the optical axis, not
along the ray); 0, negative and non-finite pixels are "no return". MuJoCo and OpenGL cameras
look along -z with y up: convert their poses with ``opengl_to_opencv``.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from gamma.geometry.rotations import _check_last_dim, _float_array
from gamma.geometry.transforms import check_pose, transform_points

#: Camera-frame change from OpenGL/MuJoCo (x right, y up, z backward) to OpenCV (x right,
#: y down, z forward): ``T_world_cv = T_world_gl @ OPENGL_TO_OPENCV``.
OPENGL_TO_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])

#: Radius of the region of interest around p_goal, metres (Eq. (1): tau = 10 cm).
ROI_RADIUS = 0.10


def intrinsics_from_fov(width: int, height: int, fovy_deg: float | None = None,
                        *, fovx_deg: float | None = None) -> np.ndarray:
    """Pinhole intrinsics with square pixels and the principal point at the image centre.

    Give exactly one field of view. With square pixels ``fx == fy``, so the other field of
    view follows from the aspect ratio (the paper's code got this wrong and stretched its
    clouds 1.78x vertically).

    Args:
        width: image width in pixels.
        height: image height in pixels.
        fovy_deg: vertical field of view in degrees (MuJoCo's ``fovy``).
        fovx_deg: horizontal field of view in degrees.

    Returns:
        (3, 3) intrinsic matrix ``K`` in pixels.
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"width, height: must be positive, got {width}x{height}")
    if (fovy_deg is None) == (fovx_deg is None):
        raise ValueError("give exactly one of fovy_deg or fovx_deg")
    fov = fovy_deg if fovy_deg is not None else fovx_deg
    if not 0 < fov < 180:
        raise ValueError(f"field of view: must be in (0, 180) degrees, got {fov}")
    half_extent = (height if fovy_deg is not None else width) / 2.0
    f = half_extent / math.tan(math.radians(fov) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def point_spacing(distance, height: int, fovy_deg: float):
    """Distance between the points of neighbouring pixels on a fronto-parallel surface at
    ``distance`` metres (z-depth) from a camera ``height`` pixels high over ``fovy_deg``,
    metres (square pixels)."""
    if height <= 0:
        raise ValueError(f"height: must be positive, got {height}")
    return np.asarray(distance, float) * 2.0 * math.tan(math.radians(fovy_deg) / 2.0) / height


class DepthView(NamedTuple):
    """A depth image with the camera that took it.

    Attributes:
        depth: (H, W) z-depth, metres (0 or non-finite: no return).
        intrinsics: (3, 3) pinhole intrinsics, pixels.
        camera_pose: (4, 4) ``T_world_camera`` of the OpenCV optical frame, metres.
    """

    depth: np.ndarray
    intrinsics: np.ndarray
    camera_pose: np.ndarray


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose of an OpenCV camera at ``eye`` looking at ``target``.

    Args:
        eye: (3,) camera position, world frame, metres.
        target: (3,) point on the optical axis, world frame.
        up: (3,) world direction that appears upwards in the image (image y points away).

    Returns:
        (4, 4) ``T_world_camera``: z towards the target, x to the right, y down.
    """
    eye = _float_array(eye, "eye")
    target = _float_array(target, "target")
    up = _float_array(up, "up")
    z = target - eye
    if np.linalg.norm(z) < 1e-12:
        raise ValueError("eye, target: must differ")
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("up: must not be parallel to the viewing direction")
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


def _check_intrinsics(K) -> np.ndarray:
    K = _float_array(K, "K")
    if K.shape != (3, 3):
        raise ValueError(f"K: expected shape (3, 3), got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ValueError("K: must be finite")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError("K: focal lengths must be positive")
    return K


def pixel_rays(width: int, height: int, K) -> np.ndarray:
    """Camera-frame directions with unit z of every pixel centre.

    Args:
        width, height: image size in pixels.
        K: (3, 3) intrinsics.

    Returns:
        (height, width, 3) directions ``((u - cx)/fx, (v - cy)/fy, 1)``; pixel (v, u) has its
        centre at (u + 0.5, v + 0.5).
    """
    K = _check_intrinsics(K)
    u = (np.arange(width) + 0.5 - K[0, 2]) / K[0, 0]
    v = (np.arange(height) + 0.5 - K[1, 2]) / K[1, 1]
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv, np.ones_like(uu)], axis=-1)


@functools.lru_cache(maxsize=8)
def _rays(width: int, height: int, K: bytes, K_dtype: str, dtype: str) -> np.ndarray:
    """``pixel_rays`` (intrinsics given by their bytes and dtype) as a read-only array of
    ``dtype``, kept for the cameras in use (an image's rays depend only on its size and
    intrinsics)."""
    K = np.frombuffer(K, dtype=K_dtype).reshape(3, 3)
    rays = pixel_rays(width, height, K).astype(dtype)
    rays.flags.writeable = False
    return rays


def depth_to_camera_points(depth, K) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a z-depth image to camera-frame points.

    Args:
        depth: (H, W) z-depth in metres; 0, negative or non-finite pixels have no return.
        K: (3, 3) intrinsics.

    Returns:
        points: (M, 3) camera-frame (OpenCV) points in metres, one per valid pixel, in
            row-major pixel order.
        valid: (H, W) bool mask of the pixels that produced a point.
    """
    depth = _float_array(depth, "depth")
    if depth.ndim != 2:
        raise ValueError(f"depth: expected shape (H, W), got {depth.shape}")
    K = _check_intrinsics(K)
    rays = _rays(depth.shape[1], depth.shape[0], K.tobytes(), K.dtype.str, depth.dtype.str)
    valid = np.isfinite(depth) & (depth > 0)
    return rays[valid] * depth[valid][:, None], valid


def depth_to_world_points(depth, K, camera_pose) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a z-depth image to world-frame points.

    Args:
        depth: (H, W) z-depth in metres.
        K: (3, 3) intrinsics.
        camera_pose: (4, 4) ``T_world_camera`` of the OpenCV optical frame.

    Returns:
        points: (M, 3) world-frame points in metres.
        valid: (H, W) bool mask of the pixels that produced a point.
    """
    camera_pose = check_pose(camera_pose, "camera_pose")
    if camera_pose.shape != (4, 4):
        raise ValueError(f"camera_pose: expected shape (4, 4), got {camera_pose.shape}")
    points, valid = depth_to_camera_points(depth, K)
    return transform_points(camera_pose, points), valid


def world_to_pixels(points, K, camera_pose) -> tuple[np.ndarray, np.ndarray]:
    """Project world-frame points into an image (the inverse of ``depth_to_world_points``).

    Args:
        points: (N, 3) world-frame points, metres.
        K: (3, 3) intrinsics.
        camera_pose: (4, 4) ``T_world_camera`` of the OpenCV optical frame.

    Returns:
        uv: (N, 2) continuous image coordinates (x right, y down, pixels): pixel (v, u)
            covers [u, u + 1) x [v, v + 1), its centre at (u + 0.5, v + 0.5); NaN for points
            not in front of the camera (z <= 0).
        z: (N,) z-depth in the camera frame, metres.
    """
    points = _float_array(points, "points")
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3), got {points.shape}")
    K = _check_intrinsics(K)
    camera_pose = check_pose(camera_pose, "camera_pose")
    R, t = camera_pose[:3, :3], camera_pose[:3, 3]
    cam = (points - t) @ R  # R^T (p - t), row-wise
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([K[0, 0] * cam[:, 0] / z + K[0, 2], K[1, 1] * cam[:, 1] / z + K[1, 2]],
                      axis=1)
    uv[z <= 0] = np.nan
    return uv, z


def roi_mask(points, center, radius: float = ROI_RADIUS) -> np.ndarray:
    """Points strictly within ``radius`` of ``center`` (Eq. (1)).

    Args:
        points: (N, 3) points, metres, any frame.
        center: (3,) p_goal in the same frame.
        radius: tau in metres (default 0.10).

    Returns:
        (N,) bool mask.
    """
    points = _float_array(points, "points")
    _check_last_dim(points, 3, "points")
    center = _float_array(center, "center")
    if center.shape != (3,):
        raise ValueError(f"center: expected shape (3,), got {center.shape}")
    if not radius > 0:  # also rejects NaN, which would silently select nothing
        raise ValueError(f"radius: must be positive, got {radius}")
    return np.sum((points - center) ** 2, axis=-1) < radius * radius


def extract_roi(points, center, radius: float = ROI_RADIUS) -> np.ndarray:
    """The region-of-interest cloud of Eq. (1): (N, 3) points -> (M, 3) points within radius."""
    points = _float_array(points, "points")
    return points[roi_mask(points, center, radius)]
