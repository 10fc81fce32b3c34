"""Point-cloud graph operations in plain torch: the few PyG / torch-cluster ops PointNet++ needs.

cgn-pytorch (``gamma.perception.cgn``) builds its PointNet++ from five ``torch_geometric.nn``
symbols, which in turn call torch-cluster's compiled kernels. This module provides them in
plain torch (CPU or GPU, no compiled extension), written from their documented semantics:

- ``fps``: farthest point sampling (``torch_geometric.nn.fps`` / ``torch_cluster.fps``).
- ``radius``: neighbours within a radius (``torch_geometric.nn.radius``).
- ``knn``: k nearest neighbours (``torch_geometric.nn.knn``), used by ``knn_interpolate``.
- ``knn_interpolate``: inverse squared distance interpolation of PointNet++'s feature
  propagation (``torch_geometric.nn.knn_interpolate``).
- ``global_max_pool``: per-cloud feature maximum (``torch_geometric.nn.global_max_pool``).
- ``PointNetConv``: the PointNet++ set layer (``torch_geometric.nn.conv.PointNetConv``).

Conventions shared by all functions: points are (N, D) float tensors (D = 3 for xyz, metres
in cgn-pytorch); ``batch`` vectors are (N,) int64 cloud indices, sorted ascending, None meaning
one cloud; an "assignment" is a (2, E) int64 tensor whose row 0 indexes the query points ``y``
and row 1 the searched points ``x``. Distances are Euclidean, computed as sums of squared
coordinate differences (no ``|a|^2 + |b|^2 - 2ab`` cancellation). Work is done in chunks of
query points so that no (M, N) matrix larger than about ``_CHUNK_ELEMENTS`` is formed.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

#: Upper bound on the elements of one chunk's (queries, points) distance matrix.
_CHUNK_ELEMENTS = 1 << 22

#: Smallest squared distance ``knn_interpolate`` divides by (PyG's guard for coincident points).
KNN_INTERPOLATE_MIN_SQ_DIST = 1e-16


def _check_points(x: Tensor, name: str) -> Tensor:
    if not isinstance(x, Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor, got {type(x).__name__}")
    if x.dim() == 1:
        x = x.view(-1, 1)
    if x.dim() != 2:
        raise ValueError(f"{name}: expected shape (N, D), got {tuple(x.shape)}")
    if not x.is_floating_point():
        raise TypeError(f"{name}: expected a floating point tensor, got {x.dtype}")
    return x


def _check_batch(batch: Tensor | None, n: int, device, name: str) -> Tensor:
    """(n,) int64 batch vector (zeros for None), checked sorted and non-negative."""
    if batch is None:
        return torch.zeros(n, dtype=torch.long, device=device)
    if not isinstance(batch, Tensor) or batch.dim() != 1 or batch.numel() != n:
        shape = tuple(batch.shape) if isinstance(batch, Tensor) else type(batch).__name__
        raise ValueError(f"{name}: expected a ({n},) tensor, got {shape}")
    if batch.is_floating_point() or batch.dtype == torch.bool:
        raise TypeError(f"{name}: expected an integer tensor, got {batch.dtype}")
    batch = batch.to(torch.long)
    if n and (batch.min() < 0 or (n > 1 and bool((batch[1:] < batch[:-1]).any()))):
        raise ValueError(f"{name}: must be non-negative and sorted ascending")
    return batch


def _chunk_rows(n_cols: int) -> int:
    return max(1, _CHUNK_ELEMENTS // max(1, n_cols))


def _sq_dist(y: Tensor, x: Tensor) -> Tensor:
    """(M, N) squared distances between rows of y (M, D) and x (N, D)."""
    d2 = (y[:, :1] - x[:, 0].unsqueeze(0)).square()
    for k in range(1, x.shape[1]):
        d2 += (y[:, k:k + 1] - x[:, k].unsqueeze(0)).square()
    return d2


def _fps_one(pts: Tensor, k: int, first: int) -> Tensor:
    """(k,) indices of farthest point sampling of one cloud ``pts`` (n, D) from ``first``."""
    cols = pts.t().contiguous()             # (D, n): one contiguous row per coordinate
    min_d2 = torch.full((pts.shape[0],), math.inf, dtype=pts.dtype, device=pts.device)
    d2, diff = torch.empty_like(min_d2), torch.empty_like(min_d2)
    picked = [first]
    for i in range(k):
        p = cols[:, picked[-1]].tolist()
        torch.sub(cols[0], p[0], out=d2).square_()
        for j in range(1, cols.shape[0]):
            torch.sub(cols[j], p[j], out=diff)
            d2.addcmul_(diff, diff)
        torch.minimum(min_d2, d2, out=min_d2)
        if i + 1 < k:
            picked.append(int(torch.argmax(min_d2)))
    return torch.tensor(picked, dtype=torch.long, device=pts.device)


def fps(src: Tensor, batch: Tensor | None = None, ratio: float | None = 0.5,
        random_start: bool = True, batch_size: int | None = None, *,
        num_samples: int | None = None, generator: torch.Generator | None = None) -> Tensor:
    """Farthest point sampling: iteratively the point farthest from those already picked.

    Per cloud of ``n`` points, ``k = ceil(n * ratio)`` points are picked (``num_samples``
    instead gives ``k = min(n, num_samples)``): the first at random (uniform over the cloud,
    from ``generator`` or torch's global generator) or, with ``random_start=False``, the cloud's
    first point; then each next one maximizes the distance to the nearest point already
    picked (the first such point on ties).

    Args:
        src: (N, D) points.
        batch: (N,) sorted cloud index of each point, or None for one cloud.
        ratio: sampling ratio in (0, 1]. ``n * ratio`` is rounded up, but a product within
            1e-6 of an integer counts as that integer (``2048 / n * n`` gives 2048).
        random_start: start from a random point (True, PyG's default) or the first.
        batch_size: accepted for API compatibility (the number of clouds), not needed.
        num_samples: points per cloud instead of a ratio.
        generator: random generator for the start points.

    Returns:
        (sum of k,) int64 indices into ``src``, cloud by cloud, each cloud's in picking order.
    """
    src = _check_points(src, "src")
    n_total = src.shape[0]
    batch = _check_batch(batch, n_total, src.device, "batch")
    if num_samples is None:
        if ratio is None or not (0.0 < float(ratio) <= 1.0):
            raise ValueError(f"ratio: expected a number in (0, 1], got {ratio!r}")
    elif isinstance(num_samples, bool) or int(num_samples) != num_samples or num_samples < 1:
        raise ValueError(f"num_samples: expected an integer >= 1, got {num_samples!r}")
    if n_total == 0:
        return torch.zeros(0, dtype=torch.long, device=src.device)
    counts = torch.bincount(batch)
    starts = torch.cumsum(counts, 0) - counts
    out = []
    for start, n in zip(starts.tolist(), counts.tolist()):
        if n == 0:
            continue
        if num_samples is None:
            k = min(n, max(1, math.ceil(n * float(ratio) - 1e-6)))
        else:
            k = min(n, int(num_samples))
        pts = src[start:start + n]
        first = int(torch.randint(n, (1,), generator=generator)) if random_start else 0
        out.append(_fps_one(pts, k, first) + start)
    return torch.cat(out)


def radius(x: Tensor, y: Tensor, r: float, batch_x: Tensor | None = None,
           batch_y: Tensor | None = None, max_num_neighbors: int = 32, num_workers: int = 1,
           batch_size: int | None = None) -> Tensor:
    """For each point of ``y``, the points of ``x`` in the same cloud closer than ``r``.

    A pair counts when its distance is strictly less than ``r``. When more than
    ``max_num_neighbors`` points qualify, the ones with the smallest indices in ``x`` are kept
    (as torch-cluster's GPU kernel does; PyG's documentation leaves the choice open, so shuffle
    ``x`` first for an unbiased subset).

    Args:
        x: (N, D) searched points.
        y: (M, D) query points (centres).
        r: radius, same unit as the points, > 0.
        batch_x, batch_y: (N,), (M,) sorted cloud indices, or None for one cloud.
        max_num_neighbors: at most this many neighbours per query point (>= 1).
        num_workers, batch_size: accepted for API compatibility, not used.

    Returns:
        (2, E) int64 assignment: row 0 indexes ``y``, row 1 ``x``; sorted by row 0, then by
        row 1 (so each query point's neighbours are in index order).
    """
    x, y = _check_points(x, "x"), _check_points(y, "y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x, y: different point dimensions {x.shape[1]} and {y.shape[1]}")
    if not (float(r) > 0 and math.isfinite(float(r))):
        raise ValueError(f"r: expected a positive finite radius, got {r!r}")
    if isinstance(max_num_neighbors, bool) or int(max_num_neighbors) != max_num_neighbors \
            or max_num_neighbors < 1:
        raise ValueError(f"max_num_neighbors: expected an integer >= 1, got "
                         f"{max_num_neighbors!r}")
    bx = _check_batch(batch_x, x.shape[0], x.device, "batch_x")
    by = _check_batch(batch_y, y.shape[0], y.device, "batch_y")
    r2 = float(r) ** 2
    batched = batch_x is not None or batch_y is not None
    rows, cols = [], []
    for q in _spatial_groups(y, x.shape[0]):
        yq = y[q]
        # Candidates: the points of x in the group's bounding box grown by r (ascending).
        lo, hi = yq.min(0).values - float(r), yq.max(0).values + float(r)
        inside = ((x >= lo) & (x <= hi)).all(1)
        if batched:
            bq = by[q]
            inside &= (bx >= bq.min()) & (bx <= bq.max())
        cand = inside.nonzero().squeeze(1)
        if cand.numel() == 0:
            continue
        mask = _sq_dist(yq, x[cand]) < r2
        if batched:
            mask &= bq.unsqueeze(1) == bx[cand].unsqueeze(0)
        # Rank of each qualifying point among its row's qualifying points, in index order.
        mask &= torch.cumsum(mask, dim=1, dtype=torch.int32) <= int(max_num_neighbors)
        row, col = mask.nonzero(as_tuple=True)
        rows.append(q[row])
        cols.append(cand[col])
    if not rows:
        return torch.zeros((2, 0), dtype=torch.long, device=x.device)
    rows, cols = torch.cat(rows), torch.cat(cols)
    # Each query point lies in one group, its columns already ascending: a stable sort by row
    # gives the (row, column) order.
    rows, order = torch.sort(rows, stable=True)
    return torch.stack([rows, cols[order]])


def _spatial_groups(y: Tensor, n_x: int, group_size: int = 64) -> list[Tensor]:
    """Index tensors partitioning the rows of ``y`` into spatially compact groups.

    One group when the whole (M, n_x) distance matrix is small; otherwise median splits along
    the widest axis until groups have at most ``group_size`` rows (a k-d tree's leaves), so
    that each group's bounding box, and with it the candidate points, stays small.
    """
    m = y.shape[0]
    if m * max(1, n_x) <= _CHUNK_ELEMENTS or m <= group_size:
        return [torch.arange(m, device=y.device)]
    out, todo = [], [torch.arange(m, device=y.device)]
    while todo:
        q = todo.pop()
        if q.numel() <= group_size:
            out.append(q)
            continue
        pts = y[q]
        axis = int(torch.argmax(pts.max(0).values - pts.min(0).values))
        order = torch.argsort(pts[:, axis], stable=True)
        half = q.numel() // 2
        todo.extend([q[order[:half]], q[order[half:]]])
    return out


def knn(x: Tensor, y: Tensor, k: int, batch_x: Tensor | None = None,
        batch_y: Tensor | None = None, cosine: bool = False, num_workers: int = 1,
        batch_size: int | None = None) -> Tensor:
    """For each point of ``y``, its ``k`` nearest points of ``x`` in the same cloud.

    A query point whose cloud has fewer than ``k`` points of ``x`` gets all of them.

    Args:
        x: (N, D) searched points.
        y: (M, D) query points.
        k: number of neighbours (>= 1).
        batch_x, batch_y: (N,), (M,) sorted cloud indices, or None for one cloud.
        cosine: not supported (Euclidean only); True raises.
        num_workers, batch_size: accepted for API compatibility, not used.

    Returns:
        (2, E) int64 assignment: row 0 indexes ``y``, row 1 ``x``; sorted by row 0, each
        query point's neighbours nearest first (ties in any order).
    """
    if cosine:
        raise NotImplementedError("knn: only the Euclidean distance is implemented")
    x, y = _check_points(x, "x"), _check_points(y, "y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x, y: different point dimensions {x.shape[1]} and {y.shape[1]}")
    if isinstance(k, bool) or int(k) != k or k < 1:
        raise ValueError(f"k: expected an integer >= 1, got {k!r}")
    bx = _check_batch(batch_x, x.shape[0], x.device, "batch_x")
    by = _check_batch(batch_y, y.shape[0], y.device, "batch_y")
    kk = min(int(k), x.shape[0])
    if kk == 0 or y.shape[0] == 0:
        return torch.zeros((2, 0), dtype=torch.long, device=x.device)
    rows, cols = [], []
    step = _chunk_rows(x.shape[0])
    for s in range(0, y.shape[0], step):
        d2 = _sq_dist(y[s:s + step], x)
        other = by[s:s + step].unsqueeze(1) != bx.unsqueeze(0)
        d2 = d2.masked_fill(other, math.inf)
        dist, col = torch.topk(d2, kk, dim=1, largest=False, sorted=True)
        keep = torch.isfinite(dist)
        row = torch.arange(s, s + d2.shape[0], device=x.device).unsqueeze(1).expand_as(col)
        rows.append(row[keep])
        cols.append(col[keep])
    return torch.stack([torch.cat(rows), torch.cat(cols)])


def knn_interpolate(x: Tensor, pos_x: Tensor, pos_y: Tensor, batch_x: Tensor | None = None,
                    batch_y: Tensor | None = None, k: int = 3, num_workers: int = 1) -> Tensor:
    """Features at ``pos_y`` from the ``k`` nearest ``pos_x`` (PointNet++ feature propagation).

    ``f(y) = sum_i w_i f(x_i) / sum_i w_i`` over the ``k`` nearest points ``x_i`` of ``y`` in
    its cloud, ``w_i = 1 / max(|p(y) - p(x_i)|^2, 1e-16)``; a point coinciding with some
    ``x_i`` thus gets (to ~1e-12 relative) that point's features.

    Args:
        x: (N, F) features at ``pos_x``.
        pos_x: (N, D) positions of the known features.
        pos_y: (M, D) positions to interpolate at.
        batch_x, batch_y: (N,), (M,) sorted cloud indices, or None for one cloud.
        k: number of neighbours (>= 1).
        num_workers: accepted for API compatibility, not used.

    Returns:
        (M, F) interpolated features (zeros for a query point whose cloud has no ``pos_x``).
    """
    pos_x, pos_y = _check_points(pos_x, "pos_x"), _check_points(pos_y, "pos_y")
    if x.dim() != 2 or x.shape[0] != pos_x.shape[0]:
        raise ValueError(f"x: expected shape ({pos_x.shape[0]}, F), got {tuple(x.shape)}")
    with torch.no_grad():
        yi, xi = knn(pos_x, pos_y, k, batch_x, batch_y)
        d2 = (pos_x[xi] - pos_y[yi]).square().sum(-1, keepdim=True)
        w = 1.0 / d2.clamp_min(KNN_INTERPOLATE_MIN_SQ_DIST)
    num = torch.zeros((pos_y.shape[0], x.shape[1]), dtype=x.dtype, device=x.device)
    num.index_add_(0, yi, x[xi] * w.to(x.dtype))
    den = torch.zeros((pos_y.shape[0], 1), dtype=x.dtype, device=x.device)
    den.index_add_(0, yi, w.to(x.dtype))
    return num / den.clamp_min(torch.finfo(x.dtype).tiny)


def _scatter_max(src: Tensor, index: Tensor, size: int) -> Tensor:
    """(size, F) row-wise maximum of ``src`` rows grouped by ``index``; 0 for empty groups."""
    out = torch.zeros((size, src.shape[1]), dtype=src.dtype, device=src.device)
    if src.shape[0] == 0:
        return out
    idx = index.view(-1, 1).expand_as(src)
    return out.scatter_reduce(0, idx, src, reduce="amax", include_self=False)


def global_max_pool(x: Tensor, batch: Tensor | None, size: int | None = None) -> Tensor:
    """Per-cloud maximum of each feature.

    Args:
        x: (N, F) features.
        batch: (N,) cloud index of each row (need not be sorted here), or None for one cloud.
        size: number of clouds B (default ``batch.max() + 1``).

    Returns:
        (B, F) maxima; a cloud without rows gets zeros. With ``batch=None``: (1, F).
    """
    if x.dim() != 2:
        raise ValueError(f"x: expected shape (N, F), got {tuple(x.shape)}")
    if batch is None:
        return x.max(dim=0, keepdim=True).values
    if batch.dim() != 1 or batch.numel() != x.shape[0]:
        raise ValueError(f"batch: expected a ({x.shape[0]},) tensor, got {tuple(batch.shape)}")
    batch = batch.to(torch.long)
    if size is None:
        size = int(batch.max()) + 1 if batch.numel() else 0
    return _scatter_max(x, batch, int(size))


class PointNetConv(torch.nn.Module):
    """The PointNet++ set layer: ``x'_i = g(max_{j in N(i)} h([x_j, p_j - p_i]))``.

    Same parameters (``local_nn``, ``global_nn``), state-dict keys and forward signature as
    ``torch_geometric.nn.conv.PointNetConv`` (PyG 2.x), so its trained weights load as is.

    ``forward(x, pos, edge_index)``: ``x`` (N_src, F) source features, a (source, target)
    pair (only the source part is used) or None; ``pos`` (N, D) positions or a
    (source (N_src, D), target (N_dst, D)) pair; ``edge_index`` (2, E) int64, row 0 the
    source point j, row 1 the target point i. The message of edge j -> i is the source
    features followed by the relative position, ``[x_j, p_j - p_i]`` (just ``p_j - p_i``
    without features); messages are reduced by an element-wise maximum per target; a target
    without edges gets zeros (before ``global_nn``). Returns (N_dst, F_out).

    ``add_self_loops`` (True, PyG's default) reproduces PyG's rule exactly, also for the
    bipartite (source, target) case that PointNet++'s set abstraction uses: edges whose two
    indices are equal are removed, then the edges ``i -> i`` for ``i < min(N_src, N_dst)``
    are added. With distinct source and target sets this pairs target ``i`` with *source
    point* ``i``, not with itself; networks trained with PyG (cgn-pytorch's) learned with
    that extra neighbour, so it is kept for fidelity.
    """

    def __init__(self, local_nn: torch.nn.Module | None = None,
                 global_nn: torch.nn.Module | None = None, add_self_loops: bool = True,
                 **kwargs):
        super().__init__()
        aggr = kwargs.pop("aggr", "max")
        if aggr != "max":
            raise NotImplementedError(f"PointNetConv: only aggr='max' is implemented, got "
                                      f"{aggr!r}")
        if kwargs:
            raise TypeError(f"PointNetConv: unexpected arguments {sorted(kwargs)}")
        self.local_nn = local_nn
        self.global_nn = global_nn
        self.add_self_loops = add_self_loops

    def forward(self, x, pos, edge_index: Tensor) -> Tensor:
        x_src = x[0] if isinstance(x, tuple) else x
        pos_src, pos_dst = pos if isinstance(pos, tuple) else (pos, pos)
        pos_src, pos_dst = _check_points(pos_src, "pos"), _check_points(pos_dst, "pos")
        if not isinstance(edge_index, Tensor) or edge_index.dim() != 2 \
                or edge_index.shape[0] != 2:
            raise ValueError("edge_index: expected a (2, E) integer tensor")
        src, dst = edge_index[0].to(torch.long), edge_index[1].to(torch.long)
        if self.add_self_loops:
            keep = src != dst
            loops = torch.arange(min(pos_src.shape[0], pos_dst.shape[0]), device=src.device)
            src = torch.cat([src[keep], loops])
            dst = torch.cat([dst[keep], loops])
        msg = pos_src[src] - pos_dst[dst]
        if x_src is not None:
            msg = torch.cat([x_src[src], msg], dim=1)
        if self.local_nn is not None:
            msg = self.local_nn(msg)
        out = _scatter_max(msg, dst, pos_dst.shape[0])
        if self.global_nn is not None:
            out = self.global_nn(out)
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(local_nn={self.local_nn}, global_nn={self.global_nn})"
