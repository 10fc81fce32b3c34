"""``gamma eval``: methods x robots x evaluation sets -> records, Table I, Fig. 5 and Fig. 6."""

from __future__ import annotations

import importlib.util
import json
import os
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Annotated

import numpy as np
import tyro

from gamma.eval.methods import METHODS
from gamma.eval.settings import EvalSettings
from gamma.outputs import folder_problem

DEFAULT_METHODS = ["spa-fused", "spa-frame", "spa-reach", "scripted"]


def episode_range(text: str) -> tuple[int, int]:
    """``"N"`` -> (0, N); ``"START:STOP"`` -> (START, STOP): episode indices START .. STOP-1."""
    start, sep, stop = str(text).partition(":")
    try:
        lo, hi = (int(start), int(stop)) if sep else (0, int(start))
    except ValueError:
        raise ValueError(f"expected N or START:STOP, got {text!r}") from None
    return lo, hi


#: ``-n N`` or ``-n START:STOP`` on the command line, a (START, STOP) tuple in the request.
EpisodeRange = Annotated[
    tuple[int, int],
    tyro.constructors.PrimitiveConstructorSpec(
        nargs=1, metavar="N|START:STOP", instance_from_str=lambda a: episode_range(a[0]),
        is_instance=lambda x: isinstance(x, tuple) and len(x) == 2,
        str_from_instance=lambda t: [f"{t[0]}:{t[1]}"]),
    tyro.conf.arg(aliases=("-n",))]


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


