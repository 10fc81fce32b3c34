"""Test shapes for the detector, the annotation and their benchmarks (generated, no assets).

Every shape is a watertight convex ``trimesh.Trimesh`` in metres, resting on the plane z = 0
(its lowest vertex at z = 0) and centred on the z axis. Sizes span 3 to 12 cm,
with at least one horizontal dimension narrow enough for an 8.5 cm gripper.
"""

from __future__ import annotations

import numpy as np
import trimesh

#: Shape families in the benchmark order (a new family goes last: a seed's shapes of the
#: earlier families stay the same).
FAMILIES = ("box", "cylinder", "sphere", "convex", "capsule")


def _rest_on_plane(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Translate so the mesh is centred on the z axis with its lowest point at z = 0."""
    lo, hi = mesh.bounds
    mesh.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return mesh


def box(extents) -> trimesh.Trimesh:
    """A box with (3,) ``extents`` (x, y, z) in metres, resting on z = 0."""
    extents = np.asarray(extents, dtype=np.float64)
    if extents.shape != (3,) or np.any(extents <= 0):
        raise ValueError(f"extents: expected 3 positive lengths, got {extents}")
    return _rest_on_plane(trimesh.creation.box(extents=extents))


def cylinder(radius: float, height: float, sections: int = 48) -> trimesh.Trimesh:
    """An upright cylinder (axis along z), metres, resting on z = 0."""
    if radius <= 0 or height <= 0:
        raise ValueError(f"radius, height: must be positive, got {radius}, {height}")
    return _rest_on_plane(trimesh.creation.cylinder(radius=radius, height=height,
                                                    sections=sections))


def sphere(radius: float, subdivisions: int = 3) -> trimesh.Trimesh:
    """An icosphere of ``radius`` metres resting on z = 0."""
    if radius <= 0:
        raise ValueError(f"radius: must be positive, got {radius}")
    return _rest_on_plane(trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius))


def capsule(radius: float, length: float, yaw: float = 0.0, sections: int = 24
            ) -> trimesh.Trimesh:
    """A capsule lying on its side (as the simulator's capsules do), metres, resting on z = 0.

    Args:
        radius: of its cylinder and caps.
        length: end to end, caps included (> 2 radius).
        yaw: heading of its axis about z, radians (0: along x).
        sections: sides about the axis and profile segments over the caps.
    """
    if radius <= 0 or length <= 2 * radius:
        raise ValueError(f"radius, length: need 0 < 2 radius < length, got {radius}, {length}")
    m = trimesh.creation.capsule(height=length - 2 * radius, radius=radius,
                                 count=[sections, sections])
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    m.apply_transform(trimesh.transformations.rotation_matrix(yaw, [0, 0, 1]))
    return _rest_on_plane(m)


def random_convex(rng: np.random.Generator | int | None = None, n_points: int = 16,
                  min_size: float = 0.04, max_size: float = 0.12,
                  max_narrow: float = 0.07) -> trimesh.Trimesh:
    """The convex hull of random points in a random ellipsoid, resting on z = 0.

    Args:
        rng: numpy Generator or seed.
        n_points: points whose hull is taken (4 to 12 give faceted shapes, more rounder ones).
        min_size, max_size: range of the ellipsoid's diameters, metres.
        max_narrow: the narrower horizontal diameter is drawn at most this large, so that
            the shape fits the gripper across at least one horizontal direction.

    Returns:
        A convex mesh whose bounding box lies within [min_size, max_size] per axis (up to the
        hull shrinking inside the ellipsoid).
    """
    rng = np.random.default_rng(rng)
    if not 4 <= n_points:
        raise ValueError(f"n_points: need at least 4, got {n_points}")
    diam = rng.uniform(min_size, max_size, size=3)
    diam[1] = rng.uniform(min_size, min(max_narrow, max_size))
    # Points on the ellipsoid surface, so the hull spans the drawn diameters.
    d = rng.normal(size=(n_points, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = d * diam / 2
    mesh = trimesh.convex.convex_hull(pts)
    rot = trimesh.transformations.rotation_matrix(rng.uniform(0, 2 * np.pi), [0, 0, 1])
    mesh.apply_transform(rot)
    return _rest_on_plane(mesh)


def random_shape(family: str, rng: np.random.Generator | int | None = None) -> trimesh.Trimesh:
    """A random shape of one family (``FAMILIES``), 4 to 12 cm.

    Boxes and convex hulls take one horizontal side at most 7 cm; cylinders and spheres a
    diameter of 4 to 7 cm, so each shape has a side the default gripper can close across;
    capsules lie on their side at a random heading, 3 to 7 cm across (the simulator's
    objects: radius 1.5 to 3.5 cm) and up to 12 cm long.
    """
    rng = np.random.default_rng(rng)
    if family == "box":
        ext = rng.uniform(0.04, 0.12, size=3)
        ext[rng.integers(2)] = rng.uniform(0.04, 0.07)
        return box(ext)
    if family == "cylinder":
        return cylinder(rng.uniform(0.02, 0.035), rng.uniform(0.04, 0.12))
    if family == "sphere":
        return sphere(rng.uniform(0.02, 0.035))
    if family == "convex":
        return random_convex(rng, n_points=int(rng.integers(8, 25)))
    if family == "capsule":
        r = rng.uniform(0.015, 0.035)
        return capsule(r, rng.uniform(2 * r + 0.01, 0.12), rng.uniform(0, 2 * np.pi))
    raise ValueError(f"family: expected one of {FAMILIES}, got {family!r}")
