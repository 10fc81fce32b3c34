"""Depth (and flat-shaded colour) images of a MuJoCo scene by triangle rasterisation.

Why: ray casting with ``mj_multiRay`` costs about 0.5-1.5 ms per 64x64 image here, two images
per step cap an environment near 400 steps/s per core; rasterising the scene's few thousand
triangles with numba costs a fraction of that and, like ray casting, needs no system package
(no OpenGL, EGL or OSMesa). Results agree with ``mj_multiRay`` exactly on planar surfaces
(boxes, planes, convex meshes) and within the tessellation error on curved primitives
(cylinders with CYLINDER_SECTIONS sides, spheres as subdivided icosahedra); see
tests/test_sim_depth.py.

Geometry: every geom of the model is turned once into triangles in its own frame
(``SceneTriangles``); each frame its vertices are moved by ``geom_xpos``/``geom_xmat`` and
drawn, one group per geom, by the package's rasteriser (gamma.geometry.raster).
"""

from __future__ import annotations

import mujoco
import numba
import numpy as np
import trimesh

from gamma.geometry.raster import rasterize

#: Sides of a tessellated cylinder or capsule.
CYLINDER_SECTIONS = 24
#: Vertex-clustering cell for robot meshes (geom group 1), m: the Fetch STL files hold about
#: 35,000 triangles, mostly sub-millimetre detail; snapping vertices to a 1 cm grid keeps the
#: shape to within a centimetre and cuts the triangles several-fold. Scene geoms are exact.
ROBOT_MESH_CELL = 0.01

_CLUSTERED: dict = {}


def cluster_mesh(verts: np.ndarray, faces: np.ndarray, cell: float):
    """Vertex-clustering decimation: snap vertices to a ``cell`` grid, merge them, drop the
    triangles that collapsed. Returns (V', 3) vertices (cluster means) and (F', 3) faces."""
    keys = np.floor(verts / cell).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    n = inverse.max() + 1
    sums = np.zeros((n, 3))
    np.add.at(sums, inverse, verts)
    counts = np.bincount(inverse, minlength=n)[:, None]
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[keep]
    f = np.unique(np.sort(f, axis=1), axis=0) if len(f) else f  # drop duplicates
    return sums / counts, f.astype(np.int64)


def _unit_primitive(kind: str) -> tuple[np.ndarray, np.ndarray]:
    if kind == "box":
        m = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    elif kind == "cylinder":
        m = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=CYLINDER_SECTIONS)
    elif kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)  # 1.3 mm sagitta at r=0.3
    else:
        raise ValueError(kind)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


_UNIT = {}


