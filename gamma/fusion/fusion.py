"""The online grasp fusion module (Sec. IV-B): one map (``GraspFusion``) or E independent maps
updated in one call (``BatchedGraspFusion``, one map per parallel environment).

Positions are world-frame metres, quaternions (w, x, y, z) with the GraspNet axes (x approach,
y closing, z height). Fused scores are sums of the merged predictions' scores (Eq. (3)), so
they grow with every merge; ``FusionSummary.score_sum`` reports them literally for r_go of
Eq. (6), and ``FusionConfig.dgg_score`` says which score weights D_gg of Eq. (7).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gamma.fusion import kernels
from gamma.fusion.config import FusionConfig
from gamma.grasps import GraspSet

_HASH_INITIAL = 64


@dataclass(frozen=True)
class FusionSummary:
    """Graspability summary of E maps (the inputs of the reward r_go, Eq. (6)).

    Attributes:
        n_valid: (E,) int64 number of valid fused grasps.
        score_sum: (E,) float64 sum of the valid grasps' fused scores.
        n_fused: (E,) int64 number of fused grasps, valid or not.
        mean_score_sum: (E,) float64 sum over the valid grasps of their mean score (fused score
            over the number of merged predictions, in the detector's [0, 1] range): grows with
            the number and quality of valid grasps, not with how often each was re-observed.
    """

    n_valid: np.ndarray
    score_sum: np.ndarray
    n_fused: np.ndarray
    mean_score_sum: np.ndarray


@dataclass(frozen=True)
class UpdateStats:
    """What one update did, per map: (E,) int64 arrays (scalars for ``GraspFusion``).

    Attributes:
        n_input: predictions received.
        n_added: predictions stored as new fused grasps.
        n_merged: predictions merged into an existing fused grasp.
        n_remerged: fused grasps absorbed by the recursive re-merge.
        n_out_of_grid: predictions dropped because they fell outside the grid.
    """

    n_input: np.ndarray
    n_added: np.ndarray
    n_merged: np.ndarray
    n_remerged: np.ndarray
    n_out_of_grid: np.ndarray


def _check_centers(centers, n_envs=None) -> np.ndarray:
    c = np.array(centers, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 3 or (n_envs is not None and c.shape[0] != n_envs):
        want = f"({n_envs}, 3)" if n_envs is not None else "(E, 3)"
        raise ValueError(f"centers: expected shape {want}, got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("centers: must be finite")
    return c


class BatchedGraspFusion:
    """E independent fusion maps, each a 64^3 grid of 3 cm voxels centred at its p_goal.

    Args:
        config: FusionConfig (the same for every map).
        centers: (E, 3) world-frame grid centres (p_goal of each environment), metres.

    All maps share one slab capacity and one hash-table size, both doubled when any map needs
    more, so memory follows the fullest map (see ``memory_bytes``).
    """

    def __init__(self, config: FusionConfig | None = None, centers=None):
        self.config = config if config is not None else FusionConfig()
        if centers is None:
            raise ValueError("centers: required, shape (E, 3)")
        self._centers = _check_centers(centers)
        if self._centers.shape[0] < 1:
            raise ValueError("centers: need at least one map")
        E = self.n_envs
        C = self.config.initial_capacity
        self._q = np.zeros((E, C, 4))
        self._p = np.zeros((E, C, 3))
        self._s = np.zeros((E, C))
        self._width = np.zeros((E, C))
        self._support = np.zeros((E, C), dtype=np.int64)
        self._members = np.zeros((E, C), dtype=np.int64)
        self._last_frame = np.zeros((E, C), dtype=np.int64)
        self._vkey = np.zeros((E, C), dtype=np.int64)
        self._nxt = np.zeros((E, C), dtype=np.int64)
        self._count = np.zeros(E, dtype=np.int64)
        self._hkeys = np.full((E, _HASH_INITIAL), -1, dtype=np.int64)
        self._hheads = np.full((E, _HASH_INITIAL), -1, dtype=np.int64)
        self._hcount = np.zeros(E, dtype=np.int64)
        self._frame = np.zeros(E, dtype=np.int64)
        self._has_widths = np.ones(E, dtype=bool)
        self._out_of_grid = np.zeros(E, dtype=np.int64)
        self._valid = np.zeros((E, C), dtype=bool)
        self._dirty = np.ones(E, dtype=bool)

    # -- properties -------------------------------------------------------------------------

    @property
    def n_envs(self) -> int:
        """Number of maps E."""
        return self._centers.shape[0]

    @property
    def centers(self) -> np.ndarray:
        """(E, 3) grid centres, world frame, metres (a copy)."""
        return self._centers.copy()

    @property
    def counts(self) -> np.ndarray:
        """(E,) number of fused grasps per map (a copy)."""
        return self._count.copy()

    @property
    def frames(self) -> np.ndarray:
        """(E,) number of non-empty updates (frames) since the last reset: changes whenever a
        map may have changed."""
        return self._frame.copy()

    @property
    def out_of_grid(self) -> np.ndarray:
        """(E,) predictions dropped since the last reset because they fell outside the grid."""
        return self._out_of_grid.copy()

    def memory_bytes(self) -> int:
        """Bytes held by the map arrays (all maps)."""
        return sum(a.nbytes for a in (
            self._q, self._p, self._s, self._width, self._support, self._members,
            self._last_frame, self._vkey, self._nxt, self._hkeys, self._hheads, self._valid))

    # -- updates ----------------------------------------------------------------------------

    def update(self, grasps: Sequence[GraspSet | None]) -> UpdateStats:
        """Fuse one frame of predictions into every map.

        Args:
            grasps: E GraspSets (world frame) or None for maps with no prediction this frame.

        Returns:
            UpdateStats with (E,) arrays.
        """
        if len(grasps) != self.n_envs:
            raise ValueError(f"grasps: expected {self.n_envs} entries, got {len(grasps)}")
        sets = [g if g is not None else GraspSet.empty() for g in grasps]
        for k, g in enumerate(sets):
            if not isinstance(g, GraspSet):
                raise ValueError(f"grasps[{k}]: expected a GraspSet or None, got {type(g)}")
        lengths = np.array([len(g) for g in sets], dtype=np.int64)
        if lengths.sum() == 0:
            return self._stats(lengths, np.zeros((self.n_envs, 4), dtype=np.int64))
        env = np.repeat(np.arange(self.n_envs), lengths)
        nonempty = [g for g in sets if len(g)]
        q = np.concatenate([g.quaternions for g in nonempty])
        p = np.concatenate([g.positions for g in nonempty])
        s = np.concatenate([g.scores for g in nonempty])
        has_w = np.array([g.widths is not None for g in sets])
        w = np.concatenate([g.widths if g.widths is not None else np.zeros(len(g))
                            for g in nonempty])
        self._has_widths &= has_w | (lengths == 0)
        return self._insert(env, q, p, s, w, lengths)

    def update_arrays(self, env, quaternions, positions, scores, widths=None) -> UpdateStats:
        """Fuse one frame given as flat arrays (the fast path for many environments).

        Args:
            env: (M,) int map index of each prediction, in [0, E).
            quaternions: (M, 4) (w, x, y, z), any non-zero norm (normalized here).
            positions: (M, 3) world frame, metres.
            scores: (M,) non-negative.
            widths: (M,) metres, or None.

        Returns:
            UpdateStats with (E,) arrays.

        Raises:
            ValueError: on mismatched shapes, non-finite values, zero-norm quaternions,
                negative scores or an env index out of range; the maps are left untouched.
        """
        env = np.asarray(env)
        if env.ndim != 1 or (env.size and not np.issubdtype(env.dtype, np.integer)):
            raise ValueError(f"env: expected (M,) integers, got {env.dtype} {env.shape}")
        env = env.astype(np.int64)
        m = env.shape[0]
        if m and (env.min() < 0 or env.max() >= self.n_envs):
            raise ValueError(f"env: indices must be in [0, {self.n_envs})")
        g = GraspSet(quaternions, positions, scores, widths=widths)  # validates shapes & values
        if len(g) != m:
            raise ValueError(f"quaternions: expected {m} rows to match env, got {len(g)}")
        lengths = np.bincount(env, minlength=self.n_envs).astype(np.int64)
        if m == 0:
            return self._stats(lengths, np.zeros((self.n_envs, 4), dtype=np.int64))
        if widths is None:
            self._has_widths &= lengths == 0
        w = g.widths if g.widths is not None else np.zeros(m)
        return self._insert(env, g.quaternions, g.positions, g.scores, w, lengths)

    def _insert(self, env, q, p, s, w, lengths) -> UpdateStats:
        touched = lengths > 0
        self._frame[touched] += 1
        stats = np.zeros((self.n_envs, 4), dtype=np.int64)
        cfg = self.config
        start = 0
        while True:
            start, status = kernels.insert_grasps(
                self._q, self._p, self._s, self._width, self._support, self._members,
                self._last_frame, self._vkey, self._nxt, self._count,
                self._hkeys, self._hheads, self._hcount, self._centers, self._frame,
                env, q, p, s, w, start,
                cfg.voxel_size, cfg.grid_size, cfg.angle_threshold, cfg.symmetric, stats)
            if status == kernels.STATUS_DONE:
                break
            if status == kernels.STATUS_GROW_GRASPS:
                self._grow_grasps()
            else:
                self._grow_hash()
        self._out_of_grid += stats[:, 0]
        self._dirty |= touched
        return self._stats(lengths, stats)

    def _stats(self, lengths, stats) -> UpdateStats:
        return UpdateStats(n_input=lengths, n_added=stats[:, 1], n_merged=stats[:, 2],
                           n_remerged=stats[:, 3], n_out_of_grid=stats[:, 0])

    def _grow_grasps(self):
        def grow(a):
            out = np.zeros((a.shape[0], 2 * a.shape[1], *a.shape[2:]), dtype=a.dtype)
            out[:, : a.shape[1]] = a
            return out

        for name in ("_q", "_p", "_s", "_width", "_support", "_members", "_last_frame",
                     "_vkey", "_nxt", "_valid"):
            setattr(self, name, grow(getattr(self, name)))

    def _grow_hash(self):
        size = 2 * self._hkeys.shape[1]
        keys = np.full((self.n_envs, size), -1, dtype=np.int64)
        heads = np.full((self.n_envs, size), -1, dtype=np.int64)
        kernels.rehash(self._hkeys, self._hheads, keys, heads)
        self._hkeys, self._hheads = keys, heads

    def reset(self, env_ids=None, centers=None) -> None:
        """Empty some maps for a new episode, optionally moving their grid centres.

        Args:
            env_ids: (K,) map indices, or None for all maps.
            centers: (K, 3) new world-frame centres (p_goal), or None to keep them.
        """
        ids = np.arange(self.n_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        if ids.ndim != 1 or (ids.size and (ids.min() < 0 or ids.max() >= self.n_envs)):
            raise ValueError(f"env_ids: expected indices in [0, {self.n_envs})")
        if centers is not None:
            self._centers[ids] = _check_centers(centers, len(ids))
        self._count[ids] = 0
        self._hkeys[ids] = -1
        self._hheads[ids] = -1
        self._hcount[ids] = 0
        self._frame[ids] = 0
        self._has_widths[ids] = True
        self._out_of_grid[ids] = 0
        self._dirty[ids] = True

    # -- outputs ----------------------------------------------------------------------------

    def valid_mask(self) -> np.ndarray:
        """(E, C) bool copy: entry [e, i] tells whether fused grasp i of map e is valid (only
        the first ``counts[e]`` entries of a row are meaningful)."""
        return self._valid_mask().copy()

    def _valid_mask(self) -> np.ndarray:
        """The cached validity mask, recomputed for the maps updated since the last call."""
        dirty = np.flatnonzero(self._dirty)
        if dirty.size:
            cfg = self.config
            cos_half = math.cos(min(cfg.cluster_angle_factor * cfg.angle_threshold, math.pi) / 2)
            self._valid[dirty] = False
            kernels.valid_masks(self._q, self._support, self._vkey, self._count,
                                self._hkeys, dirty, cfg.grid_size, cos_half,
                                cfg.symmetric, cfg.min_support, cfg.min_cluster_size,
                                self._valid)
            self._dirty[dirty] = False
        return self._valid

    def summary(self) -> FusionSummary:
        """Per-map number of valid grasps and their fused score sum (r_go of Eq. (6))."""
        valid = self._valid_mask()
        n_valid = valid.sum(axis=1).astype(np.int64)
        score_sum = np.where(valid, self._s, 0.0).sum(axis=1)
        mean_sum = np.where(valid, self.mean_scores(), 0.0).sum(axis=1)
        return FusionSummary(n_valid=n_valid, score_sum=score_sum, n_fused=self._count.copy(),
                             mean_score_sum=mean_sum)

    def grasps(self, env: int, *, valid_only: bool = True) -> GraspSet:
        """Fused grasps of one map as a GraspSet (world frame).

        Scores are the fused (summed) scores, ``support`` the distinct frames; widths are
        present when every prediction fused since the last reset carried one.
        """
        if not 0 <= env < self.n_envs:
            raise ValueError(f"env: expected an index in [0, {self.n_envs}), got {env}")
        n = self._count[env]
        sel = np.flatnonzero(self._valid_mask()[env, :n]) if valid_only else np.arange(n)
        return GraspSet(self._q[env, sel], self._p[env, sel], self._s[env, sel],
                        widths=self._width[env, sel] if self._has_widths[env] else None,
                        support=self._support[env, sel])

    def mean_scores(self) -> np.ndarray:
        """(E, C) fused score divided by the number of merged predictions (0 past counts[e])."""
        return self._s / np.maximum(self._members, 1)

    def distance_to_grasps(self, gripper_q, gripper_p) -> np.ndarray:
        """D_gg of Eq. (7) for each map.

        Args:
            gripper_q: (E, 4) gripper orientations (w, x, y, z), GraspNet axes, world frame.
            gripper_p: (E, 3) gripper grasp-point positions, world frame, metres.

        Returns:
            (E,) min over valid grasps of exp(-s) (beta1 |p_grip - p| + beta2 theta); theta in
            radians (symmetric about the approach axis if ``config.symmetric``), s as chosen by
            ``config.dgg_score``. +inf for maps with no valid grasp.
        """
        gq = GraspSet(gripper_q, gripper_p, np.zeros(len(np.asarray(gripper_q).reshape(-1, 4))))
        if len(gq) != self.n_envs:
            raise ValueError(f"gripper_q: expected shape ({self.n_envs}, 4), got "
                             f"{np.shape(gripper_q)}")
        cfg = self.config
        score = self._s if cfg.dgg_score == "fused" else self.mean_scores()
        out = np.empty(self.n_envs)
        kernels.distance_to_grasps(self._q, self._p, score, self._valid_mask(), self._count,
                                   gq.quaternions, gq.positions, cfg.beta1, cfg.beta2,
                                   cfg.symmetric, out)
        return out


class GraspFusion:
    """One online grasp fusion map (Sec. IV-B), centred at the target's p_goal.

    Args:
        config: FusionConfig; ``FusionConfig.paper()`` for the paper's method literally.
        center: (3,) world-frame p_goal, metres.

    Example:
        >>> fusion = GraspFusion(FusionConfig(), center=p_goal)
        >>> fusion.update(GraspSet(quaternions=q, positions=p, scores=s))
        >>> valid = fusion.valid()
    """

    def __init__(self, config: FusionConfig | None = None, center=None):
        c = None if center is None else np.asarray(center, dtype=np.float64)
        if c is None or c.shape != (3,):
            raise ValueError(f"center: expected shape (3,), got {None if c is None else c.shape}")
        self._maps = BatchedGraspFusion(config, c[None])

    @property
    def config(self) -> FusionConfig:
        return self._maps.config

    @property
    def center(self) -> np.ndarray:
        """(3,) grid centre, world frame, metres."""
        return self._maps.centers[0]

    @property
    def out_of_grid(self) -> int:
        """Predictions dropped since the last reset because they fell outside the grid."""
        return int(self._maps.out_of_grid[0])

    def __len__(self) -> int:
        """Number of fused grasps (valid or not)."""
        return int(self._maps.counts[0])

    def update(self, grasps: GraspSet) -> UpdateStats:
        """Fuse one frame of world-frame predictions; an empty set changes nothing."""
        if not isinstance(grasps, GraspSet):
            raise ValueError(f"grasps: expected a GraspSet, got {type(grasps)}")
        n = len(grasps)
        if n == 0:
            return UpdateStats(0, 0, 0, 0, 0)
        maps = self._maps
        if grasps.widths is None:
            maps._has_widths[0] = False
        widths = grasps.widths if grasps.widths is not None else np.zeros(n)
        st = maps._insert(np.zeros(n, dtype=np.int64), grasps.quaternions, grasps.positions,
                          grasps.scores, widths, np.array([n], dtype=np.int64))
        return UpdateStats(n, int(st.n_added[0]), int(st.n_merged[0]), int(st.n_remerged[0]),
                           int(st.n_out_of_grid[0]))

    def valid(self) -> GraspSet:
        """Valid fused grasps (passing the support and cluster tests), world frame."""
        return self._maps.grasps(0, valid_only=True)

    def all(self) -> GraspSet:
        """Every fused grasp, valid or not, world frame."""
        return self._maps.grasps(0, valid_only=False)

    def summary(self) -> FusionSummary:
        """Number of valid grasps and their fused score sum, as scalars."""
        sm = self._maps.summary()
        return FusionSummary(n_valid=int(sm.n_valid[0]), score_sum=float(sm.score_sum[0]),
                             n_fused=int(sm.n_fused[0]),
                             mean_score_sum=float(sm.mean_score_sum[0]))

    def distance_to_grasps(self, gripper_q, gripper_p) -> float:
        """D_gg of Eq. (7) for one gripper pose.

        Args:
            gripper_q: (4,) gripper orientation (w, x, y, z), GraspNet axes, world frame.
            gripper_p: (3,) gripper grasp-point position, world frame, metres.

        Returns:
            D_gg, +inf when no grasp is valid.
        """
        gq = np.asarray(gripper_q, dtype=np.float64)
        gp = np.asarray(gripper_p, dtype=np.float64)
        if gq.shape != (4,) or gp.shape != (3,):
            raise ValueError(f"gripper_q, gripper_p: expected shapes (4,), (3,), got "
                             f"{gq.shape}, {gp.shape}")
        return float(self._maps.distance_to_grasps(gq[None], gp[None])[0])

    def reset(self, center=None) -> None:
        """Empty the map for a new episode; ``center`` (3,) moves the grid to a new p_goal."""
        self._maps.reset(None, None if center is None else np.asarray(center)[None])

    def memory_bytes(self) -> int:
        """Bytes held by the map's arrays."""
        return self._maps.memory_bytes()
