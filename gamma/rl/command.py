"""``gamma train``: train a learned method with PPO (gamma.rl.train), resumable.

    gamma train --method gamma --robot fetch --set noncluttered --steps 600000 \\
        --preset cpu-dagger --out runs/gamma-fetch

writes ``config.json``, ``checkpoint.pt`` (every ``checkpoint_every`` updates, atomically),
``policy.pt`` (for ``gamma eval --methods gamma --checkpoint runs/gamma-fetch/policy.pt``),
``train_log.jsonl`` and TensorBoard scalars under ``tb/``, and with a warm start
(``cpu-dagger``) ``warm_start_log.jsonl`` and ``policy_warm_start.pt`` (the policy before
PPO); ``--resume`` continues a run from its checkpoint (a larger ``--steps`` extends it).
"""

from __future__ import annotations

import argparse
import os

from gamma.rl.presets import METHODS, PRESETS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--method", default="gamma", choices=sorted(METHODS))
    parser.add_argument("--robot", default="fetch", choices=["fetch", "b1z1"])
    parser.add_argument("--set", default="noncluttered", choices=["noncluttered", "cluttered"],
                        help="kind of training episodes")
    parser.add_argument("--steps", type=int, default=1_000_000, help="environment steps")
    parser.add_argument("--preset", default="cpu", choices=sorted(PRESETS),
                        help="training preset (gamma.rl.presets): cpu (PPO from scratch on "
                             "this machine), cpu-dagger (DAgger warm start from the servo "
                             "teacher, then PPO), paper (the paper's PPO values)")
    parser.add_argument("--envs", type=int, default=None, help="E (default: the preset's)")
    parser.add_argument("--workers", type=int, default=None,
                        help="env worker processes (default: the preset's; 0: in-process)")
    parser.add_argument("--checkpoint-every", type=int, default=None,
                        help="updates between checkpoints (default: the preset's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="output folder (default runs/METHOD-ROBOT)")
    parser.add_argument("--device", default="cpu", help="torch device, e.g. cuda")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from gamma.rl.train import TrainConfig, train

    for name in ("steps", "envs", "checkpoint_every"):
        value = getattr(args, name)
        if value is not None and value < 1:
            print(f"gamma train: --{name.replace('_', '-')} must be >= 1, got {value}")
            return 2
    if args.workers is not None and args.workers < 0:
        print(f"gamma train: --workers must be >= 0, got {args.workers}")
        return 2
    out = args.out or f"runs/{args.method}-{args.robot}"
    try:
        config = TrainConfig(method=args.method, robot=args.robot,
                             cluttered=args.set == "cluttered", steps=args.steps,
                             preset=args.preset, num_envs=args.envs, num_workers=args.workers,
                             seed=args.seed, out=out, device=args.device,
                             checkpoint_every=args.checkpoint_every)
        row = train(config, resume=args.resume, progress=not args.no_progress)
    except (FileExistsError, FileNotFoundError, ValueError) as err:
        print(f"gamma train: {err}")
        return 2
    print(f"{out}: {row.get('env_steps')} steps, last update GraspSR "
          f"{row.get('grasp_sr')}, {row.get('steps_per_second', 0):.0f} steps/s")
    return 0
