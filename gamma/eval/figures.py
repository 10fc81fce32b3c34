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
              top: int = 12, max_points: int = 4000, radius: float = 0.12,
              seed: int = 0, label: str = "valid fused grasps") -> Path:
    """Write Fig. 5: an episode's best fused grasps (gripper outlines coloured by fused score,
    red is better) over the points seen around the target, from above (x-y) and from the side
    (x-z), orthographic, world axes.

    Args:
        points: (N, 3) world-frame points gathered over the episode (e.g. the RoI clouds), m.
        grasps: valid fused grasps, world frame.
        goal: (3,) p_goal, world frame (the panels are centred on it).
        path: output PNG.
        title: heading before the count of grasps.
        top: grasps drawn, the highest-scored (all when fewer).
        radius: half-width of each panel, m.
        label: what the grasps are (the map of a pipeline without fusion holds the latest
            detector call's grasps).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gamma.plotting import draw_grasps

    goal = np.asarray(goal, dtype=float)
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    if len(points) > max_points:
        points = points[rng.choice(len(points), max_points, replace=False)]
    best = grasps[np.argsort(grasps.scores)[-top:]] if len(grasps) else grasps  # best last
    vmin = float(grasps.scores.min()) if len(grasps) else 0.0
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.8), constrained_layout=True)
    lines = None
    for ax, (i, j), name in zip(axes, ((0, 1), (0, 2)), ("from above", "from the side")):
        if len(points):
            ax.scatter(points[:, i], points[:, j], s=2, c="0.65", linewidths=0)
        lines = draw_grasps(ax, best, vmin=vmin, plane=(i, j), linewidth=1.6)
        ax.plot(goal[i], goal[j], "k+", markersize=12, label="p_goal")
        ax.set(xlim=(goal[i] - radius, goal[i] + radius), ylim=(goal[j] - radius, goal[j] + radius),
               xlabel="xyz"[i] + " (m)", ylabel="xyz"[j] + " (m)", title=name, aspect="equal")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    if lines is not None:
        fig.colorbar(lines, ax=list(axes), shrink=0.85, label="fused score (red is better)")
    shown = f"the {len(best)} best of " if len(best) < len(grasps) else ""
    count = f"{shown}{len(grasps)} {label}"
    fig.suptitle(f"{title}: {count}" if title else count, fontsize=10)
    return save_figure(fig, path)
