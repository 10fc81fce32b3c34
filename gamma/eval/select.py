"""``gamma select``: choose a training run's policy on validation episodes.

Every policy a run kept (``OUT/snapshots/policy-STEPS.pt``, gamma.rl.train.snapshots, and the
last one, ``OUT/policy.pt``) runs on the same validation episodes of the evaluation set of the
kind it was trained on; the one with the highest GraspSR (the earliest of equals) is copied to
``OUT/policy_best.pt``. Validation episodes are 0-199 of each set, the slice that tuning and
selection may read: a reported figure comes from episodes 200-999, which no choice has seen.

Files in the run folder: ``validation.jsonl`` (one row per policy: env steps, file digest,
episodes, detector, GraspSR, GazeSR; a rerun keeps the rows of unchanged files and reruns
only the others), ``validation.md`` (the table) and ``policy_best.pt``.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import tyro

from gamma.eval.command import EpisodeRange

#: Episodes of each evaluation set that tuning and checkpoint selection may read.
VALIDATION_EPISODES = (0, 200)
BEST = "policy_best.pt"
ROWS = "validation.jsonl"


@dataclass
class SelectArgs:
    """Options of ``gamma select``."""

    run: tyro.conf.Positional[Path]
    """The training run's folder (``gamma train --out``)."""
    episodes: EpisodeRange = (0, 50)
    """Validation episodes of the set of the run's kind (within 0-199)."""
    detector: Literal["oracle", "standin", "antipodal"] = "oracle"
    """Grasp detector of the pipeline (as ``gamma eval --detector``)."""
    workers: int = 0
    """Worker processes (0: one per CPU core)."""
    stochastic: bool = False
    """The policies sample their actions as in training instead of acting with the mean."""
    no_progress: bool = False
    """Hide the progress bars."""


def candidates(run: Path) -> list[tuple[int | None, Path]]:
    """(env steps, path) of every policy of a run, in training order: the policy PPO started
    from (``policy_warm_start.pt``, of a warm start or a fine-tune's policy file) where the
    run kept it, its snapshots, then its last policy (``policy.pt``, written with
    ``checkpoint.pt``, whose env steps it takes; None without one) unless the last snapshot
    is of the same update."""
    from gamma.rl.train import POLICY, WARM_START_POLICY, snapshots

    start = run / WARM_START_POLICY
    found = [(_file_steps(start), start)] if start.is_file() else []
    found += snapshots(run)
    last = run / POLICY
    if last.is_file():
        steps = _run_steps(last)
        if not (found and steps is not None and found[-1][0] == steps):
            found.append((steps, last))
    return found


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def check(args: SelectArgs) -> str | None:
    """The first problem with a ``gamma select`` command line (one line), or None."""
    lo, hi = args.episodes
    if not VALIDATION_EPISODES[0] <= lo < hi <= VALIDATION_EPISODES[1]:
        return (f"-n: validation episodes lie within [0, {VALIDATION_EPISODES[1]}) (episodes "
                f"200-999 are for reporting), got {lo}:{hi}")
    if args.workers < 0:
        return f"--workers: expected >= 0 (0: one per core), got {args.workers}"
    if not args.run.is_dir():
        return f"{args.run}: no such run folder"
    found = candidates(args.run)
    if not found:
        return f"{args.run}: holds no policy (policy.pt or snapshots/policy-*.pt)"
    from gamma.rl.agent import read_policy_file

    for _, path in found:
        try:
            read_policy_file(path)
        except (ValueError, FileNotFoundError) as err:
            return str(err)
    return None


