"""Numba kernels of the fusion map (Sec. IV-B), over E independent maps stored in flat pools.

Storage (the pools are managed by ``BatchedGraspFusion``; every map has its own capacity):

- grasp pool, flat (P, ...) arrays: map ``e`` owns rows ``gbase[e] .. gbase[e] + gcap[e] - 1``;
  its live grasps are the first ``count[e]`` of them, dense (removal swaps the last grasp into
  the hole). Row ``b + i`` (``b = gbase[e]``) holds grasp ``i`` of map ``e``: ``q`` (w, x, y, z),
  ``p`` world position (m), ``s`` fused score, ``width``, ``support`` distinct frames,
  ``members`` merged predictions, ``last_frame`` the last frame that touched it, ``vkey`` its
  linear voxel index, ``nxt`` the next grasp of its voxel's list;
- hash pool, flat (Q,) arrays: map ``e`` owns slots ``hbase[e] .. hbase[e] + hsize[e] - 1``
  (``hsize[e]`` a power of two) of an open-addressing table of the voxels it has observed
  (``hkeys`` linear voxel index or -1, ``hheads`` first grasp of the voxel's list or -1).
  Memory grows with each map's own voxels and grasps, not with the 64^3 grid or other maps.
- links (``nxt``, ``hheads``) are grasp indices relative to the map's block, so a block moves
  by a plain copy of its rows.

The grasp-angle test ``angle(q1, q2) < t`` is evaluated as ``|<q1, q2>| > cos(t / 2)``, which is
the same test without an arccos. With ``symmetric``, the grasp turned 180 degrees about its
approach (x) axis, ``q * (0, 1, 0, 0) = (-x, w, z, -y)``, counts as the same grasp.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

STATUS_DONE = 0
STATUS_GROW_GRASPS = 1
STATUS_GROW_HASH = 2

#: Columns of the (E, N_STATS) int64 ``stats`` accumulator of ``insert_grasps``.
STAT_OUT_OF_GRID, STAT_ADDED, STAT_MERGED, STAT_REMERGED, STAT_SATURATED = 0, 1, 2, 3, 4
N_STATS = 5

_HASH_MULT = np.int64(2654435761)


@nb.njit(cache=True, inline="always")
def _closeness4(w1, x1, y1, z1, w2, x2, y2, z2, symmetric):
    """|cos(angle/2)| between two quaternions (max over the flip of the second if symmetric);
    returns (closeness, use_flip)."""
    d = abs(w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2)
    if symmetric:
        # <q1, flip(q2)>, flip(q2) = (-x, w, z, -y)
        df = abs(-w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2)
        if df > d:
            return df, True
    return d, False


@nb.njit(cache=True)
def _hash_slot(hkeys, hb, hs, key):
    """Absolute slot of ``key`` in the table of one map (slots hb .. hb + hs - 1, hs a power of
    two), or the empty slot where it would go."""
    mask = hs - 1
    h = (np.int64(key) * _HASH_MULT) & mask
    while hkeys[hb + h] != -1 and hkeys[hb + h] != key:
        h = (h + 1) & mask
    return hb + h


@nb.njit(cache=True)
def _slerp_into(q, r, qb, w):
    """q[r] <- slerp(q[r], qb, w), shortest path, renormalized (Eq. (3))."""
    d = q[r, 0] * qb[0] + q[r, 1] * qb[1] + q[r, 2] * qb[2] + q[r, 3] * qb[3]
    sign = 1.0
    if d < 0.0:
        d = -d
        sign = -1.0
    if d > 1.0:
        d = 1.0
    theta = math.acos(d)
    st = math.sin(theta)
    if st < 1e-6:
        c0 = 1.0 - w
        c1 = w
    else:
        c0 = math.sin((1.0 - w) * theta) / st
        c1 = math.sin(w * theta) / st
    c1 *= sign
    n = 0.0
    for k in range(4):
        v = c0 * q[r, k] + c1 * qb[k]
        q[r, k] = v
        n += v * v
    n = math.sqrt(n)
    for k in range(4):
        q[r, k] /= n


@nb.njit(cache=True)
def _merge_into(q, p, s, width, r, qb, pb, sb, wb, use_flip, qm, max_score):
    """Merge a grasp (qb, pb, sb, wb) into the stored grasp at row r by Eq. (3); qm is a (4,)
    scratch buffer. The fused score saturates at ``max_score``, so that sums stay finite.

    Returns:
        (weight of the merged grasp, whether the sum saturated).
    """
    if use_flip:
        qm[0], qm[1], qm[2], qm[3] = -qb[1], qb[0], qb[3], -qb[2]
    else:
        qm[0], qm[1], qm[2], qm[3] = qb[0], qb[1], qb[2], qb[3]
    total = s[r] + sb
    w = sb / total if total > 0.0 else 0.5  # two zero scores: plain average
    for k in range(3):
        p[r, k] = (1.0 - w) * p[r, k] + w * pb[k]
    _slerp_into(q, r, qm, w)
    width[r] = (1.0 - w) * width[r] + w * wb
    saturated = total > max_score
    s[r] = max_score if saturated else total
    return w, saturated


@nb.njit(cache=True)
def _unlink(hkeys, hheads, nxt, vkey, b, hb, hs, j):
    """Remove grasp j of the map with grasp block b and table (hb, hs) from its voxel's list."""
    slot = _hash_slot(hkeys, hb, hs, vkey[b + j])
    cur = hheads[slot]
    if cur == j:
        hheads[slot] = nxt[b + j]
        return
    while nxt[b + cur] != j:
        cur = nxt[b + cur]
    nxt[b + cur] = nxt[b + j]


