"""Surface normals of point clouds by k-nearest-neighbour PCA, on torch tensors.

The normal of a point is the eigenvector of the smallest eigenvalue of its neighbourhood's
covariance; its sign is arbitrary until oriented (towards the camera for a single view, away
from the centroid for a closed cloud). Dense pairwise distances are used: RoI clouds have a few
thousand points, where one (N, N) distance matrix is faster than building a tree.
"""

from __future__ import annotations

import torch

_BLOCK = 2048  # query rows per distance block, bounding memory to (_BLOCK, N)


def knn_indices(queries: torch.Tensor, points: torch.Tensor, k: int) -> torch.Tensor:
    """Indices of the ``k`` nearest ``points`` of every query (the query itself included if
    it is one of the points).

    Args:
        queries: (Q, 3) query points, metres.
        points: (N, 3) points, metres, same frame.
        k: neighbours per query; clipped to N.

    Returns:
        (Q, min(k, N)) int64 indices into ``points``, nearest first.
    """
    if queries.ndim != 2 or queries.shape[1] != 3:
        raise ValueError(f"queries: expected shape (Q, 3), got {tuple(queries.shape)}")
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3), got {tuple(points.shape)}")
    if k < 1:
        raise ValueError(f"k: must be >= 1, got {k}")
    k = min(k, points.shape[0])
    out = []
    sq = (points * points).sum(1)
    for i in range(0, queries.shape[0], _BLOCK):
        q = queries[i:i + _BLOCK]
        # |q - p|^2 = |q|^2 - 2 q.p + |p|^2; |q|^2 is constant per row and does not change
        # the ranking, so it is left out.
        d2 = sq[None, :] - 2.0 * (q @ points.T)
        out.append(torch.topk(d2, k, dim=1, largest=False, sorted=True).indices)
    return torch.cat(out) if out else torch.zeros((0, k), dtype=torch.int64, device=points.device)


def pca_normals(points: torch.Tensor, neighbours: torch.Tensor) -> tuple[torch.Tensor,
                                                                           torch.Tensor]:
    """Unit normals and the local surface frame from neighbourhoods.

    Args:
        points: (N, 3) points, metres.
        neighbours: (Q, k) indices into ``points`` of each query's neighbourhood.

    Returns:
        frames: (Q, 3, 3) eigenvectors as columns, largest variance first: column 0 the
            main tangent direction, column 1 the second tangent, column 2 the (unoriented)
            normal.
        curvature: (Q,) surface variation lambda_min / (lambda_0 + lambda_1 + lambda_2),
            0 on a plane, 1/3 for isotropic noise.
    """
    nb = points[neighbours]                        # (Q, k, 3)
    centred = nb - nb.mean(dim=1, keepdim=True)
    cov = centred.transpose(1, 2) @ centred / neighbours.shape[1]
    evals, evecs = torch.linalg.eigh(cov)          # ascending eigenvalues
    frames = evecs.flip(-1)                        # columns: largest ... smallest
    curvature = evals[:, 0] / evals.sum(-1).clamp_min(1e-20)
    return frames, curvature


def orient_towards(normals: torch.Tensor, points: torch.Tensor,
                   viewpoint: torch.Tensor) -> torch.Tensor:
    """Flip normals so that each points towards ``viewpoint``.

    Args:
        normals: (N, 3) unit normals.
        points: (N, 3) their points, metres.
        viewpoint: (3,) e.g. the camera position, or (N, 3) one per point (the camera that
            observed it), same frame.

    Returns:
        (N, 3) normals with ``n . (viewpoint - p) >= 0``.
    """
    sign = torch.where(((viewpoint.expand_as(points) - points) * normals).sum(1) < 0, -1.0,
                       1.0)
    return normals * sign.to(normals.dtype)[:, None]


