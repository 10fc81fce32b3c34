"""Grasp candidates: seed sampling and the two ways of proposing gripper frames.

- *Single view*: approach along the inward surface normal at a seed, closing axes at
  ``n_rotations`` angles in the tangent plane (0 to 180 degrees: a parallel jaw is symmetric
  under a half turn about the approach axis), grasp point at the seed (GraspNet: the fingers
  reach ``depth`` past it into the object).
- *Pair*: an opposing point within the gripper's opening whose normal, like the seed's, lies
  inside the friction cone of the line joining them; closing along that line, approach
  directions all around it, contacts at half the depth.

Frames are (C, 3, 3) rotations whose columns are approach, closing and height, on torch.
"""

from __future__ import annotations

import math

import torch


def voxel_downsample(points: torch.Tensor, voxel: float) -> torch.Tensor:
    """The centroid of the points in each occupied voxel of a grid anchored at the origin.

    Args:
        points: (N, 3) metres.
        voxel: voxel edge, metres (<= 0: no downsampling).

    Returns:
        (V, 3) points, V <= N, in first-occupied order.
    """
    if voxel <= 0 or points.shape[0] == 0:
        return points
    # A grid anchored at the origin (not at the cloud's corner): each centroid stays in its
    # voxel, so ``voxel_neighbours`` finds it under the same key.
    idx = torch.floor(points / voxel).to(torch.int64)
    idx = idx - idx.min(0).values
    span = int(idx.max()) + 1
    key = (idx[:, 0] * span + idx[:, 1]) * span + idx[:, 2]
    _, inverse = torch.unique(key, return_inverse=True)
    n = int(inverse.max()) + 1
    sums = torch.zeros((n, 3), dtype=points.dtype, device=points.device).index_add_(
        0, inverse, points)
    counts = torch.zeros(n, dtype=points.dtype, device=points.device).index_add_(
        0, inverse, torch.ones_like(points[:, 0]))
    return sums / counts[:, None]


def farthest_point_sampling(points: torch.Tensor, n: int) -> torch.Tensor:
    """Indices of ``n`` points spread over the cloud (greedy farthest-point order).

    Starts at the point nearest the centroid, so the result is deterministic.

    Args:
        points: (N, 3) metres.
        n: number of samples; clipped to N.

    Returns:
        (min(n, N),) int64 indices.
    """
    total = points.shape[0]
    n = min(n, total)
    if n <= 0:
        return torch.zeros(0, dtype=torch.int64, device=points.device)
    chosen = torch.empty(n, dtype=torch.int64, device=points.device)
    dist = ((points - points.mean(0)) ** 2).sum(1)
    current = int(torch.argmin(dist))
    dist = torch.full((total,), float("inf"), dtype=points.dtype, device=points.device)
    for i in range(n):
        chosen[i] = current
        dist = torch.minimum(dist, ((points - points[current]) ** 2).sum(1))
        current = int(torch.argmax(dist))
    return chosen


def single_view_frames(seeds: torch.Tensor, normals: torch.Tensor, tangents: torch.Tensor,
                       n_rotations: int, depths) -> tuple[torch.Tensor, torch.Tensor,
                                                          torch.Tensor, torch.Tensor]:
    """Single-view candidates: approach = -normal, closing axes turned about it.

    Args:
        seeds: (S, 3) surface points, metres.
        normals: (S, 3) unit normals pointing out of the surface (towards the camera).
        tangents: (S, 3) unit tangent directions (main PCA axis) at the seeds.
        n_rotations: closing-axis angles per seed, spread over [0, 180) degrees.
        depths: sequence of finger reaches past the grasp point, metres.

    Returns:
        Candidates grouped per seed, J = n_rotations * len(depths) per group:
        positions: (S, J, 3) grasp points (the seeds), metres.
        rotations: (S, J, 3, 3) columns approach, closing, height.
        grasp_depths: (S, J) metres.
        centres: (S, 3) the point each group's closing region is centred on (the seed).
    """
    s = seeds.shape[0]
    a = -normals
    e1 = tangents - (tangents * a).sum(1, keepdim=True) * a
    e1 = e1 / e1.norm(dim=1, keepdim=True).clamp_min(1e-12)
    e2 = torch.cross(a, e1, dim=1)
    theta = torch.arange(n_rotations, dtype=seeds.dtype, device=seeds.device) * (
        math.pi / n_rotations)
    cos, sin = torch.cos(theta)[None, :, None], torch.sin(theta)[None, :, None]
    b = cos * e1[:, None] + sin * e2[:, None]          # (S, R, 3)
    c = cos * e2[:, None] - sin * e1[:, None]          # a x b
    rot = torch.stack([a[:, None].expand_as(b), b, c], dim=-1)  # (S, R, 3, 3)
    return (*_expand_depths(seeds[:, None].expand(s, n_rotations, 3), rot, depths, 0.0), seeds)


