"""``gamma eval``: methods x robots x evaluation sets -> records, Table I, Fig. 5 and Fig. 6."""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from gamma.eval.runner import EvalConfig, config_dict, evaluate, summary_line
from gamma.eval.tables import format_failures, format_table, paired_comparison, write_records

DEFAULT_METHODS = ["spa-fused", "spa-frame", "spa-reach", "scripted"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--methods", nargs="+", default=DEFAULT_METHODS,
                        help="rows of the table (gamma.eval.methods)")
    parser.add_argument("--robots", nargs="+", default=["fetch", "b1z1"])
    parser.add_argument("--sets", nargs="+", default=["noncluttered", "cluttered"],
                        help="evaluation set kinds")
    parser.add_argument("-n", "--episodes", type=int, default=10,
                        help="episodes per set (the first n of each fixed set of 1,000)")
    parser.add_argument("--detector", choices=["oracle", "antipodal"], default="oracle")
    parser.add_argument("--mode", choices=["kinematic", "physics"], default="kinematic")
    parser.add_argument("--depth-size", type=int, nargs=2, default=[64, 64],
                        metavar=("W", "H"), help="depth image size of both cameras, pixels "
                        "(the built-in detector is weak on the default 64x64's sparse clouds)")
    parser.add_argument("--workers", type=int, default=0, help="processes (0: all cores)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/eval"), help="output folder")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    parser.add_argument("--stochastic", action="store_true",
                        help="learned methods sample their actions as in training (default: "
                             "the policy's mean)")
    parser.add_argument("--checkpoint", nargs="+", default=[], metavar="[METHOD=]PATH",
                        help="policy.pt of the learned methods (gamma, gamma-nofusion, reachmm, "
                             "hb); a bare PATH applies to every learned method of the run; "
                             "default: the checkpoint shipped for the method and robot")


def checkpoints(args, learned) -> dict:
    """Method -> policy.pt path from ``--checkpoint`` (``METHOD=PATH`` or a bare PATH)."""
    out = {}
    for item in args.checkpoint:
        method, sep, path = item.partition("=")
        if not sep:
            method, path = None, item
        if method is not None and method not in learned:
            raise ValueError(f"--checkpoint: {method!r} is not a learned method of this run")
        if not Path(path).exists():
            raise ValueError(f"--checkpoint: {path} does not exist")
        for m in ([method] if method else learned):
            out[m] = path
    return out


def episode_snapshot(config: EvalConfig, index: int) -> tuple[np.ndarray, object, np.ndarray]:
    """Run one episode and return what Fig. 5 draws: (RoI points seen at the detector calls
    (N, 3), the valid fused grasps at the end, p_goal)."""
    from gamma.eval.runner import run_episode
    from gamma.geometry.camera import depth_to_world_points

    clouds: list[np.ndarray] = []
    last: dict = {}

    def on_step(pipeline, obs, out):
        last["pipeline"] = pipeline
        if out.detected[0]:
            pts, _ = depth_to_world_points(obs["gripper_depth"], obs["gripper_intrinsics"],
                                           obs["gripper_camera_pose"])
            goal = pipeline.goals[0]
            clouds.append(pts[np.linalg.norm(pts - goal, axis=1) < pipeline.config.roi_radius])

    run_episode(config, index, on_step)
    pipe = last["pipeline"]
    points = np.concatenate(clouds) if clouds else np.zeros((0, 3))
    return points, pipe.maps.grasps(0), pipe.goals[0]


def run(args: argparse.Namespace) -> int:
    from gamma.eval.figures import plot_fig5, plot_fig6
    from gamma.rl.presets import METHODS as LEARNED
    from gamma.sim.episodes import available_size, eval_set_name

    learned = [m for m in args.methods if m in LEARNED]
    try:
        ckpts = checkpoints(args, learned)
        if learned:
            from gamma.rl.agent import default_checkpoint

            for m in learned:
                for robot in args.robots:
                    if m not in ckpts:
                        default_checkpoint(m, robot)
    except (ValueError, FileNotFoundError) as err:
        print(f"gamma eval: {err}")
        return 2
    for robot in args.robots:
        for kind in args.sets:
            size = available_size(robot, kind)
            if not 1 <= args.episodes <= size:
                print(f"gamma eval: -n must lie in [1, {size}] for {robot}/{kind}, got "
                      f"{args.episodes}")
                return 2
    args.out.mkdir(parents=True, exist_ok=True)
    # What every run of this command shares (also the run's recorded configuration).
    shared = EvalConfig(detector=args.detector, mode=args.mode, seed=args.seed,
                        depth_size=tuple(args.depth_size),
                        stochastic=args.stochastic)
    records, sets = [], {}
    t0 = time.perf_counter()
    for robot in args.robots:
        for kind in args.sets:
            sets[f"{robot}/{kind}"] = eval_set_name(robot, kind, args.episodes)
            for method in args.methods:
                cfg = replace(shared, method=method, robot=robot, kind=kind,
                              n_episodes=args.episodes, workers=args.workers,
                              checkpoint=ckpts.get(method))
                recs = evaluate(cfg, progress=not args.no_progress)
                print(f"  {method:<10} {robot:<6} {kind:<13} {summary_line(recs)}", flush=True)
                records.extend(recs)
                write_records(args.out / "records.jsonl", records)  # kept as each block ends
    elapsed = time.perf_counter() - t0
    table = format_table(records, methods=args.methods)
    table += ("\n\nFailed episodes by cause (gamma.baselines.scripted.FAILURE_CAUSES):\n\n"
              + format_failures(records, methods=args.methods))
    if {"spa-fused", "spa-frame"} <= set(args.methods):  # the value of fusion, paired
        table += ("\n\nGraspSR of spa-fused vs spa-frame on the same episodes:\n\n"
                  + paired_comparison(records, "spa-fused", "spa-frame"))
    if "gamma" in args.methods:  # the learned policy against every other row, paired
        for other in (m for m in args.methods if m != "gamma"):
            table += (f"\n\nGraspSR of gamma vs {other} on the same episodes:\n\n"
                      + paired_comparison(records, "gamma", other))
    sampled = "; learned policies sample their actions" if args.stochastic else ""
    header = (f"Evaluation sets: {', '.join(sets.values())}; detector {args.detector}{sampled}, "
              f"{args.mode} mode, {args.depth_size[0]}x{args.depth_size[1]} depth images; "
              f"{len(records)} episodes in {elapsed / 60:.1f} min.")
    (args.out / "table.md").write_text(header + "\n\n" + table + "\n")
    meta = {"sets": sets, "args": {k: str(v) for k, v in vars(args).items()},
            "config": config_dict(shared),
            "minutes": elapsed / 60}
    (args.out / "run.json").write_text(json.dumps(meta, indent=2))
    fig6 = plot_fig6(records, args.out / "fig6_graspability.png", methods=args.methods)
    fig_method = "spa-fused" if "spa-fused" in args.methods else args.methods[0]
    snap_cfg = replace(shared, method=fig_method, robot=args.robots[0], kind=args.sets[-1],
                       n_episodes=1)
    points, grasps, goal = episode_snapshot(snap_cfg, 0)
    fig5 = plot_fig5(points, grasps, goal, args.out / "fig5_fused_grasps.png",
                     title=f"{fig_method}, {args.robots[0]} {args.sets[-1]} episode 0: "
                           f"{len(grasps)} valid fused grasps")
    print()
    print(header)
    print(table)
    print(f"\nrecords: {args.out / 'records.jsonl'}\ntable: {args.out / 'table.md'}\n"
          f"figures: {fig6}, {fig5}")
    return 0
