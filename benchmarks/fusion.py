"""Speed and memory of the fusion map, against a plain per-grasp Python implementation of the
same algorithm timed in the same run.

    python benchmarks/fusion.py            # full run (~1 minute)
    python benchmarks/fusion.py --quick    # fewer repeats

Figures (targets on one core): grasp insertions/s into one map and into 256 batched maps
(>= 1,000,000/s), valid() on a map of about 2,000 fused grasps (< 2 ms), the memory of that
map (< 1 MB), and the speed-up over the plain baseline (>= 25x); the memory of 256 batched maps
of which one is busy, beside that map alone.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
from hardware import describe

from gamma.fusion import BatchedGraspFusion, FusionConfig, GraspFusion
from gamma.fusion.reference import ReferenceGraspFusion
from gamma.geometry import quat_from_axis_angle, quat_multiply, random_quaternions
from gamma.grasps import GraspSet


def make_frames(n_true: int, n_frames: int, per_frame: int, seed: int) -> list[GraspSet]:
    """Frames of noisy reports of ``n_true`` grasps spread over an object of ~10 cm."""
    rng = np.random.default_rng(seed)
    tq = random_quaternions(n_true, rng)
    tp = rng.normal(scale=0.04, size=(n_true, 3))
    frames = []
    for _ in range(n_frames):
        idx = rng.integers(0, n_true, per_frame)
        axis = rng.normal(size=(per_frame, 3))
        noise = quat_from_axis_angle(axis, rng.normal(scale=np.radians(5), size=per_frame))
        frames.append(GraspSet(quat_multiply(noise, tq[idx]),
                               tp[idx] + rng.normal(scale=0.003, size=(per_frame, 3)),
                               rng.uniform(0.2, 1.0, per_frame)))
    return frames


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args()
    repeats = 3 if args.quick else 7
    cfg = FusionConfig()
    print(f"hardware: {describe('numpy', 'numba')}; single-threaded kernels")
    print(f"config: {cfg}\n")

    frames = make_frames(n_true=1500, n_frames=30, per_frame=200, seed=0)
    n_ins = sum(len(f) for f in frames)
    center = np.zeros(3)

    def stream_single():
        f = GraspFusion(cfg, center=center)
        for fr in frames:
            f.update(fr)
        return f

    stream_single()  # JIT compile
    t_single = median_time(stream_single, repeats)

    def stream_reference():
        r = ReferenceGraspFusion(cfg, center)
        for fr in frames:
            r.update(fr)
        return r

    t_ref = median_time(stream_reference, max(1, repeats // 3))

    E = 256
    rng = np.random.default_rng(1)
    batched_frames = []
    for fr in frames:
        idx = np.concatenate([rng.permutation(len(fr)) for _ in range(E)])
        env = np.repeat(np.arange(E), len(fr))
        batched_frames.append((env, fr.quaternions[idx], fr.positions[idx], fr.scores[idx]))
    maps = BatchedGraspFusion(cfg, np.zeros((E, 3)))

    def stream_batched():
        maps.reset()
        for env, q, p, s in batched_frames:
            maps.update_arrays(env, q, p, s)

    stream_batched()  # allocate capacity once, as a long-running trainer would
    t_batched = median_time(stream_batched, max(1, repeats // 2))

    # valid() on a map of ~2,000 fused grasps, recomputed from scratch each time.
    big = make_frames(n_true=2600, n_frames=30, per_frame=400, seed=2)
    fmap = GraspFusion(cfg, center=center)
    for fr in big:
        fmap.update(fr)
    ref_big = ReferenceGraspFusion(cfg, center)
    for fr in big:
        ref_big.update(fr)

    def valid_fresh():
        fmap._maps._dirty[:] = True
        return fmap.valid()

    valid_fresh()
    t_valid = median_time(valid_fresh, 50)
    t_valid_ref = median_time(ref_big.valid, max(1, repeats // 3))
    t_dgg = median_time(lambda: fmap.distance_to_grasps(np.array([1.0, 0, 0, 0]),
                                                        np.array([0.3, 0, 0])), 50)
    mem = fmap.memory_bytes()

    # Memory follows each map's own content: 256 maps of which one receives 20,000 predictions
    # (100 frames x 200), against that map alone.
    crowd = make_frames(n_true=4000, n_frames=100, per_frame=200, seed=3)
    one_busy = BatchedGraspFusion(cfg, np.zeros((E, 3)))
    alone = GraspFusion(cfg, center=center)
    for fr in crowd:
        one_busy.update_arrays(np.zeros(len(fr), dtype=np.int64), fr.quaternions, fr.positions,
                               fr.scores)
        alone.update(fr)
    n_crowd = sum(len(f) for f in crowd)

    rows = [
        ("insertions/s, one map", n_ins / t_single, ">= 1e6", n_ins / t_single >= 1e6),
        ("insertions/s, 256 batched maps", E * n_ins / t_batched, ">= 1e6",
         E * n_ins / t_batched >= 1e6),
        ("insertions/s, plain Python baseline", n_ins / t_ref, "", None),
        ("speed-up of insertion over baseline", t_ref / t_single, ">= 25", t_ref / t_single >= 25),
        (f"valid() ms, map of {len(fmap)} grasps", t_valid * 1e3, "< 2", t_valid < 2e-3),
        ("valid() ms, plain Python baseline", t_valid_ref * 1e3, "", None),
        ("speed-up of valid() over baseline", t_valid_ref / t_valid, ">= 25",
         t_valid_ref / t_valid >= 25),
        ("distance_to_grasps (D_gg) ms", t_dgg * 1e3, "", None),
        (f"memory KB, map of {len(fmap)} grasps", mem / 1024, "< 1024", mem < 2**20),
        (f"memory MB, 256 batched maps (~{int(maps.counts.mean())} grasps each)",
         maps.memory_bytes() / 2**20, "", None),
        (f"memory MB, 256 maps, one fed {n_crowd} predictions", one_busy.memory_bytes() / 2**20,
         "", None),
        (f"memory MB, that map alone ({len(alone)} grasps)", alone.memory_bytes() / 2**20, "",
         None),
    ]
    print(f"{'figure':<58} {'value':>12}  {'target':<8} ok")
    for name, value, target, ok in rows:
        mark = "" if ok is None else ("yes" if ok else "NO")
        print(f"{name:<58} {value:>12.4g}  {target:<8} {mark}")
    print(f"\n{n_ins} insertions per stream (30 frames x 200), median of {repeats} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
