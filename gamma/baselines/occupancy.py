"""What a robot has seen, and whether its own body at a configuration runs into it.

``RobotShape`` holds the robot's own collision geometry (from a model holding the robot, e.g.
gamma.sim.robot_model.build_robot_model): every robot geom as a primitive or, for meshes, the
convex hull MuJoCo collides them as, with signed distances to points in the geom's frame.

``ObservedWorld`` accumulates the depth images of the robot's cameras into a point map, world
frame, and tests robot configurations against it:

- every valid pixel of a depth image is back-projected (gamma.geometry.camera) to a world point
  that stands for a ball of radius ``footprint_scale`` times its pixel footprint (depth / focal
  length, the spacing of neighbouring pixels' points there), clipped to [``min_radius``,
  ``max_radius``]: the balls of one image cover the surface it saw without holes;
- points on the floor (below ``floor_height``; the robot stands on the floor and never collides
  with it) and points on the robot itself (within ``self_margin`` of its geoms at the
  configuration the image was taken from) are dropped;
- points are merged into cells of ``voxel`` m, each keeping its smallest radius; when a later
  image sees a stored point's surface again from closer, the point takes the new, smaller
  radius; when it sees through a stored point (its pixel reads a surface more than
  ``see_through`` m behind it), the point is removed (something moved, e.g. a pushed object);
- where the robot stands, space is free (``carve``): points inside its geoms are removed and
  balls reaching into them shrink to end at its surface (the robot stood there; a ball's
  inflation, not an obstacle, put them there);
- **space no camera has seen is free**: the map holds only what was observed, so a planner on
  it is optimistic about what lies outside its cameras' views (it may plan into an unseen
  obstacle; the simulator then refuses the move and the planner can plan again with what it
  has seen by then).

``ObservedWorld.free(data)`` is True when no stored point's ball reaches into a robot geom at
the state ``data`` holds, apart from points within ``exempt_radius`` of ``exempt_center`` (the
target, which a grasp must touch). Distances to meshes are the convex hull's largest plane
distance, a lower bound outside the hull near its edges (conservative: it may report a
collision a little early there).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial import ConvexHull, cKDTree

from gamma.geometry.camera import depth_to_camera_points
from gamma.geometry.transforms import transform_points


@dataclass(frozen=True)
class OccupancyConfig:
    """Settings of the observed point map.

    Attributes:
        voxel: cell size of the merged map, m.
        footprint_scale: a point's ball radius in pixel footprints (0.71 covers the square
            between four neighbouring pixels' points).
        min_radius: smallest ball radius, m.
        max_radius: largest ball radius, m (far points are kept, with at most this radius).
        max_depth: pixels farther than this along the optical axis are not used, m.
        floor_height: points below this height are the floor, m.
        self_margin: points within this distance of the robot's own geoms at the image's
            configuration are the robot, m.
        see_through: a stored point in a camera's view whose pixel reads a surface more than
            this far behind it is removed; one within it is seen again, m.
    """

    voxel: float = 0.015
    footprint_scale: float = 0.75
    min_radius: float = 0.005
    max_radius: float = 0.03
    max_depth: float = 6.0
    floor_height: float = 0.03
    self_margin: float = 0.03
    see_through: float = 0.03

    def __post_init__(self):
        for name in ("voxel", "footprint_scale", "min_radius", "max_depth", "self_margin",
                     "see_through"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be positive, got {getattr(self, name)}")
        if self.max_radius < self.min_radius:
            raise ValueError(f"max_radius: must be >= min_radius ({self.min_radius}), got "
                             f"{self.max_radius}")


_SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX, _MESH = (
    int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID), int(mujoco.mjtGeom.mjGEOM_CYLINDER),
    int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_MESH))


class RobotShape:
    """The collision geoms of the robot in a MuJoCo model.

    Args:
        model: a model holding the robot.
        robot_geom: (ngeom,) bool, the robot's geoms (ModelIndex.robot_geom).
        max_planes: a mesh's convex hull keeps at most this many face planes, spread over the
            directions, plus the six of its bounding box (dropping planes only grows the
            polytope: the test stays conservative, and it is much cheaper on finely meshed
            parts).

    Attributes:
        geoms: (G,) ids of the robot geoms that collide (contype or conaffinity set).
        rbound: (G,) bounding-sphere radius of each about its frame origin, m.
    """

    def __init__(self, model: mujoco.MjModel, robot_geom: np.ndarray, max_planes: int = 32):
        ids = [g for g in np.flatnonzero(robot_geom)
               if model.geom_contype[g] or model.geom_conaffinity[g]]
        self.geoms = np.array(ids, dtype=int)
        self.types = model.geom_type[self.geoms].astype(int)
        self.sizes = model.geom_size[self.geoms].astype(np.float64)
        self.planes: dict[int, np.ndarray] = {}
        rbound, half = [], []
        for k, g in enumerate(self.geoms):
            t, s = self.types[k], self.sizes[k]
            if t == _MESH:
                m = model.geom_dataid[g]
                a, n = model.mesh_vertadr[m], model.mesh_vertnum[m]
                v = np.asarray(model.mesh_vert[a:a + n], dtype=np.float64)
                self.planes[k] = hull_planes(v, max_planes)
                rbound.append(float(np.linalg.norm(v, axis=1).max()))
                half.append(np.abs(v).max(axis=0))
            elif t in (_SPHERE, _CAPSULE, _ELLIPSOID, _CYLINDER, _BOX):
                rbound.append(float(model.geom_rbound[g]))
                half.append({_SPHERE: np.full(3, s[0]), _CAPSULE: np.array([s[0], s[0],
                                                                            s[0] + s[1]]),
                             _ELLIPSOID: s, _CYLINDER: np.array([s[0], s[0], s[1]]),
                             _BOX: s}[t])
            else:
                raise ValueError(f"robot geom {g}: type {mujoco.mjtGeom(t).name} has no "
                                 "distance function here")
        self.rbound = np.array(rbound)
        #: (G, 3) half extents of a box about each geom's frame origin that contains it
        self.half = np.array(half, dtype=np.float64).reshape(-1, 3)

    def signed_distance(self, k: int, p: np.ndarray) -> np.ndarray:
        """(N,) signed distance of points ``p`` (N, 3), in the frame of robot geom ``k``
        (index into ``geoms``), to its surface, m (negative inside)."""
        t, s = self.types[k], self.sizes[k]
        if t == _SPHERE:
            return np.linalg.norm(p, axis=1) - s[0]
        if t == _CAPSULE:
            axis = np.zeros_like(p)
            axis[:, 2] = np.clip(p[:, 2], -s[1], s[1])
            return np.linalg.norm(p - axis, axis=1) - s[0]
        if t == _CYLINDER:
            q = np.stack([np.hypot(p[:, 0], p[:, 1]) - s[0], np.abs(p[:, 2]) - s[1]], axis=1)
            return _box_distance(q)
        if t == _BOX:
            return _box_distance(np.abs(p) - s)
        if t == _ELLIPSOID:  # scaled-sphere distance: exact on the axes, close elsewhere
            return (np.linalg.norm(p / s, axis=1) - 1.0) * s.min()
        P = self.planes[k]
        return (p @ P[:, :3].T + P[:, 3]).max(axis=1)

    def poses(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """(G, 3) world positions and (G, 3, 3) world rotations of the robot geoms in
        ``data`` (kinematics computed)."""
        return data.geom_xpos[self.geoms], data.geom_xmat[self.geoms].reshape(-1, 3, 3)

    def near(self, data: mujoco.MjData, points: np.ndarray, margin) -> np.ndarray:
        """(N,) bool: world points (N, 3) within ``margin`` (scalar or (N,), m) of a robot
        geom in ``data``."""
        points = np.asarray(points, dtype=np.float64)
        margin = np.broadcast_to(np.asarray(margin, dtype=np.float64), (len(points),))
        out = np.zeros(len(points), dtype=bool)
        if not len(points):
            return out
        pos, rot = self.poses(data)
        reach = self.rbound + margin.max()
        sub = self._within_bounds(pos, reach, points)
        points, margin = points[sub], margin[sub]
        for k in range(len(self.geoms)):
            d = points - pos[k]
            idx = np.flatnonzero(np.einsum("ij,ij->i", d, d) < reach[k] ** 2)
            if len(idx):
                local = d[idx] @ rot[k]
                box = np.all(np.abs(local) < self.half[k] + margin[idx, None], axis=1)
                idx, local = idx[box], local[box]
                out[sub[idx]] |= self.signed_distance(k, local) < margin[idx]
        return out

    def distance(self, data: mujoco.MjData, points: np.ndarray, reach: float) -> np.ndarray:
        """(N,) signed distance of world points (N, 3) to the nearest robot geom in ``data``,
        m (negative inside); ``inf`` for points farther than ``reach`` from every geom's box."""
        points = np.asarray(points, dtype=np.float64)
        out = np.full(len(points), np.inf)
        if not len(points):
            return out
        pos, rot = self.poses(data)
        sub = self._within_bounds(pos, self.rbound + reach, points)
        points = points[sub]
        for k in range(len(self.geoms)):
            d = points - pos[k]
            idx = np.flatnonzero(np.einsum("ij,ij->i", d, d) < (self.rbound[k] + reach) ** 2)
            if len(idx):
                local = d[idx] @ rot[k]
                box = np.all(np.abs(local) < self.half[k] + reach, axis=1)
                idx, local = idx[box], local[box]
                out[sub[idx]] = np.minimum(out[sub[idx]], self.signed_distance(k, local))
        return out

    @staticmethod
    def _within_bounds(pos: np.ndarray, reach: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Indices of the points (N, 3) inside the axis-aligned box around every geom's
        sphere (centres ``pos`` (G, 3), radii ``reach`` (G,)): one pass that leaves the
        per-geom tests only the points near the robot."""
        lo = (pos - reach[:, None]).min(axis=0)
        hi = (pos + reach[:, None]).max(axis=0)
        return np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))

    def reaches(self, k: int, local: np.ndarray, radii: np.ndarray) -> bool:
        """Does any ball (centres ``local`` (N, 3) in geom ``k``'s frame, radii (N,)) reach
        into geom ``k``?"""
        box = np.all(np.abs(local) < self.half[k] + radii[:, None], axis=1)
        if not box.any():
            return False
        return bool(np.any(self.signed_distance(k, local[box]) < radii[box]))


def hull_planes(vertices: np.ndarray, max_planes: int) -> np.ndarray:
    """(F, 4) face planes ``n . x + d <= 0`` (unit n) of the convex hull of ``vertices``
    (V, 3): coplanar facets merged, at most ``max_planes`` of them chosen by farthest-point
    sampling of their normals, plus the six planes of the vertices' bounding box. The
    polytope they bound contains the hull."""
    eq = ConvexHull(vertices).equations
    eq = np.unique(np.round(eq, 6), axis=0)
    if len(eq) > max_planes:
        chosen = [int(np.argmax(eq[:, 3]))]  # the plane farthest out first
        dist = np.full(len(eq), np.inf)
        for _ in range(max_planes - 1):
            dist = np.minimum(dist, np.linalg.norm(eq[:, :3] - eq[chosen[-1], :3], axis=1))
            chosen.append(int(np.argmax(dist)))
        eq = eq[chosen]
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    box = np.concatenate([np.concatenate([np.eye(3), -hi[:, None]], axis=1),
                          np.concatenate([-np.eye(3), lo[:, None]], axis=1)])
    return np.concatenate([eq, box])


def _cell_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """(N,) int64 key of each point's cell of ``voxel`` m (21 bits per axis, so cells within
    about +-1e6 voxels of the origin map one-to-one)."""
    c = np.floor(points / voxel).astype(np.int64) + (1 << 20)
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def _box_distance(q: np.ndarray) -> np.ndarray:
    """Signed distance of a box from ``q = |p| - half_extents`` (N, D)."""
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


class ObservedWorld:
    """The point map of one episode and the collision test against it.

    Args:
        shape: the robot's own collision geometry (RobotShape).
        config: OccupancyConfig.

    Attributes:
        points: (M, 3) stored points, world frame, m.
        radii: (M,) their ball radii, m.
        exempt_center: (3,) centre of the region that may be touched (the target), or None.
        exempt_radius: radius of that region, m.
        frames: depth images added.
    """

    def __init__(self, shape: RobotShape, config: OccupancyConfig | None = None):
        self.shape, self.config = shape, config or OccupancyConfig()
        self.points = np.zeros((0, 3))
        self.radii = np.zeros(0)
        self._keys = np.zeros(0, dtype=np.int64)  # cell keys of the points, sorted
        self.exempt_center: np.ndarray | None = None
        self.exempt_radius = 0.0
        self.frames = 0
        self._tree = None

    def set_exempt(self, center, radius: float) -> None:
        """Points within ``radius`` m of ``center`` (3,) never count as obstacles."""
        if not radius >= 0:
            raise ValueError(f"radius: must be >= 0, got {radius}")
        self.exempt_center = np.asarray(center, dtype=np.float64).reshape(3)
        self.exempt_radius = float(radius)
        self._tree = None

    def add_depth(self, depth, K, camera_pose, robot_data: mujoco.MjData | None = None) -> int:
        """Add one depth image.

        Args:
            depth: (H, W) z-depth, m (0 = no return).
            K: (3, 3) intrinsics, pixels.
            camera_pose: (4, 4) ``T_world_camera`` (OpenCV optical frame).
            robot_data: the robot's state when the image was taken (a robot-only model's
                data, kinematics computed), for dropping the robot's own points; None keeps
                them.

        Returns:
            Points added (after the floor, the robot and the merge).
        """
        cfg = self.config
        depth = np.asarray(depth, dtype=np.float64)
        K = np.asarray(K, dtype=np.float64)
        T = np.asarray(camera_pose, dtype=np.float64)
        self.frames += 1
        self._revisit(depth, K, T)
        cam, _ = depth_to_camera_points(np.where(depth <= cfg.max_depth, depth, 0.0), K)
        if not len(cam):
            return 0
        pts = transform_points(T, cam)
        radii = np.clip(cfg.footprint_scale * cam[:, 2] / min(K[0, 0], K[1, 1]),
                        cfg.min_radius, cfg.max_radius)
        keep = pts[:, 2] >= cfg.floor_height
        if robot_data is not None and keep.any():
            keep[keep] = ~self.shape.near(robot_data, pts[keep], cfg.self_margin)
        return self._merge(pts[keep], radii[keep])

    def _revisit(self, depth, K, T) -> None:
        """Stored points in this image's view: removed when seen through, else given the
        smaller of their radius and this image's footprint there."""
        if not len(self.points):
            return
        cfg = self.config
        R, t = T[:3, :3], T[:3, 3]
        c = (self.points - t) @ R  # camera frame
        z = c[:, 2]
        h, w = depth.shape
        front = z > 1e-3
        u = np.full(len(z), -1)
        v = np.full(len(z), -1)
        u[front] = np.floor(K[0, 0] * c[front, 0] / z[front] + K[0, 2]).astype(int)
        v[front] = np.floor(K[1, 1] * c[front, 1] / z[front] + K[1, 2]).astype(int)
        inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        idx = np.flatnonzero(inside)
        if not len(idx):
            return
        seen = depth[v[idx], u[idx]]
        hit = (seen > 0) & (seen <= cfg.max_depth)
        through = idx[hit & (seen > z[idx] + cfg.see_through)]
        again = idx[hit & (np.abs(seen - z[idx]) <= cfg.see_through)]
        if len(again):
            r = np.clip(cfg.footprint_scale * z[again] / min(K[0, 0], K[1, 1]),
                        cfg.min_radius, cfg.max_radius)
            self.radii[again] = np.minimum(self.radii[again], r)
            self._tree = None
        if len(through):
            keep = np.ones(len(self.points), dtype=bool)
            keep[through] = False
            self.points, self.radii = self.points[keep], self.radii[keep]
            self._keys = self._keys[keep]
            self._tree = None

    def carve(self, robot_data: mujoco.MjData) -> int:
        """The robot stands where ``robot_data`` puts it, so that space is free: stored
        points inside its geoms are removed, and balls reaching into them shrink to end at
        their surface. Returns how many points changed."""
        if not len(self.points):
            return 0
        dist = self.shape.distance(robot_data, self.points, self.config.max_radius)
        touch = np.flatnonzero(dist < self.radii)
        if not len(touch):
            return 0
        inside = dist[touch] <= 0
        self.radii[touch[~inside]] = dist[touch[~inside]]
        if inside.any():
            keep = np.ones(len(self.points), dtype=bool)
            keep[touch[inside]] = False
            self.points, self.radii, self._keys = (self.points[keep], self.radii[keep],
                                                   self._keys[keep])
        self._tree = None
        return len(touch)

    def _merge(self, pts: np.ndarray, radii: np.ndarray) -> int:
        """Merge points into the map by cell of ``voxel`` m: a new cell keeps its first point,
        every cell its smallest radius; returns how many cells are new."""
        if not len(pts):
            return 0
        keys = _cell_keys(pts, self.config.voxel)
        uk, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        r = np.full(len(uk), np.inf)
        np.minimum.at(r, inverse.reshape(-1), radii)
        pos = np.searchsorted(self._keys, uk)
        known = pos < len(self._keys)
        known[known] = self._keys[pos[known]] == uk[known]
        if known.any():
            at = pos[known]
            self.radii[at] = np.minimum(self.radii[at], r[known])
        new = ~known
        if new.any():  # inserted where they sort: the map stays ordered by cell key
            self._keys = np.insert(self._keys, pos[new], uk[new])
            self.points = np.insert(self.points, pos[new], pts[first[new]], axis=0)
            self.radii = np.insert(self.radii, pos[new], r[new])
        self._tree = None
        return int(new.sum())

    def _obstacles(self):
        """The KD-tree over the stored points outside the exempt region (built lazily)."""
        if self._tree is None:
            pts, radii = self.points, self.radii
            if self.exempt_center is not None and len(pts):
                d = pts - self.exempt_center
                out = np.einsum("ij,ij->i", d, d) >= self.exempt_radius ** 2
                pts, radii = pts[out], radii[out]
            self._obs_points, self._obs_radii = pts, radii
            self._tree = cKDTree(pts) if len(pts) else False
        return self._tree

    def free(self, data: mujoco.MjData) -> bool:
        """Is the robot in ``data`` (kinematics computed) clear of every observed point's
        ball (the exempt region aside)? Unobserved space is free."""
        tree = self._obstacles()
        if tree is False:
            return True
        shape = self.shape
        pos, rot = shape.poses(data)
        rmax = float(self._obs_radii.max())
        hits = tree.query_ball_point(pos, shape.rbound + rmax)
        for k, idx in enumerate(hits):
            if not idx:
                continue
            idx = np.asarray(idx)
            local = (self._obs_points[idx] - pos[k]) @ rot[k]
            if shape.reaches(k, local, self._obs_radii[idx]):
                return False
        return True

    def colliding_points(self, data: mujoco.MjData) -> np.ndarray:
        """(K, 3) the stored points whose balls reach into the robot in ``data`` (for
        inspection)."""
        self._obstacles()
        if not len(self._obs_points):
            return np.zeros((0, 3))
        hit = self.shape.near(data, self._obs_points, self._obs_radii)
        return self._obs_points[hit]


__all__ = ["ObservedWorld", "OccupancyConfig", "RobotShape"]