@nb.njit(cache=True)
def _relink(hkeys, hheads, nxt, vkey, b, hb, hs, old, new):
    """Grasp ``old`` of a map now lives at ``new``: fix the pointer that referenced it."""
    slot = _hash_slot(hkeys, hb, hs, vkey[b + old])
    cur = hheads[slot]
    if cur == old:
        hheads[slot] = new
        return
    while nxt[b + cur] != old:
        cur = nxt[b + cur]
    nxt[b + cur] = new


@nb.njit(cache=True)
def _remove(q, p, s, width, support, members, last_frame, vkey, nxt, hkeys, hheads, count,
            e, b, hb, hs, j):
    """Delete grasp j of map e, keeping grasps dense; returns the index the last grasp moved
    from (== j's new occupant) so callers can track it."""
    _unlink(hkeys, hheads, nxt, vkey, b, hb, hs, j)
    last = count[e] - 1
    if j != last:
        _relink(hkeys, hheads, nxt, vkey, b, hb, hs, last, j)
        rj, rl = b + j, b + last
        q[rj] = q[rl]
        p[rj] = p[rl]
        s[rj] = s[rl]
        width[rj] = width[rl]
        support[rj] = support[rl]
        members[rj] = members[rl]
        last_frame[rj] = last_frame[rl]
        vkey[rj] = vkey[rl]
        nxt[rj] = nxt[rl]
    count[e] = last
    return last


@nb.njit(cache=True, inline="always")
def _nearest_in_voxel(q, nxt, b, head, w, x, y, z, symmetric, exclude):
    """The grasp of a voxel's list (starting at ``head``, indices relative to block b) closest
    in angle to the quaternion (w, x, y, z), skipping index ``exclude``: (index or -1,
    closeness, use_flip, second-best closeness)."""
    best, best_c, best_flip, second_c = -1, -1.0, False, -1.0
    j = head
    while j != -1:
        if j != exclude:
            r = b + j
            c, fl = _closeness4(q[r, 0], q[r, 1], q[r, 2], q[r, 3], w, x, y, z, symmetric)
            if c > best_c:
                second_c = best_c
                best, best_c, best_flip = j, c, fl
            elif c > second_c:
                second_c = c
        j = nxt[b + j]
    return best, best_c, best_flip, second_c


