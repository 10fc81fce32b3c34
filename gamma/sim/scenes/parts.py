"""Geometry of an object's parts (gamma.sim.scenes.types.ObjectPart): surface meshes, bounds,
volumes and footprints, all in the object frame, metres."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import trimesh

from gamma.geometry.rotations import quat_to_matrix

if TYPE_CHECKING:
    from gamma.sim.scenes.types import ObjectPart

#: Facets of trimesh cylinders: enough for annotation, cheap to build.
SECTIONS = 20


def is_rotated(p: ObjectPart) -> bool:
    """Whether a primitive part is turned in the object frame (a mesh part carries its
    rotation in its vertices)."""
    return p.type != "mesh" and abs(p.quat[0]) < 1.0 - 1e-12


def part_mesh(p: ObjectPart) -> trimesh.Trimesh:
    """The trimesh surface of one part in the object frame."""
    if p.type == "box":
        m = trimesh.creation.box(extents=2 * p.size)
    elif p.type == "cylinder":
        m = trimesh.creation.cylinder(radius=p.size[0], height=2 * p.size[1], sections=SECTIONS)
    elif p.type == "sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=p.size[0])
    elif p.type == "capsule":
        m = trimesh.creation.capsule(height=2 * p.size[1], radius=p.size[0],
                                     count=[SECTIONS, SECTIONS])
    elif p.type == "mesh":
        m = trimesh.convex.convex_hull(p.vertices)  # MuJoCo also hulls a vertex-only mesh
    else:
        raise ValueError(f"part type: unknown {p.type!r}")
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(p.quat)
    T[:3, 3] = p.pos
    m.apply_transform(T)
    return m


def part_bounds(p: ObjectPart) -> np.ndarray:
    """(2, 3) axis-aligned bounds of a part in the object frame, m."""
    if is_rotated(p) and p.type == "capsule":  # analytic: segment along R z, swept sphere
        axis = quat_to_matrix(p.quat)[:, 2]
        half = np.abs(axis) * p.size[1] + p.size[0]
        return np.stack([p.pos - half, p.pos + half])
    if is_rotated(p):
        v = np.asarray(part_mesh(p).vertices)
        return np.stack([v.min(axis=0), v.max(axis=0)])
    if p.type == "mesh":
        return np.stack([p.vertices.min(axis=0), p.vertices.max(axis=0)]) + p.pos
    r = p.size[0]
    half = {"box": p.size, "cylinder": np.array([r, r, p.size[1]]),
            "sphere": np.array([r, r, r]), "capsule": np.array([r, r, p.size[1] + r])}[p.type]
    return np.stack([p.pos - half, p.pos + half])


def part_volume(p: ObjectPart) -> float:
    """Volume of one part, m^3 (a mesh part: of its convex hull)."""
    r = p.size[0]
    if p.type == "box":
        return float(8 * np.prod(p.size))
    if p.type == "cylinder":
        return float(np.pi * r * r * 2 * p.size[1])
    if p.type == "sphere":
        return float(4 / 3 * np.pi * r**3)
    if p.type == "capsule":
        return float(np.pi * r * r * 2 * p.size[1] + 4 / 3 * np.pi * r**3)
    from scipy.spatial import ConvexHull

    return float(ConvexHull(p.vertices).volume)


def footprint_radius(parts) -> float:
    """Radius about the object-frame z axis of a disk covering every part, m."""
    r = 0.0
    for p in parts:
        if is_rotated(p) and p.type == "capsule":
            axis = quat_to_matrix(p.quat)[:2, 2]
            r = max(r, float(np.hypot(*p.pos[:2]) + np.hypot(*axis) * p.size[1] + p.size[0]))
        elif is_rotated(p):
            r = max(r, float(np.hypot(*np.asarray(part_mesh(p).vertices)[:, :2].T).max()))
        elif p.type == "mesh":
            r = max(r, float(np.hypot(*(p.vertices[:, :2] + p.pos[:2]).T).max()))
        elif p.type == "box":
            r = max(r, float(np.hypot(abs(p.pos[0]) + p.size[0], abs(p.pos[1]) + p.size[1])))
        else:
            r = max(r, float(np.hypot(*p.pos[:2])) + p.size[0])
    return r


def parts_mesh(parts) -> trimesh.Trimesh:
    """The object's surface (parts concatenated, not boolean-united), object frame."""
    return trimesh.util.concatenate([part_mesh(p) for p in parts])
