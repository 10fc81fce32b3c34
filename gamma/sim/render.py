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


def third_person(sim, size: int = PANEL) -> np.ndarray:
    """(size, size, 3) uint8 view of the robot and the target from behind and above."""
    if getattr(sim, "_tp_model", None) is not sim.model:
        mask = np.isin(sim.model.geom_group, (0, 1))
        scene = SceneTriangles(sim.model, mask)
        sim._tp_model = sim.model
        sim._tp_cam = RasterCamera(scene, intrinsics_from_fov(size, size, 60.0), size, size,
                                   mask, 30.0)
    cam = sim._tp_cam
    x, y, yaw = sim.base_pose()
    goal = sim.goal()
    mid = 0.5 * (np.array([x, y, 0.6]) + goal)
    back = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    side = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    eye = np.array([x, y, 0.0]) - 1.6 * back + 0.8 * side + np.array([0, 0, 2.0])
    cam.render_pose(sim.data, look_at(eye, mid))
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
