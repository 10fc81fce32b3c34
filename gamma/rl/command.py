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

import os
from dataclasses import dataclass
from typing import Literal

from gamma.rl.presets import METHODS, PRESETS


@dataclass
class TrainRequest:
    """Options of ``gamma train``: a gamma.rl.train.TrainConfig and how to run it."""

    method: Literal[tuple(sorted(METHODS))] = "gamma"
    """Learned method (gamma.rl.presets.METHODS)."""
    robot: Literal["fetch", "b1z1"] = "fetch"
    """Robot."""
    set: Literal["noncluttered", "cluttered"] = "noncluttered"
    """Kind of training episodes."""
    steps: int = 1_000_000
    """Environment steps (all environments together)."""
    preset: Literal[tuple(sorted(PRESETS))] = "cpu"
    """Training preset (gamma.rl.presets): cpu (PPO from scratch on this machine),
    cpu-paper (cpu with the paper's reward as written), cpu-dagger (DAgger warm start from
    the servo teacher, then PPO), paper (the paper's PPO values)."""
    envs: int | None = None
    """E, environments stepped together (None: the preset's)."""
    workers: int | None = None
    """Env worker processes (None: the preset's; 0: in-process)."""
    checkpoint_every: int | None = None
    """Updates between checkpoints (None: the preset's)."""
    seed: int = 0
    """Seed of the networks, the action noise and the episode draws."""
    out: str | None = None
    """Output folder (None: runs/METHOD-ROBOT)."""
    device: str = "cpu"
    """Torch device, e.g. cuda."""
    resume: bool = False
    """Continue from OUT/checkpoint.pt (a larger --steps extends the run)."""
    no_progress: bool = False
    """Hide the progress bar."""


def run(args: TrainRequest) -> int:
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
