"""A plain per-grasp Python implementation of the same fusion algorithm.

It is deliberately written without numpy in the inner loop: it is the baseline of
``benchmarks/fusion.py`` and an independent oracle for the tests, which check that the numba
map produces the same fused grasps. Do not use it for real work.
"""

from __future__ import annotations

import math

from gamma.fusion.config import FusionConfig
from gamma.grasps import GraspSet
from gamma.grasps.grasp_set import MAX_SCORE


def _closeness(a, b, symmetric):
    d = abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3])
    if symmetric:
        df = abs(-a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2])
        if df > d:
            return df, True
    return d, False


def _flip(q):
    return [-q[1], q[0], q[3], -q[2]]


def _slerp(q0, q1, w):
    d = sum(x * y for x, y in zip(q0, q1))
    if d < 0:
        q1 = [-x for x in q1]
        d = -d
    theta = math.acos(min(d, 1.0))
    st = math.sin(theta)
    if st < 1e-6:
        c0, c1 = 1.0 - w, w
    else:
        c0, c1 = math.sin((1.0 - w) * theta) / st, math.sin(w * theta) / st
    q = [c0 * x + c1 * y for x, y in zip(q0, q1)]
    n = math.sqrt(sum(x * x for x in q))
    return [x / n for x in q]


class _Grasp:
    __slots__ = ("frame", "key", "members", "p", "q", "s", "support")

    def __init__(self, q, p, s, frame, key):
        self.q, self.p, self.s = q, p, s
        self.support, self.members, self.frame, self.key = 1, 1, frame, key


class ReferenceGraspFusion:
    """Dict-of-lists fusion map with the semantics of ``GraspFusion`` (widths not tracked)."""

    def __init__(self, config: FusionConfig, center):
        self.config = config
        self.center = [float(c) for c in center]
        self.voxels: dict[tuple[int, int, int], list[_Grasp]] = {}
        self.frame = 0
        self.out_of_grid = 0

    def _merge(self, g: _Grasp, q, p, s, flip):
        if flip:
            q = _flip(q)
        total = g.s + s
        w = s / total if total > 0 else 0.5
        g.p = [(1 - w) * a + w * b for a, b in zip(g.p, p)]
        g.q = _slerp(g.q, q, w)
        g.s = min(total, MAX_SCORE)  # the numba map's saturation

    def update(self, grasps: GraspSet) -> None:
        if len(grasps) == 0:
            return
        cfg = self.config
        cos_half = math.cos(cfg.angle_threshold / 2)
        half = cfg.grid_size // 2
        self.frame += 1
        for q, p, s in zip(grasps.quaternions.tolist(), grasps.positions.tolist(),
                           grasps.scores.tolist()):
            key = tuple(math.floor((p[k] - self.center[k]) / cfg.voxel_size) + half
                        for k in range(3))
            if any(i < 0 or i >= cfg.grid_size for i in key):
                self.out_of_grid += 1
                continue
            voxel = self.voxels.setdefault(key, [])
            best, best_c, best_flip = None, -1.0, False
            for g in voxel:  # newest first, as the numba map's linked lists
                c, fl = _closeness(g.q, q, cfg.symmetric)
                if c > best_c:
                    best, best_c, best_flip = g, c, fl
            if best is None or best_c <= cos_half:
                voxel.insert(0, _Grasp(q, p, s, self.frame, key))
                continue
            self._merge(best, q, p, s, best_flip)
            best.members += 1
            if best.frame != self.frame:
                best.support += 1
                best.frame = self.frame
            while True:
                other, other_c, other_flip = None, -1.0, False
                for g in voxel:
                    if g is not best:
                        c, fl = _closeness(g.q, best.q, cfg.symmetric)
                        if c > other_c:
                            other, other_c, other_flip = g, c, fl
                if other is None or other_c <= cos_half:
                    break
                self._merge(best, other.q, other.p, other.s, other_flip)
                best.members += other.members
                best.support = max(best.support, other.support)
                best.frame = max(best.frame, other.frame)
                voxel.remove(other)

    def _all(self) -> list[_Grasp]:
        return [g for voxel in self.voxels.values() for g in voxel]

    def _valid(self) -> list[_Grasp]:
        cfg = self.config
        cos_half = math.cos(min(cfg.cluster_angle_factor * cfg.angle_threshold, math.pi) / 2)
        cand = [g for g in self._all() if g.support >= cfg.min_support]
        parent = list(range(len(cand)))

        def find(i):
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        by_voxel: dict[tuple[int, int, int], list[int]] = {}
        for i, g in enumerate(cand):
            by_voxel.setdefault(g.key, []).append(i)
        offsets = [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)]
        for i, a in enumerate(cand):
            for dx, dy, dz in offsets:
                for j in by_voxel.get((a.key[0] + dx, a.key[1] + dy, a.key[2] + dz), ()):
                    if j > i and _closeness(a.q, cand[j].q, cfg.symmetric)[0] > cos_half:
                        parent[find(i)] = find(j)
        sizes: dict[int, int] = {}
        for i in range(len(cand)):
            sizes[find(i)] = sizes.get(find(i), 0) + 1
        return [g for i, g in enumerate(cand) if sizes[find(i)] >= cfg.min_cluster_size]

    @staticmethod
    def _as_set(grasps: list[_Grasp]) -> GraspSet:
        if not grasps:
            return GraspSet.empty()
        return GraspSet([g.q for g in grasps], [g.p for g in grasps], [g.s for g in grasps],
                        support=[g.support for g in grasps])

    def all(self) -> GraspSet:
        return self._as_set(self._all())

    def valid(self) -> GraspSet:
        return self._as_set(self._valid())