def voxel_neighbours(points: torch.Tensor, voxel: float, radius: int = 2) -> torch.Tensor:
    """Neighbours of voxel-downsampled points by hashing their voxel indices.

    After ``voxel_downsample`` there is one point per voxel, so the points within ``radius``
    voxels of a point are found by looking up the keys of the voxels around its own: no
    (N, N) distance matrix and no top-k (which dominate dense kNN on the CPU).

    Args:
        points: (N, 3) one point per voxel, metres.
        voxel: the voxel edge used to downsample, metres.
        radius: neighbourhood radius in voxels (offsets inside a ball of this radius).

    Returns:
        (N, B) int64 indices into ``points``; -1 marks an empty voxel. Column 0 is the point
        itself.
    """
    if voxel <= 0:
        raise ValueError(f"voxel: must be positive, got {voxel}")
    r = torch.arange(-radius, radius + 1, device=points.device)
    off = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    off = off[(off * off).sum(1) <= radius * radius + 0.5]
    off = off[torch.argsort((off * off).sum(1), stable=True)]      # (0, 0, 0) first
    idx = torch.floor(points / voxel).to(torch.int64)
    lo = idx.min(0).values - radius
    idx = idx - lo
    span = int(idx.max()) + radius + 1
    key = (idx[:, 0] * span + idx[:, 1]) * span + idx[:, 2]
    order = torch.argsort(key)
    sorted_key = key[order]
    nkey = (((idx[:, None, 0] + off[None, :, 0]) * span + idx[:, None, 1] + off[None, :, 1])
            * span + idx[:, None, 2] + off[None, :, 2])
    pos = torch.searchsorted(sorted_key, nkey).clamp_max(key.numel() - 1)
    found = sorted_key[pos] == nkey
    out = order[pos]
    out[~found] = -1
    return out


def masked_pca_normals(points: torch.Tensor, neighbours: torch.Tensor) -> tuple[torch.Tensor,
                                                                                  torch.Tensor]:
    """``pca_normals`` for neighbourhoods padded with -1 (as ``voxel_neighbours`` returns).

    Returns:
        frames: (N, 3, 3) eigenvector columns, largest variance first (column 2: normal).
        curvature: (N,) surface variation lambda_min / sum(lambda): ~0 on a plane, large on
            edges and corners, where the normal is a blend of the faces.
    """
    frames, evals, _ = masked_pca(points, neighbours)
    return frames, evals[:, 2] / evals.sum(-1).clamp_min(1e-20)


def masked_pca(points: torch.Tensor, neighbours: torch.Tensor) -> tuple[torch.Tensor,
                                                                         torch.Tensor,
                                                                         torch.Tensor]:
    """Principal axes of neighbourhoods padded with -1 (as ``voxel_neighbours`` returns).

    Args:
        points: (N, 3) points, metres.
        neighbours: (N, B) indices into ``points``, -1 for none.

    Returns:
        frames: (N, 3, 3) eigenvector columns, largest variance first (column 2: the
            unoriented normal).
        eigenvalues: (N, 3) the matching variances, largest first, square metres.
        counts: (N,) neighbours used (the point itself included).
    """
    w = (neighbours >= 0).to(points.dtype)                          # (N, B)
    nb = points[neighbours.clamp_min(0)]                            # (N, B, 3)
    cnt = w.sum(1)
    mean = (nb * w[..., None]).sum(1) / cnt[:, None]
    d = (nb - mean[:, None]) * w[..., None]
    cov = d.transpose(1, 2) @ d / cnt[:, None, None]
    evals, evecs = torch.linalg.eigh(cov)
    return evecs.flip(-1), evals.flip(-1), cnt


def estimate_normals(points: torch.Tensor, k: int = 16,
                     viewpoint: torch.Tensor | None = None) -> torch.Tensor:
    """Unit normals of every point of a cloud, oriented towards ``viewpoint`` if given, else
    away from the cloud's centroid.

    Args:
        points: (N, 3) points, metres.
        k: neighbourhood size (the point itself included).
        viewpoint: (3,) camera position in the points' frame, or None.

    Returns:
        (N, 3) unit normals.
    """
    frames, _ = pca_normals(points, knn_indices(points, points, k))
    n = frames[:, :, 2]
    if viewpoint is None:
        # Away from the centroid is towards a point mirrored through it.
        viewpoint = points.mean(0)
        return -orient_towards(n, points, viewpoint)
    return orient_towards(n, points, viewpoint)
