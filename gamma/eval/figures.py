"""The paper's Fig. 6 (number of grasps and distance to the grasps over an episode, averaged
per method) and Fig. 5 (an episode's fused grasps over its point cloud), from records."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gamma.grasps import GraspSet
from gamma.plotting import save_figure


def mean_traces(records: list[dict], key: str, max_steps: int | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-step mean of a trace over the episodes still running at that step.

    Args:
        records: episode records holding ``key`` as a list of per-step values (``None`` or
            ``inf`` entries are skipped: D_gg is undefined before the first valid grasp).
        key: trace name, e.g. ``"trace_n_valid"`` or ``"trace_dgg"``.
        max_steps: length of the returned curves (default: the longest trace).

    Returns:
        steps (T,), mean (T,) (nan where no episode has a value), count (T,) of episodes
        contributing at each step.
    """
    traces = [r[key] for r in records if r.get(key)]
    T = max_steps or max((len(t) for t in traces), default=0)
    total = np.zeros(T)
    count = np.zeros(T, dtype=np.int64)
    for t in traces:
        v = np.array([np.nan if x is None else x for x in t[:T]], dtype=np.float64)
        ok = np.isfinite(v)
        total[: len(v)][ok] += v[ok]
        count[: len(v)][ok] += 1
    with np.errstate(invalid="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return np.arange(T), mean, count


def plot_fig6(records: list[dict], path, methods: list[str] | None = None) -> Path:
    """Write Fig. 6: mean number of valid grasps and mean D_gg per step, one curve per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = methods or list(dict.fromkeys(r["method"] for r in records))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for method in methods:
        recs = [r for r in records if r["method"] == method]
        for ax, key in zip(axes, ("trace_n_valid", "trace_dgg")):
            steps, mean, count = mean_traces(recs, key)
            if count.sum():
                ax.plot(steps, mean, label=f"{method} ({len(recs)} episodes)")
    axes[0].set(xlabel="step", ylabel="valid fused grasps", title="number of grasping poses")
    axes[1].set(xlabel="step", ylabel="D_gg (Eq. 7)", title="distance to grasping poses")
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_lines():
            ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_fig5(points: np.ndarray, grasps: GraspSet, goal, path, title: str = "",
              max_points: int = 4000, seed: int = 0) -> Path:
    """Write Fig. 5: fused grasps (gripper outlines, red is better) over the point cloud.

    Args:
        points: (N, 3) world-frame points gathered over the episode (e.g. the RoI clouds).
        grasps: fused grasps, world frame.
        goal: (3,) p_goal.
        path: output PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gamma.plotting import draw_grasps

    goal = np.asarray(goal, dtype=float)
    rng = np.random.default_rng(seed)
    if len(points) > max_points:
        points = points[rng.choice(len(points), max_points, replace=False)]
    fig = plt.figure(figsize=(6, 5.5))
    ax = fig.add_subplot(projection="3d")
    if len(points):
        ax.scatter(points[:, 0], points[:, 1], points[:, 2], s=1, c="0.6", alpha=0.5)
    lines = draw_grasps(ax, grasps, vmin=0.0)
    if lines is not None:
        fig.colorbar(lines, ax=ax, shrink=0.6, label="fused score (red is better)")
    r = 0.12
    ax.set(xlim=(goal[0] - r, goal[0] + r), ylim=(goal[1] - r, goal[1] + r),
           zlim=(goal[2] - r, goal[2] + r), xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax.set_title(title or f"{len(grasps)} valid fused grasps", fontsize=10)
    return save_figure(fig, path)
