"""Single views: whether what the camera sees supports an unseen contact wall.

A candidate whose contact wall on one side is not observed assumes that wall runs along the
approach axis. It is dropped where that guess has no support: a closing axis near the line
of sight (the wall faces away, behind a deep shadow) unless the candidate is prismatic
(nothing oblique around, the seen opposite wall square: a box), and visible faces tilted in
the closing plane (a polyhedron, whose hidden face may widen or narrow) unless the side is a
smooth silhouette seen square (a cylinder's side).
"""

from __future__ import annotations

import math

import torch

from gamma.grasps.gripper import GripperModel
from gamma.perception.detector.config import AntipodalConfig
from gamma.perception.detector.contacts import MASK_OFFSET
from gamma.perception.detector.proposals import CandidateGroup


def deep_unseen_wall(positions: torch.Tensor, closing: torch.Tensor, hidden: torch.Tensor,
                     camera_position: torch.Tensor, max_cos: float) -> torch.Tensor:
    """(C,) bool: candidates with an unseen contact wall whose closing axis is more aligned
    with the camera ray than ``max_cos``.

    Such a wall faces away from the camera, behind a deep shadow of the object: what it
    looks like (the detector assumes a wall along the approach axis) is a guess. A closing
    axis across the line of sight leaves unseen walls near grazing, with a thin shadow.

    Args:
        positions: (C, 3) grasp points, world frame, metres.
        closing: (C, 3) unit closing axes, world frame.
        hidden: (C,) unseen contact walls per candidate (0 to 2).
        camera_position: (3,) camera centre, world frame, metres.
        max_cos: largest allowed |cos| between the closing axis and the ray to the camera.
    """
    ray = positions - camera_position
    cos = ((ray * closing).sum(1) / ray.norm(dim=1).clamp_min(1e-12)).abs()
    return (hidden > 0) & (cos > max_cos)


def oblique_fraction(normals: torch.Tensor, neighbours: torch.Tensor, rotations: torch.Tensor,
                     normal_ok: torch.Tensor, range_deg: tuple[float, float]) -> torch.Tensor:
    """Fraction of the reliable normals around each grasp that are tilted in its closing
    plane: neither facing the gripper nor a wall along the approach axis.

    A normal's tilt is the angle of its projection on the (approach, closing) plane from the
    approach axis; normals nearly along the height axis (projection below half their length)
    do not count, so that a surface curved only about the closing axis (a cylinder grasped
    along its axis) reads as prismatic.

    Args:
        normals: (N, 3) unit normals (sign ignored).
        neighbours: (C, K) indices of the points around each grasp.
        rotations: (C, 3, 3) grasp rotations (columns approach, closing, height).
        normal_ok: (N,) bool, points whose normal is reliable.
        range_deg: (low, high) tilts that count as oblique, degrees.

    Returns:
        (C,) fraction in [0, 1] (0 where a grasp has no reliable normal around).
    """
    c, k = neighbours.shape
    flat = neighbours.reshape(-1)
    nb = normals.index_select(0, flat).reshape(c, k, 3)
    ok = normal_ok.index_select(0, flat).reshape(c, k)
    ab = torch.bmm(nb, rotations[:, :, :2]).abs()                     # (C, K, 2)
    na, nc = ab[..., 0], ab[..., 1]
    # tan(low) < |n.b| / |n.a| < tan(high), without the division.
    lo, hi = (math.tan(math.radians(a)) for a in range_deg)
    oblique = (nc > lo * na) & (nc < hi * na) & (na * na + nc * nc > 0.25) & ok
    return oblique.sum(-1).to(normals.dtype) / ok.sum(-1).clamp_min(1).to(normals.dtype)


