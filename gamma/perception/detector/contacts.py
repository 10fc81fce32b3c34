"""Opening and contact angles of candidate grasps, from the points between the fingers.

Per candidate, the opening is the *observed* extent of the points between the fingers (the
grasp is re-centred between the extremes, plus ``clearance`` per side): the far side of an
object is usually not seen, so the extent is what the camera shows. The contact angle on
each side is the normal of the outermost wall point at the extreme; with no wall point there
(the side is not seen) the wall is assumed to run along the approach axis and its tilt
across the finger height is read from the outline.
"""

from __future__ import annotations

import math

import torch

from gamma.grasps.gripper import GripperModel
from gamma.perception.detector.config import AntipodalConfig
from gamma.perception.detector.scoring import antipodal_scores, friction_ok

#: Metres: an offset that turns a masked max into a product, (v + MASK_OFFSET) * mask
#: (torch.where is slow on the CPU); empty masks give -MASK_OFFSET.
MASK_OFFSET = 1e3


def evaluate_groups(points, normals, positions, rotations, depths, neighbours,
                    gripper: GripperModel, cfg: AntipodalConfig,
                    normal_ok: torch.Tensor | None = None, n_depths: int = 1) -> dict:
    """Opening, re-centred position, contact score and validity of grouped candidates.

    The fingers close on ``points``; only each group's ``neighbours`` are looked at (the
    caller checks the final grasps against every observed point with ``collision_free``).

    Args:
        points: (N, 3) RoI points, world frame, metres.
        normals: (N, 3) their unit normals (sign ignored).
        positions: (G, J, 3) candidate grasp points before re-centring.
        rotations: (G, J, 3, 3) candidate rotations (columns approach, closing, height).
        depths: (G, J) finger reach past the grasp point, metres.
        neighbours: (G, K) indices of the points around each group.
        gripper: gripper dimensions.
        cfg: detector settings (``contacts``, ``scoring``).
        normal_ok: (N,) bool, points whose normal is reliable (flat neighbourhood); None: all.
        n_depths: J = R * n_depths with the depth fastest, as ``single_view_frames`` and
            ``pair_frames`` return them: the candidates of one rotation share their axes and
            differ only along the approach axis, so point coordinates are computed once per
            rotation (checked).

    Returns:
        dict of flat (G * J) tensors: ``positions`` (., 3) re-centred grasp points,
        ``widths``, ``scores`` in [0, 1], ``mu`` (friction needed), ``hidden`` (unseen
        contact walls, 0 to 2), ``plus_unseen`` (bool: the wall on the +closing side is one
        of them), ``valid`` (opening, inner points and friction; collisions
        with the whole scene are not yet checked).
    """
    g, j = depths.shape
    k = neighbours.shape[1]
    nd = n_depths
    if j % nd:
        raise ValueError(f"n_depths: must divide the {j} candidates per group, got {nd}")
    nr = j // nd
    rot4 = rotations.reshape(g, nr, nd, 3, 3)
    pos4 = positions.reshape(g, nr, nd, 3)
    rot_r, pos_r = rot4[:, :, 0], pos4[:, :, 0]                         # (G, R, ...)
    if nd > 1 and not torch.allclose(rot4, rot_r[:, :, None].expand_as(rot4)):
        raise ValueError("rotations: candidates of one rotation must share it across depths")
    flat = neighbours.reshape(-1)
    nbp = points.index_select(0, flat).reshape(g, k, 3)
    nbn = normals.index_select(0, flat).reshape(g, k, 3)
    axes = rot_r.transpose(2, 3).reshape(g, 3 * nr, 3)                # rows a, b, c per rot.
    # (G, R, 3, K) layout: every reduction below runs over the contiguous last axis.
    local = torch.bmm(axes, nbp.transpose(1, 2)).reshape(g, nr, 3, k)
    local = local - (pos_r[:, :, None, :] @ rot_r).reshape(g, nr, 3, 1)
    x, y, z = (local[:, :, i].contiguous() for i in range(3))           # (G, R, K)
    nl = torch.bmm(axes, nbn.transpose(1, 2)).reshape(g, nr, 3, k)
    na, nb = nl[:, :, 0].abs(), nl[:, :, 1].abs()
    hh = gripper.finger_height / 2
    reach = gripper.max_width / 2 + gripper.finger_width
    # Depth d moves the grasp point along the approach axis: x_d = x + shift_d.
    shift = ((pos_r[:, :, None] - pos4) * rot_r[:, :, None, :, 0]).sum(-1)  # (G, R, D)
    dep = depths.reshape(g, nr, nd)
    lo = (dep - gripper.finger_depth - shift)[..., None]
    hi = (dep - shift)[..., None]
    # Masks stay bool (& is nearly free) and become float once: float x bool products take a
    # slow path in torch on the CPU, float x float ones do not.
    band = (z.abs() < hh) & (y.abs() < reach)                          # (G, R, K)
    xd = x[:, :, None]
    inside = band[:, :, None] & (xd > lo) & (xd < hi)                   # (G, R, D, K)
    inside_f = inside.to(y.dtype)
    count = inside_f.sum(-1)                                            # (G, R, D)
    ymax = ((y + MASK_OFFSET)[:, :, None] * inside_f).amax(-1) - MASK_OFFSET
    ymin = MASK_OFFSET - ((MASK_OFFSET - y)[:, :, None] * inside_f).amax(-1)
    width = ymax - ymin + 2 * cfg.contacts.clearance
    centre = (ymax + ymin) / 2
    ok = (count >= cfg.contacts.min_inner_points) & (width <= gripper.max_width) & \
        (width >= gripper.min_width)
    # Contact angles only for the candidates whose opening fits (rows of a flat (C, K) view;
    # row // D is the row of its rotation).
    rows = torch.nonzero(ok.reshape(-1))[:, 0]
    mu = torch.full((g * j,), float("inf"), dtype=y.dtype, device=y.device)
    hidden = torch.zeros(g * j, dtype=torch.int64, device=y.device)
    plus_unseen = torch.zeros(g * j, dtype=torch.bool, device=y.device)
    if rows.numel():
        rrows = torch.div(rows, nd, rounding_mode="floor")

        def pick(t):
            return t.reshape(g * nr, k).index_select(0, rrows)

        wall = na < math.cos(math.radians(cfg.contacts.wall_angle_deg))
        if normal_ok is not None:
            wall = wall & normal_ok.index_select(0, flat).reshape(g, 1, k)
        ins = inside.reshape(g * j, k).index_select(0, rows)
        m_sub, h_sub, p_sub = _contact_friction(pick(y), pick(z), pick(nb), ins,
                                                pick(wall) & ins, ymax.reshape(-1)[rows],
                                                ymin.reshape(-1)[rows], hh, cfg)
        mu[rows], hidden[rows], plus_unseen[rows] = m_sub, h_sub, p_sub
    ok = ok.reshape(-1) & friction_ok(mu, hidden, cfg)
    score = antipodal_scores(mu, hidden, cfg)
    ok_f = ok.to(mu.dtype)
    new_pos = positions.reshape(-1, 3) + (centre.reshape(-1) * ok_f)[:, None] * \
        rotations.reshape(-1, 3, 3)[:, :, 1]
    return {"positions": new_pos, "widths": width.reshape(-1) * ok_f, "scores": score * ok_f,
            "mu": mu, "hidden": hidden, "plus_unseen": plus_unseen, "valid": ok}


