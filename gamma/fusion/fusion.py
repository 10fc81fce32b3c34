"""The online grasp fusion module (Sec. IV-B): one map (``GraspFusion``) or E independent maps
updated in one call (``BatchedGraspFusion``, one map per parallel environment).

Positions are world-frame metres, quaternions (w, x, y, z) with the GraspNet axes (x approach,
y closing, z height). Fused scores are sums of the merged predictions' scores (Eq. (3)), so
they grow with every merge (held at ``MAX_SCORE`` = 1e6 so that they stay finite, counted in
``UpdateStats.n_saturated``); ``FusionSummary.score_sum`` reports them literally for r_go of
Eq. (6), and ``FusionConfig.dgg_score`` says which score weights D_gg of Eq. (7).

Every public method validates all of its arguments before it changes anything: a rejected
call (ValueError / TypeError naming the argument) leaves the maps as they were.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gamma.fusion import kernels
from gamma.fusion.config import FusionConfig
from gamma.fusion.pool import BlockPool, block_rows
from gamma.geometry.arrays import real_array
from gamma.geometry.rotations import quat_normalize
from gamma.grasps import GraspSet
from gamma.grasps.grasp_set import MAX_SCORE

#: Hash-table slots per map after construction and reset (a power of two).
_HASH_INITIAL = 64

# Grasp rows past a map's count are never read (the kernels and outputs stop at count), so
# fresh rows need no fill; hash slots must start empty (-1).
_GRASP_COLUMNS = {
    "q": ((4,), np.float64, None), "p": ((3,), np.float64, None),
    "s": ((), np.float64, None), "width": ((), np.float64, None),
    "support": ((), np.int64, None), "members": ((), np.int64, None),
    "last_frame": ((), np.int64, None), "vkey": ((), np.int64, None),
    "nxt": ((), np.int64, None), "valid": ((), np.bool_, None),
}
_HASH_COLUMNS = {"keys": ((), np.int64, -1), "heads": ((), np.int64, -1)}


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
        n_saturated: merges whose fused score sum reached ``MAX_SCORE`` and was held there
            (the sum would otherwise grow without bound; 0 for detector scores in [0, 1]
            short of a million merges).
    """

    n_input: np.ndarray
    n_added: np.ndarray
    n_merged: np.ndarray
    n_remerged: np.ndarray
    n_out_of_grid: np.ndarray
    n_saturated: np.ndarray | int = 0


def check_grasp_sequence(grasps, n_envs: int) -> None:
    """Raise TypeError / ValueError naming ``grasps`` unless it is a sequence of ``n_envs``
    GraspSets or None (a bare GraspSet is refused: it is not one set per map)."""
    if isinstance(grasps, GraspSet) or not isinstance(grasps, Sequence):
        raise TypeError(f"grasps: expected a sequence of {n_envs} GraspSets or None, "
                        f"got {type(grasps).__name__}")
    if len(grasps) != n_envs:
        raise ValueError(f"grasps: expected {n_envs} entries, got {len(grasps)}")
    for k, g in enumerate(grasps):
        if g is not None and not isinstance(g, GraspSet):
            raise TypeError(f"grasps[{k}]: expected a GraspSet or None, got {type(g).__name__}")


