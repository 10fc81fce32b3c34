"""Quality of the fusion presets on the synthetic multi-view streams, and the measurement
behind FusionConfig's defaults (tau_count = min_cluster_size, min_support, symmetric, the merge
angle).

    python benchmarks/fusion_quality.py [--seeds 40]

An output grasp is correct within 2 cm and 22.5 degrees of a true grasp (parallel-jaw
symmetric); recall is over the true grasps reported at least once. Figures are pooled over
the streams (sums of counts, not means of ratios); "min prec." is the lowest precision of a
single stream. Two stream kinds: the project's (``StreamConfig()``: duplicates and half-turned
reports) and single reports (``StreamConfig.single_report()``: each grasp once, in its true
pose), both with 1-3 outliers per frame.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from gamma.fusion import FusionConfig, GraspFusion
from gamma.fusion.quality import match_matrix
from gamma.fusion.synthetic import StreamConfig, generate_stream


def pooled(config: FusionConfig, streams) -> tuple[float, float, float, float, float]:
    """(precision, recall, output grasps per observed true grasp, ms per frame, lowest
    precision of one stream)."""
    correct = output = found = observed = 0
    elapsed, worst = 0.0, 1.0
    for st in streams:
        t0 = time.perf_counter()
        f = GraspFusion(config, center=st.center)
        for frame in st.frames:
            f.update(frame)
        valid = f.valid()
        elapsed += time.perf_counter() - t0
        m = match_matrix(valid, st.truth)
        correct += int(m.any(axis=1).sum())
        output += len(valid)
        if len(valid):
            worst = min(worst, float(m.any(axis=1).mean()))
        found += int(m[:, st.observed].any(axis=0).sum())
        observed += int(st.observed.sum())
    ms = elapsed * 1e3 / sum(len(st.frames) for st in streams)
    return correct / max(output, 1), found / observed, output / observed, ms, worst


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=40, help="number of streams")
    parser.add_argument("--first-seed", type=int, default=0,
                        help="seed of the first stream (0-39 were used to choose the values)")
    args = parser.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    kinds = {"project": [generate_stream(seed=s) for s in seeds],
             "single-report": [generate_stream(StreamConfig.single_report(), seed=s)
                               for s in seeds]}
    streams = kinds["project"]
    GraspFusion(FusionConfig(), center=np.zeros(3)).update(streams[0].frames[0])  # JIT
    for kind, sts in kinds.items():
        n_true = sum(int(st.observed.sum()) for st in sts)
        n_out = sum(int(o.sum()) for st in sts for o in st.outlier)
        print(f"{kind}: {args.seeds} streams (seeds {seeds.start}-{seeds.stop - 1}), {n_true} "
              f"observed true grasps, {n_out} outlier reports")

    head = (f"\n{'configuration':<52} {'streams':>13} {'precision':>9} {'min prec.':>9} "
            f"{'recall':>7} {'per true':>8} {'ms/frame':>8}")
    print(head)
    presets = [
        ("paper (Sec. IV-B literally)", FusionConfig.paper()),
        ("paper + symmetric", FusionConfig.paper(symmetric=True)),
        ("paper + min_support=2", FusionConfig.paper(min_support=2)),
        ("paper + min_support=2 + symmetric (45 deg)", FusionConfig(angle_threshold=math.pi / 4)),
        ("default (the same, merge angle 30 deg)", FusionConfig()),
    ]
    for name, cfg in presets:
        for kind, sts in kinds.items():
            p, r, k, ms, worst = pooled(cfg, sts)
            print(f"{name:<52} {kind:>13} {p:>9.3f} {worst:>9.3f} {r:>7.3f} {k:>8.2f} "
                  f"{ms:>8.3f}")

    print("\nsweep of tau_count (min_cluster_size) and min_support, symmetric=True, merge angle "
          "45 deg (where the defaults of both were chosen), project streams")
    print(head)
    for ms_ in (1, 2, 3):
        for tc in (1, 2, 3, 4, 5):
            cfg = FusionConfig(min_cluster_size=tc, min_support=ms_, angle_threshold=math.pi / 4)
            p, r, k, t, worst = pooled(cfg, streams)
            print(f"{f'min_cluster_size={tc}, min_support={ms_}':<52} {'project':>13} "
                  f"{p:>9.3f} {worst:>9.3f} {r:>7.3f} {k:>8.2f} {t:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