@nb.njit(cache=True)
def insert_grasps(q, p, s, width, support, members, last_frame, vkey, nxt, gbase, gcap, count,
                  hkeys, hheads, hbase, hsize, hcount, centers, frame,
                  env, qn, pn, sn, wn, start,
                  voxel_size, grid_size, angle_threshold, symmetric, max_score, stats):
    """Insert predictions ``start ..`` into their maps, in order.

    Args (new grasps): env (M,) map index; qn (M, 4) unit quaternions; pn (M, 3) world positions;
        sn (M,) scores in [0, max_score]; wn (M,) widths. ``frame[e]`` is the current frame id
        of map e.
    stats: (E, N_STATS) int64 accumulators (columns STAT_*).

    Returns:
        (index of the first unprocessed grasp, status). Status STATUS_GROW_* asks the caller to
        enlarge the grasp block or the hash table of map ``env[index]`` and call again from that
        index; nothing of that grasp has been applied yet.
    """
    cos_half_angle = math.cos(angle_threshold / 2.0)
    half = grid_size // 2
    m = env.shape[0]
    qm = np.empty(4)
    qo = np.empty(4)
    po = np.empty(3)
    for g in range(start, m):
        e = env[g]
        # Voxel of the grasp: v_min <= p < v_max per axis, grid centred at p_goal.
        ix = math.floor((pn[g, 0] - centers[e, 0]) / voxel_size) + half
        iy = math.floor((pn[g, 1] - centers[e, 1]) / voxel_size) + half
        iz = math.floor((pn[g, 2] - centers[e, 2]) / voxel_size) + half
        if ix < 0 or iy < 0 or iz < 0 or ix >= grid_size or iy >= grid_size or iz >= grid_size:
            stats[e, STAT_OUT_OF_GRID] += 1
            continue
        if count[e] >= gcap[e]:
            return g, STATUS_GROW_GRASPS
        hb, hs = hbase[e], hsize[e]
        if 2 * (hcount[e] + 1) > hs:
            return g, STATUS_GROW_HASH
        b = gbase[e]
        key = (ix * grid_size + iy) * grid_size + iz
        slot = _hash_slot(hkeys, hb, hs, key)
        if hkeys[slot] == -1:
            hkeys[slot] = key
            hheads[slot] = -1
            hcount[e] += 1
        # The fused grasp of this voxel with the smallest angle to the new one.
        best, best_c, best_flip, second_c = _nearest_in_voxel(
            q, nxt, b, hheads[slot], qn[g, 0], qn[g, 1], qn[g, 2], qn[g, 3], symmetric, -1)
        if best == -1 or best_c <= cos_half_angle:
            i = count[e]
            r = b + i
            q[r] = qn[g]
            p[r] = pn[g]
            s[r] = sn[g]
            width[r] = wn[g]
            support[r] = 1
            members[r] = 1
            last_frame[r] = frame[e]
            vkey[r] = key
            nxt[r] = hheads[slot]
            hheads[slot] = i
            count[e] = i + 1
            stats[e, STAT_ADDED] += 1
            continue
        f = best
        w_new, sat = _merge_into(q, p, s, width, b + f, qn[g], pn[g], sn[g], wn[g], best_flip,
                                 qm, max_score)
        stats[e, STAT_SATURATED] += sat
        members[b + f] += 1
        if last_frame[b + f] != frame[e]:
            support[b + f] += 1
            last_frame[b + f] = frame[e]
        stats[e, STAT_MERGED] += 1
        # The merged orientation may now be within the threshold of another grasp of the
        # voxel: merge again until all grasps of the voxel are >= tau_angle apart.
        # Shortcut: the merge moved f to within (1 - w) theta of the prediction, so by the
        # triangle inequality every other grasp o stays >= theta_2 - (1 - w) theta from it,
        # theta_2 being the prediction's second-smallest angle in the voxel.
        if second_c < 0.0:
            continue
        theta = 2.0 * math.acos(min(best_c, 1.0))
        theta2 = 2.0 * math.acos(min(second_c, 1.0))
        if theta2 - (1.0 - w_new) * theta > angle_threshold + 1e-9:
            continue
        while True:
            rf = b + f
            other, other_c, other_flip, _ = _nearest_in_voxel(
                q, nxt, b, hheads[slot], q[rf, 0], q[rf, 1], q[rf, 2], q[rf, 3], symmetric, f)
            if other == -1 or other_c <= cos_half_angle:
                break
            ro = b + other
            qo[:] = q[ro]
            po[:] = p[ro]
            # flip is symmetric in its arguments: closeness(f, flip(o)) == closeness(o, flip(f))
            _, sat = _merge_into(q, p, s, width, rf, qo, po, s[ro], width[ro], other_flip, qm,
                                 max_score)
            stats[e, STAT_SATURATED] += sat
            members[rf] += members[ro]
            # Distinct frames of the union are unknown; the larger count is a lower bound.
            support[rf] = max(support[rf], support[ro])
            last_frame[rf] = max(last_frame[rf], last_frame[ro])
            moved = _remove(q, p, s, width, support, members, last_frame, vkey, nxt,
                            hkeys, hheads, count, e, b, hb, hs, other)
            if moved == f:
                f = other
            stats[e, STAT_REMERGED] += 1
    return m, STATUS_DONE