def check_env_ids(env_ids, n_envs: int, name: str = "env_ids", *, unique: bool = True
                  ) -> np.ndarray:
    """Validate map / environment indices.

    Args:
        env_ids: (K,) integer indices in [0, n_envs); floats (even 1.0), bools and other dtypes
            are refused rather than truncated or read as masks.
        n_envs: E.
        name: the caller's argument name, used in error messages.
        unique: refuse repeated indices (a reset or move of the same map twice).

    Returns:
        (K,) int64 copy.

    Raises:
        TypeError: for a non-integer dtype; ValueError: for a wrong shape, an index out of
            range or (``unique``) a repeated index, naming ``name``.
    """
    try:
        ids = np.asarray(env_ids)
    except ValueError as err:
        raise ValueError(f"{name}: expected (K,) integer indices, got a ragged sequence "
                         f"({err})") from None
    if ids.size == 0:
        return np.zeros(0, dtype=np.int64)
    if ids.ndim != 1:
        raise ValueError(f"{name}: expected shape (K,), got {ids.shape}")
    if ids.dtype.kind not in "iu":
        raise TypeError(f"{name}: expected integer indices in [0, {n_envs}), got dtype "
                        f"{ids.dtype} ({ids[:4].tolist()}...)")
    if ids.min() < 0 or ids.max() >= n_envs:
        raise ValueError(f"{name}: indices must be in [0, {n_envs}), got values in "
                         f"[{ids.min()}, {ids.max()}]")
    ids = ids.astype(np.int64)
    if unique and len(np.unique(ids)) != len(ids):
        raise ValueError(f"{name}: repeated indices {ids.tolist()}")
    return ids


def check_centers(centers, n_envs: int | None = None, name: str = "centers") -> np.ndarray:
    """Validate grid centres: (n_envs, 3) (any E if None) finite reals, world frame, metres;
    returns a float64 copy. Raises ValueError / TypeError naming ``name``."""
    return real_array(centers, name, (n_envs, 3), finite=True)


