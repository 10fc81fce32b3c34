"""The gripper must not reach into space hidden behind the observed surface.

Finger and palm samples are tested against a z-buffer of every observed point
(``OcclusionGrid``; with several views ``MultiViewOcclusion``: hidden only where every view's
surface hides it); where both contact walls are seen, probes just beyond each contact must
not hide either (the object may widen there, out of sight).
"""

from __future__ import annotations

import numpy as np
import torch

from gamma.grasps.gripper import GripperModel
from gamma.perception.collision import OcclusionGrid
from gamma.perception.detector.config import AntipodalConfig


def occlusion_grid(points: np.ndarray, scene: np.ndarray | None, camera_pose: np.ndarray,
                   pitch: float, cfg: AntipodalConfig, dtype: torch.dtype) -> OcclusionGrid:
    """z-buffer of every observed point, cells ``occlusion_cell`` wide at the median depth
    and at least ``occlusion_pixels`` of the image's pixel ``pitch``.

    Args:
        points: (N, 3) cleaned RoI points, world frame, metres.
        scene: (M, 3) scene points near the RoI, world frame, metres, or None.
        camera_pose: (4, 4) ``T_world_camera`` (OpenCV optical frame, metres).
        pitch: the image's pixel pitch, radians (``grid_pitch``; 0: not on a pixel grid).
        cfg: detector settings (``visibility``; ``compute.device``).
        dtype: torch dtype of the grid.
    """
    vis = cfg.visibility
    cloud = points if scene is None else np.concatenate([points, scene])
    cloud_t = torch.as_tensor(np.ascontiguousarray(cloud), dtype=dtype,
                              device=cfg.compute.device)
    pose_t = torch.as_tensor(np.ascontiguousarray(camera_pose), dtype=dtype,
                             device=cfg.compute.device)
    depth = ((cloud_t - pose_t[:3, 3]) @ pose_t[:3, 2]).median().clamp_min(0.05)
    cell = float(vis.occlusion_cell / depth)
    if vis.occlusion_pixels > 0:
        cell = max(cell, vis.occlusion_pixels * pitch)
    return OcclusionGrid(cloud_t, pose_t, cell)


def observing_cameras(points: torch.Tensor, grids, camera_positions: torch.Tensor,
                      tol: float) -> torch.Tensor:
    """For each point the position of the latest camera whose view holds it on its observed
    surface (``OcclusionGrid.observed`` within ``tol``), else the last camera's: where the
    normals of a cloud merged from several views face.

    Args:
        points: (V, 3) world frame, metres.
        grids: one ``OcclusionGrid`` per view, oldest first.
        camera_positions: (C, 3) the views' camera centres, same order, world frame, metres.
        tol: metres.

    Returns:
        (V, 3) camera positions, world frame, metres.
    """
    out = camera_positions[-1].expand(points.shape[0], 3).clone()
    seen = torch.zeros(points.shape[0], dtype=torch.bool, device=points.device)
    for k in range(len(grids) - 1, -1, -1):
        new = grids[k].observed(points, tol) & ~seen
        out[new] = camera_positions[k]
        seen |= new
    return out


def fingers_visible(grid: OcclusionGrid, positions: torch.Tensor, rotations: torch.Tensor,
                    widths: torch.Tensor, depths: torch.Tensor, probe: torch.Tensor,
                    gripper: GripperModel, cfg: AntipodalConfig) -> torch.Tensor:
    """(V,) bool: no finger or palm sample of each grasp hides behind the observed surface,
    nor, where ``probe`` is set, a probe just beyond an observed contact.

    Args:
        grid: z-buffer of the observed points (``occlusion_grid``).
        positions: (V, 3) re-centred grasp points, world frame, metres.
        rotations: (V, 3, 3) rotations (columns approach, closing, height).
        widths: (V,) openings, metres; depths: (V,) finger reach past the grasp point, m.
        probe: (V,) bool, grasps whose contact walls were both observed.
        gripper: gripper dimensions.
        cfg: detector settings (``visibility``; ``contacts.clearance``).
    """
    vis, grip = cfg.visibility, gripper
    # 11 samples per grasp: each finger's centre line at mid and full depth at +-h/4, and
    # the palm's centre line at its middle and ends (a palm in unseen space may sit in
    # the object's hidden back).
    fx = torch.stack([depths / 2, depths], -1)                        # (V, 2)
    fy = torch.stack([-(widths / 2 + grip.finger_width / 2),
                      widths / 2 + grip.finger_width / 2], -1)        # (V, 2)
    fz = torch.tensor([-grip.finger_height / 4, grip.finger_height / 4], dtype=fx.dtype,
                      device=fx.device)
    fingers = torch.stack(torch.broadcast_tensors(
        fx[:, :, None, None], fy[:, None, :, None], fz[None, None, None, :]), -1)
    px = (depths - grip.finger_depth - grip.palm_depth / 2)[:, None].expand(-1, 3)
    py = widths[:, None] * torch.tensor([-0.5, 0.0, 0.5], dtype=fx.dtype, device=fx.device)
    palm = torch.stack([px, py, torch.zeros_like(px)], -1)            # (V, 3, 3)
    local = torch.cat([fingers.reshape(positions.shape[0], -1, 3), palm], 1)
    world = positions[:, None] + local @ rotations.transpose(1, 2)
    hidden = grid.occluded(world.reshape(-1, 3), vis.occlusion_tol)
    out = ~hidden.reshape(positions.shape[0], -1).any(1)
    if bool(probe.any()):
        # The re-centred opening is the observed extent plus ``clearance`` per side.
        off = vis.probe_offset - cfg.contacts.clearance
        sel = torch.nonzero(probe)[:, 0]
        qy = torch.stack([-(widths[sel] / 2 + off), widths[sel] / 2 + off], -1)
        qx = torch.stack([depths[sel] / 2, depths[sel]], -1)
        q = torch.stack(torch.broadcast_tensors(
            qx[:, :, None, None], qy[:, None, :, None], fz[None, None, None, :]), -1)
        q = positions[sel, None] + q.reshape(sel.numel(), -1, 3) @ \
            rotations[sel].transpose(1, 2)
        behind = grid.occluded(q.reshape(-1, 3), vis.probe_tol)
        out[sel] &= ~behind.reshape(sel.numel(), -1).any(1)
    return out
