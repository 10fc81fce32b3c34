"""Numba kernels of the fusion map (Sec. IV-B), over E independent maps stored in flat slabs.

Storage of map ``e`` (capacity ``C`` grasps, hash table of ``H`` slots, H a power of two):

- grasps ``0 .. count[e]-1`` are live and dense: removal swaps the last grasp into the hole;
- ``q[e, i]`` (w, x, y, z), ``p[e, i]`` world position (m), ``s[e, i]`` fused score,
  ``width[e, i]``, ``support[e, i]`` distinct frames, ``members[e, i]`` merged predictions,
  ``last_frame[e, i]`` the last frame that touched it, ``vkey[e, i]`` its linear voxel index;
- voxels are allocated lazily in an open-addressing hash table (``hkeys`` linear voxel index or
  -1, ``hheads`` first grasp of the voxel's linked list or -1); ``nxt[e, i]`` links grasps of one
  voxel. Memory grows with the voxels and grasps observed, not with the 64^3 grid.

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


@nb.njit(cache=True, inline="always")
def _closeness(q, i, qb, symmetric):
    """_closeness4 of stored grasp q[i] and quaternion qb."""
    return _closeness4(q[i, 0], q[i, 1], q[i, 2], q[i, 3], qb[0], qb[1], qb[2], qb[3],
                       symmetric)


@nb.njit(cache=True)
def _hash_slot(hkeys, key):
    """Slot of ``key`` in one map's table, or the empty slot where it would go."""
    mask = hkeys.shape[0] - 1
    h = (np.int64(key) * _HASH_MULT) & mask
    while hkeys[h] != -1 and hkeys[h] != key:
        h = (h + 1) & mask
    return h


@nb.njit(cache=True)
def _slerp_into(q, i, qb, w):
    """q[i] <- slerp(q[i], qb, w), shortest path, renormalized (Eq. (3))."""
    d = q[i, 0] * qb[0] + q[i, 1] * qb[1] + q[i, 2] * qb[2] + q[i, 3] * qb[3]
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
        v = c0 * q[i, k] + c1 * qb[k]
        q[i, k] = v
        n += v * v
    n = math.sqrt(n)
    for k in range(4):
        q[i, k] /= n


@nb.njit(cache=True)
def _merge_into(q, p, s, width, e, i, qb, pb, sb, wb, use_flip, qm):
    """Merge a grasp (qb, pb, sb, wb) into stored grasp (e, i) by Eq. (3); qm is a (4,)
    scratch buffer."""
    if use_flip:
        qm[0], qm[1], qm[2], qm[3] = -qb[1], qb[0], qb[3], -qb[2]
    else:
        qm[0], qm[1], qm[2], qm[3] = qb[0], qb[1], qb[2], qb[3]
    total = s[e, i] + sb
    w = sb / total if total > 0.0 else 0.5  # two zero scores: plain average
    for k in range(3):
        p[e, i, k] = (1.0 - w) * p[e, i, k] + w * pb[k]
    _slerp_into(q[e], i, qm, w)
    width[e, i] = (1.0 - w) * width[e, i] + w * wb
    s[e, i] = total


@nb.njit(cache=True)
def _unlink(hkeys, hheads, nxt, vkey, e, j):
    """Remove grasp j of map e from its voxel's list."""
    slot = _hash_slot(hkeys[e], vkey[e, j])
    cur = hheads[e, slot]
    if cur == j:
        hheads[e, slot] = nxt[e, j]
        return
    while nxt[e, cur] != j:
        cur = nxt[e, cur]
    nxt[e, cur] = nxt[e, j]


@nb.njit(cache=True)
def _relink(hkeys, hheads, nxt, vkey, e, old, new):
    """The grasp stored at ``old`` now lives at ``new``: fix the pointer that referenced it."""
    slot = _hash_slot(hkeys[e], vkey[e, old])
    cur = hheads[e, slot]
    if cur == old:
        hheads[e, slot] = new
        return
    while nxt[e, cur] != old:
        cur = nxt[e, cur]
    nxt[e, cur] = new


@nb.njit(cache=True)
def _remove(q, p, s, width, support, members, last_frame, vkey, nxt, hkeys, hheads, count, e, j):
    """Delete grasp j of map e, keeping grasps dense; returns the index the last grasp moved
    from (== j's new occupant) so callers can track it."""
    _unlink(hkeys, hheads, nxt, vkey, e, j)
    last = count[e] - 1
    if j != last:
        _relink(hkeys, hheads, nxt, vkey, e, last, j)
        q[e, j] = q[e, last]
        p[e, j] = p[e, last]
        s[e, j] = s[e, last]
        width[e, j] = width[e, last]
        support[e, j] = support[e, last]
        members[e, j] = members[e, last]
        last_frame[e, j] = last_frame[e, last]
        vkey[e, j] = vkey[e, last]
        nxt[e, j] = nxt[e, last]
    count[e] = last
    return last


