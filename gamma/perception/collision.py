"""Model-free collision check of parallel-jaw grasps against a point cloud, on torch tensors.

A grasp collides if any observed point lies in a finger box, in the palm box, or in the
approach corridor: the volume the gripper's cross-section sweeps while moving in along the
approach axis from ``corridor`` metres back (as GraspNet's ``ModelFreeCollisionDetector``).
Boxes are in the gripper frame of ``gamma.grasps.gripper`` (x approach, y closing, z height).
"""

from __future__ import annotations

import torch

from gamma.grasps.gripper import GripperModel

#: (grasp x point) pairs per block: bounds the temporary tensors to ~50 MB.
BLOCK_ELEMS = 4_000_000


def to_gripper_frame(points: torch.Tensor, positions: torch.Tensor,
                     rotations: torch.Tensor) -> torch.Tensor:
    """Points in the frames of several grasps.

    Args:
        points: (M, 3) points, world frame, metres.
        positions: (C, 3) grasp points, world frame.
        rotations: (C, 3, 3) grasp rotations (columns approach, closing, height).

    Returns:
        (C, M, 3) coordinates (x along approach, y closing, z height), metres.
    """
    return (points[None, :, :] - positions[:, None, :]) @ rotations


def collision_mask(local: torch.Tensor, widths: torch.Tensor, depths: torch.Tensor,
                   gripper: GripperModel, corridor: float) -> torch.Tensor:
    """Which points each grasp's gripper hits (the explicit per-part form of
    ``collision_free``, which computes the same with fewer operations).

    Args:
        local: (C, M, 3) points in the grasps' frames (``to_gripper_frame``), metres.
        widths: (C,) openings, metres.
        depths: (C,) finger tip reach past the grasp point, metres.
        gripper: finger and palm dimensions.
        corridor: approach distance checked behind the palm, metres (0: pose only).

    Returns:
        (C, M) bool: point inside a finger, the palm or the approach corridor.
    """
    x, y, z = local[..., 0], local[..., 1], local[..., 2]
    hw = (widths / 2)[:, None]
    base = (depths - gripper.finger_depth)[:, None]
    band = z.abs() < gripper.finger_height / 2
    outer = y.abs() < hw + gripper.finger_width
    finger = (x > base) & (x < depths[:, None]) & (y.abs() > hw) & outer
    behind = (x <= base) & (x > base - gripper.palm_depth - corridor) & outer
    return band & (finger | behind)


