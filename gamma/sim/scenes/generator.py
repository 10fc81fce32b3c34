"""Procedural apartment-like rooms and pick episodes, deterministic in a seed.

A room is a rectangle with four walls, 2 to 4 receptacles (tables, counters, shelves, top
surface 0.4 to 1.1 m high) and a few floor obstacles. Objects from the library
(gamma.sim.scenes.objects) stand upright with a random yaw on receptacle tops. Two episode
kinds as in the paper (Sec. VI): *non-cluttered* (the target alone or with up to three objects
at least ``SceneConfig.sparse_clearance`` away) and *cluttered* (about ten objects packed
within ``SceneConfig.clutter_radius`` of the target on its receptacle). The robot starts 1 to
2.5 m (horizontal) from the target, facing a uniformly random direction, with its footprint disk
clear of every wall, receptacle and obstacle.

Objects are instances of a finite pool per kind (``SceneConfig.object_pool``, like a fixed
object dataset), so their grasp annotations are computed once and cached. Everything is drawn
from one ``numpy.random.Generator(PCG64(seed))`` in a fixed order, so an episode is
reproducible bit for bit for a given numpy/trimesh/scipy version
(see gamma.sim.episodes for the checksummed evaluation sets).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from gamma.sim.scenes.objects import (
    OBJECT_KINDS,
    library_object,
    make_parts,
    part_bounds,
    yaw_quat,
)
from gamma.sim.scenes.types import Episode, Receptacle, SceneObject, StaticGeom

_WOOD = (0.55, 0.40, 0.25, 1.0)
_WALL = (0.85, 0.85, 0.80, 1.0)
_OBSTACLE = (0.35, 0.45, 0.55, 1.0)


@dataclass(frozen=True)
class SceneConfig:
    """Parameters of the scene and episode generator.

    Attributes:
        room_min: smallest room side, m.
        room_max: largest room side, m.
        wall_height: wall height, m.
        wall_thickness: wall thickness, m.
        n_receptacles: (min, max) receptacle count (the task's 2 to 4).
        receptacle_height: (min, max) top-surface height, m (the task's 0.4 to 1.1).
        n_obstacles: (min, max) floor obstacle count.
        n_sparse_distractors: (min, max) other objects in a non-cluttered episode.
        sparse_clearance: least distance from the target to any other object in a
            non-cluttered episode, m.
        n_clutter: (min, max) objects besides the target in a cluttered episode ("about 10").
        clutter_radius: distractor centres lie within this distance of the target, m.
        object_gap: least gap between object footprint disks, m.
        start_distance: (min, max) horizontal robot-to-target distance at the start, m
            (the paper's 1 to 2.5).
        start_clearance: extra gap between the robot footprint and static geometry, m.
        object_pool: distinct instances per object kind that scenes draw from
            (gamma.sim.scenes.objects.library_object; their grasp annotations are cached);
            0 draws every object anew.
        object_first: library index of the first of them: scenes draw the instances
            ``object_first .. object_first + object_pool - 1`` of each kind (another range
            gives objects that scenes of the default range never hold).
        target_max_min_extent: the target's smallest bounding-box extent is at most this,
            m, so that a parallel gripper of 8-9 cm opening can close on it (distractors may
            be larger).
    """

    room_min: float = 4.0
    room_max: float = 6.5
    wall_height: float = 1.4
    wall_thickness: float = 0.1
    n_receptacles: tuple[int, int] = (2, 4)
    receptacle_height: tuple[float, float] = (0.4, 1.1)
    n_obstacles: tuple[int, int] = (0, 3)
    n_sparse_distractors: tuple[int, int] = (0, 3)
    sparse_clearance: float = 0.3
    n_clutter: tuple[int, int] = (8, 11)
    clutter_radius: float = 0.22
    object_gap: float = 0.005
    start_distance: tuple[float, float] = (1.0, 2.5)
    start_clearance: float = 0.05
    object_pool: int = 16
    object_first: int = 0
    target_max_min_extent: float = 0.07


def _box(pos, half, yaw=0.0, rgba=_WOOD) -> StaticGeom:
    return StaticGeom("box", np.asarray(pos, float), np.asarray(half, float), float(yaw), rgba)


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _receptacle(kind: str, center, yaw: float, half, height: float) -> Receptacle:
    """Build the geoms of a receptacle whose top surface is at ``height``."""
    center = np.asarray(center, float)
    hx, hy = half
    R = _rot2(yaw)

    def at(lx, ly):
        return center + R @ np.array([lx, ly])

    geoms = []
    if kind == "table":
        t = 0.02
        geoms.append(_box([*center, height - t], [hx, hy, t], yaw))
        for sx in (-1, 1):
            for sy in (-1, 1):
                xy = at(sx * (hx - 0.04), sy * (hy - 0.04))
                geoms.append(_box([*xy, (height - 2 * t) / 2], [0.025, 0.025,
                                                                (height - 2 * t) / 2], yaw))
    elif kind == "counter":
        geoms.append(_box([*center, height / 2], [hx, hy, height / 2], yaw))
    elif kind == "shelf":
        t = 0.015
        geoms.append(_box([*center, height - t], [hx, hy, t], yaw))              # top board
        geoms.append(_box([*center, height / 2], [hx, hy, t], yaw))              # middle board
        geoms.append(_box([*at(-hx + t, 0), height / 2], [t, hy, height / 2], yaw))  # back
        for sy in (-1, 1):
            geoms.append(_box([*at(0, sy * (hy - t)), height / 2], [hx, t, height / 2], yaw))
    else:
        raise ValueError(f"kind: expected table, counter or shelf, got {kind!r}")
    return Receptacle(kind, center, float(yaw), np.array([hx, hy], float), float(height),
                      tuple(geoms))


def _rect_corners(center, yaw, half) -> np.ndarray:
    R = _rot2(yaw)
    signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], float)
    return center + (signs * half) @ R.T


def _rects_overlap(a, b, margin: float) -> bool:
    """Separating-axis test of two rotated rectangles (center, yaw, half), inflated by margin."""
    ca = _rect_corners(a[0], a[1], np.asarray(a[2]) + margin)
    cb = _rect_corners(b[0], b[1], np.asarray(b[2]) + margin)
    for yaw in (a[1], b[1]):
        for axis in _rot2(yaw).T:
            pa, pb = ca @ axis, cb @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def point_rect_distance(p, center, yaw, half) -> float:
    """Distance from a floor point to a rotated rectangle (0 inside), m."""
    local = _rot2(yaw).T @ (np.asarray(p, float) - center)
    d = np.maximum(np.abs(local) - half, 0.0)
    return float(np.hypot(*d))


def _footprint(g: StaticGeom):
    """(center, yaw, half) floor rectangle covering a static geom."""
    if g.type == "box":
        return g.pos[:2], g.yaw, g.size[:2]
    return g.pos[:2], 0.0, np.array([g.size[0], g.size[0]])


def _sample_receptacles(rng, cfg: SceneConfig, room) -> list[Receptacle]:
    n = int(rng.integers(cfg.n_receptacles[0], cfg.n_receptacles[1] + 1))
    out, rects = [], []
    for _ in range(60 * n):
        if len(out) == n:
            break
        kind = ("table", "counter", "shelf")[int(rng.integers(3))]
        height = float(rng.uniform(*cfg.receptacle_height))
        depth = rng.uniform(0.22, 0.3) if kind == "shelf" else rng.uniform(0.28, 0.45)
        width = rng.uniform(0.35, 0.8)
        half = np.array([depth, width])
        wall = int(rng.integers(4))
        free = kind == "table" and rng.uniform() < 0.5
        if free:  # free-standing table somewhere inside the room
            yaw = float(rng.uniform(0, 2 * np.pi))
            center = rng.uniform([1.2, 1.2], room - 1.2)
        else:  # back against a wall, local +x pointing into the room
            yaw = (0.0, np.pi / 2, np.pi, -np.pi / 2)[wall]
            along = rng.uniform(width + 0.1, (room[1] if wall in (0, 2) else room[0]) - width - 0.1)
            center = {0: (depth, along), 1: (along, depth),
                      2: (room[0] - depth, along), 3: (along, room[1] - depth)}[wall]
            center = np.asarray(center, float)
        rect = (center, yaw, half)
        # keep a robot-sized passage (0.9 m) between receptacles
        if any(_rects_overlap(rect, r, 0.45) for r in rects):
            continue
        rects.append(rect)
        out.append(_receptacle(kind, center, yaw, half, height))
    return out


def _sample_obstacles(rng, cfg, room, receptacles) -> list[StaticGeom]:
    n = int(rng.integers(cfg.n_obstacles[0], cfg.n_obstacles[1] + 1))
    out = []
    rects = [(r.center, r.yaw, r.half_extent) for r in receptacles]
    for _ in range(40 * max(n, 1)):
        if len(out) == n:
            break
        h = float(rng.uniform(0.15, 0.4))
        if rng.uniform() < 0.5:
            half = rng.uniform(0.1, 0.25, size=2)
            g = _box([*rng.uniform(0.5, room - 0.5), h], [*half, h], rng.uniform(0, np.pi),
                     _OBSTACLE)
        else:
            r = float(rng.uniform(0.1, 0.22))
            g = StaticGeom("cylinder", np.array([*rng.uniform(0.5, room - 0.5), h]),
                           np.array([r, h, 0.0]), 0.0, _OBSTACLE)
        fp = _footprint(g)
        if any(_rects_overlap(fp, r, 0.45) for r in rects):
            continue
        rects.append(fp)
        out.append(g)
    return out


def _walls(cfg: SceneConfig, room) -> list[StaticGeom]:
    t, h = cfg.wall_thickness / 2, cfg.wall_height / 2
    X, Y = room
    return [_box([-t, Y / 2, h], [t, Y / 2 + 2 * t, h], 0.0, _WALL),
            _box([X + t, Y / 2, h], [t, Y / 2 + 2 * t, h], 0.0, _WALL),
            _box([X / 2, -t, h], [X / 2, t, h], 0.0, _WALL),
            _box([X / 2, Y + t, h], [X / 2, t, h], 0.0, _WALL)]


def _place_on(rng, rec: Receptacle, radius: float, near=None, within: float = 0.0):
    """A random floor point on ``rec``'s top keeping ``radius`` from its edges (or None)."""
    margin = rec.half_extent - radius - 0.01
    if np.any(margin <= 0):
        return None
    if near is None:
        local = rng.uniform(-margin, margin)
        return rec.center + _rot2(rec.yaw) @ local
    a, r = rng.uniform(0, 2 * np.pi), within * math.sqrt(rng.uniform())
    p = near + r * np.array([math.cos(a), math.sin(a)])
    local = _rot2(rec.yaw).T @ (p - rec.center)
    return p if np.all(np.abs(local) <= margin) else None


def _make_scene_object(i, kind, rng, rec: Receptacle, xy, pool: int,
                       first: int = 0) -> SceneObject:
    if pool > 0:
        instance = first + int(rng.integers(pool))
        parts, mass = library_object(kind, instance)
    else:
        instance = -1
        parts, mass = make_parts(kind, rng)
    yaw = float(rng.uniform(-np.pi, np.pi))
    z = rec.height - min(float(part_bounds(p)[0, 2]) for p in parts) + 0.001
    hue = rng.uniform(0.2, 0.95, size=3)
    return SceneObject(f"obj{i}", kind, parts, np.array([xy[0], xy[1], z]), yaw_quat(yaw),
                       mass, (*hue, 1.0), instance)


def _rotated_radius(obj: SceneObject) -> float:
    return obj.radius  # the footprint radius about z does not depend on the yaw


def _sample_objects(rng, cfg: SceneConfig, receptacles, cluttered: bool):
    """Target first, then distractors; returns (objects, target index) or None."""
    target_rec = receptacles[int(rng.integers(len(receptacles)))]
    for _ in range(100):  # a target the gripper can close on
        kind = OBJECT_KINDS[int(rng.integers(len(OBJECT_KINDS)))]
        parts_rng = np.random.default_rng(rng.integers(2**63))
        target = _make_scene_object(0, kind, parts_rng, target_rec, (0.0, 0.0),
                                    cfg.object_pool, cfg.object_first)
        bounds = np.stack([part_bounds(p) for p in target.parts])
        extent = bounds[:, 1].max(axis=0) - bounds[:, 0].min(axis=0)
        if extent.min() <= cfg.target_max_min_extent:
            break
    xy = _place_on(rng, target_rec, _rotated_radius(target))
    if xy is None:
        return None
    target = SceneObject(target.name, target.kind, target.parts,
                         np.array([xy[0], xy[1], target.pos[2]]), target.quat, target.mass,
                         target.rgba, target.instance)
    objects = [target]
    if cluttered:
        n = int(rng.integers(cfg.n_clutter[0], cfg.n_clutter[1] + 1))
    else:
        n = int(rng.integers(cfg.n_sparse_distractors[0], cfg.n_sparse_distractors[1] + 1))
    for _ in range(30 * max(n, 1)):
        if len(objects) == n + 1:
            break
        kind = OBJECT_KINDS[int(rng.integers(len(OBJECT_KINDS)))]
        rec = target_rec if cluttered else receptacles[int(rng.integers(len(receptacles)))]
        obj = _make_scene_object(len(objects), kind, np.random.default_rng(rng.integers(2**63)),
                                 rec, (0.0, 0.0), cfg.object_pool, cfg.object_first)
        r = _rotated_radius(obj)
        if cluttered:
            xy = _place_on(rng, rec, r, near=target.pos[:2], within=cfg.clutter_radius)
        else:
            xy = _place_on(rng, rec, r)
        if xy is None:
            continue
        ok = True
        for other in objects:
            d = float(np.hypot(*(xy - other.pos[:2])))
            same_level = abs(other.pos[2] - obj.pos[2]) < 0.3
            if same_level and d < r + _rotated_radius(other) + cfg.object_gap:
                ok = False
            if not cluttered and other is target and d < cfg.sparse_clearance + r:
                ok = False
        if ok:
            objects.append(SceneObject(obj.name, obj.kind, obj.parts,
                                       np.array([xy[0], xy[1], obj.pos[2]]), obj.quat, obj.mass,
                                       obj.rgba, obj.instance))
    return objects, 0


def _sample_start(rng, cfg: SceneConfig, room, goal, static, robot_radius: float):
    rects = [_footprint(g) for g in static]
    for _ in range(300):
        d = rng.uniform(*cfg.start_distance)
        a = rng.uniform(0, 2 * np.pi)
        p = goal[:2] + d * np.array([math.cos(a), math.sin(a)])
        clear = robot_radius + cfg.start_clearance
        if np.any(p < clear) or np.any(p > room - clear):
            continue
        if all(point_rect_distance(p, c, y, h) > clear for c, y, h in rects):
            return np.array([p[0], p[1], rng.uniform(-np.pi, np.pi)])
    return None


def resample_start(episode: Episode, rng: np.random.Generator,
                   start_distance: tuple[float, float], robot_radius: float,
                   config: SceneConfig | None = None) -> Episode | None:
    """``episode`` with a new robot start: a horizontal distance to the target drawn uniformly
    from ``start_distance`` (m), a random bearing and heading, clear of the walls, obstacles
    and receptacles by ``robot_radius`` + ``config.start_clearance`` as every start is; None
    when 300 draws find no such pose. The scene is unchanged (a solvable episode stays
    solvable: solvability does not depend on the start).

    Args:
        episode: the episode.
        rng: the generator the pose is drawn from.
        start_distance: (min, max) robot-to-target distance, m, 0 < min <= max.
        robot_radius: the robot's footprint radius, m.
        config: scene settings (``start_clearance``; the defaults when None).
    """
    lo, hi = start_distance
    if not 0 < lo <= hi:
        raise ValueError(f"start_distance: expected 0 < min <= max, got {start_distance}")
    cfg = replace(config or SceneConfig(), start_distance=(float(lo), float(hi)))
    static = tuple(episode.static) + tuple(g for r in episode.receptacles for g in r.geoms)
    start = _sample_start(rng, cfg, np.asarray(episode.room_size), episode.target_object.pos,
                          static, robot_radius)
    return None if start is None else replace(episode, start=start)


def episode_draws(seed: int, robot_name: str, robot_radius: float, cluttered: bool,
                  config: SceneConfig | None = None, max_draws: int = 10_000):
    """The valid episodes one seed's generator draws, in order (an iterator).

    ``generate_episode`` takes the first; a filter that rejects draws (such as the
    solvability test of the v1 evaluation sets) takes the next, so that its result is still a
    function of the seed. Arguments as ``generate_episode``; ``max_draws`` bounds the attempts
    (valid or not) before RuntimeError.
    """
    if seed < 0:
        raise ValueError(f"seed: must be non-negative, got {seed}")
    if robot_radius <= 0:
        raise ValueError(f"robot_radius: must be positive, got {robot_radius}")
    cfg = config or SceneConfig()
    rng = np.random.default_rng(np.random.PCG64(seed))
    for _ in range(max_draws):
        room = rng.uniform(cfg.room_min, cfg.room_max, size=2)
        receptacles = _sample_receptacles(rng, cfg, room)
        if len(receptacles) < cfg.n_receptacles[0]:
            continue
        obstacles = _sample_obstacles(rng, cfg, room, receptacles)
        sampled = _sample_objects(rng, cfg, receptacles, cluttered)
        if sampled is None:
            continue
        objects, target = sampled
        static = tuple(_walls(cfg, room) + obstacles)
        all_static = static + tuple(g for r in receptacles for g in r.geoms)
        start = _sample_start(rng, cfg, room, objects[target].pos, all_static, robot_radius)
        if start is None:
            continue
        yield Episode(int(seed), robot_name, bool(cluttered), room, static, tuple(receptacles),
                      tuple(objects), target, start)
    raise RuntimeError(f"seed {seed}: no further valid episode in {max_draws} draws; "
                       "widen SceneConfig")


def generate_episode(seed: int, robot_name: str, robot_radius: float, cluttered: bool,
                     config: SceneConfig | None = None) -> Episode:
    """Generate one episode, deterministic in its arguments.

    Args:
        seed: non-negative integer seed.
        robot_name: robot the start pose is for (recorded in the episode).
        robot_radius: footprint radius of that robot (its arm in the home pose included), m.
        cluttered: cluttered (True) or non-cluttered (False) episode.
        config: generator parameters; the defaults when None.

    Returns:
        The Episode. Rejected draws (no room for the robot, a receptacle too small) restart
        from the same generator, so the result is still a function of the seed.
    """
    try:
        return next(episode_draws(seed, robot_name, robot_radius, cluttered, config,
                                  max_draws=100))
    except RuntimeError:
        raise RuntimeError(f"seed {seed}: no valid episode in 100 draws; widen SceneConfig") \
            from None
