"""``gamma grasps-demo``: detect grasps on a rendered shape and draw them.

Renders one test shape on a table, detects grasps with the built-in antipodal detector on a
single view and on a full cloud (views all around, fused), and writes a figure of both clouds
with the top grasps drawn as gripper outlines coloured by score.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from gamma.outputs import file_problem

if TYPE_CHECKING:
    from gamma.grasps.grasp_set import GraspSet
    from gamma.grasps.gripper import GripperModel

#: gamma.perception.shapes.FAMILIES (its module loads trimesh, which --help does not need).
SHAPES = ("box", "cylinder", "sphere", "convex", "capsule")


@dataclass
class GraspsDemoArgs:
    """Options of ``gamma grasps-demo``."""

    shape: Literal[SHAPES] = "box"
    """Shape family to render."""
    seed: int = 0
    """Shape and view seed."""
    top: int = 15
    """Grasps drawn per panel."""
    out: Path = Path("grasps_demo.png")
    """Figure to write (.png, .pdf or .svg)."""


def views(mesh, seed: int):
    """(single-view points, camera pose, full-cloud points, RoI centre) of a shape on a table.

    Points are world-frame (N, 3) metres; the full cloud fuses 8 views around the object and
    keeps the RoI (10 cm around the object's centre).
    """
    from gamma.perception import render

    rng = np.random.default_rng(seed)
    centre = np.array([0.0, 0.0, mesh.bounds[1, 2] / 2])
    pose = render.orbit_poses(centre, 0.45, rng.uniform(35, 65), rng.uniform(0, 360))[0]
    single = render.render_points(mesh, pose, width=240, height=180)
    ring = render.orbit_poses(centre, 0.45, [25, 60], np.arange(0, 360, 90) + 45)
    full = np.concatenate([render.render_points(mesh, p, width=160, height=120) for p in ring])
    return single, pose, full, centre


def draw(ax, points, grasps: GraspSet, gripper: GripperModel, title: str, top: int) -> None:
    """Scatter ``points`` and draw the best ``top`` grasps as outlines coloured by score."""
    import matplotlib.pyplot as plt

    sub = points[np.random.default_rng(0).permutation(len(points))[:4000]]
    # Points shaded by height, so the object stands out from the table.
    ax.scatter(sub[:, 0], sub[:, 1], sub[:, 2], s=0.5, c=sub[:, 2], cmap="Greys", vmin=-0.05,
               depthshade=False)
    cmap = plt.get_cmap("viridis")
    g = grasps.sorted_by_score()[:top]
    for i in range(len(g)):
        w = g.widths[i] if g.widths is not None else gripper.max_width
        d = g.depths[i] if g.depths is not None else 0.02
        line = gripper.outline(w, d) @ g.rotations[i].T + g.positions[i]
        ax.plot(line[:, 0], line[:, 1], line[:, 2], color=cmap(float(g.scores[i])), lw=1.5)
    ax.set_title(title, fontsize=9)
    lo, hi = points.min(0), points.max(0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2
    for setter, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
        setter(m - half, m + half)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def check(args: GraspsDemoArgs) -> str | None:
    """The first problem with a ``gamma grasps-demo`` command line (one line), None when it
    can run; creates nothing."""
    if args.top < 1:
        return f"--top: expected >= 1, got {args.top}"
    if args.seed < 0:
        return f"--seed: expected >= 0, got {args.seed}"
    return file_problem(args.out, (".png", ".pdf", ".svg"))


def run(args: GraspsDemoArgs) -> int:
    """Render, detect, draw; prints timings and the ground-truth quality of the top grasps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gamma.geometry.camera import roi_mask
    from gamma.grasps.gripper import GripperModel
    from gamma.perception import shapes
    from gamma.perception.detector import FULL_CLOUD, AntipodalDetector
    from gamma.perception.quality import MeshTruth
    from gamma.plotting import save_figure

    mesh = shapes.random_shape(args.shape, args.seed)
    single, pose, full, centre = views(mesh, args.seed)
    gripper = GripperModel()
    truth = MeshTruth(mesh)
    fig = plt.figure(figsize=(11, 5))
    for col, (name, pts, det) in enumerate((
            ("single view", single, AntipodalDetector()),
            ("full cloud", full, AntipodalDetector(FULL_CLOUD)))):
        inside = roi_mask(pts, centre, 0.10)
        t0 = time.perf_counter()
        grasps = det.detect(pts[inside], pose, scene_points=pts[~inside])
        dt = time.perf_counter() - t0
        good = truth.check(grasps[: args.top], gripper).good
        frac = f"{good.mean():.0%}" if len(good) else "n/a"
        print(f"{name}: {inside.sum()} RoI points, {len(grasps)} grasps in {dt * 1e3:.0f} ms; "
              f"top {len(good)}: {frac} antipodal and collision-free (true mesh)")
        ax = fig.add_subplot(1, 2, col + 1, projection="3d")
        draw(ax, pts[inside], grasps, gripper,
             f"{args.shape}, {name}: {len(grasps)} grasps, top {len(good)} {frac} good",
             args.top)
    sm = plt.cm.ScalarMappable(cmap="viridis", norm=plt.Normalize(0, 1))
    fig.colorbar(sm, ax=fig.axes, shrink=0.6, label="score (1.1 - mu)")
    save_figure(fig, args.out)
    print(f"wrote {args.out}")
    return 0