def check_gripper_poses(gripper_q, gripper_p, n: int | None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Validate gripper poses for D_gg (Eq. (7)).

    Args:
        gripper_q: (n, 4) orientations (w, x, y, z), any finite norm of at least 1e-12; (4,)
            when ``n`` is None.
        gripper_p: (n, 3) grasp-point positions, world frame, metres; (3,) when ``n`` is None.
        n: number of poses expected, or None for one unbatched pose.

    Returns:
        (n, 4) unit quaternions and (n, 3) positions (n = 1 for an unbatched pose), float64
        copies.

    Raises:
        ValueError / TypeError naming ``gripper_q`` or ``gripper_p``.
    """
    out = []
    for name, x, k in (("gripper_q", gripper_q, 4), ("gripper_p", gripper_p, 3)):
        a = real_array(x, name, (k,) if n is None else (n, k), finite=True)
        out.append(a.reshape(-1, k))
    return quat_normalize(out[0], name="gripper_q"), out[1]


class BatchedGraspFusion:
    """E independent fusion maps, each a 64^3 grid of 3 cm voxels centred at its p_goal.

    Args:
        config: FusionConfig (the same for every map).
        centers: (E, 3) world-frame grid centres (p_goal of each environment), metres.

    Each map has its own grasp capacity and hash-table size (blocks of shared flat pools,
    ``gamma.fusion.pool``): a map doubles its block when it fills up and ``reset`` cuts it to
    what its last episode needed, so memory follows each map's own content, not the fullest
    map's. Bound: the pools hold at most twice the maps' capacities, and a map's capacity is at
    most twice the larger of its current and its previous episode's content (or
    ``config.initial_capacity``); see ``memory_bytes`` and ``capacities``.
    """

    def __init__(self, config: FusionConfig | None = None, centers=None):
        self.config = config if config is not None else FusionConfig()
        if not isinstance(self.config, FusionConfig):
            raise TypeError(f"config: expected a FusionConfig, got {type(config).__name__}")
        if centers is None:
            raise ValueError("centers: required, shape (E, 3)")
        self._centers = check_centers(centers)
        if self._centers.shape[0] < 1:
            raise ValueError("centers: need at least one map")
        E = self.n_envs
        self._grasps = BlockPool(E, self.config.initial_capacity, _GRASP_COLUMNS)
        self._hash = BlockPool(E, _HASH_INITIAL, _HASH_COLUMNS)
        self._count = np.zeros(E, dtype=np.int64)
        self._hcount = np.zeros(E, dtype=np.int64)
        self._frame = np.zeros(E, dtype=np.int64)
        self._has_widths = np.ones(E, dtype=bool)
        self._out_of_grid = np.zeros(E, dtype=np.int64)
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
    def capacities(self) -> np.ndarray:
        """(E,) grasp slots allocated per map (a copy)."""
        return self._grasps.cap.copy()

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
        return self._grasps.nbytes + self._hash.nbytes

    # -- updates ----------------------------------------------------------------------------

    def update(self, grasps: Sequence[GraspSet | None]) -> UpdateStats:
        """Fuse one frame of predictions into every map.

        Args:
            grasps: E GraspSets (world frame) or None for maps with no prediction this frame.

        Returns:
            UpdateStats with (E,) arrays.

        Raises:
            TypeError / ValueError naming ``grasps`` for anything but E GraspSets or None; the
                maps are left untouched.
        """
        check_grasp_sequence(grasps, self.n_envs)
        sets = [g if g is not None else GraspSet.empty() for g in grasps]
        lengths = np.array([len(g) for g in sets], dtype=np.int64)
        if lengths.sum() == 0:
            return self._stats(lengths, np.zeros((self.n_envs, kernels.N_STATS), np.int64))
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
            scores: (M,) in [0, MAX_SCORE] (detector scores are in [0, 1]).
            widths: (M,) metres, or None.

        Returns:
            UpdateStats with (E,) arrays.

        Raises:
            ValueError / TypeError: on mismatched shapes, non-finite values, zero-norm
                quaternions, scores out of range or an env index out of range or not an
                integer; the maps are left untouched.
        """
        env = check_env_ids(env, self.n_envs, "env", unique=False)
        m = env.shape[0]
        g = GraspSet(quaternions, positions, scores, widths=widths)  # validates shapes & values
        if len(g) != m:
            raise ValueError(f"quaternions: expected {m} rows to match env, got {len(g)}")
        lengths = np.bincount(env, minlength=self.n_envs).astype(np.int64)
        if m == 0:
            return self._stats(lengths, np.zeros((self.n_envs, kernels.N_STATS), np.int64))
        if widths is None:
            self._has_widths &= lengths == 0
        w = g.widths if g.widths is not None else np.zeros(m)
        return self._insert(env, g.quaternions, g.positions, g.scores, w, lengths)

    def _insert(self, env, q, p, s, w, lengths) -> UpdateStats:
        """Fuse validated predictions: env (M,) int64, q (M, 4) unit, p (M, 3), s (M,) in
        [0, MAX_SCORE], w (M,)."""
        touched = lengths > 0
        self._frame[touched] += 1
        stats = np.zeros((self.n_envs, kernels.N_STATS), dtype=np.int64)
        cfg = self.config
        # The kernel reads the inputs only: read-only views give it one signature whatever
        # the caller passed (GraspSet arrays are read-only, concatenations are not).
        q, p, s, w = (_read_only(np.ascontiguousarray(a, dtype=np.float64))
                      for a in (q, p, s, w))
        env = _read_only(np.ascontiguousarray(env, dtype=np.int64))
        start = 0
        while True:
            g, h = self._grasps, self._hash
            ga = g.arrays
            start, status = kernels.insert_grasps(
                ga["q"], ga["p"], ga["s"], ga["width"], ga["support"], ga["members"],
                ga["last_frame"], ga["vkey"], ga["nxt"], g.base, g.cap, self._count,
                h.arrays["keys"], h.arrays["heads"], h.base, h.cap, self._hcount,
                self._centers, self._frame, env, q, p, s, w, start,
                cfg.voxel_size, cfg.grid_size, cfg.angle_threshold, cfg.symmetric, MAX_SCORE,
                stats)
            if status == kernels.STATUS_DONE:
                break
            if status == kernels.STATUS_GROW_GRASPS:
                self._grow_grasps(int(env[start]))
            else:
                self._grow_hash(int(env[start]))
        self._out_of_grid += stats[:, kernels.STAT_OUT_OF_GRID]
        self._dirty |= touched
        return self._stats(lengths, stats)

    def _stats(self, lengths, stats) -> UpdateStats:
        return UpdateStats(n_input=lengths, n_added=stats[:, kernels.STAT_ADDED],
                           n_merged=stats[:, kernels.STAT_MERGED],
                           n_remerged=stats[:, kernels.STAT_REMERGED],
                           n_out_of_grid=stats[:, kernels.STAT_OUT_OF_GRID],
                           n_saturated=stats[:, kernels.STAT_SATURATED])

    def _grow_grasps(self, e: int) -> None:
        self._grasps.grow(e, 2 * int(self._grasps.cap[e]), int(self._count[e]), self._count)

    def _grow_hash(self, e: int) -> None:
        h = self._hash
        b, c = int(h.base[e]), int(h.cap[e])
        old_keys = h.arrays["keys"][b:b + c].copy()
        old_heads = h.arrays["heads"][b:b + c].copy()
        h.grow(e, 2 * c, 0, h.cap)
        kernels.rehash(old_keys, old_heads, h.arrays["keys"], h.arrays["heads"],
                       h.base[e], h.cap[e])

    def reset(self, env_ids=None, centers=None) -> None:
        """Empty some maps for a new episode, optionally moving their grid centres.

        A reset map's storage is cut to what the episode that just ended needed (its grasp
        count and voxel count, doubled up from ``config.initial_capacity`` and 64 slots): a
        map that sees as much every episode does not regrow, and one that saw an unusually
        full episode gives the memory back at the reset after the next one.

        Args:
            env_ids: (K,) distinct integer map indices in [0, E), or None for all maps.
            centers: (K, 3) new world-frame centres (p_goal), metres, or None to keep them.

        Raises:
            TypeError / ValueError naming ``env_ids`` or ``centers``; nothing is reset then.
        """
        ids = np.arange(self.n_envs) if env_ids is None else check_env_ids(env_ids,
                                                                            self.n_envs)
        c = None if centers is None else check_centers(centers, len(ids))
        if c is not None:
            self._centers[ids] = c
        grasps_before, voxels_before = self._count[ids], self._hcount[ids]
        self._count[ids] = 0
        self._hcount[ids] = 0
        self._frame[ids] = 0
        self._has_widths[ids] = True
        self._out_of_grid[ids] = 0
        self._dirty[ids] = True
        self._grasps.shrink(ids, _doubled(self.config.initial_capacity, grasps_before),
                            self._count)
        self._hash.shrink(ids, _doubled(_HASH_INITIAL, 2 * voxels_before), self._hash.cap)

    # -- outputs ----------------------------------------------------------------------------

    def _padded(self, column: np.ndarray) -> np.ndarray:
        """(E, C) rows of a pool column, C = the largest count (0 past counts[e])."""
        C = int(self._count.max()) if self.n_envs else 0
        out = np.zeros((self.n_envs, C), dtype=column.dtype)
        rows = block_rows(self._grasps.base, self._count)
        env = np.repeat(np.arange(self.n_envs), self._count)
        out[env, block_rows(np.zeros(self.n_envs, np.int64), self._count)] = column[rows]
        return out

    def valid_mask(self) -> np.ndarray:
        """(E, C) bool, C = max(counts): entry [e, i] tells whether fused grasp i of map e is
        valid (only the first ``counts[e]`` entries of a row are meaningful; False after)."""
        return self._padded(self._valid_mask())

    def _valid_mask(self) -> np.ndarray:
        """The cached (P,) validity column of the grasp pool, recomputed for the maps updated
        since the last call."""
        dirty = np.flatnonzero(self._dirty)
        if dirty.size:
            cfg = self.config
            cos_half = math.cos(min(cfg.cluster_angle_factor * cfg.angle_threshold, math.pi) / 2)
            g, h = self._grasps, self._hash
            kernels.valid_masks(g.arrays["q"], g.arrays["support"], g.arrays["vkey"], g.base,
                                self._count, h.arrays["keys"], h.base, h.cap, dirty,
                                cfg.grid_size, cos_half, cfg.symmetric, cfg.min_support,
                                cfg.min_cluster_size, g.arrays["valid"])
            self._dirty[dirty] = False
        return self._grasps.arrays["valid"]

    def summary(self) -> FusionSummary:
        """Per-map number of valid grasps and their fused score sum (r_go of Eq. (6))."""
        valid = self._valid_mask()
        E = self.n_envs
        n_valid = np.zeros(E, dtype=np.int64)
        score_sum = np.zeros(E)
        mean_sum = np.zeros(E)
        ga = self._grasps.arrays
        kernels.summaries(ga["s"], ga["members"], valid, self._grasps.base, self._count,
                          n_valid, score_sum, mean_sum)
        return FusionSummary(n_valid=n_valid, score_sum=score_sum, n_fused=self._count.copy(),
                             mean_score_sum=mean_sum)

    def grasps(self, env: int, *, valid_only: bool = True) -> GraspSet:
        """Fused grasps of one map as a GraspSet (world frame): the valid ones, or with
        ``valid_only=False`` all of them, in the map's order.

        Scores are the fused (summed) scores, ``support`` the distinct frames; widths are
        present when every prediction fused since the last reset carried one.
        """
        return self._rows(env, "valid" if valid_only else "all")

    def unconfirmed_grasps(self, env: int) -> GraspSet:
        """The fused grasps of one map that the validity test (temporal support, cluster
        size) has not confirmed, as ``grasps``: the map's grasps minus its valid ones."""
        return self._rows(env, "unconfirmed")

    def _rows(self, env: int, which: str) -> GraspSet:
        if isinstance(env, bool) or not isinstance(env, (int, np.integer)):
            raise TypeError(f"env: expected an integer index, got {type(env).__name__}")
        if not 0 <= env < self.n_envs:
            raise ValueError(f"env: expected an index in [0, {self.n_envs}), got {env}")
        n = int(self._count[env])
        b = int(self._grasps.base[env])
        if which == "all":
            sel = np.arange(n)
        else:
            valid = self._valid_mask()[b:b + n]
            sel = np.flatnonzero(valid if which == "valid" else ~valid)
        rows = b + sel
        ga = self._grasps.arrays
        return GraspSet(ga["q"][rows], ga["p"][rows], ga["s"][rows],
                        widths=ga["width"][rows] if self._has_widths[env] else None,
                        support=ga["support"][rows])

    def mean_scores(self) -> np.ndarray:
        """(E, C) fused score divided by the number of merged predictions, C = max(counts)
        (0 past counts[e])."""
        ga = self._grasps.arrays
        return self._padded(ga["s"] / np.maximum(ga["members"], 1))

    def distance_to_grasps(self, gripper_q, gripper_p) -> np.ndarray:
        """D_gg of Eq. (7) for each map.

        Args:
            gripper_q: (E, 4) gripper orientations (w, x, y, z), GraspNet axes, world frame;
                any finite non-zero norm (normalized here, overflow-free).
            gripper_p: (E, 3) gripper grasp-point positions, world frame, metres.

        Returns:
            (E,) min over valid grasps of exp(-s) (beta1 |p_grip - p| + beta2 theta); theta in
            radians (symmetric about the approach axis if ``config.symmetric``), s as chosen by
            ``config.dgg_score``. +inf for maps with no valid grasp.

        Raises:
            ValueError / TypeError naming ``gripper_q`` or ``gripper_p``.
        """
        gq, gp = check_gripper_poses(gripper_q, gripper_p, self.n_envs)
        cfg = self.config
        valid = self._valid_mask()
        ga = self._grasps.arrays
        out = np.empty(self.n_envs)
        kernels.distance_to_grasps(ga["q"], ga["p"], ga["s"], ga["members"],
                                   cfg.dgg_score == "mean", valid, self._grasps.base,
                                   self._count, gq, gp, cfg.beta1, cfg.beta2, cfg.symmetric,
                                   out)
        return out


