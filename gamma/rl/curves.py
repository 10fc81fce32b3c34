"""Learning curves of a training run from its ``train_log.jsonl`` (gamma.rl.train).

``plot_training(log, png)`` draws, against environment steps: the GraspSR and GazeSR of the
training episodes that ended in each update (and a moving average), the mean episode return,
the episode length, and the mean per-step value of every reward term. ``plot_runs({name:
log}, png)`` draws several runs' GraspSR, return and r_gg in one figure. Training episodes
are not the evaluation sets: the evaluation of a checkpoint is ``gamma eval``'s.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gamma.plotting import save_figure


def read_log(path: str | Path) -> list[dict]:
    """The rows of a ``train_log.jsonl``."""
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def _smooth(x: np.ndarray, w: int) -> np.ndarray:
    ok = np.isfinite(x)
    if not ok.any():
        return x
    xs = np.where(ok, x, 0.0)
    k = np.ones(max(1, min(w, len(x))))  # "same" keeps the length only up to len(x)
    num = np.convolve(xs, k, mode="same")
    den = np.convolve(ok.astype(float), k, mode="same")
    return np.where(den > 0, num / np.maximum(den, 1), np.nan)


def pooled_rate(rows: list[dict], key: str = "grasp_sr", window: int = 20) -> np.ndarray:
    """(n_rows,) percentage of the training episodes ended over ``window`` updates around
    each row for which ``key`` held (episodes pooled, not rates averaged)."""
    n = np.array([r.get("episodes") or 0 for r in rows], dtype=float)
    x = np.array([r.get(key) or 0.0 for r in rows], dtype=float)
    k = np.ones(max(1, min(window, len(rows))))
    hits, total = np.convolve(x * n, k, mode="same"), np.convolve(n, k, mode="same")
    return np.where(total > 0, 100 * hits / np.maximum(total, 1), np.nan)


def plot_runs(logs: dict, png: str | Path, title: str = "", window: int = 20) -> Path:
    """Draw several runs (name -> log path or rows) into ``png``: GraspSR of the training
    episodes and the share of them ended by a grasp call (both pooled over ``window``
    updates), the episode return and r_gg per step, against env steps; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(19, 3.8))
    for i, (name, log) in enumerate(logs.items()):
        rows = read_log(log) if not isinstance(log, list) else log
        if not rows:
            raise ValueError(f"logs[{name!r}]: no rows")
        steps = np.array([r["env_steps"] for r in rows], dtype=float) / 1e6
        color = f"C{i}"
        axes[0].plot(steps, pooled_rate(rows, "grasp_sr", window), color=color, label=name)
        axes[1].plot(steps, pooled_rate(rows, "called", window), color=color)
        for ax, key in ((axes[2], "return"), (axes[3], "term/r_gg")):
            y = np.array([np.nan if r.get(key) is None else r[key] for r in rows], dtype=float)
            ax.plot(steps, _smooth(y, window), color=color)
    axes[0].set(xlabel="env steps (M)", ylabel="%", title=f"GraspSR of training episodes "
                f"(pooled over {window} updates)")
    axes[0].legend(fontsize=7)
    axes[1].set(xlabel="env steps (M)", ylabel="%", title="training episodes ended by a "
                "grasp call")
    axes[2].set(xlabel="env steps (M)", title="episode return")
    axes[3].set(xlabel="env steps (M)", title="r_gg (mean per step, weighted)")
    axes[3].axhline(0.0, color="k", lw=0.5)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, png)


def plot_training(log: str | Path | list[dict], png: str | Path, title: str = "",
                  window: int = 20, warm_start: str | Path | list[dict] | None = None) -> Path:
    """Draw the learning curves of a run into ``png``; returns its path.

    ``warm_start``: the run's ``warm_start_log.jsonl`` (or its rows): each DAgger round's
    GraspSR of its training episodes is drawn as a point at the env steps it ended at, before
    the PPO curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_log(log) if not isinstance(log, list) else log
    if not rows:
        raise ValueError("log: no rows")
    steps = np.array([r["env_steps"] for r in rows], dtype=float) / 1e6

    def col(key):
        return np.array([np.nan if r.get(key) is None else r[key] for r in rows], dtype=float)

    fig, axes = plt.subplots(1, 4, figsize=(17, 3.6))
    ax = axes[0]
    for key, label, color in (("grasp_sr", "GraspSR", "C0"), ("gaze_sr", "GazeSR", "C1"),
                              ("called", "grasp called", "C7")):
        ax.plot(steps, pooled_rate(rows, key, window), color=color, label=label)
    if warm_start is not None:
        rounds = [r for r in (read_log(warm_start) if not isinstance(warm_start, list)
                              else warm_start) if "round" in r]
        if rounds:
            per_round = rounds[0]["samples"]  # every round adds as many labelled states
            x = np.array([(i + 1) * per_round for i in range(len(rounds))]) / 1e6
            y = [100 * (r["grasp_sr"] or 0.0) for r in rounds]
            ax.plot(x, y, "o--", color="C0", ms=4, lw=0.8,
                    label="GraspSR, DAgger rounds (teacher, then student)")
            ax.axvline(x[-1], color="k", lw=0.5)
    ax.set(xlabel="env steps (M)", ylabel="% of ended training episodes",
           title=f"training episodes (pooled over {window} updates)")
    ax.legend(fontsize=8)
    axes[1].plot(steps, col("return"), alpha=0.3, color="C2")
    axes[1].plot(steps, _smooth(col("return"), window), color="C2")
    axes[1].set(xlabel="env steps (M)", title="episode return")
    axes[2].plot(steps, col("episode_length"), alpha=0.3, color="C3")
    axes[2].plot(steps, _smooth(col("episode_length"), window), color="C3")
    axes[2].set(xlabel="env steps (M)", title="episode length (steps)")
    terms = [k for k in rows[-1] if k.startswith("term/") and k not in ("term/total",
                                                                         "term/sigma")]
    for k in terms:
        axes[3].plot(steps, _smooth(col(k), window), label=k[5:])
    axes[3].set(xlabel="env steps (M)", title="reward terms (mean per step)")
    axes[3].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, png)


__all__ = ["plot_runs", "plot_training", "pooled_rate", "read_log"]