@nb.njit(cache=True, inline="always")
def _nearest_in_voxel(q, nxt, e, head, w, x, y, z, symmetric, exclude):
    """The grasp of a voxel's list (starting at ``head``) closest in angle to the quaternion
    (w, x, y, z), skipping index ``exclude``: (index or -1, closeness, use_flip, second-best
    closeness)."""
    best, best_c, best_flip, second_c = -1, -1.0, False, -1.0
    j = head
    while j != -1:
        if j != exclude:
            c, fl = _closeness4(q[e, j, 0], q[e, j, 1], q[e, j, 2], q[e, j, 3], w, x, y, z,
                                symmetric)
            if c > best_c:
                second_c = best_c
                best, best_c, best_flip = j, c, fl
            elif c > second_c:
                second_c = c
        j = nxt[e, j]
    return best, best_c, best_flip, second_c


@nb.njit(cache=True)
def insert_grasps(q, p, s, width, support, members, last_frame, vkey, nxt, count,
                  hkeys, hheads, hcount, centers, frame,
                  env, qn, pn, sn, wn, start,
                  voxel_size, grid_size, angle_threshold, symmetric, stats):
    """Insert predictions ``start ..`` into their maps, in order.

    Args (new grasps): env (M,) map index; qn (M, 4) unit quaternions; pn (M, 3) world positions;
        sn (M,) scores; wn (M,) widths. ``frame[e]`` is the current frame id of map e.
    stats: (E, 4) int64 accumulators: out_of_grid, added, merged, remerged.

    Returns:
        (index of the first unprocessed grasp, status). Status STATUS_GROW_* asks the caller to
        enlarge the grasp slab or the hash table and call again from that index; nothing of
        that grasp has been applied yet.
    """
    cos_half_angle = math.cos(angle_threshold / 2.0)
    cap = q.shape[1]
    hsize = hkeys.shape[1]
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
            stats[e, 0] += 1
            continue
        if count[e] >= cap:
            return g, STATUS_GROW_GRASPS
        if 2 * (hcount[e] + 1) > hsize:
            return g, STATUS_GROW_HASH
        key = (ix * grid_size + iy) * grid_size + iz
        slot = _hash_slot(hkeys[e], key)
        if hkeys[e, slot] == -1:
            hkeys[e, slot] = key
            hheads[e, slot] = -1
            hcount[e] += 1
        # The fused grasp of this voxel with the smallest angle to the new one.
        best, best_c, best_flip, second_c = _nearest_in_voxel(
            q, nxt, e, hheads[e, slot], qn[g, 0], qn[g, 1], qn[g, 2], qn[g, 3], symmetric, -1)
        if best == -1 or best_c <= cos_half_angle:
            i = count[e]
            q[e, i] = qn[g]
            p[e, i] = pn[g]
            s[e, i] = sn[g]
            width[e, i] = wn[g]
            support[e, i] = 1
            members[e, i] = 1
            last_frame[e, i] = frame[e]
            vkey[e, i] = key
            nxt[e, i] = hheads[e, slot]
            hheads[e, slot] = i
            count[e] = i + 1
            stats[e, 1] += 1
            continue
        f = best
        _merge_into(q, p, s, width, e, f, qn[g], pn[g], sn[g], wn[g], best_flip, qm)
        members[e, f] += 1
        if last_frame[e, f] != frame[e]:
            support[e, f] += 1
            last_frame[e, f] = frame[e]
        stats[e, 2] += 1
        # The merged orientation may now be within the threshold of another grasp of the
        # voxel: merge again until all grasps of the voxel are >= tau_angle apart.
        # Shortcut: the merge moved f to within (1 - w) theta of the prediction, so by the
        # triangle inequality every other grasp o stays >= theta_2 - (1 - w) theta from it,
        # theta_2 being the prediction's second-smallest angle in the voxel.
        if second_c < 0.0:
            continue
        w_new = sn[g] / s[e, f] if s[e, f] > 0.0 else 0.5
        theta = 2.0 * math.acos(min(best_c, 1.0))
        theta2 = 2.0 * math.acos(min(second_c, 1.0))
        if theta2 - (1.0 - w_new) * theta > angle_threshold + 1e-9:
            continue
        while True:
            other, other_c, other_flip, _ = _nearest_in_voxel(
                q, nxt, e, hheads[e, slot], q[e, f, 0], q[e, f, 1], q[e, f, 2], q[e, f, 3],
                symmetric, f)
            if other == -1 or other_c <= cos_half_angle:
                break
            qo[:] = q[e, other]
            po[:] = p[e, other]
            # flip is symmetric in its arguments: closeness(f, flip(o)) == closeness(o, flip(f))
            _merge_into(q, p, s, width, e, f, qo, po, s[e, other], width[e, other], other_flip,
                        qm)
            members[e, f] += members[e, other]
            # Distinct frames of the union are unknown; the larger count is a lower bound.
            support[e, f] = max(support[e, f], support[e, other])
            last_frame[e, f] = max(last_frame[e, f], last_frame[e, other])
            moved = _remove(q, p, s, width, support, members, last_frame, vkey, nxt,
                            hkeys, hheads, count, e, other)
            if moved == f:
                f = other
            stats[e, 3] += 1
    return m, STATUS_DONE