def _doubled(initial: int, need: np.ndarray) -> np.ndarray:
    """(K,) the capacity that doubling from ``initial`` reaches to hold ``need`` (K,) rows."""
    need = np.maximum(np.asarray(need, dtype=np.int64), 1)
    k = np.ceil(np.log2(np.maximum(need / initial, 1.0))).astype(np.int64)
    return initial * (2 ** k)


def _read_only(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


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
        self._maps = BatchedGraspFusion(config, _check_center(center))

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
        """Fuse one frame of world-frame predictions (N grasps, positions in metres); an empty
        set changes nothing.

        Raises:
            TypeError: if ``grasps`` is not a GraspSet (the map is left untouched).
        """
        if not isinstance(grasps, GraspSet):
            raise TypeError(f"grasps: expected a GraspSet, got {type(grasps).__name__}")
        n = len(grasps)
        if n == 0:
            return UpdateStats(0, 0, 0, 0, 0, 0)
        maps = self._maps
        if grasps.widths is None:
            maps._has_widths[0] = False
        widths = grasps.widths if grasps.widths is not None else np.zeros(n)
        st = maps._insert(np.zeros(n, dtype=np.int64), grasps.quaternions, grasps.positions,
                          grasps.scores, widths, np.array([n], dtype=np.int64))
        return UpdateStats(n, int(st.n_added[0]), int(st.n_merged[0]), int(st.n_remerged[0]),
                           int(st.n_out_of_grid[0]), int(st.n_saturated[0]))

    def valid(self) -> GraspSet:
        """Valid fused grasps (passing the support and cluster tests), world frame."""
        return self._maps.grasps(0, valid_only=True)

    def all(self) -> GraspSet:
        """Every fused grasp, valid or not, world frame."""
        return self._maps.grasps(0, valid_only=False)

    def unconfirmed(self) -> GraspSet:
        """The fused grasps that are not valid (yet), world frame."""
        return self._maps.unconfirmed_grasps(0)

    def summary(self) -> FusionSummary:
        """Number of valid grasps and their fused score sum, as scalars."""
        sm = self._maps.summary()
        return FusionSummary(n_valid=int(sm.n_valid[0]), score_sum=float(sm.score_sum[0]),
                             n_fused=int(sm.n_fused[0]),
                             mean_score_sum=float(sm.mean_score_sum[0]))

    def distance_to_grasps(self, gripper_q, gripper_p) -> float:
        """D_gg of Eq. (7) for one gripper pose.

        Args:
            gripper_q: (4,) gripper orientation (w, x, y, z), GraspNet axes, world frame; any
                finite non-zero norm.
            gripper_p: (3,) gripper grasp-point position, world frame, metres.

        Returns:
            D_gg, +inf when no grasp is valid.

        Raises:
            ValueError / TypeError naming ``gripper_q`` or ``gripper_p``.
        """
        gq, gp = check_gripper_poses(gripper_q, gripper_p, None)
        return float(self._maps.distance_to_grasps(gq, gp)[0])

    def reset(self, center=None) -> None:
        """Empty the map for a new episode; ``center`` (3,) world frame, metres, moves the grid
        to a new p_goal (nothing changes if it is invalid)."""
        self._maps.reset(None, None if center is None else _check_center(center))

    def memory_bytes(self) -> int:
        """Bytes held by the map's arrays."""
        return self._maps.memory_bytes()


def _check_center(center) -> np.ndarray:
    """(1, 3) float64 of a (3,) world-frame centre, metres."""
    if center is None:
        raise ValueError("center: required, shape (3,)")
    try:
        shape = np.shape(center)
    except ValueError:
        shape = "a ragged sequence"
    if shape != (3,):
        raise ValueError(f"center: expected shape (3,), got {shape}")
    return check_centers(np.asarray(center)[None], 1, "center")
