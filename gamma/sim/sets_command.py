"""``gamma sets``: build, verify and describe the versioned evaluation sets.

- ``gamma sets build --robots fetch b1z1 --sets noncluttered cluttered -n 1000``: run the
  solvability test over each set's seeds and write the episodes' draws and digests to the
  package's set file (resumable: an interrupted build continues where it stopped);
- ``gamma sets verify -n 40``: regenerate episodes and check them against the pinned digests
  (``--version v0``: the first 40 or all 1,000 episodes of each v0 set against its pinned set
  digest, about 40 s for all four full sets);
- ``gamma sets show``: per set, its size, digest and the share of drawn episodes the
  solvability test rejected, by reason.
"""

from __future__ import annotations

import time

from gamma.sim.episodes import (
    DEFAULT_VERSION,
    EVAL_KINDS,
    EVAL_SET_SIZE,
    PREFIX_SIZE,
    V0_PREFIX_DIGESTS,
    V0_SET_DIGESTS,
    EpisodeDigestError,
    available_size,
    build_set,
    eval_episode,
    eval_set_digest,
    eval_set_name,
    set_entry,
)


def add_arguments(parser) -> None:
    parser.add_argument("action", choices=["build", "verify", "show"])
    parser.add_argument("--robots", nargs="+", default=["fetch", "b1z1"],
                        choices=["fetch", "b1z1"])
    parser.add_argument("--sets", nargs="+", default=list(EVAL_KINDS), choices=EVAL_KINDS)
    parser.add_argument("-n", type=int, default=None,
                        help="episodes per set (build: target size, default 1000; verify: "
                             "first n, default all)")
    parser.add_argument("--version", default=DEFAULT_VERSION, choices=["v1", "v0"],
                        help="set version (v0: verify only)")
    parser.add_argument("--workers", type=int, default=1, help="build: processes")
    parser.add_argument("--train", action="store_true",
                        help="build: the training pool (seeds 0 .. n-1) instead of the "
                             "evaluation set")


def rejection_table(robots, kinds, version: str = DEFAULT_VERSION) -> str:
    """Markdown table: per set, episodes, drawn, rejected share and reasons."""
    lines = ["| set | episodes | draws tested | rejected | no annotation | no support-clear "
             "grasp | unreachable |", "|---|---|---|---|---|---|---|"]
    for robot in robots:
        for kind in kinds:
            try:
                e = set_entry(robot, kind, version)
            except FileNotFoundError:
                continue
            n = len(e["draws"])
            rej = e["rejected"]
            total = n + sum(rej.values())
            share = 100.0 * sum(rej.values()) / max(total, 1)
            lines.append(
                f"| {eval_set_name(robot, kind, n, version)} | {n} | {total} | {share:.1f}% | "
                + " | ".join(str(rej.get(r, 0)) for r in
                             ("no-annotation", "no-support-clear-grasp", "unreachable"))
                + " |")
    return "\n".join(lines)


def run(args) -> int:
    if args.n is not None and not 1 <= args.n <= (100_000 if args.train else EVAL_SET_SIZE):
        print(f"gamma sets: -n must lie in [1, {EVAL_SET_SIZE}], got {args.n}")
        return 2
    if args.version == "v0":
        return _verify_v0(args) if args.action == "verify" else _refuse_v0(args.action)
    if args.action == "build":
        for robot in args.robots:
            for kind in args.sets:
                build_set(robot, kind, args.n or EVAL_SET_SIZE, args.version, args.workers,
                          split="train" if args.train else "eval")
        print(rejection_table(args.robots, args.sets, args.version))
        return 0
    if args.action == "show":
        print(rejection_table(args.robots, args.sets, args.version))
        return 0
    bad = 0
    for robot in args.robots:
        for kind in args.sets:
            n = min(args.n or EVAL_SET_SIZE, available_size(robot, kind, args.version))
            t0 = time.perf_counter()
            for i in range(n):
                try:
                    eval_episode(robot, kind, i, args.version)
                except EpisodeDigestError as err:
                    bad += 1
                    print(err)
            print(f"{eval_set_name(robot, kind, n, args.version)}: {n} episodes regenerated "
                  f"in {time.perf_counter() - t0:.1f} s")
    print("all digests match" if bad == 0 else f"{bad} episodes differ")
    return 1 if bad else 0


def _refuse_v0(action: str) -> int:
    print(f"gamma sets: {action} --version v0: v0 sets are first draws, not built; only "
          "verify applies")
    return 2


def _verify_v0(args) -> int:
    """v0 pins one digest per whole set and per first PREFIX_SIZE episodes."""
    n = args.n or EVAL_SET_SIZE
    pinned = {EVAL_SET_SIZE: V0_SET_DIGESTS, PREFIX_SIZE: V0_PREFIX_DIGESTS}
    if n not in pinned:
        print(f"gamma sets: -n with --version v0 must be {PREFIX_SIZE} or {EVAL_SET_SIZE} "
              f"(the pinned digests), got {n}")
        return 2
    bad = 0
    for robot in args.robots:
        for kind in args.sets:
            t0 = time.perf_counter()
            ok = eval_set_digest(robot, kind, n, "v0") == pinned[n][(robot, kind)]
            bad += not ok
            print(f"{eval_set_name(robot, kind, n, 'v0')}: {n} episodes regenerated in "
                  f"{time.perf_counter() - t0:.1f} s, digest {'matches' if ok else 'DIFFERS'}")
    print("all digests match" if bad == 0 else f"{bad} sets differ")
    return 1 if bad else 0
