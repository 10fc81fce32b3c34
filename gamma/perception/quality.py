"""Ground-truth checks of grasps against a known mesh and support plane (tests, benchmarks).

A grasp is **antipodal** w.r.t. the true geometry if, closing the jaws along the closing axis
at the given pose, each finger's first contact (the mesh surface point with the largest
``|y|`` on its side inside the closing region) has an outward surface normal within the
friction cone (half-angle atan(mu)) of the finger's pushing direction (-y for the +y finger),
and the contacts' separation is within the gripper's opening range. The contact normal is the
mean of the face normals of dense surface samples within ``contact_tol`` of the extreme (a
flat face gives its own normal, a curved surface the normal at the extreme, an edge a blend).

A grasp is **collision-free** if no dense surface sample lies inside a finger or the palm box
(shrunk by ``tolerance``), no point of a box lies inside the (convex) mesh, and no box corner
lies below the support plane. The approach corridor is not part of this check: it is the
pose that must be free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from gamma.grasps.grasp_set import GraspSet
from gamma.grasps.gripper import GripperModel


@dataclass(frozen=True)
class GraspTruth:
    """Per-grasp ground truth flags.

    Attributes:
        antipodal: (N,) bool, antipodal with the given friction and opening range.
        collision_free: (N,) bool, gripper free of the mesh and the support plane.
        contact_angle_deg: (N,) larger of the two contact normals' angles to the closing
            axis, degrees (inf where a side has no contact).
        contact_width: (N,) separation of the two contacts along the closing axis, metres.
    """

    antipodal: np.ndarray
    collision_free: np.ndarray
    contact_angle_deg: np.ndarray
    contact_width: np.ndarray

    @property
    def good(self) -> np.ndarray:
        """(N,) bool: antipodal and collision-free."""
        return self.antipodal & self.collision_free


class MeshTruth:
    """Dense surface samples of a mesh for ``check``.

    Args:
        mesh: the true object, same frame as the grasps to check, metres.
        density: surface samples per square millimetre.
        seed: sampling seed.
        plane_z: height of the support plane (world z), or None for none.
    """

    def __init__(self, mesh: trimesh.Trimesh, density: float = 1.5, seed: int = 0,
                 plane_z: float | None = 0.0):
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise ValueError("mesh: expected a non-empty trimesh.Trimesh")
        n = int(np.clip(mesh.area * 1e6 * density, 2000, 400_000))
        pts, face = trimesh.sample.sample_surface(mesh, n, seed=seed)
        self.points = np.asarray(pts)
        self.normals = np.asarray(mesh.face_normals)[face]
        self.convex = bool(mesh.is_convex)
        self.planes = (np.asarray(mesh.face_normals), np.asarray(mesh.triangles_center))
        self.plane_z = plane_z

    def inside(self, q: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(..., 3) points -> (...) bool, deeper than ``margin`` inside the convex mesh (False
        for every point of a non-convex mesh, whose interior is not tested)."""
        if not self.convex:
            return np.zeros(q.shape[:-1], dtype=bool)
        n, c = self.planes
        d = np.einsum("...j,fj->...f", q, n) - np.einsum("fj,fj->f", c, n)
        return np.all(d < -margin, axis=-1)

    def check(self, grasps: GraspSet, gripper: GripperModel | None = None,
              friction: float = 0.4, contact_tol: float = 0.001,
              tolerance: float = 0.0005, collisions: bool = True) -> GraspTruth:
        """Antipodal and collision-free flags of ``grasps`` (same frame as the mesh).

        Args:
            grasps: N grasps with widths and depths (defaults: max width, 0.02 m).
            gripper: gripper dimensions (default ``GripperModel()``).
            friction: friction coefficient mu (cone half-angle atan(mu)).
            contact_tol: samples within this of the extreme form the contact, metres.
            tolerance: boxes are shrunk by this before testing, metres.
            collisions: False skips the collision test (``collision_free`` all True).
        """
        grip = gripper or GripperModel()
        n = len(grasps)
        widths = grasps.widths if grasps.widths is not None else np.full(n, grip.max_width)
        depths = grasps.depths if grasps.depths is not None else np.full(n, 0.02)
        rot, pos = grasps.rotations, grasps.positions
        anti = np.zeros(n, dtype=bool)
        free = np.zeros(n, dtype=bool)
        angle = np.full(n, np.inf)
        cwidth = np.full(n, np.inf)
        cone = np.degrees(np.arctan(friction))
        hh = grip.finger_height / 2
        for i in range(n):
            local = (self.points - pos[i]) @ rot[i]
            nl = self.normals @ rot[i]
            x, y, z = local[:, 0], local[:, 1], local[:, 2]
            base = depths[i] - grip.finger_depth
            region = (np.abs(z) < hh) & (x > base) & (x < depths[i]) & \
                (np.abs(y) <= widths[i] / 2)
            if region.sum() >= 2:
                ys, ns = y[region], nl[region]
                side_angles = []
                for sign in (1.0, -1.0):
                    ext = (sign * ys).max()
                    near = sign * ys >= ext - contact_tol
                    m = ns[near].mean(0)
                    m /= max(np.linalg.norm(m), 1e-12)
                    side_angles.append(np.degrees(np.arccos(np.clip(sign * m[1], -1, 1))))
                angle[i] = max(side_angles)
                cwidth[i] = ys.max() - ys.min()
                anti[i] = (angle[i] <= cone) and grip.min_width <= cwidth[i] <= grip.max_width
            free[i] = not collisions or self._free(local, pos[i], rot[i], widths[i], depths[i],
                                                   grip, tolerance)
        return GraspTruth(anti, free, angle, cwidth)

    def _free(self, local, pos, rot, width, depth, grip, tol) -> bool:
        lower, upper = grip.boxes(width, depth)
        lower, upper = lower + tol, upper - tol
        for lo, hi in zip(lower, upper):
            if np.any(np.all((local > lo) & (local < hi), axis=1)):
                return False
            # A 4 x 4 x 4 grid of each box: catches a box buried inside the mesh.
            g = np.stack(np.meshgrid(*[np.linspace(lo[j], hi[j], 4) for j in range(3)],
                                     indexing="ij"), -1).reshape(-1, 3)
            world = g @ rot.T + pos
            if np.any(self.inside(world, tol)):
                return False
            if self.plane_z is not None and np.any(world[:, 2] < self.plane_z - tol):
                return False
        return True
