"""GazeSR at the grasp calls that pass GraspSR, for every camera mount of
gamma.sim.tasks.gaze_mounts, from the records of ``gamma eval``.

    gamma eval --methods scripted --robots fetch b1z1 --set-version v2 -n 200:300 \\
        --out runs/gaze-scripted
    python benchmarks/gaze.py runs/gaze-scripted/records.jsonl

prints per (method, robot, set) the episodes, the GraspSR successes and, among those, the share
that pass the gaze test (15 cm, 10 degrees; gamma.sim.tasks.success) with each mount, the
recorded one (``gaze_success``, the perception camera) first; then, for the perception camera,
why the others fail (distance, angle or both), the quartiles of its distance and angle to
p_goal, and of p_goal's offset from the grasp point (``|goal_in_gripper|``) and its part
across the line of sight. Every mount is evaluated on the same calls from ``goal_in_gripper``
(p_goal in the grasp frame at the call); the perception mount's figures recomputed that way
are checked against the recorded ones.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict

import numpy as np

from gamma.sim.tasks.gaze_mounts import gaze_mounts
from gamma.sim.tasks.success import GAZE_MAX_ANGLE_DEG, GAZE_MAX_DISTANCE


def _quartiles(x) -> str:
    q = np.percentile(x, [25, 50, 75])
    return f"{q[0]:.3f} / {q[1]:.3f} / {q[2]:.3f}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("records", nargs="+", help="records.jsonl files of gamma eval")
    args = parser.parse_args(argv)
    groups = defaultdict(list)
    for path in args.records:
        with open(path) as fh:
            for line in fh:
                r = json.loads(line)
                groups[(r["method"], r["robot"], r.get("set_version", "v1"), r["set"])].append(r)
    mounts = {}
    for (method, robot, version, kind), rs in sorted(groups.items()):
        if robot not in mounts:
            mounts[robot] = gaze_mounts(robot)
        ok = [r for r in rs if r["grasp_success"]]
        eps = sorted(r["episode"] for r in rs)
        print(f"\n{method} on {robot}/{kind}@{version}[{eps[0]}:{eps[-1] + 1}] "
              f"({len(rs)} episodes): GraspSR {len(ok)} ({100 * len(ok) / len(rs):.1f}%)")
        if not ok:
            continue
        if any(r.get("goal_in_gripper") is None for r in ok):
            print("  records without goal_in_gripper (made before it was recorded): skipped")
            continue
        g = np.array([r["goal_in_gripper"] for r in ok])
        recorded = np.array([r["gaze_success"] for r in ok])
        print(f"  GazeSR among them, recorded (perception camera): {recorded.sum()} of {len(ok)}"
              f" ({100 * recorded.mean():.1f}%)")
        for m in mounts[robot]:
            d, a = m.errors(g)
            passed = m.passes(g)
            print(f"  {m.name:22s} {passed.sum():4d} of {len(ok)} ({100 * passed.mean():5.1f}%)"
                  f"  distance {_quartiles(d)} m, angle {_quartiles(a)} deg (quartiles)")
            if m.name == "perception":
                rd = np.array([r["gaze_distance"] for r in ok])
                ra = np.array([r["gaze_angle_deg"] for r in ok])
                if not (np.allclose(d, rd, atol=1e-5) and np.allclose(a, ra, atol=1e-3)
                        and (passed == recorded).all()):
                    print("  ERROR: the perception mount does not reproduce the recorded gaze "
                          "errors", file=sys.stderr)
                    return 1
                far, off = d >= GAZE_MAX_DISTANCE, a >= GAZE_MAX_ANGLE_DEG  # why it fails
                print(f"    failing: distance only {(far & ~off).sum()}, angle only "
                      f"{(off & ~far).sum()}, both {(far & off).sum()}")
                view = m.axis
                across = np.linalg.norm(g - (g @ view)[:, None] * view[None], axis=1)
                print(f"    p_goal from the grasp point: {_quartiles(np.linalg.norm(g, axis=1))}"
                      f" m, across the line of sight {_quartiles(across)} m (quartiles)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
