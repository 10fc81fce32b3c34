"""The privileged scripted planner as the benchmark's ceiling: its success rates per evaluation
set, why each failed episode failed, and how many steps the successes took.

    python benchmarks/scripted.py --robots fetch b1z1 --sets noncluttered cluttered -n 200
    python benchmarks/scripted.py --robots fetch -n 60 --mode physics
    python benchmarks/scripted.py -n 60 --solvable-only      # v0 episodes that pass the test

It runs gamma.baselines.scripted.ScriptedPolicy in one process on the first ``n`` episodes of
each set (``gamma.sim.episodes.eval_episode``) and prints per set GraspSR (and LiftSR in physics
mode) with 95% Wilson intervals, the failures by cause (gamma.baselines.scripted.failure_cause),
the steps of the successful episodes (median / p95 / max, against the robot's step limit) and
the planning and episode times; the machine's ``uptime`` (load) before and after. Targets, in
kinematic mode on the v1 sets: GraspSR >= 95% non-cluttered and >= 90% cluttered on both robots;
in physics mode LiftSR >= 85% on Fetch non-cluttered.

``--solvable-only`` runs the v0 sets instead, skipping every episode that
gamma.sim.tasks.solvable.check_solvable rejects until ``n`` solvable ones ran (v0 episodes are
drawn with the default receptacle heights; the v1 sets draw them within each robot's
``support_heights`` and keep only solvable draws).
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import sys
import time
from collections import Counter

import numpy as np
from hardware import describe, uptime


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of k successes in n trials, as fractions."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def episodes(robot: str, kind: str, n: int, solvable_only: bool, sim):
    """Yield (index, episode) of the set: the first n of the default version, or with
    ``solvable_only`` the first n v0 episodes that pass check_solvable (the skipped ones are
    counted in the returned Counter, filled as the generator runs)."""
    from gamma.sim import episodes as eps
    from gamma.sim.tasks.solvable import check_solvable

    if not solvable_only:
        for i in range(n):
            yield i, eps.eval_episode(robot, kind, i)
        return
    takes_version = "version" in inspect.signature(eps.eval_episode).parameters
    found, i = 0, 0
    while found < n:
        ep = (eps.eval_episode(robot, kind, i, version="v0") if takes_version
              else eps.eval_episode(robot, kind, i))
        sim.reset(ep)
        result = check_solvable(sim)
        if result.solvable:
            found += 1
            yield i, ep
        else:
            SKIPPED[(robot, kind)][result.reason] += 1
        i += 1


SKIPPED: dict = {}


def run_set(robot: str, kind: str, n: int, mode: str, solvable_only: bool, records: list,
            verbose: bool) -> dict:
    from gamma.baselines.scripted import ScriptedPolicy, failure_cause
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickConfig, PickSim

    sim = PickSim(get_robot(robot), PickConfig(mode=mode))
    SKIPPED[(robot, kind)] = Counter()
    rows = []
    for i, ep in episodes(robot, kind, n, solvable_only, sim):
        t0 = time.perf_counter()
        sim.reset(ep)
        policy = ScriptedPolicy(sim)
        t_plan = time.perf_counter() - t0
        while True:
            _, _, term, trunc, info = sim.step(policy.act())
            if term or trunc:
                break
        cause = failure_cause(policy.outcome, info)
        r = policy.result
        row = {"robot": robot, "set": kind, "episode": i, "seed": int(ep.seed), "mode": mode,
               "grasp_success": bool(info.get("grasp_success")),
               "lift_success": info.get("lift_success"), "cause": cause,
               "outcome": policy.outcome, "steps": int(info["steps"]),
               "collisions": int(info["collisions"]), "replans": policy.replans,
               "tried": r.tried, "reachable": r.reachable, "path_blocked": r.path_blocked,
               "too_slow": r.too_slow, "plan_s": t_plan,
               "episode_s": time.perf_counter() - t0}
        rows.append(row)
        records.append(row)
        if verbose:
            print(json.dumps(row), flush=True)
    return summarize(robot, kind, mode, rows, get_robot(robot).episode_steps)


def summarize(robot: str, kind: str, mode: str, rows: list, limit: int) -> dict:
    n = len(rows)
    ok_key = "lift_success" if mode == "physics" else "grasp_success"
    grasp = sum(r["grasp_success"] for r in rows)
    ok = [r for r in rows if r[ok_key]]
    steps = np.array([r["steps"] for r in ok]) if ok else np.zeros(0)
    out = {"robot": robot, "set": kind, "mode": mode, "n": n, "GraspSR": grasp / max(n, 1),
           "GraspSR_ci": wilson(grasp, n),
           "causes": dict(Counter(r["cause"] for r in rows if r["cause"] is not None)),
           "steps_median": float(np.median(steps)) if len(steps) else None,
           "steps_p95": float(np.percentile(steps, 95)) if len(steps) else None,
           "steps_max": int(steps.max()) if len(steps) else None, "step_limit": limit,
           "plan_s_median": float(np.median([r["plan_s"] for r in rows])) if rows else None,
           "episode_s_mean": float(np.mean([r["episode_s"] for r in rows])) if rows else None}
    if mode == "physics":
        lift = sum(bool(r["lift_success"]) for r in rows)
        out["LiftSR"] = lift / max(n, 1)
        out["LiftSR_ci"] = wilson(lift, n)
    return out


def print_summary(s: dict, solvable_only: bool) -> None:
    lo, hi = s["GraspSR_ci"]
    line = (f"{s['robot']:5s} {s['set']:12s} n={s['n']:3d}  GraspSR {100 * s['GraspSR']:5.1f}% "
            f"[{100 * lo:.1f}, {100 * hi:.1f}]")
    if "LiftSR" in s:
        lo, hi = s["LiftSR_ci"]
        line += f"  LiftSR {100 * s['LiftSR']:5.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"
    print(line)
    causes = ", ".join(f"{k} {v}" for k, v in sorted(s["causes"].items(), key=lambda kv: -kv[1]))
    print(f"      failures: {causes or 'none'}")
    if s["steps_median"] is not None:
        print(f"      steps of successes: median {s['steps_median']:.0f}, p95 "
              f"{s['steps_p95']:.0f}, max {s['steps_max']} (limit {s['step_limit']})")
    print(f"      planning {s['plan_s_median']:.2f} s median, {s['episode_s_mean']:.2f} s per "
          "episode")
    if solvable_only:
        skipped = SKIPPED.get((s["robot"], s["set"]), {})
        print(f"      v0 episodes skipped as not solvable: {sum(skipped.values())} "
              f"({dict(skipped)})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["fetch", "b1z1"],
                        choices=["fetch", "b1z1"])
    parser.add_argument("--sets", nargs="+", default=["noncluttered", "cluttered"],
                        choices=["noncluttered", "cluttered"])
    parser.add_argument("-n", type=int, default=200, help="episodes per set")
    parser.add_argument("--mode", default="kinematic", choices=["kinematic", "physics"])
    parser.add_argument("--solvable-only", action="store_true",
                        help="v0 sets, skipping the episodes check_solvable rejects")
    parser.add_argument("--records", type=str, default=None,
                        help="write one JSON line per episode to this file")
    parser.add_argument("--verbose", action="store_true", help="print every episode")
    args = parser.parse_args(argv)
    if args.n < 1:
        parser.error(f"-n: must be >= 1, got {args.n}")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import mujoco

    from gamma.sim import episodes as eps

    print(describe("numpy", "mujoco") if mujoco else describe("numpy"))
    print("uptime before:", uptime())
    source = ("v0 episodes passing check_solvable" if args.solvable_only
              else f"eval_episode() default sets ({getattr(eps, 'DEFAULT_VERSION', 'v0')})")
    print(f"episodes: {source}; mode {args.mode}; one process")
    records: list = []
    t0 = time.perf_counter()
    for robot in args.robots:
        for kind in args.sets:
            s = run_set(robot, kind, args.n, args.mode, args.solvable_only, records,
                        args.verbose)
            print_summary(s, args.solvable_only)
            sys.stdout.flush()
    print(f"{len(records)} episodes in {(time.perf_counter() - t0) / 60:.1f} min")
    print("uptime after:", uptime())
    if args.records:
        with open(args.records, "w") as f:
            for r in records:
                f.write(json.dumps(r) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