def collision_free(points: torch.Tensor, positions: torch.Tensor, rotations: torch.Tensor,
                   widths: torch.Tensor, depths: torch.Tensor, gripper: GripperModel,
                   corridor: float = 0.05) -> torch.Tensor:
    """Whether each grasp's gripper is free of all ``points``, including its approach corridor.

    Args:
        points: (M, 3) obstacle points, world frame, metres.
        positions: (C, 3) grasp points, world frame.
        rotations: (C, 3, 3) grasp rotations.
        widths: (C,) openings, metres.
        depths: (C,) finger tip reach past the grasp point, metres.
        gripper: gripper dimensions.
        corridor: approach distance behind the palm, metres.

    Returns:
        (C,) bool, True where no point is hit.
    """
    c, m = positions.shape[0], points.shape[0]
    out = torch.ones(c, dtype=torch.bool, device=positions.device)
    if c == 0 or m == 0:
        return out
    step = max(1, BLOCK_ELEMS // (4 * m))
    hh, fw, fd = gripper.finger_height / 2, gripper.finger_width, gripper.finger_depth
    for i in range(0, c, step):
        sl = slice(i, i + step)
        r, p = rotations[sl], positions[sl]
        # One matrix product gives every point's coordinates along every grasp's axes:
        # (M, 3) @ (3, 3c) -> (M, 3c), minus each grasp position's own coordinates.
        axes = r.transpose(1, 2).reshape(-1, 3)                      # rows a0 b0 c0 a1 ...
        local = points @ axes.T - (p[:, None, :] @ r).reshape(1, -1)  # (M, 3c)
        x, y, z = local[:, 0::3], local[:, 1::3].abs(), local[:, 2::3].abs()
        hw = widths[sl][None] / 2
        base = (depths[sl] - fd)[None]
        # The gripper's bounding box (fingers, palm, corridor and the gap between the fingers)
        # minus the gap: a point hits iff it is in the box but not between the fingers.
        box = (z < hh) & (y < hw + fw) & (x < depths[sl][None]) & \
            (x > base - gripper.palm_depth - corridor)
        gap = (x > base) & (y <= hw)
        out[sl] = ~(box & ~gap).any(0)
    return out


class OcclusionGrid:
    """A coarse z-buffer of an observed cloud, seen from the camera that took it.

    Space behind an observed surface is unknown, not free: a finger placed there may hit the
    unseen far side of the object. ``occluded`` marks query points that lie more than ``tol``
    behind the nearest observed point along the same viewing direction.

    Args:
        points: (M, 3) observed points (RoI and scene), world frame, metres.
        camera_pose: (4, 4) ``T_world_camera`` (OpenCV optical frame).
        cell: angular cell size as a tangent (metres per metre of depth).
    """

    def __init__(self, points: torch.Tensor, camera_pose: torch.Tensor, cell: float):
        if cell <= 0:
            raise ValueError(f"cell: must be positive, got {cell}")
        self.rot, self.origin, self.cell = camera_pose[:3, :3], camera_pose[:3, 3], cell
        key, depth = self._keys(points)
        order = torch.argsort(key)
        key, depth = key[order], depth[order]
        self.keys, inverse = torch.unique_consecutive(key, return_inverse=True)
        self.depth = torch.full((self.keys.numel(),), float("inf"), dtype=points.dtype,
                                device=points.device)
        self.depth = self.depth.scatter_reduce(0, inverse, depth, reduce="amin")

    def _keys(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        cam = (points - self.origin) @ self.rot                # camera frame
        z = cam[:, 2].clamp_min(1e-6)
        iu = torch.floor(cam[:, 0] / z / self.cell).to(torch.int64)
        iv = torch.floor(cam[:, 1] / z / self.cell).to(torch.int64)
        return iu * 1_000_003 + iv, cam[:, 2]

    def occluded(self, query: torch.Tensor, tol: float) -> torch.Tensor:
        """(Q, 3) world points -> (Q,) bool: behind an observed surface by more than ``tol``
        metres (points in cells with no observation count as free)."""
        if self.keys.numel() == 0 or query.shape[0] == 0:
            return torch.zeros(query.shape[0], dtype=torch.bool, device=query.device)
        found, depth, nearest = self._lookup(query)
        return found & (depth > nearest + tol)

    def observed(self, query: torch.Tensor, tol: float) -> torch.Tensor:
        """(Q, 3) world points -> (Q,) bool: within ``tol`` metres of the nearest observed
        surface along the viewing direction (on what this camera saw)."""
        if self.keys.numel() == 0 or query.shape[0] == 0:
            return torch.zeros(query.shape[0], dtype=torch.bool, device=query.device)
        found, depth, nearest = self._lookup(query)
        return found & ((depth - nearest).abs() <= tol)

    def _lookup(self, query: torch.Tensor):
        """(found, depth, nearest observed depth) of each query point's cell."""
        key, depth = self._keys(query)
        pos = torch.searchsorted(self.keys, key).clamp_max(self.keys.numel() - 1)
        return self.keys[pos] == key, depth, self.depth[pos]


class MultiViewOcclusion:
    """Space hidden from every one of several views: a point is known free where any camera
    saw past it (``OcclusionGrid`` per view; the same ``occluded`` interface).

    Args:
        grids: one ``OcclusionGrid`` per view, at least one.
    """

    def __init__(self, grids):
        self.grids = list(grids)
        if not self.grids:
            raise ValueError("grids: need at least one view")

    def occluded(self, query: torch.Tensor, tol: float) -> torch.Tensor:
        """(Q, 3) world points -> (Q,) bool: behind the observed surface by more than ``tol``
        metres in every view."""
        out = self.grids[0].occluded(query, tol)
        for grid in self.grids[1:]:
            out &= grid.occluded(query, tol)
        return out
