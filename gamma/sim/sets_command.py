"""``gamma sets``: build, verify and describe the versioned evaluation sets.

- ``gamma sets build --robots fetch b1z1 --sets noncluttered cluttered -n 1000``: run the
  solvability test over each set's seeds and write the episodes' draws and digests to the
  user's set file (gamma.sim.episodes.user_set_file: ``$GAMMA_CACHE/sets``, default
  ``~/.cache/gamma/sets``; never the installed package), extending the pinned episodes
  (resumable: an interrupted build continues where it stopped);
- ``gamma sets verify -n 40``: regenerate episodes and check them against the pinned digests
  (``--version v0``: the first 40 or all 1,000 episodes of each v0 set against its pinned set
  digest, about 40 s for all four full sets);
- ``gamma sets show``: per set, its size, digest and the share of drawn episodes the
  solvability test rejected, by reason;
- ``gamma sets describe``: per robot, the object instances (kind and index in the object
  library) of the training pools' scenes and of each evaluation set's targets, and how many
  of the targets' instances the training pools contain.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Annotated, Literal

import tyro


@dataclass
class SetsArgs:
    """Options of ``gamma sets``."""

    action: tyro.conf.Positional[Literal["build", "verify", "show", "describe"]]
    """What to do with the sets."""
    robots: list[Literal["fetch", "b1z1"]] = field(default_factory=lambda: ["fetch", "b1z1"])
    """Robots."""
    sets: list[Literal["noncluttered", "cluttered"]] = field(
        default_factory=lambda: ["noncluttered", "cluttered"])
    """Set kinds."""
    n: Annotated[int | None, tyro.conf.arg(aliases=("-n",))] = None
    """Episodes per set (build: the target size, None: 1000; verify and describe: the first
    n of each set and pool, None: all of them)."""
    version: Literal["v1", "v2", "v0"] = "v2"
    """Set version (v0: verify only; v2: evaluation sets on object instances the training
    pools never hold, gamma.sim.episodes.V2_INSTANCES)."""
    workers: int = 1
    """Build: processes."""
    train: bool = False
    """Build: the training pool (seeds 0 .. n-1) instead of the evaluation set."""


def rejection_table(robots, kinds, version: str = "v2") -> str:
    """Markdown table: per set, episodes, drawn, rejected share and reasons."""
    from gamma.sim.episodes import eval_set_name, set_entry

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


def check(args: SetsArgs) -> str | None:
    """The first problem with a ``gamma sets`` command line (one line), None when it can
    run; creates nothing."""
    from gamma.sim.episodes import EVAL_SET_SIZE, PREFIX_SIZE

    most = TRAIN_POOL_MAX if args.train else EVAL_SET_SIZE
    if args.n is not None and not 1 <= args.n <= most:
        return f"-n must lie in [1, {most}], got {args.n}"
    if args.workers < 1:
        return f"--workers: expected >= 1, got {args.workers}"
    if not args.robots or not args.sets:
        return "--robots and --sets: expected at least one each"
    if args.train and args.action != "build":
        return f"--train: only with build (the training pool is not verified), not {args.action}"
    if args.version == "v0" and args.action != "verify":
        return (f"{args.action} --version v0: v0 sets are first draws, not built; only "
                "verify applies to them")
    if args.version == "v0" and args.n not in (None, PREFIX_SIZE, EVAL_SET_SIZE):
        return (f"-n with --version v0 must be {PREFIX_SIZE} or {EVAL_SET_SIZE} (the pinned "
                f"digests), got {args.n}")
    return None


def instances(robot: str, kind: str, split: str, version: str = "v2",
              n: int | None = None, targets_only: bool = False) -> set[tuple[str, int]]:
    """(kind, library index) of the objects in the first ``n`` episodes (None: all) of a
    set (``split="eval"``) or training pool (``"train"``), or of their targets only."""
    from gamma.sim.episodes import available_size, eval_episode, training_episode
    from gamma.sim.episodes import training_pool_size as pool_size

    size = available_size(robot, kind, version) if split == "eval" else pool_size(
        robot, kind, version)
    out = set()
    for i in range(size if n is None else min(n, size)):
        ep = (eval_episode(robot, kind, i, version) if split == "eval"
              else training_episode(robot, i, kind == "cluttered", version=version))
        objs = [ep.target_object] if targets_only else ep.objects
        out |= {(o.kind, int(o.instance)) for o in objs if o.instance >= 0}
    return out


def describe(robots, kinds, version: str = "v2", n: int | None = None) -> str:
    """Markdown table: per robot and set, the instances of its targets, of the training
    pools' scenes (both kinds together) and how many targets' instances the pools contain."""
    lines = [f"Object instances, sets {version}" + (f" (first {n} episodes of each)" if n
                                                     else "") + ":", "",
             "| robot | set | target instances | in the training pools' scenes | overlap |",
             "|---|---|---|---|---|"]
    for robot in robots:
        pools = set().union(*(instances(robot, k, "train", version, n) for k in
                              ("noncluttered", "cluttered")))
        for kind in kinds:
            targets = instances(robot, kind, "eval", version, n, targets_only=True)
            lines.append(f"| {robot} | {kind} | {len(targets)} | {len(pools)} | "
                         f"{len(targets & pools)} of {len(targets)} |")
    return "\n".join(lines)


#: The largest training pool ``gamma sets build --train`` draws (-n).
TRAIN_POOL_MAX = 100_000


def run(args: SetsArgs) -> int:
    """Run ``gamma sets`` on a command line that passed ``check`` (gamma.cli runs it first)."""
    from gamma.sim.episodes import (
        EVAL_SET_SIZE,
        EpisodeDigestError,
        available_size,
        build_set,
        eval_episode,
        eval_set_name,
    )

    if args.version == "v0":
        return _verify_v0(args)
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
    if args.action == "describe":
        print(describe(args.robots, args.sets, args.version, args.n))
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


def _verify_v0(args) -> int:
    """v0 pins one digest per whole set and per first PREFIX_SIZE episodes."""
    from gamma.sim.episodes import (
        EVAL_SET_SIZE,
        PREFIX_SIZE,
        V0_PREFIX_DIGESTS,
        V0_SET_DIGESTS,
        eval_set_digest,
        eval_set_name,
    )

    n = args.n or EVAL_SET_SIZE
    pinned = {EVAL_SET_SIZE: V0_SET_DIGESTS, PREFIX_SIZE: V0_PREFIX_DIGESTS}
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