def contact_sides(points, normals, normal_ok, positions, rotations, widths, depths,
                  neighbours, gripper: GripperModel,
                  cfg: AntipodalConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Per grasp, the observed contact walls' worst angle and whether every unseen side is a
    smooth silhouette; the sides as ``evaluate_groups`` judges them (a side is seen if a
    reliable wall normal lies within ``extreme_tol`` of its extreme).

    Args:
        points: (N, 3) downsampled RoI points, world frame, metres.
        normals: (N, 3) their unit normals.
        normal_ok: (N,) bool, reliable normals.
        positions: (C, 3) re-centred grasp points; rotations: (C, 3, 3); widths, depths:
            (C,) metres, as ``evaluate_groups`` returns them.
        neighbours: (C, K) indices of the points each grasp was judged on.
        gripper: gripper dimensions.
        cfg: detector settings (``contacts.wall_angle_deg``, ``contacts.extreme_tol``,
            ``hidden_walls.silhouette_turn_deg``).

    Returns:
        seen_angle: (C,) the larger angle between a seen wall's best-aligned normal and the
            closing axis, radians (-1 where no wall is seen);
        smooth: (C,) bool, on every unseen side a reliable normal within two
            ``extreme_tol`` of the extreme is tilted more than ``silhouette_turn_deg`` from
            the approach axis and none at the extreme faces the gripper.
    """
    c, k = neighbours.shape
    flat = neighbours.reshape(-1)
    local = torch.bmm(points.index_select(0, flat).reshape(c, k, 3) - positions[:, None],
                      rotations)
    nl = torch.bmm(normals.index_select(0, flat).reshape(c, k, 3), rotations)
    ok = normal_ok.index_select(0, flat).reshape(c, k)
    x, y, z = local.unbind(-1)
    inside = (z.abs() < gripper.finger_height / 2) & (y.abs() < widths[:, None] / 2) & \
        (x > (depths - gripper.finger_depth)[:, None]) & (x < depths[:, None])
    na, nb = nl[..., 0].abs(), nl[..., 1].abs()
    wall = ok & (na < math.cos(math.radians(cfg.contacts.wall_angle_deg)))
    turned = ok & (na < math.cos(math.radians(cfg.hidden_walls.silhouette_turn_deg)))
    smooth = torch.ones(c, dtype=torch.bool, device=points.device)
    seen_angle = torch.full((c,), -1.0, dtype=points.dtype, device=points.device)
    for sy in (y, -y):
        ext = ((sy + MASK_OFFSET) * inside.to(sy.dtype)).amax(-1, keepdim=True) - MASK_OFFSET
        at = inside & (sy >= ext - cfg.contacts.extreme_tol)
        best = ((nb + 1.0) * (at & wall).to(nb.dtype)).amax(-1) - 1.0
        seen = best > -1.0
        seen_angle = torch.where(seen, torch.maximum(seen_angle,
                                                     torch.arccos(best.clamp(0, 1))), seen_angle)
        turns = (inside & turned & (sy >= ext - 2 * cfg.contacts.extreme_tol)).any(-1)
        # A reliable normal facing the gripper at the extreme: a face ends there (a crease).
        crease = (at & ok & ~wall).any(-1)
        smooth &= seen | (turns & ~crease)
    return seen_angle, smooth


def unsupported_hidden_walls(points: torch.Tensor, normals: torch.Tensor,
                             normal_ok: torch.Tensor, groups: list[CandidateGroup], res: dict,
                             rotations: torch.Tensor, depths: torch.Tensor,
                             valid: torch.Tensor, camera_position: torch.Tensor,
                             gripper: GripperModel, cfg: AntipodalConfig) -> torch.Tensor:
    """(C,) bool: valid candidates with an unseen contact wall whose assumed direction (along
    the approach axis) what is seen does not support: a deep shadow (``hidden_view_max``)
    unless prismatic (``prismatic_view_max``), or oblique normals around
    (``hidden_oblique_max``) unless a smooth silhouette (``silhouette_turn_deg``,
    ``silhouette_view_max``). Judged on the candidates' ``neighbourhood`` points.

    Args:
        points: (N, 3) downsampled RoI points, world frame, metres.
        normals: (N, 3) their unit normals; normal_ok: (N,) bool, reliable normals.
        groups: the candidate groups, whose candidates (J per group) are concatenated in
            ``res``, ``rotations``, ``depths`` and ``valid``.
        res: ``evaluate_groups`` output of all groups, concatenated: flat (C,) tensors.
        rotations: (C, 3, 3) candidate rotations; depths: (C,) metres.
        valid: (C,) bool, candidates that passed so far (the others stay False).
        camera_position: (3,) camera centre, world frame, metres.
        gripper: gripper dimensions.
        cfg: detector settings (``hidden_walls``, ``contacts``).
    """
    hw = cfg.hidden_walls
    out = torch.zeros_like(valid)
    sel = torch.nonzero(valid & (res["hidden"] > 0))[:, 0]
    if sel.numel() == 0:
        return out
    # The neighbourhood of each selected candidate: the groups' candidates are
    # concatenated, J per group.
    nbs, start = [], 0
    for g in groups:
        n_group, j = g.rotations.shape[:2]
        m = (sel >= start) & (sel < start + n_group * j)
        nbs.append(g.neighbours[torch.div(sel[m] - start, j, rounding_mode="floor")])
        start += n_group * j
    nb = torch.cat(nbs)
    pos, r, hidden = res["positions"][sel], rotations[sel], res["hidden"][sel]
    b = r[:, :, 1]
    oblique = oblique_fraction(normals, nb, r, normal_ok, hw.oblique_range_deg)
    deep = deep_unseen_wall(pos, b, hidden, camera_position, hw.hidden_view_max)
    # The contact sides decide the two exceptions; only their candidates need them.
    maybe_prismatic = deep & (oblique <= hw.prismatic_oblique_max) & (hidden == 1) & \
        ~deep_unseen_wall(pos, b, hidden, camera_position, hw.prismatic_view_max)
    tilted = oblique > hw.hidden_oblique_max
    maybe_smooth = tilted & ~deep & ~deep_unseen_wall(pos, b, hidden, camera_position,
                                                      hw.silhouette_view_max)
    ask = torch.nonzero(maybe_prismatic | maybe_smooth)[:, 0]
    if ask.numel():
        seen_angle, smooth = contact_sides(points, normals, normal_ok, pos[ask], r[ask],
                                           res["widths"][sel[ask]], depths[sel[ask]], nb[ask],
                                           gripper, cfg)
        square = (seen_angle >= 0) & \
            (seen_angle <= math.radians(hw.prismatic_seen_angle_deg))
        deep[ask[maybe_prismatic[ask] & square]] = False
        tilted[ask[maybe_smooth[ask] & smooth]] = False
    out[sel[deep | tilted]] = True
    return out
