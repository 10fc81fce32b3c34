"""``gamma train``: train a learned method with PPO (gamma.rl.train), resumable.

    gamma train --method gamma --robot fetch --set noncluttered --steps 600000 \\
        --preset cpu-dagger --out runs/gamma-fetch

writes ``config.json``, ``checkpoint.pt`` (every ``checkpoint_every`` updates, atomically),
``policy.pt`` (for ``gamma eval --methods gamma --checkpoint runs/gamma-fetch/policy.pt``),
``train_log.jsonl`` and TensorBoard scalars under ``tb/``, and with a warm start
(``cpu-dagger``) ``warm_start_log.jsonl`` and ``policy_warm_start.pt`` (the policy before
PPO), and every ``--snapshot-every`` updates ``snapshots/policy-STEPS.pt`` (``gamma select``
chooses among them on validation episodes); ``--resume`` continues a run from its checkpoint
(a larger ``--steps`` extends it).
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import tyro

from gamma.outputs import folder_problem
from gamma.pipeline.config import PipelineConfig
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
    steps: int | None = None
    """Environment steps, all environments together (None: 600,000, the shipped policies'
    budget; with --resume, the run's own, which a larger value extends)."""
    preset: Literal[tuple(sorted(PRESETS))] | None = None
    """Training preset (gamma.rl.presets; None: cpu-dagger, or with --resume the run's own). Time on this project's 2-core CPU machine; GraspSR of the method gamma, oracle detector, Fetch non-cluttered evaluation episodes:
    cpu-dagger (the shipped recipe): DAgger warm start from the servo teacher, then PPO; 600k steps in about 61 min; 74.0% on held-out episodes 800-849.
    cpu-dagger-standin: cpu-dagger whose teacher and policy read the stand-in calibrated to the built-in detector (gamma.perception.standin) instead of the oracle; 600k steps in about 14 min; 10% / 17% with the built-in detector on held-out episodes 200-299 (the shipped policy: 56% / 52%).
    cpu: PPO from scratch on this project's reward; 1.5M steps in 57 min; 0% (3.5% with sampled actions).
    cpu-paper: cpu with the paper's reward as written; 1e7 steps in about 2 h; 16 GraspSR successes in 33,355 training episodes, 0% on held-out episodes 200-249.
    cpu-paper-curriculum: cpu-paper with starts 0.8-1.2 m from the target at first, widening to 1-2.5 m over 4M steps; 4.1M steps in 44 min; 0% on validation episodes, 0% on held-out 200-299.
    cpu-paper-bernoulli: cpu-paper with a Bernoulli grasp call (0.005 per step at first); 4.0M steps in 41 min; no episode ended by a call, 0% on validation episodes.
    paper: the paper's PPO values and network (K = 128, depth CNN); not run here."""  # noqa: E501
    envs: int | None = None
    """E, environments stepped together (None: the preset's)."""
    workers: int | None = None
    """Env worker processes (None: the preset's; 0: in-process)."""
    checkpoint_every: int | None = None
    """Updates between checkpoints (None: the preset's)."""
    pipeline: tyro.conf.OmitArgPrefixes[PipelineConfig] = field(
        default_factory=PipelineConfig)
    """The training pipeline's settings (gamma.pipeline.PipelineConfig, each an option:
    --detect-every, --angle-threshold, --voxel-size, --min-support, --frame, ...), recorded
    in the run's configuration and its checkpoints; the state's K is the preset's."""
    snapshot_every: int = 250
    """Updates between the policies kept in OUT/snapshots/, which `gamma select` evaluates on
    validation episodes (0: none kept)."""
    seed: int = 0
    """Seed of the networks, the action noise and the episode draws."""
    init_policy: str | None = None
    """Start PPO from this policy file's network (policy.pt of an earlier run; the preset's
    network) instead of the preset's warm start: a fine-tune."""
    training_pool: int | None = None
    """Draw the training episodes from the first N seeds of the pinned training pool (None:
    all of it, `gamma sets describe`; with --resume, the run's own)."""
    out: str | None = None
    """Output folder (None: runs/METHOD-ROBOT)."""
    device: str = "cpu"
    """Torch device, e.g. cuda."""
    resume: bool = False
    """Continue from OUT/checkpoint.pt (a larger --steps extends the run)."""
    no_progress: bool = False
    """Hide the progress bar."""


def resolve(args: TrainRequest) -> TrainRequest:
    """``args`` with ``preset`` and ``steps`` filled in: those given, else with --resume the
    run folder's own (config.json), else the defaults (gamma.rl.presets.DEFAULT_PRESET,
    DEFAULT_STEPS). With --resume, every option left at its default (method, robot, set,
    seed, envs, workers, checkpoint-every and the pipeline's settings) takes the run's own
    value, so that ``gamma train --resume --out RUN`` continues RUN as it was started (a
    resume that changes what the run is, is refused by gamma.rl.train).

    Raises:
        ValueError: --resume of a run whose preset is none of PRESETS, without --preset.
    """
    from dataclasses import replace

    from gamma.rl.presets import DEFAULT_PRESET, DEFAULT_STEPS

    preset, steps = args.preset, args.steps
    if args.resume:
        from gamma.rl.train import preset_name, recorded_run

        recorded = recorded_run(output_folder(args))
        if recorded is not None:
            if preset is None:
                preset = preset_name(recorded["preset"])
                if preset is None:
                    raise ValueError(f"--resume: {output_folder(args)} was trained with a "
                                     f"preset of its own; name the closest with --preset")
            steps = recorded["steps"] if steps is None else steps
            args = _recorded_defaults(args, recorded)
    return replace(args, preset=DEFAULT_PRESET if preset is None else preset,
                   steps=DEFAULT_STEPS if steps is None else steps)


def _recorded_defaults(args: TrainRequest, recorded: dict) -> TrainRequest:
    """``args`` with the options left at their defaults set to a recorded run's values."""
    from dataclasses import replace

    default = TrainRequest()
    names = {"method": "method", "robot": "robot", "seed": "seed", "envs": "num_envs",
             "workers": "num_workers", "checkpoint_every": "checkpoint_every",
             "training_pool": "training_pool", "init_policy": "init_policy"}
    values = {k: recorded[name] for k, name in names.items() if name in recorded}
    if "cluttered" in recorded:
        values["set"] = "cluttered" if recorded["cluttered"] else "noncluttered"
    if recorded.get("pipeline") is not None:
        values["pipeline"] = PipelineConfig.from_dict(recorded["pipeline"])
    return replace(args, **{k: v for k, v in values.items()
                            if getattr(args, k) == getattr(default, k)})


def check(args: TrainRequest) -> str | None:
    """The first problem with a ``gamma train`` command line (one line), None when it can
    run; creates nothing."""
    try:
        args = resolve(args)
    except ValueError as err:
        return str(err)
    for name in ("steps", "envs", "checkpoint_every"):
        value = getattr(args, name)
        if value is not None and value < 1:
            return f"--{name.replace('_', '-')} must be >= 1, got {value}"
    if args.workers is not None and args.workers < 0:
        return f"--workers must be >= 0, got {args.workers}"
    if args.snapshot_every < 0:
        return f"--snapshot-every must be >= 0 (0: none), got {args.snapshot_every}"
    out = Path(output_folder(args))
    problem = folder_problem(out)
    if problem is not None:
        return problem
    if args.resume and not (out / "checkpoint.pt").is_file():
        return f"--resume: no {out / 'checkpoint.pt'} to resume"
    if not args.resume and (out / "checkpoint.pt").exists():
        return f"--out: {out} holds a run already; add --resume or choose another folder"
    from gamma.rl.train import device_problem

    problem = device_problem(args.device)
    if problem is not None:
        return f"--device {problem}"
    try:
        train_config(args)
    except ValueError as err:
        return str(err)
    return None


def check_given(args: TrainRequest, given: set[str]) -> str | None:
    """The problem with the options named on the command line (``given``, as ``--name``)
    that ``check`` cannot see: ``--n-grasps`` equal to its default (the paper's 128) differs
    from a preset's K all the same."""
    if "--n-grasps" in given:
        from gamma.rl.presets import PRESETS

        name = resolve(args).preset
        k = PRESETS[name].n_grasps
        if args.pipeline.state.n_grasps != k:
            return (f"--n-grasps: the state's K is the preset's n_grasps ({k} for {name}), "
                    f"got {args.pipeline.state.n_grasps}; drop --n-grasps or choose a preset "
                    f"with K = {args.pipeline.state.n_grasps}")
    return None


def train_config(args: TrainRequest):
    """The gamma.rl.train.TrainConfig of a command line (ValueError names a refused field)."""
    from gamma.rl.train import TrainConfig

    return TrainConfig(method=args.method, robot=args.robot, cluttered=args.set == "cluttered",
                       steps=args.steps, preset=args.preset, num_envs=args.envs,
                       num_workers=args.workers, seed=args.seed, out=output_folder(args),
                       training_pool=args.training_pool, init_policy=args.init_policy,
                       device=args.device, checkpoint_every=args.checkpoint_every,
                       snapshot_every=args.snapshot_every or None,
                       pipeline=None if args.pipeline == PipelineConfig() else args.pipeline)


def output_folder(args: TrainRequest) -> str:
    """The run folder: ``--out``, or ``runs/METHOD-ROBOT``."""
    return args.out or f"runs/{args.method}-{args.robot}"


def run(args: TrainRequest) -> int:
    """Run ``gamma train`` on a command line that passed ``check`` (gamma.cli runs it first)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from gamma.rl.train import train

    args = resolve(args)
    out = output_folder(args)
    try:
        row = train(train_config(args), resume=args.resume, progress=not args.no_progress)
    except (FileExistsError, FileNotFoundError, ValueError) as err:
        print(f"gamma train: {err}", file=sys.stderr)
        return 2
    print(f"{out}: {row.get('env_steps')} steps, last update GraspSR "
          f"{row.get('grasp_sr')}, {row.get('steps_per_second', 0):.0f} steps/s")
    return 0