def pair_frames(points: torch.Tensor, normals: torch.Tensor, seed_index: torch.Tensor, *,
                min_distance: float, max_distance: float, friction: float, n_approaches: int,
                depths) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pair candidates: for each seed, the most antipodal partner within reach.

    Args:
        points: (K, 3) cloud, metres.
        normals: (K, 3) unit normals (sign ignored).
        seed_index: (S,) indices of the seeds in ``points``.
        min_distance, max_distance: allowed contact separation, metres.
        friction: friction coefficient of the cone both normals must contain the joining line
            in (cone half-angle atan(friction)).
        n_approaches: approach directions per pair, spread over 360 degrees about the
            closing axis.
        depths: finger reaches past the grasp point, metres; the contacts sit at depth / 2.

    Returns:
        positions (P, J, 3), rotations (P, J, 3, 3), grasp_depths (P, J) and centres (P, 3)
        (the contacts' midpoints), grouped per contact pair as ``single_view_frames``, with
        J = n_approaches * len(depths); seeds without a partner give no group.
    """
    if seed_index.numel() == 0:
        return _empty(points)
    p1, n1 = points[seed_index], normals[seed_index]
    v = points[None] - p1[:, None]                     # (S, K, 3)
    dist = v.norm(dim=-1)
    u = v / dist.clamp_min(1e-12)[..., None]
    cos1 = (u * n1[:, None]).sum(-1).abs()
    cos2 = (u * normals[None]).sum(-1).abs()
    quality = torch.minimum(cos1, cos2)
    cone = math.cos(math.atan(friction))
    ok = (dist >= min_distance) & (dist <= max_distance) & (quality >= cone)
    quality = torch.where(ok, quality, torch.full_like(quality, -1.0))
    best = quality.argmax(1)
    has = quality.gather(1, best[:, None])[:, 0] >= 0
    if not bool(has.any()):
        return _empty(points)
    keep = torch.nonzero(has)[:, 0]
    p2 = points[best[keep]]
    b = (p2 - p1[keep])
    b = b / b.norm(dim=1, keepdim=True)
    mid = (p1[keep] + p2) / 2
    # A unit vector perpendicular to b: cross with the world axis least aligned with b.
    axis = torch.eye(3, dtype=points.dtype, device=points.device)[b.abs().argmin(1)]
    e1 = torch.cross(b, axis, dim=1)
    e1 = e1 / e1.norm(dim=1, keepdim=True)
    e2 = torch.cross(b, e1, dim=1)
    phi = torch.arange(n_approaches, dtype=points.dtype, device=points.device) * (
        2 * math.pi / n_approaches)
    cos, sin = torch.cos(phi)[None, :, None], torch.sin(phi)[None, :, None]
    a = cos * e1[:, None] + sin * e2[:, None]          # (P, A, 3), perpendicular to b
    bb = b[:, None].expand_as(a)
    c = torch.cross(a, bb, dim=-1)
    rot = torch.stack([a, bb, c], dim=-1)
    return (*_expand_depths(mid[:, None].expand_as(a), rot, depths, 0.5), mid)


def _expand_depths(pos, rot, depths, offset: float):
    """Repeat (G, R) frames for every depth -> (G, R * D) candidates; the grasp point moves
    back along the approach axis by ``offset * depth``."""
    d = torch.as_tensor(list(depths), dtype=pos.dtype, device=pos.device)
    approach = rot[..., :, 0]                            # (G, R, 3)
    positions = pos[:, :, None] - offset * d[None, None, :, None] * approach[:, :, None]
    g, j = pos.shape[0], pos.shape[1] * d.numel()
    rotations = rot[:, :, None].expand(g, pos.shape[1], d.numel(), 3, 3)
    return (positions.reshape(g, j, 3), rotations.reshape(g, j, 3, 3),
            d.expand(g, pos.shape[1], d.numel()).reshape(g, j))


def _empty(like: torch.Tensor):
    def z(*shape):
        return torch.zeros(shape, dtype=like.dtype, device=like.device)
    return z(0, 1, 3), z(0, 1, 3, 3), z(0, 1), z(0, 3)
