"""Grasps drawn as parallel-jaw gripper outlines in matplotlib axes, 3-D or projected onto a
plane (as the paper's Fig. 5)."""

from __future__ import annotations

import numpy as np

from gamma.grasps import GraspSet

#: Outline dimensions, metres: fingers reach ``FINGER_DEPTH`` past the grasp point along the
#: approach axis, the palm sits ``PALM_OFFSET`` behind it, the stem is ``STEM`` long.
FINGER_DEPTH = 0.02
PALM_OFFSET = 0.02
STEM = 0.03
DEFAULT_WIDTH = 0.06


def gripper_outlines(grasps: GraspSet, default_width: float = DEFAULT_WIDTH) -> np.ndarray:
    """Polyline segments of each grasp's gripper outline.

    Args:
        grasps: N grasps (GraspNet axes: x approach, y closing), any frame, metres.
        default_width: opening drawn when the set has no widths, metres.

    Returns:
        (N, 4, 2, 3) segments (left finger, palm, right finger, stem), each two 3-D points in
        the grasps' frame.
    """
    n = len(grasps)
    widths = grasps.widths if grasps.widths is not None else np.full(n, default_width)
    half = widths / 2
    d, b = FINGER_DEPTH, -PALM_OFFSET
    # points in the grasp frame: (N, 6, 3)
    zero = np.zeros(n)
    local = np.stack([
        np.stack([np.full(n, d), -half, zero], -1),
        np.stack([np.full(n, b), -half, zero], -1),
        np.stack([np.full(n, b), half, zero], -1),
        np.stack([np.full(n, d), half, zero], -1),
        np.stack([np.full(n, b), zero, zero], -1),
        np.stack([np.full(n, b - STEM), zero, zero], -1),
    ], axis=1)
    world = np.einsum("nij,nkj->nki", grasps.rotations, local) + grasps.positions[:, None]
    pairs = [(0, 1), (1, 2), (2, 3), (4, 5)]
    return np.stack([world[:, [a, c]] for a, c in pairs], axis=1)


def draw_grasps(ax, grasps: GraspSet, values=None, *, cmap: str = "jet", vmin=None, vmax=None,
                linewidth: float = 1.2, default_width: float = DEFAULT_WIDTH, plane=None):
    """Draw grasps coloured by ``values`` (default: score; red is better) on a 3-D axes, or
    projected onto a plane of a 2-D axes.

    Args:
        ax: a matplotlib ``Axes3D`` (``plane`` None) or a 2-D ``Axes``.
        grasps: N grasps in the axes' frame, metres.
        values: (N,) colour values, or None for ``grasps.scores``.
        cmap, vmin, vmax: colour map and its range (default: the values' range).
        plane: two coordinate indices drawn on a 2-D axes' x and y, e.g. (0, 2) for the
            x-z side view (an orthographic projection).

    Returns:
        The ``Line3DCollection`` or ``LineCollection`` (pass it to ``fig.colorbar``), or None
        for an empty set.
    """
    import matplotlib as mpl
    from matplotlib.collections import LineCollection
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    if len(grasps) == 0:
        return None
    values = grasps.scores if values is None else np.asarray(values, dtype=float)
    if values.shape != (len(grasps),):
        raise ValueError(f"values: expected shape ({len(grasps)},), got {values.shape}")
    norm = mpl.colors.Normalize(values.min() if vmin is None else vmin,
                                values.max() if vmax is None else vmax)
    segments = gripper_outlines(grasps, default_width).reshape(-1, 2, 3)
    colors = mpl.colormaps[cmap](norm(np.repeat(values, 4)))
    if plane is None:
        lines = Line3DCollection(segments, colors=colors, linewidths=linewidth)
        add = ax.add_collection3d
    else:
        plane = list(plane)
        if len(plane) != 2 or not set(plane) <= {0, 1, 2}:
            raise ValueError(f"plane: expected two of the indices 0, 1, 2, got {plane}")
        lines = LineCollection(segments[..., plane], colors=colors, linewidths=linewidth)
        add = ax.add_collection
    lines.set_array(np.repeat(values, 4))
    lines.set_cmap(cmap)
    lines.set_norm(norm)
    add(lines)
    return lines


def draw_grasps_on_image(image: np.ndarray, grasps: GraspSet, K, camera_pose, values=None, *,
                         cmap: str = "jet", vmin=None, vmax=None, width: int = 2,
                         default_width: float = DEFAULT_WIDTH) -> np.ndarray:
    """The image with grasps drawn as gripper outlines projected through a pinhole camera
    (over the picture: nothing hides them), coloured by ``values`` (default: score; red is
    better).

    Args:
        image: (H, W, 3) uint8 RGB picture taken by the camera (K, camera_pose).
        grasps: N grasps, world frame, metres.
        K: (3, 3) intrinsics of the picture.
        camera_pose: (4, 4) ``T_world_camera`` of its OpenCV optical frame.
        values, cmap, vmin, vmax: colours as ``draw_grasps``.
        width: line width, pixels.

    Returns:
        (H, W, 3) uint8, a new array; segments behind the camera are left out.
    """
    import matplotlib as mpl
    from PIL import Image, ImageDraw

    from gamma.geometry.camera import world_to_pixels

    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image: expected (H, W, 3) uint8, got {image.shape} {image.dtype}")
    picture = Image.fromarray(image.copy())
    if len(grasps) == 0:
        return np.asarray(picture)
    values = grasps.scores if values is None else np.asarray(values, dtype=float)
    if values.shape != (len(grasps),):
        raise ValueError(f"values: expected shape ({len(grasps)},), got {values.shape}")
    norm = mpl.colors.Normalize(values.min() if vmin is None else vmin,
                                values.max() if vmax is None else vmax)
    colours = (mpl.colormaps[cmap](norm(values))[:, :3] * 255).astype(int)
    segments = gripper_outlines(grasps, default_width)  # (N, 4, 2, 3)
    uv, _ = world_to_pixels(segments.reshape(-1, 3), K, camera_pose)
    uv = uv.reshape(len(grasps), 4, 2, 2)
    pen = ImageDraw.Draw(picture)
    for i in np.argsort(values):  # the best drawn last, on top
        for a, b in uv[i]:
            if np.isfinite(a).all() and np.isfinite(b).all():
                pen.line([tuple(a), tuple(b)], fill=tuple(colours[i]), width=width)
    return np.asarray(picture)