class Fig5Snapshot:
    """What Fig. 5 draws of one episode, gathered while it runs (an ``on_step`` hook of
    gamma.eval.runner.run_episode): the RoI points seen at the detector calls, and at the
    end the valid fused grasps and p_goal."""

    MAX_POINTS_PER_CALL = 2000

    def __init__(self):
        self.clouds: list[np.ndarray] = []
        self.pipeline = None

    def __call__(self, pipeline, view, out) -> None:
        from gamma.geometry.camera import depth_to_world_points

        self.pipeline = pipeline
        if out.detected[0]:
            pts, _ = depth_to_world_points(view.depth, view.intrinsics, view.camera_pose)
            goal = pipeline.goals[0]
            roi = pts[np.linalg.norm(pts - goal, axis=1) < pipeline.config.roi_radius]
            # a perception image's RoI holds ~10^5 points; the figure draws a few thousand
            stride = max(1, -(-len(roi) // self.MAX_POINTS_PER_CALL))  # ceil division
            self.clouds.append(roi[::stride])

    def result(self) -> tuple[np.ndarray, object, np.ndarray]:
        """(RoI points (N, 3), the valid fused grasps (GraspSet), p_goal (3,))."""
        points = np.concatenate(self.clouds) if self.clouds else np.zeros((0, 3))
        return points, self.pipeline.maps.grasps(0), self.pipeline.goals[0]


FIG5_SNAPSHOT = "fig5_snapshot.npz"


def save_snapshot(path: Path, key: tuple, points, grasps, goal) -> Path:
    """Write what Fig. 5 draws of the episode ``key`` = (method, robot, kind, episode) to a
    ``.npz`` file, so that a resumed run draws it without running the episode again."""
    arrays = {f"grasp_{k}": v for k, v in grasps.arrays().items()}
    np.savez(path, key=np.array([str(x) for x in key]), points=points, goal=goal, **arrays)
    return path


def load_snapshot(path: Path, key: tuple):
    """(points, grasps, goal) saved by ``save_snapshot`` for ``key``, or None when the file
    is missing or holds another episode."""
    from gamma.grasps import GraspSet

    if not path.exists():
        return None
    with np.load(path) as data:
        if list(data["key"]) != [str(x) for x in key]:
            return None
        grasps = GraspSet(**{k[len("grasp_"):]: data[k] for k in data.files
                             if k.startswith("grasp_")})
        return data["points"], grasps, data["goal"]


@dataclass
class EvalRequest:
    """What one ``gamma eval`` run evaluates: every method on the same episodes of every robot's
    sets. The command line's options are these fields (parsed by tyro)."""

    methods: list[str] = field(default_factory=lambda: list(DEFAULT_METHODS))
    """Rows of the table (gamma.eval.methods)."""
    robots: list[str] = field(default_factory=lambda: ["fetch", "b1z1"])
    """Robots (gamma.sim.robots)."""
    sets: list[str] = field(default_factory=lambda: ["noncluttered", "cluttered"])
    """Evaluation set kinds."""
    episodes: EpisodeRange = (0, 10)
    """Episodes of each set: the first N, or indices START .. STOP-1."""
    settings: tyro.conf.OmitArgPrefixes[EvalSettings] = field(default_factory=EvalSettings)
    """What every episode of the run shares (gamma.eval.runner.EvalSettings)."""
    out: Path = Path("out/eval")
    """Output folder."""
    checkpoint: list[str] = field(default_factory=list)
    """The policy.pt of learned methods (gamma, gamma-nofusion, reachmm, hb), each as
    METHOD=PATH; a bare PATH applies to every learned method of the run; default: the
    checkpoint shipped for the method and robot."""
    ray: str | None = None
    """Run the episodes as Ray tasks: ``local`` starts a local cluster of --workers CPUs, any
    other value is the address of a running cluster (needs pip install 'gamma-mm[cluster]');
    None: local processes."""
    resume: bool = False
    """Keep the records already in --out's records.jsonl made by this same configuration and
    run only the missing episodes."""
    no_progress: bool = False
    """Hide the progress bars."""


def _check_arguments(args) -> str | None:
    """The first problem with the command line, as one line; None when it is usable."""
    from gamma.sim.episodes import EVAL_KINDS, available_size
    from gamma.sim.robots import ROBOTS

    for name, given, known in (("--methods", args.methods, METHODS),
                               ("--robots", args.robots, ROBOTS), ("--sets", args.sets,
                                                                   EVAL_KINDS)):
        if not given:
            return f"{name}: expected at least one of {', '.join(known)}"
        unknown = [x for x in given if x not in known]
        if unknown:
            return f"{name}: unknown {', '.join(map(repr, unknown))} (known: {', '.join(known)})"
    if args.settings.workers < 0:
        return f"--workers: expected >= 0 (0: one per core), got {args.settings.workers}"
    if args.ray is not None and importlib.util.find_spec("ray") is None:
        return "--ray: Ray is not installed (pip install 'gamma-mm[cluster]')"
    for robot in args.robots:
        for kind in args.sets:
            try:
                size = available_size(robot, kind, args.settings.set_version)
            except FileNotFoundError as err:
                return str(err)
            lo, hi = args.episodes
            if not 0 <= lo < hi <= size:
                return (f"-n must select episodes within [0, {size}) of {robot}/{kind} "
                        f"(N in [1, {size}] or START:STOP with START < STOP), got {lo}:{hi}")
    return None


def _resumable(path: Path, digests: set[str]) -> tuple[list[dict], str | None]:
    """Records of an earlier run in ``path`` that this run may keep, or a reason to refuse.

    A last line cut short by a killed run is dropped (its episode runs again); a record
    under a digest this run does not produce means the folder holds another configuration's
    run, and the run is refused rather than mixing the two."""
    if not path.exists():
        return [], None
    kept, lines = [], path.read_text().splitlines()
    for i, line in enumerate(lines):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            if i == len(lines) - 1:
                print(f"  {path}: dropped an incomplete last record (its episode runs again)")
                continue
            return [], f"{path}: line {i + 1} is not a record"
        if rec.get("config_digest") not in digests:
            return [], (f"{path} holds records of another configuration (digest "
                        f"{rec.get('config_digest')}); use another --out or drop --resume")
        kept.append(rec)
    return kept, None


#: EvalConfig fields that differ between the blocks (method x robot x set) of one run.
BLOCK_FIELDS = ("method", "robot", "kind", "start", "n_episodes", "checkpoint")


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def checkpoint_paths(args: EvalRequest) -> dict[tuple[str, str], str]:
    """(learned method, robot) -> the policy.pt it runs: ``--checkpoint`` or the shipped one,
    each read (safely) to check that it is a policy of that robot.

    Raises:
        ValueError, FileNotFoundError: one line naming the checkpoint and the problem.
    """
    from gamma.rl.methods import METHODS as LEARNED

    learned = [m for m in args.methods if m in LEARNED]
    given = checkpoints(args, learned)
    if not learned:
        return {}
    from gamma.rl.agent import default_checkpoint, read_policy_file

    paths = {}
    for m in learned:
        for robot in args.robots:
            path = paths[(m, robot)] = str(given.get(m) or default_checkpoint(m, robot))
            trained = read_policy_file(path)["config"].get("train", {}).get("robot")
            if trained != robot:
                raise ValueError(f"--checkpoint: {path} is a policy of {trained}, not of "
                                 f"{robot} (pass METHOD=PATH and one --robots)")
    return paths


def _checked(args: EvalRequest) -> tuple[str | None, dict[tuple[str, str], str]]:
    """(the first problem with the command line as one line or None, the learned methods'
    checkpoints: ``checkpoint_paths``, each read once); creates nothing."""
    problem = _check_arguments(args) or folder_problem(args.out)
    if problem is None and (args.out / "records.jsonl").is_dir():
        problem = f"{args.out / 'records.jsonl'} is a folder, not a records file"
    if problem is None and args.settings.detector == "cgn":
        from gamma.perception.cgn import INSTALL_COMMAND, cgn_available

        if not cgn_available():
            problem = (f"--detector cgn needs the optional package cgn-pytorch: "
                       f"`{INSTALL_COMMAND}`")
    if problem is not None:
        return problem, {}
    try:
        return None, checkpoint_paths(args)
    except (ValueError, FileNotFoundError) as err:
        return str(err), {}


def check(args: EvalRequest) -> str | None:
    """The first problem with a ``gamma eval`` command line (one line), None when it can
    run; creates nothing."""
    return _checked(args)[0]


def run(args: EvalRequest) -> int:
    return run_request(args)


def run_request(args: EvalRequest) -> int:
    """Run an evaluation: records, tables and figures in ``args.out``; prints the table.
    Returns the exit code (2 with a one-line message on stderr for unusable arguments)."""
    import sys

    from gamma.eval.figures import plot_fig5, plot_fig6
    from gamma.eval.runner import (
        EvalConfig,
        config_dict,
        config_digest,
        evaluate,
        summary_line,
    )
    from gamma.eval.tables import (
        format_failures,
        format_lift_by_offset,
        format_table,
        paired_comparison,
    )
    from gamma.sim.episodes import eval_set_name

    problem, paths = _checked(args)
    if problem is not None:
        print(f"gamma eval: {problem}", file=sys.stderr)
        return 2
    # What every run of this command shares (also the run's recorded configuration).
    shared = EvalConfig(**{f.name: getattr(args.settings, f.name)
                           for f in fields(EvalSettings)})
    lo, hi = args.episodes
    blocks = [replace(shared, method=method, robot=robot, kind=kind, start=lo, n_episodes=hi - lo,
                      checkpoint=paths.get((method, robot)))
              for robot in args.robots for kind in args.sets for method in args.methods]
    digests = [config_digest(cfg) for cfg in blocks]
    path = args.out / "records.jsonl"
    kept: list[dict] = []
    if args.resume:
        kept, problem = _resumable(path, set(digests))
        if problem is not None:
            print(f"gamma eval: {problem}", file=sys.stderr)
            return 2
    args.out.mkdir(parents=True, exist_ok=True)
    for stale in ("table.md", "run.json"):  # an earlier run's results must not look current
        (args.out / stale).unlink(missing_ok=True)
    # Records are appended as each episode ends (a killed run keeps them; --resume goes on).
    _write_atomic(path, "".join(json.dumps(r, sort_keys=True) + "\n" for r in kept))
    sets = {f"{c.robot}/{c.kind}": eval_set_name(c.robot, c.kind, hi, c.set_version, start=lo)
            for c in blocks}
    records: list[dict] = []
    ran = 0
    t0 = time.perf_counter()
    fig_method = "spa-fused" if "spa-fused" in args.methods else args.methods[0]
    fig_key = (fig_method, args.robots[0], args.sets[-1])
    snap = Fig5Snapshot()
    if args.ray is not None:
        from gamma.eval import cluster

        res = cluster.connect(None if args.ray == "local" else args.ray,
                              num_cpus=args.settings.workers or None)
        print(f"  Ray cluster: {res.get('CPU', 0):.0f} CPUs")
    try:
        with path.open("a") as fh:
            def append(rec: dict) -> None:
                fh.write(json.dumps(rec, sort_keys=True) + "\n")
                fh.flush()

            for cfg, digest in zip(blocks, digests):
                done = {r["episode"]: r for r in kept
                        if r["config_digest"] == digest and lo <= r["episode"] < hi}
                # Fig. 5's episode runs in this process, its snapshot gathered as it runs
                inline = {lo: snap} if (cfg.method, cfg.robot, cfg.kind) == fig_key else {}
                recs = evaluate(cfg, progress=not args.no_progress, skip=done,
                                on_record=append, ray=args.ray is not None, inline=inline)
                ran += len(recs)
                recs = sorted([*done.values(), *recs], key=lambda r: r["episode"])
                resumed = f" ({len(done)} resumed)" if done else ""
                print(f"  {cfg.method:<10} {cfg.robot:<6} {cfg.kind:<13} "
                      f"{summary_line(recs)}{resumed}", flush=True)
                records.extend(recs)
    finally:
        if args.ray is not None:
            cluster.shutdown()
    elapsed = time.perf_counter() - t0
    table = format_table(records, methods=args.methods)
    table += ("\n\nFailed episodes by cause (gamma.baselines.scripted.FAILURE_CAUSES):\n\n"
              + format_failures(records, methods=args.methods))
    lift = format_lift_by_offset(records, methods=args.methods)
    if lift is not None:
        table += ("\n\nEpisodes that passed GraspSR, lifted or not, by the distance from the "
                  "gripper at the call to the grasp the test matched:\n\n" + lift)
    if {"spa-fused", "spa-frame"} <= set(args.methods):  # the value of fusion, paired
        table += ("\n\nGraspSR of spa-fused vs spa-frame on the same episodes:\n\n"
                  + paired_comparison(records, "spa-fused", "spa-frame"))
    if "gamma" in args.methods:  # the learned policy against every other row, paired
        lifts = any(r.get("lift_success") is not None for r in records)
        for other in (m for m in args.methods if m != "gamma"):
            table += (f"\n\nGraspSR of gamma vs {other} on the same episodes:\n\n"
                      + paired_comparison(records, "gamma", other))
            if lifts:
                table += (f"\n\nLiftSR of gamma vs {other} on the same episodes:\n\n"
                          + paired_comparison(records, "gamma", other, "lift_success"))
    run_settings = args.settings
    sampled = "; learned policies sample their actions" if run_settings.stochastic else ""
    resumed = len(records) - ran
    counted = (f"{len(records)} episodes, {ran} run in {elapsed / 60:.1f} min and {resumed} "
               f"resumed" if resumed else f"{len(records)} episodes in {elapsed / 60:.1f} min")
    w, h = run_settings.depth_size
    from gamma.sim.tasks.pick import PickConfig

    pw, ph = PickConfig().perception_size
    image = (f"on the {pw}x{ph} perception image" if run_settings.perception_image
             else f"on the {w}x{h} gripper image")
    views = run_settings.pipeline.detect_views
    if views > 1:
        image += f" (the last {views} detection views together)"
    privileged = {"oracle": " (privileged: it reads the annotation; an upper bound)",
                  "standin": " (privileged: the annotation through a model of the built-in "
                             "detector's errors)"}.get(run_settings.detector, "")
    header = (f"Evaluation sets: {', '.join(sets.values())}; detector "
              f"{run_settings.detector}{privileged}{sampled} {image}, {run_settings.mode} "
              f"mode, {w}x{h} "
              f"depth images for the policies; {counted}.")
    _write_atomic(args.out / "table.md", header + "\n\n" + table + "\n")
    meta = {"sets": sets, "args": {k: (v if isinstance(v, dict) else str(v))
                                   for k, v in asdict(args).items()},
            # what the blocks share; each block's own fields are in "blocks"
            "config": {k: v for k, v in config_dict(shared).items() if k not in BLOCK_FIELDS},
            "blocks": [{**{k: getattr(c, k) for k in BLOCK_FIELDS}, "config_digest": d}
                       for c, d in zip(blocks, digests)],
            "config_digests": dict(zip(
                (f"{c.method} {c.robot} {c.kind}" for c in blocks), digests)),
            "minutes": elapsed / 60}
    _write_atomic(args.out / "run.json", json.dumps(meta, indent=2))
    fig6 = plot_fig6(records, args.out / "fig6_graspability.png", methods=args.methods)
    snap_key = (*fig_key, lo)
    if snap.pipeline is not None:
        shot = snap.result()
        save_snapshot(args.out / FIG5_SNAPSHOT, snap_key, *shot)
    else:  # its record was resumed: the snapshot saved when it ran
        shot = load_snapshot(args.out / FIG5_SNAPSHOT, snap_key)
    figures = [str(fig6)]
    if shot is not None:
        label = ("valid fused grasps" if METHODS[fig_method].use_fusion
                 else "grasps of the latest detector call")
        figures.append(str(plot_fig5(*shot, args.out / "fig5_fused_grasps.png",
                                     title=f"{fig_method}, {args.robots[0]} {args.sets[-1]} "
                                           f"episode {lo}", label=label)))
    else:
        figures.append(f"no Fig. 5 (episode {lo}'s record was resumed and "
                       f"{args.out / FIG5_SNAPSHOT} does not hold its snapshot)")
    print()
    print(header)
    print(table)
    print(f"\nrecords: {args.out / 'records.jsonl'}\ntable: {args.out / 'table.md'}\n"
          f"figures: {', '.join(figures)}")
    return 0