@nb.njit(cache=True)
def rehash(old_keys, old_heads, hkeys, hheads, hb, hs):
    """Insert every entry of one map's old table (1-D copies) into its new table, slots
    hb .. hb + hs - 1 of the hash pool, which must be filled with -1."""
    for h in range(old_keys.shape[0]):
        key = old_keys[h]
        if key != -1:
            slot = _hash_slot(hkeys, hb, hs, key)
            hkeys[slot] = key
            hheads[slot] = old_heads[h]


@nb.njit(cache=True, inline="always")
def _pair_closeness(qs, u, v, symmetric):
    """|cos(angle/2)| between rows u and v of qs (max over the flip if symmetric)."""
    d = abs(qs[u, 0] * qs[v, 0] + qs[u, 1] * qs[v, 1] + qs[u, 2] * qs[v, 2]
            + qs[u, 3] * qs[v, 3])
    if symmetric:
        df = abs(-qs[u, 0] * qs[v, 1] + qs[u, 1] * qs[v, 0] + qs[u, 2] * qs[v, 3]
                 - qs[u, 3] * qs[v, 2])
        if df > d:
            return df
    return d


@nb.njit(cache=True, inline="always")
def _find(parent, i):
    while parent[i] != i:  # path halving
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@nb.njit(cache=True)
def _link_rows(qs, parent, a, b, c, d, same, symmetric, threshold):
    """Union rows u in [a, b) with rows v in [c, d) (only v > u when ``same``) closer than the
    cluster angle; pairs already in one cluster skip the angle test."""
    for u in range(a, b):
        for v in range(u + 1 if same else c, d):
            ru = _find(parent, u)
            rv = _find(parent, v)
            if ru != rv and _pair_closeness(qs, u, v, symmetric) > threshold:
                parent[rv] = ru


