"""How much of a target's feasible grasps GraspSR's reference credits.

    python benchmarks/graspsr_reference.py --robot fetch --set noncluttered --per-kind 3
    python benchmarks/graspsr_reference.py --kinds sphere capsule --per-kind 5

GraspSR counts an episode a success when the gripper ends within 10 cm and 10 degrees of one of
the target's feasible annotated grasps (``PickSim.feasible_grasps``: the mesh annotation of
gamma.perception.annotation placed in the scene, cut to the grasps whose open fingers clear the
support). A method that grasps where no annotation lies is judged against a finite sample of
the grasp space. For the first ``--per-kind`` targets of each kind in the evaluation set this
annotates each target's mesh twice more, independently (seed 1), places both at the target's
pose and cuts them with the same support test:

- the baseline: the default annotation settings (the reference's density, another draw);
- dense: 4x the contact seeds, 48 approach directions (7.5 degree steps), a finer
  non-maximum suppression (3 mm, 3 degrees).

Every grasp of both passes the same ground-truth antipodal and collision test as the reference,
so each is a valid grasp. Printed per target and pooled per kind: the number of feasible grasps
of each, and the fraction of the independent ones that pass the GraspSR test against the
reference (a gripper standing exactly at a valid grasp). Dense annotations take 1-3 minutes
per target on one core; they are cached under ``--cache-dir`` (default: the annotation cache).
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np
import torch
from hardware import describe, uptime

from gamma.perception.annotation import AnnotationConfig, annotate
from gamma.sim.episodes import eval_episode, eval_set_name
from gamma.sim.tasks import success
from gamma.sim.tasks.grasps import lowest_point
from gamma.sim.tasks.solvable import support_clear

DENSE = AnnotationConfig(n_seeds=4 * AnnotationConfig().n_seeds, n_approaches=48,
                         max_grasps=60000, nms_distance=0.003, nms_angle_deg=3.0)


def credited(grasps, reference) -> float:
    """Fraction of ``grasps`` (GraspSet, world) that pass GraspSR against ``reference``."""
    if len(grasps) == 0:
        return float("nan")
    if len(reference) == 0:
        return 0.0
    hit = []
    for i in range(0, len(grasps), 512):
        g = grasps[np.arange(i, min(i + 512, len(grasps)))]
        n = len(g)
        hit.append(success.grasp_success(
            g.positions, g.quaternions,
            np.broadcast_to(reference.positions, (n, *reference.positions.shape)),
            np.broadcast_to(reference.quaternions, (n, *reference.quaternions.shape))))
    return float(np.concatenate(hit).mean())


def _mean_min(x: np.ndarray) -> str:
    return f"{x.mean():.0%} ({x.min():.0%})" if len(x) else "-"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robot", default="fetch")
    parser.add_argument("--set", default="noncluttered", choices=["noncluttered", "cluttered"])
    parser.add_argument("--kinds", nargs="*", default=None,
                        help="object kinds (default: every kind among the set's targets)")
    parser.add_argument("--per-kind", type=int, default=3)
    parser.add_argument("--search", type=int, default=200,
                        help="episodes of the set searched for targets of each kind")
    parser.add_argument("--cache-dir", default=None)
    args = parser.parse_args()
    if args.per_kind < 1 or args.search < 1:
        parser.error("--per-kind, --search: must be >= 1")
    torch.set_num_threads(1)
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickSim

    print(describe("numpy", "torch", "mujoco"))
    print(uptime())
    print(f"set {eval_set_name(args.robot, args.set, args.search)}; GraspSR test 10 cm / 10 "
          "degrees against PickSim.feasible_grasps")
    sim = PickSim(get_robot(args.robot))
    chosen: dict[str, list[int]] = defaultdict(list)
    for i in range(args.search):
        kind = eval_episode(args.robot, args.set, i).target_object.kind
        if (args.kinds is None or kind in args.kinds) and len(chosen[kind]) < args.per_kind:
            chosen[kind].append(i)
    if not chosen:
        parser.error(f"no target of kinds {args.kinds} in the first {args.search} episodes")
    cache = args.cache_dir
    print(f"\n{'episode':>7} {'kind':<9} {'reference':>9} {'baseline':>8} {'credited':>8} "
          f"{'dense':>6} {'credited':>8} {'s':>5}")
    pooled = {}
    for kind, eps in sorted(chosen.items()):
        rows = []
        for i in eps:
            episode = eval_episode(args.robot, args.set, i)
            sim.reset(episode)
            obj, pose = episode.target_object, sim.target_pose()
            reference = sim.feasible_grasps()
            bottom = lowest_point(obj.mesh, pose)
            t = time.perf_counter()
            found = []
            for config in (AnnotationConfig(), DENSE):
                g = annotate(obj.mesh, seed=1, cache_dir=cache, config=config).transform(pose)
                found.append(g[support_clear(g, bottom)])
            dt = time.perf_counter() - t
            base, dense = found
            row = (len(reference), len(base), credited(base, reference), len(dense),
                   credited(dense, reference))
            rows.append(row)
            print(f"{i:7d} {kind:<9} {row[0]:9d} {row[1]:8d} {row[2]:8.0%} {row[3]:6d} "
                  f"{row[4]:8.0%} {dt:5.0f}", flush=True)
        pooled[kind] = rows
    print(f"\n{'kind':<9} {'targets':>7} {'baseline credited':>17} {'dense credited':>14} "
          "(mean over targets; lowest)")
    for kind, rows in pooled.items():
        b = np.array([r[2] for r in rows if np.isfinite(r[2])])
        d = np.array([r[4] for r in rows if np.isfinite(r[4])])
        print(f"{kind:<9} {len(rows):7d} {_mean_min(b):>17} {_mean_min(d):>14}")
    print(uptime())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
