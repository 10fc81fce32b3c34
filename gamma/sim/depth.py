"""Z-depth images from MuJoCo cameras without OpenGL: rasterised (default) or ray-cast.

Two backends, neither needs a system package (EGL/OSMesa rendering would need Debian's Mesa):
- ``"raster"`` (default): gamma.sim.raster, a numba triangle rasteriser; fast.
- ``"raycast"``: MuJoCo's own ray caster (``mujoco.mj_multiRay``) from the camera centre;
  exact on MuJoCo's analytic primitives, about 0.5-1.5 ms per 64x64 image measured here: the
  reference the rasteriser is tested against (tests/test_sim_depth.py).
benchmarks/env.py times both on the machine it runs on.

The image follows gamma.geometry.camera: pixel (v, u) looks along the camera-frame (OpenCV)
direction ``((u + 0.5 - cx)/fx, (v + 0.5 - cy)/fy, 1)``, and holds the z-depth (metres along
the optical axis) of the first surface hit, or 0 for no hit within ``max_depth``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from gamma.geometry.camera import OPENGL_TO_OPENCV, intrinsics_from_fov, pixel_rays


@dataclass(frozen=True)
class DepthConfig:
    """Depth-image settings, shared by the head and gripper cameras.

    Attributes:
        width: image width, pixels (default 64).
        height: image height, pixels (default 64).
        max_depth: rays stop here; farther surfaces read 0 (no return), m.
        see_robot: whether the robot's own geoms appear in the images (the housing body of
            each camera is always skipped).
        backend: ``"raster"`` or ``"raycast"``.
    """

    width: int = 64
    height: int = 64
    max_depth: float = 10.0
    see_robot: bool = True
    backend: str = "raster"

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"width, height: must be positive, got {self.width}x{self.height}")
        if self.max_depth <= 0:
            raise ValueError(f"max_depth: must be positive, got {self.max_depth}")
        if self.backend not in ("raster", "raycast"):
            raise ValueError(f"backend: expected 'raster' or 'raycast', got {self.backend!r}")


def camera_pose_cv(data: mujoco.MjData, cam_id: int) -> np.ndarray:
    """(4, 4) ``T_world_camera`` of a MuJoCo camera's OpenCV optical frame (needs mj_camlight)."""
    T = np.eye(4)
    T[:3, :3] = data.cam_xmat[cam_id].reshape(3, 3)
    T[:3, 3] = data.cam_xpos[cam_id]
    return T @ OPENGL_TO_OPENCV