@nb.njit(cache=True)
def rehash(hkeys, hheads, new_keys, new_heads):
    """Copy every map's voxel table into larger tables (E, H') filled with -1."""
    for e in range(hkeys.shape[0]):
        for h in range(hkeys.shape[1]):
            key = hkeys[e, h]
            if key != -1:
                slot = _hash_slot(new_keys[e], key)
                new_keys[e, slot] = key
                new_heads[e, slot] = hheads[e, h]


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
def valid_masks(q, support, vkey, count, hkeys, envs,
                grid_size, cos_half_cluster_angle, symmetric, min_support, min_cluster_size,
                out):
    """Valid-grasp identification for the maps in ``envs``; writes out[e, :count[e]].

    A grasp is a candidate when its support (distinct frames) reaches ``min_support``.
    Candidates in the same or 26-adjacent voxels whose angle is below the cluster angle are
    connected; candidates in connected clusters of fewer than ``min_cluster_size`` are invalid.
    Candidates are first sorted by voxel into contiguous rows, and each pair of voxels is
    visited once, from the one with the smaller linear index.
    """
    g3 = grid_size
    hsize = hkeys.shape[1]
    for e in envs:
        n = count[e]
        slot_of = np.empty(n, dtype=np.int64)
        start = np.zeros(hsize + 1, dtype=np.int64)
        for i in range(n):
            if support[e, i] >= min_support:
                h = _hash_slot(hkeys[e], vkey[e, i])
                slot_of[i] = h
                start[h + 1] += 1
            else:
                slot_of[i] = -1
        for h in range(hsize):
            start[h + 1] += start[h]
        fill = start[:-1].copy()
        m = start[hsize]
        order = np.empty(m, dtype=np.int64)
        qs = np.empty((m, 4))
        for i in range(n):
            h = slot_of[i]
            if h >= 0:
                k = fill[h]
                fill[h] += 1
                order[k] = i
                for c in range(4):
                    qs[k, c] = q[e, i, c]
        parent = np.arange(m)
        for h in range(hsize):
            a, b = start[h], start[h + 1]
            if a == b:
                continue
            _link_rows(qs, parent, a, b, a, b, True, symmetric, cos_half_cluster_angle)
            key = hkeys[e, h]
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
                        nslot = _hash_slot(hkeys[e], (x * g3 + y) * g3 + z)
                        c, d = start[nslot], start[nslot + 1]
                        if hkeys[e, nslot] == -1 or c == d:
                            continue
                        _link_rows(qs, parent, a, b, c, d, False, symmetric,
                                   cos_half_cluster_angle)
        size = np.zeros(m, dtype=np.int64)
        for k in range(m):
            size[_find(parent, k)] += 1
        for i in range(n):
            out[e, i] = False
        for k in range(m):
            out[e, order[k]] = size[_find(parent, k)] >= min_cluster_size


@nb.njit(cache=True)
def distance_to_grasps(q, p, score, valid, count, gq, gp, beta1, beta2, symmetric, out):
    """D_gg of Eq. (7) per map: min over valid grasps of exp(-score) (beta1 |dp| + beta2 theta).

    ``score`` is (E, C), already chosen by the caller (fused sum or mean); gq (E, 4), gp (E, 3)
    gripper poses; out (E,) is +inf for maps with no valid grasp.
    """
    for e in range(q.shape[0]):
        best = np.inf
        for i in range(count[e]):
            if not valid[e, i]:
                continue
            c, _ = _closeness(q[e], i, gq[e], symmetric)
            theta = 2.0 * math.acos(min(c, 1.0))
            dx = gp[e, 0] - p[e, i, 0]
            dy = gp[e, 1] - p[e, i, 1]
            dz = gp[e, 2] - p[e, i, 2]
            d = math.exp(-score[e, i]) * (beta1 * math.sqrt(dx * dx + dy * dy + dz * dz)
                                          + beta2 * theta)
            if d < best:
                best = d
        out[e] = best
