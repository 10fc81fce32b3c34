"""``gamma fusion-demo``: fuse a synthetic multi-view grasp stream with the paper's preset and
the default, and draw the fused grasps (as the paper's Fig. 5) and the valid grasps per frame."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gamma.fusion.config import FusionConfig
from gamma.fusion.fusion import GraspFusion
from gamma.fusion.quality import fusion_quality, match_matrix
from gamma.fusion.synthetic import StreamConfig, generate_stream
from gamma.outputs import folder_problem
from gamma.plotting import save_figure

PRESETS = {"paper": FusionConfig.paper(), "default": FusionConfig()}


@dataclass
class FusionDemoArgs:
    """Options of ``gamma fusion-demo``."""

    out: Path = Path("out")
    """Output folder."""
    seed: int = 0
    """Seed of the stream drawn in the figure."""
    frames: int = 30
    """Frames in the stream."""
    seeds: int = 20
    """Streams averaged in the printed table (the figure shows --seed)."""


def check(args: FusionDemoArgs) -> str | None:
    """The first problem with a ``gamma fusion-demo`` command line (one line), None when it
    can run; creates nothing."""
    if args.frames < 1:
        return f"--frames: expected >= 1, got {args.frames}"
    if args.seeds < 1:
        return f"--seeds: expected >= 1, got {args.seeds}"
    return folder_problem(args.out)


def run_stream(config: FusionConfig, stream) -> tuple[GraspFusion, dict]:
    """Fuse every frame of a stream; returns the map and per-frame curves."""
    fusion = GraspFusion(config, center=stream.center)
    curves = {"n_valid": [], "n_observed": [], "outliers_valid": []}
    seen = np.zeros(len(stream.truth), dtype=bool)
    for frame, src in zip(stream.frames, stream.source):
        fusion.update(frame)
        seen[src[src >= 0]] = True
        valid = fusion.valid()
        curves["n_valid"].append(len(valid))
        curves["n_observed"].append(int(seen.sum()))
        curves["outliers_valid"].append(int((~match_matrix(valid, stream.truth).any(1)).sum()))
    return fusion, curves


def draw(stream, results: dict, path: Path) -> Path:
    """Write the demo figure: one 3-D panel per preset and the per-frame valid-grasp counts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gamma.plotting import draw_grasps

    fig = plt.figure(figsize=(17, 5.6))
    n = len(results)
    grid = fig.add_gridspec(1, n + 2, width_ratios=[1.0] * n + [0.04, 0.9], wspace=0.45)
    vmax = max((float(f.valid().scores.max()) for f, _ in results.values() if len(f.valid())),
               default=1.0)
    lines = None
    for k, (name, (fusion, _)) in enumerate(results.items()):
        ax = fig.add_subplot(grid[0, k], projection="3d")
        valid = fusion.valid()
        lines = draw_grasps(ax, valid, vmin=0.0, vmax=vmax) or lines
        t = stream.truth.positions
        ax.scatter(t[:, 0], t[:, 1], t[:, 2], s=6, c="k", label="true grasp points")
        r = 0.12
        c = stream.center
        ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r),
               xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
        q = fusion_quality(valid, stream.truth, stream.observed)
        ax.set_title(f"{name}: {len(valid)} valid grasps\nprecision {q.precision:.2f}, "
                     f"recall {q.recall:.2f}", fontsize=10)
        ax.legend(loc="upper left", fontsize=7)
    if lines is not None:
        fig.colorbar(lines, cax=fig.add_subplot(grid[0, n]), label="fused score (red is better)")
    ax = fig.add_subplot(grid[0, n + 1])
    ax.set_box_aspect(0.8)
    frames = np.arange(1, len(stream.frames) + 1)
    for name, (_, curves) in results.items():
        (line,) = ax.plot(frames, curves["n_valid"], label=f"{name}: valid")
        ax.plot(frames, curves["outliers_valid"], ls=":", color=line.get_color(),
                label=f"{name}: valid but wrong")
    ax.plot(frames, next(iter(results.values()))[1]["n_observed"], "k--",
            label="true grasps observed so far")
    ax.set(xlabel="frame", ylabel="grasps", title="valid fused grasps per frame")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.subplots_adjust(left=0.02, right=0.98)
    return save_figure(fig, path)


def run(args: FusionDemoArgs) -> int:
    return fusion_demo(args.out, seed=args.seed, frames=args.frames, seeds=args.seeds)


def fusion_demo(out: Path, seed: int = 0, frames: int = 30, seeds: int = 20) -> int:
    """Fuse the synthetic stream ``seed`` (``frames`` frames) with every preset, draw it to
    ``out/fusion_demo.png``, and print precision and recall over streams ``seed`` ..
    ``seed + seeds - 1``. Returns 0."""
    stream_cfg = StreamConfig(n_frames=frames)
    stream = generate_stream(stream_cfg, seed=seed)
    n_reports = sum(len(f) for f in stream.frames)
    print(f"synthetic stream (seed {seed}): {len(stream.truth)} true grasps, "
          f"{len(stream.frames)} frames, {n_reports} predictions "
          f"({sum(int(o.sum()) for o in stream.outlier)} outliers)")
    results = {}
    for name, config in PRESETS.items():
        results[name] = run_stream(config, stream)
    path = draw(stream, results, Path(out) / "fusion_demo.png")

    seeds = range(seed, seed + seeds)
    streams = [generate_stream(stream_cfg, seed=s) for s in seeds]
    print(f"\nmean over streams {seeds.start}..{seeds.stop - 1} (match: 2 cm, 22.5 deg)")
    print(f"{'preset':<8} {'valid':>6} {'fused':>6} {'precision':>9} {'recall':>7} "
          f"{'per true':>8} {'ms/frame':>8}")
    for name, config in PRESETS.items():
        rows, elapsed = [], 0.0
        for st in streams:
            t0 = time.perf_counter()
            fusion = GraspFusion(config, center=st.center)
            for frame in st.frames:
                fusion.update(frame)
                fusion.valid()
            elapsed += time.perf_counter() - t0
            q = fusion_quality(fusion.valid(), st.truth, st.observed)
            rows.append((q.n_output, len(fusion), q.precision, q.recall, q.per_true))
        m = np.mean(rows, axis=0)
        ms = elapsed * 1e3 / sum(len(st.frames) for st in streams)
        print(f"{name:<8} {m[0]:>6.1f} {m[1]:>6.1f} {m[2]:>9.3f} {m[3]:>7.3f} {m[4]:>8.2f} "
              f"{ms:>8.3f}")
    print(f"\nfigure: {path}")
    return 0
