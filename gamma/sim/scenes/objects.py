"""The generated object library: household-sized shapes of 3 to 15 cm, nothing downloaded.

Kinds: primitives (``box``, ``cylinder``, ``sphere``, ``capsule``), composites built from
primitives (``mug`` = cylinder + handle bar, ``bottle`` = body + neck + cap, ``can``,
``package`` = a flat box with a lid), and ``hull`` = the convex hull of random points. Each
object carries its MuJoCo parts and a trimesh surface (the parts concatenated, object frame,
origin at the bounding-box centre) for grasp annotation. The largest extent of every object
lies in [OBJECT_MIN_SIZE, OBJECT_MAX_SIZE].
"""

from __future__ import annotations

import functools

import numpy as np

from gamma.geometry.rotations import quat_from_axis_angle, quat_to_matrix
from gamma.sim.scenes.parts import (
    part_bounds,
    part_volume,
)
from gamma.sim.scenes.types import ObjectPart

#: Smallest and largest extent of a library object, m (the task's 3 to 15 cm).
OBJECT_MIN_SIZE, OBJECT_MAX_SIZE = 0.03, 0.15
#: Every kind the library generates.
OBJECT_KINDS = ("box", "cylinder", "sphere", "capsule", "mug", "bottle", "can", "package", "hull")
#: Density used for masses, kg/m^3 (a light plastic/cardboard household object).
OBJECT_DENSITY = 400.0
#: Seed of the fixed object instances (library_object).
OBJECT_POOL_SEED = 7_000_000

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _part(type_, size, pos=(0, 0, 0), quat=_IDENTITY, vertices=None) -> ObjectPart:
    s = np.zeros(3)
    s[:len(size)] = size
    return ObjectPart(type_, s, np.asarray(pos, float), np.asarray(quat, float), vertices)


def _rest_on_largest_facet(pts: np.ndarray) -> np.ndarray:
    """Rotate points so that their hull's largest flat facet faces down (-z): a stable pose to
    stand on, so physics mode does not topple the object at reset."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(pts)
    tri = pts[hull.simplices]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    # Qhull triangulates flat facets: sum the triangles that share a plane
    _, group = np.unique(np.round(hull.equations, 6), axis=0, return_inverse=True)
    group = group.reshape(-1)
    total = np.bincount(group, weights=area)
    n = hull.equations[np.argmax(total[group] + 1e-12 * area), :3]
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(n, down)
    s, c = np.linalg.norm(axis), float(n @ down)
    if s < 1e-9:
        return pts if c > 0 else pts * np.array([1.0, -1.0, -1.0])
    R = quat_to_matrix(quat_from_axis_angle(axis / s, np.arctan2(s, c)))
    return pts @ R.T


def _shape_parts(kind: str, rng: np.random.Generator) -> list[ObjectPart]:
    """Parts of one object of ``kind`` (sizes drawn from ``rng``), before centring."""
    u = rng.uniform
    if kind == "box":
        return [_part("box", u(0.015, 0.06, size=3))]
    if kind == "cylinder":
        return [_part("cylinder", (u(0.015, 0.045), u(0.02, 0.07)))]
    if kind == "sphere":
        return [_part("sphere", (u(0.015, 0.045),))]
    if kind == "capsule":  # lying along x: a capsule on its end would topple
        r = u(0.015, 0.035)
        return [_part("capsule", (r, u(0.01, 0.075 - r)),
                      quat=quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2))]
    if kind == "can":
        return [_part("cylinder", (u(0.028, 0.036), u(0.045, 0.065)))]
    if kind == "mug":
        r, h = u(0.03, 0.042), u(0.04, 0.055)
        bar = (0.006, 0.006, h * 0.7)  # the handle: a vertical bar on two short arms
        return [_part("cylinder", (r, h)),
                _part("box", bar, pos=(r + 0.02, 0, 0)),
                _part("box", (0.012, 0.006, 0.006), pos=(r + 0.008, 0, h * 0.6)),
                _part("box", (0.012, 0.006, 0.006), pos=(r + 0.008, 0, -h * 0.6))]
    if kind == "bottle":
        r, h = u(0.025, 0.04), u(0.035, 0.05)
        rn, hn = r * u(0.35, 0.5), u(0.015, 0.02)
        return [_part("cylinder", (r, h)),
                _part("cylinder", (rn, hn), pos=(0, 0, h + hn)),
                _part("cylinder", (rn * 1.2, 0.006), pos=(0, 0, h + 2 * hn + 0.006))]
    if kind == "package":
        sx, sy, sz = u(0.04, 0.07), u(0.03, 0.05), u(0.015, 0.035)
        return [_part("box", (sx, sy, sz)),
                _part("box", (sx + 0.003, sy + 0.003, 0.004), pos=(0, 0, sz))]
    if kind == "hull":
        pts = rng.normal(size=(int(rng.integers(8, 20)), 3)) * u(0.015, 0.03, size=3)
        return [_part("mesh", (), vertices=_rest_on_largest_facet(pts))]
    raise ValueError(f"kind: expected one of {OBJECT_KINDS}, got {kind!r}")


def make_parts(kind: str, rng: np.random.Generator) -> tuple[tuple[ObjectPart, ...], float]:
    """Generate the parts of one object of a library kind (cheap: no mesh is built).

    Args:
        kind: one of OBJECT_KINDS.
        rng: the generator to draw sizes from.

    Returns:
        parts: the MuJoCo parts in the object frame, origin at the bounding-box centre,
            largest extent in [OBJECT_MIN_SIZE, OBJECT_MAX_SIZE].
        mass: kg (part volumes, overlaps counted twice, times OBJECT_DENSITY; at least 20 g).
    """
    parts = _shape_parts(kind, rng)
    bounds = np.stack([part_bounds(p) for p in parts])
    lo, hi = bounds[:, 0].min(axis=0), bounds[:, 1].max(axis=0)
    extent = float((hi - lo).max())
    # Rescale when the random draw left the size window (hull points, capsule caps).
    scale = float(np.clip(extent, OBJECT_MIN_SIZE, OBJECT_MAX_SIZE) / extent)
    center = (lo + hi) / 2
    out = []
    for p in parts:
        if p.type == "mesh":
            out.append(_part("mesh", (), vertices=(p.vertices - center) * scale))
        else:
            out.append(_part(p.type, p.size * scale, (p.pos - center) * scale, p.quat))
    mass = max(0.02, sum(part_volume(p) for p in out) * OBJECT_DENSITY)
    return tuple(out), mass


@functools.lru_cache(maxsize=8192)
def library_object(kind: str, index: int) -> tuple[tuple[ObjectPart, ...], float]:
    """Instance ``index`` of a kind: the same parts and mass on every call and machine.

    Scenes draw their objects from a finite pool of such instances (SceneConfig.object_pool),
    so grasp annotations, which take seconds per mesh, are computed once per instance and
    cached on disk, like a fixed object dataset (the paper's YCB objects).
    """
    if kind not in OBJECT_KINDS:
        raise ValueError(f"kind: expected one of {OBJECT_KINDS}, got {kind!r}")
    if index < 0:
        raise ValueError(f"index: must be non-negative, got {index}")
    rng = np.random.default_rng([OBJECT_POOL_SEED, OBJECT_KINDS.index(kind), index])
    return make_parts(kind, rng)


def yaw_quat(yaw: float) -> np.ndarray:
    """(4,) quaternion (w, x, y, z) of a rotation by ``yaw`` rad about world z."""
    return quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