def _geom_triangles(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices in the geom frame and (F, 3) faces of geom ``g``."""
    t = int(model.geom_type[g])
    s = model.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_MESH:
        mid = model.geom_dataid[g]
        va, vn = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        fa, fn = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        v = model.mesh_vert[va:va + vn].astype(float)
        f = model.mesh_face[fa:fa + fn].astype(np.int64)
        if model.geom_group[g] == 1 and ROBOT_MESH_CELL > 0:
            key = (model.mesh(mid).name, int(vn), int(fn), v[:4].tobytes())
            if key not in _CLUSTERED:
                _CLUSTERED[key] = cluster_mesh(v, f, ROBOT_MESH_CELL)
            return _CLUSTERED[key]
        return v, f
    if t == G.mjGEOM_PLANE:
        x, y = (s[0] or 50.0), (s[1] or 50.0)
        v = np.array([[-x, -y, 0], [x, -y, 0], [x, y, 0], [-x, y, 0]], float)
        return v, np.array([[0, 1, 2], [0, 2, 3]], np.int64)
    if t == G.mjGEOM_CAPSULE:
        r, h = s[0], s[1]
        # trimesh's count is (profile segments over both caps, sides around the axis)
        n = CYLINDER_SECTIONS
        m = trimesh.creation.capsule(height=2 * h, radius=r, count=[n, n])
        return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    # int keys: pybind enums do not hash like the ints that geom_type holds
    kind = {int(G.mjGEOM_BOX): "box", int(G.mjGEOM_CYLINDER): "cylinder",
            int(G.mjGEOM_SPHERE): "sphere", int(G.mjGEOM_ELLIPSOID): "sphere"}.get(t)
    if kind is None:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    if kind not in _UNIT:
        _UNIT[kind] = _unit_primitive(kind)
    v, f = _UNIT[kind]
    if t == G.mjGEOM_BOX or t == G.mjGEOM_ELLIPSOID:
        scale = s[:3]
    elif t == G.mjGEOM_CYLINDER:
        scale = np.array([s[0], s[0], s[1]])
    else:
        scale = np.array([s[0]] * 3)
    return v * scale, f


class SceneTriangles:
    """All geoms of a model as triangles in their own frames.

    Args:
        model: the compiled model.
        geom_mask: (ngeom,) bool, geoms to include (None = all).

    Attributes:
        verts: (V, 3) float64 vertices, geom frames.
        vert_geom: (V,) int64 geom of each vertex.
        faces: (F, 3) int64 vertex indices.
        face_geom: (F,) int64 geom of each face.
        geom_face_start: (ngeom + 1,) face ranges per geom.
        geom_radius: (ngeom,) bounding radius of each geom's vertices about its origin, m.
    """

    def __init__(self, model: mujoco.MjModel, geom_mask=None):
        verts, vgeom, faces, fgeom = [], [], [], []
        starts = [0]
        radius = np.zeros(model.ngeom)
        nv = 0
        for g in range(model.ngeom):
            if geom_mask is None or geom_mask[g]:
                v, f = _geom_triangles(model, g)
            else:
                v, f = np.zeros((0, 3)), np.zeros((0, 3), np.int64)
            verts.append(v)
            vgeom.append(np.full(len(v), g, np.int64))
            faces.append(f + nv)
            fgeom.append(np.full(len(f), g, np.int64))
            nv += len(v)
            starts.append(starts[-1] + len(f))
            radius[g] = np.linalg.norm(v, axis=1).max() if len(v) else 0.0
        self.verts = np.concatenate(verts)
        self.vert_geom = np.concatenate(vgeom)
        self.faces = np.concatenate(faces).astype(np.int64)
        self.face_geom = np.concatenate(fgeom)
        self.geom_face_start = np.asarray(starts, np.int64)
        self.geom_radius = radius
        self.world = np.empty_like(self.verts)

    def update(self, data: mujoco.MjData) -> np.ndarray:
        """(V, 3) world-frame vertices for the current geom poses."""
        _transform(self.verts, self.vert_geom, data.geom_xpos, data.geom_xmat, self.world)
        return self.world


@numba.njit(cache=True, fastmath=False)
def _transform(verts, vgeom, xpos, xmat, out):
    for i in range(verts.shape[0]):
        g = vgeom[i]
        x, y, z = verts[i, 0], verts[i, 1], verts[i, 2]
        for r in range(3):
            out[i, r] = (xmat[g, 3 * r] * x + xmat[g, 3 * r + 1] * y + xmat[g, 3 * r + 2] * z
                         + xpos[g, r])


class RasterCamera:
    """Depth images of one camera by rasterisation (same interface as DepthCamera).

    Args:
        scene: the model's SceneTriangles (shared by the cameras of one model).
        K: (3, 3) intrinsics.
        width, height: image size.
        geom_mask: (ngeom,) bool, geoms this camera sees.
        max_depth: farther surfaces read 0, m.
    """

    def __init__(self, scene: SceneTriangles, K, width: int, height: int, geom_mask,
                 max_depth: float):
        self.scene, self.K = scene, np.asarray(K, float)
        self.width, self.height, self.max_depth = width, height, max_depth
        self.geom_mask = np.asarray(geom_mask, np.bool_)
        self.zbuf = np.empty((height, width))
        self.idbuf = np.empty((height, width), np.int64)

    def render_pose(self, data: mujoco.MjData, T_world_cam: np.ndarray,
                    update: bool = True) -> np.ndarray:
        """(H, W) float64 z-depth (0 = none) seen from OpenCV pose ``T_world_cam`` (4, 4).

        ``update=False`` reuses world vertices already computed this frame.
        """
        world = self.scene.update(data) if update else self.scene.world
        rasterize(world, self.scene.faces, self.scene.geom_face_start, self.scene.geom_radius,
                  data.geom_xpos, self.geom_mask, T_world_cam, self.K, self.width, self.height,
                  self.max_depth, self.zbuf, self.idbuf)
        return self.zbuf


def shade(scene: SceneTriangles, model: mujoco.MjModel, idbuf: np.ndarray,
          light=(0.3, 0.5, 0.8)) -> np.ndarray:
    """(H, W, 3) uint8 flat-shaded colours of a triangle-id buffer (background dark grey)."""
    light = np.asarray(light, float) / np.linalg.norm(light)
    w = scene.world
    f = scene.faces
    n = np.cross(w[f[:, 1]] - w[f[:, 0]], w[f[:, 2]] - w[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    lum = 0.35 + 0.65 * np.abs(n @ light)
    rgb = model.geom_rgba[scene.face_geom, :3] * lum[:, None]
    out = np.full((*idbuf.shape, 3), 40, np.uint8)
    hit = idbuf >= 0
    out[hit] = np.clip(rgb[idbuf[hit]] * 255, 0, 255).astype(np.uint8)
    return out
