"""``gamma demo``: the README's first command.

1. The fusion demo on the embedded synthetic multi-view stream (``gamma fusion-demo``).
2. The shipped GAMMA policy (trained with ``gamma train``, gamma.rl): its warm start's
   rounds and its training curves, drawn from the shipped logs.
3. A small end-to-end evaluation in the simulator (``gamma eval``): the shipped policy
   (deterministic: the Gaussian's mean) beside the servo teacher it was warm-started from,
   the sense-plan-act baseline on fused grasps and the privileged scripted ceiling, on the
   first episodes of Fetch's v1 non-cluttered and cluttered sets, with the oracle detector;
   it prints the table and writes the figures.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gamma.eval import command as eval_command
from gamma.fusion import demo as fusion_demo

DEMO_METHODS = ["gamma", "servo", "spa-fused", "scripted"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    parser.add_argument("--episodes", type=int, default=24,
                        help="episodes per set in the evaluation")
    parser.add_argument("--workers", type=int, default=0, help="processes (0: all cores)")
    parser.add_argument("--skip-eval", action="store_true", help="only the fusion demo")


def run(args: argparse.Namespace) -> int:
    print("== 1. online grasp fusion on a synthetic multi-view stream ==")
    fusion_demo.fusion_demo(args.out, seed=0, frames=30, seeds=20)
    if args.skip_eval:
        return 0
    from gamma.rl.agent import default_checkpoint
    from gamma.rl.curves import plot_training, read_log
    from gamma.rl.train import LOG, WARM_START_LOG

    print("\n== 2. the shipped GAMMA policy (Fetch): training ==")
    ckpt = default_checkpoint("gamma", "fetch")
    warm = ckpt.parent / WARM_START_LOG
    if warm.exists():
        for r in read_log(warm):
            if "round" in r:
                print(f"warm start, DAgger round {r['round']} ({r['actor']} acting): GraspSR "
                      f"{100 * (r['grasp_sr'] or 0):.1f}% of {r['episodes']} training "
                      f"episodes; fit on {r['samples']:,} labelled states")
    rows = read_log(ckpt.parent / LOG)
    png = plot_training(rows, args.out / "training_curves.png",
                        warm_start=warm if warm.exists() else None,
                        title=f"gamma, fetch non-cluttered training episodes ({ckpt.parent})")
    last = rows[-20:]
    n = sum(r["episodes"] for r in last)
    sr = sum((r["grasp_sr"] or 0) * r["episodes"] for r in last) / max(n, 1)
    print(f"{ckpt}: {rows[-1]['env_steps']:,} env steps in "
          f"{rows[-1]['wall_seconds'] / 60:.0f} min; GraspSR of the last {n} training "
          f"episodes {100 * sr:.1f}%; curves: {png}")
    print("\n== 3. end-to-end evaluation in the simulator ==")
    return eval_command.run_request(eval_command.EvalRequest(
        methods=list(DEMO_METHODS), robots=["fetch"], episodes=(0, args.episodes),
        workers=args.workers, out=args.out / "eval"))
