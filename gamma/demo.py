"""``gamma demo``: the README's first command.

1. The fusion demo on the embedded synthetic multi-view stream (``gamma fusion-demo``).
2. A small end-to-end evaluation in the simulator (``gamma eval``): the sense-plan-act
   baselines on fused, per-frame and no grasps, and the privileged scripted reference, on the
   first episodes of both robots' fixed non-cluttered and cluttered sets, with the oracle
   detector; it prints the table and writes the figures.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gamma.eval import command as eval_command
from gamma.fusion import demo as fusion_demo


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    parser.add_argument("--episodes", type=int, default=24,
                        help="episodes per robot and set in the evaluation")
    parser.add_argument("--workers", type=int, default=0, help="processes (0: all cores)")
    parser.add_argument("--skip-eval", action="store_true", help="only the fusion demo")


def run(args: argparse.Namespace) -> int:
    print("== 1. online grasp fusion on a synthetic multi-view stream ==")
    fusion_demo.run(argparse.Namespace(out=args.out, seed=0, frames=30, seeds=20))
    if args.skip_eval:
        return 0
    print("\n== 2. end-to-end evaluation in the simulator ==")
    parser = argparse.ArgumentParser()
    eval_command.add_arguments(parser)
    eval_args = parser.parse_args(["--out", str(args.out / "eval"), "-n", str(args.episodes),
                                   "--workers", str(args.workers)])
    return eval_command.run(eval_args)