class DepthCamera:
    """A pinhole depth camera bound to one MuJoCo camera id.

    Args:
        model: the compiled model.
        cam_id: MuJoCo camera id.
        fovy_deg: vertical field of view, degrees.
        exclude_body: body id whose geoms the rays skip (-1 for none).
        config: resolution and range.

    Attributes:
        K: (3, 3) intrinsics, pixels.
    """

    def __init__(self, model: mujoco.MjModel, cam_id: int, fovy_deg: float, exclude_body: int,
                 config: DepthConfig):
        self.model, self.cam_id = model, cam_id
        self.exclude_body, self.config = exclude_body, config
        self.K = intrinsics_from_fov(config.width, config.height, fovy_deg)
        rays = pixel_rays(config.width, config.height, self.K).reshape(-1, 3)
        norm = np.linalg.norm(rays, axis=1, keepdims=True)
        self._dirs_cv = rays / norm          # unit directions, camera (OpenCV) frame
        self._z_of_unit = (1.0 / norm[:, 0])  # z-depth per metre along the unit ray
        n = rays.shape[0]
        self._vec = np.empty(3 * n)
        self._geom = np.empty(n, np.int32)
        self._dist = np.empty(n)
        self._group = np.array([1, int(config.see_robot), 0, 0, 0, 0], np.uint8)

    def render(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """Cast the image's rays in the current state (camera poses must be up to date).

        Args:
            data: MjData after mj_kinematics + mj_camlight (or mj_forward).
            out: optional (H, W) float32 array to write into.

        Returns:
            (H, W) float32 z-depth, m; 0 = no return.
        """
        R = data.cam_xmat[self.cam_id].reshape(3, 3) @ OPENGL_TO_OPENCV[:3, :3]
        np.matmul(self._dirs_cv, R.T, out=self._vec.reshape(-1, 3))
        mujoco.mj_multiRay(self.model, data, data.cam_xpos[self.cam_id], self._vec, self._group,
                           1, self.exclude_body, self._geom, self._dist, None,
                           self._geom.shape[0], self.config.max_depth)
        # mj_multiRay's cutoff drops geoms, not far hits: apply max_depth to the hits as well
        hit = (self._geom >= 0) & (self._dist <= self.config.max_depth)
        z = np.where(hit, self._dist * self._z_of_unit, 0.0)
        h, w = self.config.height, self.config.width
        if out is None:
            return z.reshape(h, w).astype(np.float32)
        out[...] = z.reshape(h, w)
        return out

    def pose(self, data: mujoco.MjData) -> np.ndarray:
        """(4, 4) world pose of the camera's OpenCV optical frame."""
        return camera_pose_cv(data, self.cam_id)


def visible_geoms(model: mujoco.MjModel, exclude_body: int, see_robot: bool) -> np.ndarray:
    """(ngeom,) bool: geoms in group 0 (scene), group 1 (robot) if ``see_robot``, not on
    ``exclude_body``."""
    group = model.geom_group
    mask = (group == 0) | ((group == 1) & see_robot)
    return mask & (model.geom_bodyid != exclude_body)


class RasterDepthCamera:
    """DepthCamera's interface on the rasteriser (gamma.sim.raster).

    Args:
        model: the compiled model.
        scene: the model's SceneTriangles (shared by its cameras).
        cam_id, fovy_deg, exclude_body, config: as DepthCamera.

    Attributes:
        K: (3, 3) intrinsics, pixels.
    """

    def __init__(self, model, scene, cam_id: int, fovy_deg: float, exclude_body: int,
                 config: DepthConfig):
        from gamma.sim.raster import RasterCamera

        self.cam_id, self.config = cam_id, config
        self.K = intrinsics_from_fov(config.width, config.height, fovy_deg)
        self._cam = RasterCamera(scene, self.K, config.width, config.height,
                                 visible_geoms(model, exclude_body, config.see_robot),
                                 config.max_depth)

    def render(self, data: mujoco.MjData, out: np.ndarray | None = None,
               update: bool = True) -> np.ndarray:
        """(H, W) float32 z-depth, m (0 = no return); ``update=False`` reuses this frame's
        world vertices (when another camera of the same model rendered it already)."""
        z = self._cam.render_pose(data, camera_pose_cv(data, self.cam_id), update)
        if out is None:
            return z.astype(np.float32)
        out[...] = z
        return out

    def pose(self, data: mujoco.MjData) -> np.ndarray:
        """(4, 4) world pose of the camera's OpenCV optical frame."""
        return camera_pose_cv(data, self.cam_id)


def make_cameras(model: mujoco.MjModel, cameras, config: DepthConfig) -> list:
    """Depth cameras of one model for ``cameras`` = [(cam_id, fovy_deg, exclude_body), ...].

    An entry may carry a fourth element, its own DepthConfig (e.g. a higher resolution of
    the same camera); its ``backend`` and ``see_robot`` must be ``config``'s, since the
    cameras of one model share one set of scene triangles.
    """
    entries = []
    for entry in cameras:
        own = entry[3] if len(entry) > 3 else config
        if (own.backend, own.see_robot) != (config.backend, config.see_robot):
            raise ValueError("make_cameras: every camera's DepthConfig must share backend and "
                             f"see_robot ({config.backend!r}, {config.see_robot}); got "
                             f"({own.backend!r}, {own.see_robot})")
        entries.append((*entry[:3], own))
    if config.backend == "raycast":
        return [DepthCamera(model, c, f, e, own) for c, f, e, own in entries]
    from gamma.sim.raster import SceneTriangles

    see = visible_geoms(model, -1, config.see_robot)
    scene = SceneTriangles(model, see)
    return [RasterDepthCamera(model, scene, c, f, e, own) for c, f, e, own in entries]
