"""The detector's view of the surface: PCA normals of the downsampled cloud, which of them
are reliable, and the pixel grid a cloud from a depth image lies on.

Points on edges (high surface variation) have blended normals and points whose
neighbourhood is a line (sparse grazing walls) have none: neither is reliable, so they are
neither seeds nor contact walls.
"""

from __future__ import annotations

import numpy as np
import torch

from gamma.perception.detector.config import AntipodalConfig
from gamma.perception.normals import masked_pca, orient_towards, voxel_neighbours


def grid_pitch(points: np.ndarray, camera_pose: np.ndarray, min_gaps: int = 20) -> float:
    """Pixel pitch of a cloud back-projected from a depth image, radians (0 if none shows).

    The points of a depth image lie on rays through a pixel grid: their normalised image
    coordinates x/z, y/z take a few distinct values one pitch apart. Sorted, the gaps
    between distinct values are the pitch (or multiples, where columns are empty); a cloud
    from elsewhere (fused views, mesh samples, a wrong pose) has no such gaps and gives 0.

    Args:
        points: (N, 3) world frame, metres.
        camera_pose: (4, 4) ``T_world_camera`` (OpenCV optical frame).
        min_gaps: fewer distinct coordinate steps than this give 0.

    Returns:
        The median gap between distinct image coordinates (both axes), radians at the
        optical axis (tan of the pixel angle).
    """
    local = (np.asarray(points, dtype=np.float64) - camera_pose[:3, 3]) @ camera_pose[:3, :3]
    local = local[local[:, 2] > 1e-6]
    gaps = []
    for axis in (0, 1):
        c = np.sort(local[:, axis] / local[:, 2])
        d = np.diff(c)
        # Points of one pixel column share the coordinate up to rounding (~1e-7 here): a
        # pixel of a 4,000-pixel-wide image at 90 degrees is 5e-4.
        gaps.append(d[d > 1e-5])
    gaps = np.concatenate(gaps)
    if gaps.size < min_gaps:
        return 0.0
    pitch = float(np.median(gaps))
    # A grid has most gaps at one pitch; scattered points have gaps of every size.
    return pitch if np.mean(np.abs(gaps - pitch) < 0.05 * pitch) > 0.5 else 0.0


def needs_pitch(cfg: AntipodalConfig) -> bool:
    """Whether any setting uses the image's pixel pitch (``sparse_spacing``,
    ``occlusion_pixels``): full clouds and settings with both off skip ``grid_pitch``."""
    vis = cfg.visibility
    return cfg.surface.sparse_spacing > 0 or (vis.occlusion_check and vis.occlusion_pixels > 0)


def normal_radius(points: np.ndarray, camera_pose: np.ndarray, pitch: float,
                  cfg: AntipodalConfig) -> int:
    """Radius of the normals' neighbourhood for this cloud, voxels: ``normal_radius``, plus
    one where ``sparse_spacing`` is on and the image's points lie farther apart than it.

    Args:
        points: (N, 3) cleaned RoI points, world frame, metres.
        camera_pose: (4, 4) ``T_world_camera`` (OpenCV optical frame, metres).
        pitch: the image's pixel pitch, radians (``grid_pitch``; 0: not on a pixel grid).
        cfg: detector settings (``surface``).
    """
    s = cfg.surface
    radius = s.normal_radius
    if s.sparse_spacing > 0 and pitch > 0:
        depth = float(np.median((points - camera_pose[:3, 3]) @ camera_pose[:3, 2]))
        radius += int(pitch * depth > s.sparse_spacing)
    return radius


def surface_normals(points: torch.Tensor, radius: int, camera_position: torch.Tensor,
                    cfg: AntipodalConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Oriented PCA normals of a downsampled cloud and whether each is reliable.

    Args:
        points: (V, 3) downsampled points, world frame, metres.
        radius: neighbourhood radius, voxels of ``voxel_size``.
        camera_position: (3,) camera centre, or (V, 3) the camera that observed each point
            (several views), world frame, metres (orients the normals when
            ``normal_orientation`` is 'camera').
        cfg: detector settings (``surface``).

    Returns:
        normals: (V, 3) unit normals, towards the camera ('camera') or away from the
            cloud's centroid ('centroid');
        normal_ok: (V,) bool, surface variation below ``max_curvature`` and second variance
            at least ``min_planarity`` of the first (a face, not an edge or a line).
    """
    s = cfg.surface
    frames, evals, _ = masked_pca(points, voxel_neighbours(points, s.voxel_size, radius))
    curvature = evals[:, 2] / evals.sum(-1).clamp_min(1e-20)
    normals = frames[:, :, 2]
    if s.normal_orientation == "camera":
        normals = orient_towards(normals, points, camera_position)
    else:
        normals = -orient_towards(normals, points, points.mean(0))
    normal_ok = (curvature < s.max_curvature) & (evals[:, 1] >= s.min_planarity * evals[:, 0])
    return normals, normal_ok
