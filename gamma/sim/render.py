"""Pictures of an episode: a third-person view beside the head and gripper depth images.

The third-person view is flat-shaded by the same rasteriser as the depth cameras (no OpenGL):
a virtual camera behind and above the robot looks at the midpoint of robot and target.
"""

from __future__ import annotations

import numpy as np

from gamma.geometry.camera import intrinsics_from_fov, look_at
from gamma.sim.raster import RasterCamera, SceneTriangles, shade

#: Size of each panel, pixels.
PANEL = 240


def third_person_camera(sim, size: int = PANEL) -> tuple[np.ndarray, np.ndarray]:
    """(K (3, 3), T_world_camera (4, 4), OpenCV optical frame) of the third-person view: 1.6 m
    behind, 0.8 m beside and 2 m above the base, looking at the midpoint of the base (at 0.6 m
    height) and the target; 60 degree vertical field of view."""
    x, y, yaw = sim.base_pose()
    mid = 0.5 * (np.array([x, y, 0.6]) + sim.goal())
    back = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    side = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    eye = np.array([x, y, 0.0]) - 1.6 * back + 0.8 * side + np.array([0, 0, 2.0])
    return intrinsics_from_fov(size, size, 60.0), look_at(eye, mid)


def close_up_camera(sim, size: int = PANEL) -> tuple[np.ndarray, np.ndarray]:
    """(K (3, 3), T_world_camera (4, 4)) of a close view of the target from the side: 0.45 m
    across the line from the base to the target, 0.15 m back towards the base and 0.3 m above
    it (0.56 m away), looking at it; 50 degree vertical field of view."""
    x, y, _ = sim.base_pose()
    goal = sim.goal()
    ahead = goal[:2] - np.array([x, y])
    ahead = ahead / max(np.linalg.norm(ahead), 1e-9)
    side = np.array([-ahead[1], ahead[0], 0.0])
    eye = goal + 0.45 * side - 0.15 * np.array([*ahead, 0.0]) + np.array([0.0, 0.0, 0.3])
    return intrinsics_from_fov(size, size, 50.0), look_at(eye, goal)


def third_person(sim, size: int = PANEL, camera=None) -> np.ndarray:
    """(size, size, 3) uint8 flat-shaded view through ``camera`` = (K, T_world_camera) (default
    ``third_person_camera``: the robot and the target from behind and above)."""
    K, pose = third_person_camera(sim, size) if camera is None else camera
    key = (size, K.tobytes())
    views = getattr(sim, "_views", None)  # (model, mask, its triangles, cameras by key)
    if views is None or views[0] is not sim.model:
        mask = np.isin(sim.model.geom_group, (0, 1))
        views = sim._views = (sim.model, mask, SceneTriangles(sim.model, mask), {})
    _, mask, scene, cameras = views
    if key not in cameras:
        cameras[key] = RasterCamera(scene, K, size, size, mask, 30.0)
    cam = cameras[key]
    cam.render_pose(sim.data, pose)
    return shade(cam.scene, sim.model, cam.idbuf)


def colorize_depth(depth: np.ndarray, size: int = PANEL, far: float = 4.0) -> np.ndarray:
    """(size, size, 3) uint8 viridis picture of a z-depth image (black = no return)."""
    from matplotlib import colormaps

    d = np.asarray(depth, float)
    rgb = colormaps["viridis"](np.clip(d / far, 0, 1))[..., :3]
    rgb[d <= 0] = 0.0
    rows = (np.arange(size) * d.shape[0] // size)
    cols = (np.arange(size) * d.shape[1] // size)
    return (rgb[rows][:, cols] * 255).astype(np.uint8)


def episode_frame(sim, obs: dict) -> np.ndarray:
    """(PANEL, 3 * PANEL, 3) uint8: third-person | head depth | gripper depth."""
    return np.concatenate([third_person(sim), colorize_depth(obs["head_depth"]),
                           colorize_depth(obs["gripper_depth"])], axis=1)
