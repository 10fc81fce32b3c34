"""Seeds and candidate grasps: where the detector looks and the gripper frames it tries.

Seeds are spread by farthest-point sampling over the reliable normals off the dominant plane
(the table). At each seed, single-view mode approaches along the inward normal with closing
axes turned about it; pair mode closes on an opposing point inside the friction cone with
approaches all around the closing axis; both at a few depths (``gamma.perception.candidates``).
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from gamma.grasps.gripper import GripperModel
from gamma.perception.candidates import farthest_point_sampling, pair_frames, single_view_frames
from gamma.perception.detector.config import AntipodalConfig
from gamma.perception.normals import knn_indices, pca_normals


class CandidateGroup(NamedTuple):
    """Candidates sharing one neighbourhood: those of one seed or one contact pair."""

    positions: torch.Tensor
    """(G, J, 3) grasp points before re-centring, world frame, metres."""
    rotations: torch.Tensor
    """(G, J, 3, 3) rotations, world frame (columns approach, closing, height)."""
    depths: torch.Tensor
    """(G, J) finger reach past the grasp point, metres; J = rotations x depths, the depth
    fastest."""
    neighbours: torch.Tensor
    """(G, K) indices of the points each group is judged on (``neighbourhood``)."""


def dominant_plane(points: torch.Tensor, tol: float, min_fraction: float,
                   iterations: int = 64) -> torch.Tensor:
    """Inliers of the largest plane of a cloud (deterministic RANSAC), if it is large enough.

    Args:
        points: (N, 3) metres.
        tol: inlier distance, metres.
        min_fraction: the plane must hold at least this fraction of the points.
        iterations: random triples tried (seeded: the same cloud gives the same plane).

    Returns:
        (N,) bool inlier mask; all False when no plane is large enough.
    """
    n = points.shape[0]
    gen = torch.Generator().manual_seed(0)
    tri = torch.randint(0, n, (iterations, 3), generator=gen).to(points.device)
    p0, p1, p2 = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    normal = torch.cross(p1 - p0, p2 - p0, dim=1)
    norm = normal.norm(dim=1, keepdim=True)
    normal = normal / norm.clamp_min(1e-12)
    dist = ((points[None] - p0[:, None]) * normal[:, None]).sum(-1).abs()   # (I, N)
    inliers = (dist < tol) & (norm > 1e-9)
    counts = inliers.sum(1)
    best = int(counts.argmax())
    if counts[best] < min_fraction * n:
        return torch.zeros(n, dtype=torch.bool, device=points.device)
    return inliers[best]


def select_seeds(points: torch.Tensor, normal_ok: torch.Tensor,
                 cfg: AntipodalConfig) -> torch.Tensor:
    """Seed indices: farthest-point samples off the dominant plane and on reliable normals
    (each restriction dropped if it leaves fewer than ``min_points``).

    Args:
        points: (V, 3) downsampled points, world frame, metres.
        normal_ok: (V,) bool, reliable normals (``surface_normals``).
        cfg: detector settings (``candidates``, ``surface``).

    Returns:
        (S,) int64 indices into ``points``, S = min(``n_seeds``, the points allowed).
    """
    min_points = cfg.surface.min_points
    seedable = torch.ones(points.shape[0], dtype=torch.bool, device=points.device)
    if cfg.candidates.support_plane_fraction < 1:
        seedable = ~dominant_plane(points, cfg.surface.voxel_size,
                                   cfg.candidates.support_plane_fraction)
        if int(seedable.sum()) < min_points:
            seedable[:] = True
    # Blended normals on edges are neither a face nor a contact wall: no seeds there.
    if int((seedable & normal_ok).sum()) >= min_points:
        seedable &= normal_ok
    pool = torch.nonzero(seedable)[:, 0]
    return pool[farthest_point_sampling(points[pool], cfg.candidates.n_seeds)]


def propose(points: torch.Tensor, normals: torch.Tensor, seeds: torch.Tensor,
            gripper: GripperModel, cfg: AntipodalConfig) -> list[CandidateGroup]:
    """Candidate groups of the enabled modes: single view (one group per seed) first, then
    pair (one group per contact pair found).

    Args:
        points: (V, 3) downsampled points, world frame, metres.
        normals: (V, 3) their unit normals, oriented outwards.
        seeds: (S,) int64 seed indices (``select_seeds``).
        gripper: gripper dimensions (the pair mode's opening).
        cfg: detector settings (``candidates``; ``contacts.clearance`` narrows the pairs).

    Returns:
        Up to two ``CandidateGroup``; a pair mode that finds no pair adds none.
    """
    c = cfg.candidates
    groups = []
    if c.single_view:
        # Closing axes start from the main axis of a patch the size of the gripper, so
        # that one of the turns lines up with a face's edges.
        nb = knn_indices(points[seeds], points, c.neighbourhood)
        tangent = pca_normals(points, nb)[0][:, :, 0]
        pos, rot, dep, _ = single_view_frames(points[seeds], normals[seeds], tangent,
                                              c.n_rotations, c.depths)
        groups.append(CandidateGroup(pos, rot, dep, nb))
    if c.pair:
        pos, rot, dep, mid = pair_frames(
            points, normals, seeds, min_distance=gripper.min_width + 0.002,
            max_distance=gripper.max_width - 2 * cfg.contacts.clearance,
            friction=c.pair_friction, n_approaches=c.n_approaches, depths=c.depths)
        if pos.shape[0]:
            groups.append(CandidateGroup(pos, rot, dep, knn_indices(mid, points,
                                                                    c.neighbourhood)))
    return groups