def validate(run: Path, episodes: tuple[int, int] = (0, 50), detector: str = "oracle",
             workers: int = 0, progress: bool = True, stochastic: bool = False) -> list[dict]:
    """Evaluate every policy of ``run`` on the validation ``episodes`` (START, STOP) and copy
    the best to ``run/policy_best.pt``; returns one row per policy (``validation.jsonl``)."""
    from gamma.eval.runner import EvalConfig, evaluate
    from gamma.rl.agent import read_policy_file
    from gamma.sim.episodes import eval_set_name

    lo, hi = episodes
    rows_path = run / ROWS
    old = {}
    if rows_path.is_file():
        for line in rows_path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by a killed run: its policy runs again
            old[_key(row)] = row
    rows = []
    for steps, path in candidates(run):
        train = read_policy_file(path)["config"]["train"]
        kind = "cluttered" if train["cluttered"] else "noncluttered"
        digest = _sha256(path)
        row = old.get((digest, (lo, hi), detector, stochastic))
        if row is not None:  # the same file measured so: its place in this run is current
            row = {**row, "env_steps": steps, "path": str(path.relative_to(run))}
        if row is None:
            cfg = EvalConfig(method=train["method"], robot=train["robot"], kind=kind, start=lo,
                             n_episodes=hi - lo, detector=detector, workers=workers,
                             checkpoint=str(path), traces=False, stochastic=stochastic)
            recs = evaluate(cfg, progress=progress)
            row = {"env_steps": steps,
                   "path": str(path.relative_to(run)), "sha256": digest,
                   "episodes": [lo, hi], "detector": detector, "stochastic": stochastic,
                   "set": eval_set_name(train["robot"], kind, hi, start=lo),
                   "grasp_sr": sum(r["grasp_success"] for r in recs) / len(recs),
                   "gaze_sr": sum(r["gaze_success"] for r in recs) / len(recs),
                   "n": len(recs)}
        rows.append(row)
        # the rows so far beside every earlier one of other episodes or settings: a killed
        # run keeps them, and a run on other episodes does not drop those measured before
        mine = {_key(r) for r in rows}
        kept = [r for k, r in old.items() if k not in mine]
        tmp = rows_path.with_suffix(".tmp")
        tmp.write_text("".join(json.dumps(r) + "\n" for r in kept + rows))
        tmp.replace(rows_path)
    best = best_row(rows)
    shutil.copyfile(run / rows[best]["path"], run / BEST)
    (run / "validation.md").write_text(format_rows(rows, best) + "\n")
    return rows


def _key(row: dict) -> tuple:
    """What a validation row measured: the file, the episodes, the detector, the acting."""
    return (row["sha256"], tuple(row["episodes"]), row["detector"],
            row.get("stochastic", False))


def _file_steps(path: Path) -> int | None:
    """The env steps a policy file records (None: written before they were recorded)."""
    import torch

    steps = torch.load(path, map_location="cpu", weights_only=True).get("env_steps")
    return None if steps is None else int(steps)


def _run_steps(path: Path) -> int | None:
    """The env steps of the checkpoint beside a run's last policy, when it is there."""
    from gamma.rl.train import CHECKPOINT

    ckpt = path.parent / CHECKPOINT
    if not ckpt.is_file():
        return None
    import torch

    return int(torch.load(ckpt, map_location="cpu", weights_only=True)["env_steps"])


def best_row(rows: list[dict]) -> int:
    """Index of the chosen row: the highest GraspSR, the earliest of equals."""
    return max(range(len(rows)), key=lambda i: (rows[i]["grasp_sr"], -i))


def format_rows(rows: list[dict], best: int) -> str:
    """A Markdown table of the validation rows, the chosen one marked."""
    acting = "sampled actions" if rows[0].get("stochastic") else "the mean action"
    head = (f"Validation: {rows[0]['set']}, detector {rows[0]['detector']}, {acting}; the "
            f"chosen policy "
            f"is copied to {BEST}.\n\n| policy | env steps | GraspSR % | GazeSR % | episodes |"
            "\n|---|---|---|---|---|")
    lines = [head]
    for i, r in enumerate(rows):
        mark = " (chosen)" if i == best else ""
        steps = "-" if r["env_steps"] is None else f"{r['env_steps']:,}"
        lines.append(f"| {r['path']}{mark} | {steps} | {100 * r['grasp_sr']:.1f} | "
                     f"{100 * r['gaze_sr']:.1f} | {r['n']} |")
    return "\n".join(lines)


def run(args: SelectArgs) -> int:
    rows = validate(args.run, args.episodes, args.detector, args.workers,
                    progress=not args.no_progress, stochastic=args.stochastic)
    best = best_row(rows)
    print(format_rows(rows, best))
    print(f"\nchosen: {args.run / rows[best]['path']} -> {args.run / BEST}", file=sys.stdout)
    return 0


__all__ = [
    "BEST",
    "VALIDATION_EPISODES",
    "SelectArgs",
    "candidates",
    "format_rows",
    "validate",
]