@nb.njit(cache=True)
def valid_masks(q, support, vkey, gbase, count, hkeys, hbase, hsize, envs,
                grid_size, cos_half_cluster_angle, symmetric, min_support, min_cluster_size,
                out):
    """Valid-grasp identification for the maps in ``envs``; writes out[gbase[e] + i] for
    i < count[e] (``out`` is a (P,) bool array over the grasp pool).

    A grasp is a candidate when its support (distinct frames) reaches ``min_support``.
    Candidates in the same or 26-adjacent voxels whose angle is below the cluster angle are
    connected; candidates in connected clusters of fewer than ``min_cluster_size`` are invalid.
    Candidates are first sorted by voxel into contiguous rows, and each pair of voxels is
    visited once, from the one with the smaller linear index.
    """
    g3 = grid_size
    for e in envs:
        n = count[e]
        b, hb, hs = gbase[e], hbase[e], hsize[e]
        slot_of = np.empty(n, dtype=np.int64)  # relative slots
        start = np.zeros(hs + 1, dtype=np.int64)
        for i in range(n):
            if support[b + i] >= min_support:
                h = _hash_slot(hkeys, hb, hs, vkey[b + i]) - hb
                slot_of[i] = h
                start[h + 1] += 1
            else:
                slot_of[i] = -1
        for h in range(hs):
            start[h + 1] += start[h]
        fill = start[:-1].copy()
        m = start[hs]
        order = np.empty(m, dtype=np.int64)
        qs = np.empty((m, 4))
        for i in range(n):
            h = slot_of[i]
            if h >= 0:
                k = fill[h]
                fill[h] += 1
                order[k] = i
                for c in range(4):
                    qs[k, c] = q[b + i, c]
        parent = np.arange(m)
        for h in range(hs):
            a, bb = start[h], start[h + 1]
            if a == bb:
                continue
            _link_rows(qs, parent, a, bb, a, bb, True, symmetric, cos_half_cluster_angle)
            key = hkeys[hb + h]
            iz = key % g3
            iy = (key // g3) % g3
            ix = key // (g3 * g3)
            for dx in range(0, 2):  # the 13 neighbours with a larger linear index
                x = ix + dx
                if x >= g3:
                    continue
                for dy in range(-1, 2):
                    y = iy + dy
                    if y < 0 or y >= g3 or (dx == 0 and dy < 0):
                        continue
                    for dz in range(-1, 2):
                        z = iz + dz
                        if z < 0 or z >= g3 or (dx == 0 and dy == 0 and dz <= 0):
                            continue
                        nslot = _hash_slot(hkeys, hb, hs, (x * g3 + y) * g3 + z)
                        if hkeys[nslot] == -1:
                            continue
                        c, d = start[nslot - hb], start[nslot - hb + 1]
                        if c == d:
                            continue
                        _link_rows(qs, parent, a, bb, c, d, False, symmetric,
                                   cos_half_cluster_angle)
        size = np.zeros(m, dtype=np.int64)
        for k in range(m):
            size[_find(parent, k)] += 1
        for i in range(n):
            out[b + i] = False
        for k in range(m):
            out[b + order[k]] = size[_find(parent, k)] >= min_cluster_size


@nb.njit(cache=True)
def summaries(s, members, valid, gbase, count, n_valid, score_sum, mean_sum):
    """Per map: number of valid grasps, sum of their fused scores and of their mean scores
    (fused score / merged predictions); outputs (E,) arrays."""
    for e in range(gbase.shape[0]):
        b = gbase[e]
        nv = 0
        ss = 0.0
        ms = 0.0
        for i in range(count[e]):
            r = b + i
            if valid[r]:
                nv += 1
                ss += s[r]
                ms += s[r] / max(members[r], 1)
        n_valid[e] = nv
        score_sum[e] = ss
        mean_sum[e] = ms


@nb.njit(cache=True)
def distance_to_grasps(q, p, s, members, use_mean, valid, gbase, count, gq, gp, beta1, beta2,
                       symmetric, out):
    """D_gg of Eq. (7) per map: min over valid grasps of exp(-score) (beta1 |dp| + beta2 theta).

    The score is the fused sum ``s`` or, with ``use_mean``, ``s / members``; gq (E, 4) unit
    quaternions, gp (E, 3) gripper poses; out (E,) is +inf for maps with no valid grasp.
    """
    for e in range(gbase.shape[0]):
        best = np.inf
        b = gbase[e]
        for i in range(count[e]):
            r = b + i
            if not valid[r]:
                continue
            c, _ = _closeness4(q[r, 0], q[r, 1], q[r, 2], q[r, 3],
                               gq[e, 0], gq[e, 1], gq[e, 2], gq[e, 3], symmetric)
            theta = 2.0 * math.acos(min(c, 1.0))
            dx = gp[e, 0] - p[r, 0]
            dy = gp[e, 1] - p[r, 1]
            dz = gp[e, 2] - p[r, 2]
            score = s[r] / max(members[r], 1) if use_mean else s[r]
            d = math.exp(-score) * (beta1 * math.sqrt(dx * dx + dy * dy + dz * dz)
                                    + beta2 * theta)
            if d < best:
                best = d
        out[e] = best