def _contact_friction(y, z, nb, inside, wall, ymax, ymin, hh: float, cfg: AntipodalConfig):
    """Friction needed, number of unseen contact walls and whether the +y one is unseen,
    (C, K) rows -> (C,), (C,), (C,) bool.

    Args:
        y, z: (C, K) closing and height coordinates of the points, metres.
        nb: (C, K) |normal . closing axis| of the points.
        inside: (C, K) bool, points in the closing region.
        wall: (C, K) bool, inside points whose normal can be a contact wall.
        ymax, ymin: (C,) extremes of y over the closing region.
        hh: half the finger height, metres.
        cfg: detector settings (``contacts``).

    Per side: the normal of the wall point farthest out (``contact_normal='extreme'``) or
    the best-aligned wall normal (``'aligned'``) among the points within ``extreme_tol`` of
    the extreme; with no wall point there, the wall is unseen and assumed to run along the
    approach axis, its tilt across the finger height taken from the outline: the extremes in
    the outermost occupied quarters of the finger band.
    """
    quarter = ((z + hh) * (2 / hh)).floor_().clamp_(0, 3).long()
    inside_f = inside.to(y.dtype)
    qi = torch.arange(4, dtype=y.dtype, device=y.device)
    angles, unseen = [], []
    for ext, sign in ((ymax, 1.0), (ymin, -1.0)):
        sy = y if sign > 0 else -y
        near = (wall & (sy >= (sign * ext)[:, None] - cfg.contacts.extreme_tol)).to(y.dtype)
        best = ((nb + 1.0) * near).amax(-1) - 1.0
        seen = best > -1.0
        if cfg.contacts.contact_normal == "extreme":
            # The wall point farthest out (rows without one keep best = -1: unseen).
            outer = ((sy + MASK_OFFSET) * near).argmax(-1, keepdim=True)
            best = torch.where(seen, nb.gather(-1, outer)[:, 0], best)
        # Extreme per quarter in one scatter; empty quarters stay at 0 (-MASK_OFFSET after).
        shifted = (sy + MASK_OFFSET) * inside_f
        qext = torch.zeros((y.shape[0], 4), dtype=y.dtype, device=y.device).scatter_reduce_(
            1, quarter, shifted, reduce="amax") - MASK_OFFSET
        occupied = qext > -MASK_OFFSET / 2
        first = torch.where(occupied, qi, torch.full_like(qi, 9.0)).amin(-1)
        last = torch.where(occupied, qi, torch.full_like(qi, -9.0)).amax(-1)
        e_first = qext.gather(-1, first.clamp(0, 3).long()[:, None])[:, 0]
        e_last = qext.gather(-1, last.clamp(0, 3).long()[:, None])[:, 0]
        span = (last - first) * (hh / 2)
        slope = torch.where(span > 0, (e_last - e_first) / span.clamp_min(1e-9),
                            torch.full_like(span, cfg.contacts.single_quarter_slope))
        angles.append(torch.where(seen, torch.arccos(best.clamp(0, 1)), torch.atan(slope.abs())))
        unseen.append(~seen)
    hidden = unseen[0].to(torch.int64) + unseen[1].to(torch.int64)
    return torch.tan(torch.maximum(angles[0], angles[1])), hidden, unseen[0]


