"""Plain descriptions of a generated episode: static geometry, objects (with meshes), start pose.

Everything is in the world frame (z up, metres, floor at z = 0). An ``Episode`` is pure data,
produced deterministically from a seed by gamma.sim.scenes.generator and compiled into a MuJoCo
model by gamma.sim.model; ``episode_digest`` fingerprints it.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass

import numpy as np

from gamma.sim.scenes.parts import footprint_radius, parts_mesh


@dataclass(frozen=True, eq=False)
class StaticGeom:
    """A fixed box or cylinder (wall, receptacle part, floor obstacle).

    Attributes:
        type: ``"box"`` or ``"cylinder"``.
        pos: (3,) centre, world frame, m.
        size: (3,) MuJoCo size: box half extents; cylinder (radius, half height, 0).
        yaw: rotation about world z, rad.
        rgba: (4,) colour for the third-person view.
    """

    type: str
    pos: np.ndarray
    size: np.ndarray
    yaw: float = 0.0
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True, eq=False)
class Receptacle:
    """A table, counter or shelf whose top surface holds objects.

    Attributes:
        kind: ``"table"``, ``"counter"`` or ``"shelf"``.
        center: (2,) top-surface centre in the floor plane, m.
        yaw: rotation about world z, rad (the receptacle's local x is its depth).
        half_extent: (2,) top-surface half sizes along local (x, y), m.
        height: top-surface height above the floor, m (0.4 to 1.1).
        geoms: the static geoms it is made of.
    """

    kind: str
    center: np.ndarray
    yaw: float
    half_extent: np.ndarray
    height: float
    geoms: tuple[StaticGeom, ...]


@dataclass(frozen=True, eq=False)
class ObjectPart:
    """One collision/visual geom of an object, in the object frame.

    Attributes:
        type: ``"box"``, ``"cylinder"``, ``"sphere"``, ``"capsule"`` or ``"mesh"``.
        size: (3,) MuJoCo size (unused entries 0); ignored for meshes.
        pos: (3,) position in the object frame, m.
        quat: (4,) orientation (w, x, y, z) in the object frame.
        vertices: (V, 3) convex mesh vertices in the part frame for ``"mesh"``, else None.
    """

    type: str
    size: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    vertices: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class SceneObject:
    """A graspable object.

    Attributes:
        name: unique body name in the model (``obj0``, ``obj1``, ...).
        kind: library shape (``box``, ``cylinder``, ``sphere``, ``capsule``, ``mug``,
            ``bottle``, ``can``, ``package``, ``hull``).
        parts: the geoms, object frame; its bounding-box centre is the object-frame origin.
        pos: (3,) object-frame origin in the world, m.
        quat: (4,) object orientation (w, x, y, z) in the world.
        mass: kg.
        rgba: colour.
        instance: index of the library instance (gamma.sim.scenes.objects.library_object),
            or -1 for an object drawn outside the pool.
    """

    name: str
    kind: str
    parts: tuple[ObjectPart, ...]
    pos: np.ndarray
    quat: np.ndarray
    mass: float
    rgba: tuple[float, float, float, float] = (0.8, 0.3, 0.2, 1.0)
    instance: int = -1

    @property
    def pose(self) -> np.ndarray:
        """(4, 4) ``T_world_object``."""
        from gamma.geometry.transforms import make_pose

        return make_pose(quaternion=self.quat, translation=self.pos)

    @functools.cached_property
    def mesh(self):
        """The surface as a ``trimesh.Trimesh`` in the object frame (parts concatenated), for
        grasp annotation; built on first use and kept."""
        return parts_mesh(self.parts)

    @functools.cached_property
    def radius(self) -> float:
        """Radius of the object's footprint about its z axis, m."""
        return footprint_radius(self.parts)


@dataclass(frozen=True, eq=False)
class Episode:
    """One generated episode.

    Attributes:
        seed: the generator seed.
        robot: robot name the start pose was checked for.
        cluttered: True for a cluttered episode.
        room_size: (2,) inner room extent along x and y, m; the room spans [0, size].
        static: walls and obstacles (receptacle geoms are in ``receptacles``).
        receptacles: the receptacles.
        objects: the objects; ``objects[target]`` is the target.
        target: index of the target object.
        start: (3,) robot start (x, y, yaw), world frame, m and rad.
    """

    seed: int
    robot: str
    cluttered: bool
    room_size: np.ndarray
    static: tuple[StaticGeom, ...]
    receptacles: tuple[Receptacle, ...]
    objects: tuple[SceneObject, ...]
    target: int
    start: np.ndarray

    @property
    def target_object(self) -> SceneObject:
        """The target object."""
        return self.objects[self.target]

    @property
    def goal(self) -> np.ndarray:
        """(3,) p_goal: the target's object-frame origin in the world, m."""
        return self.target_object.pos.copy()

    def all_static(self) -> tuple[StaticGeom, ...]:
        """Walls, obstacles and every receptacle geom."""
        return self.static + tuple(g for r in self.receptacles for g in r.geoms)


#: Grid every number of an episode is rounded to before it is hashed (metres for lengths,
#: kg for masses, unitless for quaternions and yaw). The same draw computed on two CPUs differs
#: in the last bits where a matrix product runs through BLAS (OpenBLAS picks its kernels by
#: CPU: up to 1.4e-17 m measured between two kernels on one seed's hull vertices); the grid is
#: ten orders of magnitude coarser than that and far finer than anything that changes a scene.
DIGEST_QUANTUM = 1e-7


def _feed(h, x) -> None:
    a = np.asarray(x, dtype=np.float64)
    if not np.isfinite(a).all():
        raise ValueError("episode_digest: an episode holds a non-finite number")
    h.update(np.ascontiguousarray(np.rint(a / DIGEST_QUANTUM).astype(np.int64)).tobytes())


def episode_digest(episode: Episode) -> str:
    """SHA-256 of every number in an episode (geometry, meshes, poses, start), each rounded to
    DIGEST_QUANTUM: equal for the same draw on any CPU, different where any number of a
    scene moves by more than that."""
    h = hashlib.sha256()
    h.update(f"{episode.seed}|{episode.robot}|{episode.cluttered}|{episode.target}".encode())
    _feed(h, episode.room_size)
    _feed(h, episode.start)
    for g in episode.all_static():
        h.update(g.type.encode())
        _feed(h, [*g.pos, *g.size, g.yaw])
    for o in episode.objects:
        h.update(f"{o.kind}|{o.instance}".encode())
        _feed(h, [*o.pos, *o.quat, o.mass])
        for p in o.parts:
            _feed(h, [*p.size, *p.pos, *p.quat])
            if p.vertices is not None:
                _feed(h, p.vertices)
    return h.hexdigest()
