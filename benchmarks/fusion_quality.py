"""Quality of the fusion presets on the synthetic multi-view streams, and the measurement
behind FusionConfig's defaults (tau_count = min_cluster_size, min_support, symmetric).

    python benchmarks/fusion_quality.py [--seeds 40]

An output grasp is correct within 2 cm and 22.5 degrees of a true grasp (parallel-jaw
symmetric); recall is over the true grasps reported at least once. Figures are pooled over
the streams (sums of counts, not means of ratios).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from gamma.fusion import FusionConfig, GraspFusion
from gamma.fusion.quality import match_matrix
from gamma.fusion.synthetic import generate_stream


def pooled(config: FusionConfig, streams) -> tuple[float, float, float, float]:
    """(precision, recall, output grasps per observed true grasp, ms per frame)."""
    correct = output = found = observed = 0
    elapsed = 0.0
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
        found += int(m[:, st.observed].any(axis=0).sum())
        observed += int(st.observed.sum())
    ms = elapsed * 1e3 / sum(len(st.frames) for st in streams)
    return correct / max(output, 1), found / observed, output / observed, ms


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=40, help="number of streams")
    args = parser.parse_args()
    streams = [generate_stream(seed=s) for s in range(args.seeds)]
    GraspFusion(FusionConfig(), center=np.zeros(3)).update(streams[0].frames[0])  # JIT
    n_true = sum(int(st.observed.sum()) for st in streams)
    n_out = sum(int(o.sum()) for st in streams for o in st.outlier)
    print(f"{args.seeds} streams, {n_true} observed true grasps, {n_out} outlier reports\n")

    head = f"{'configuration':<52} {'precision':>9} {'recall':>7} {'per true':>8} {'ms/frame':>8}"
    print(head)
    presets = [
        ("paper (Sec. IV-B literally)", FusionConfig.paper()),
        ("paper + symmetric", FusionConfig.paper(symmetric=True)),
        ("paper + min_support=2", FusionConfig.paper(min_support=2)),
        ("default (paper + min_support=2 + symmetric)", FusionConfig()),
    ]
    for name, cfg in presets:
        p, r, k, ms = pooled(cfg, streams)
        print(f"{name:<52} {p:>9.3f} {r:>7.3f} {k:>8.2f} {ms:>8.3f}")

    print("\nsweep of tau_count (min_cluster_size) and min_support, symmetric=True")
    print(head)
    for ms_ in (1, 2, 3):
        for tc in (1, 2, 3, 4, 5):
            cfg = FusionConfig(min_cluster_size=tc, min_support=ms_)
            p, r, k, t = pooled(cfg, streams)
            print(f"{f'min_cluster_size={tc}, min_support={ms_}':<52} {p:>9.3f} {r:>7.3f} "
                  f"{k:>8.2f} {t:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
