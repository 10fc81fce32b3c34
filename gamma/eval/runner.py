"""The evaluation harness: run a method on an evaluation set, in parallel, and keep one record
per episode (JSON lines) with the success flags and the per-step graspability traces.

A *method* is a policy plus the graspability pipeline that feeds it: the graspability pipeline
runs in every episode (also for methods that do not read it), so that Fig. 6's curves exist
for every row of the table. The methods are gamma.eval.methods.METHODS by name; each is a
factory ``make(robot, pipeline, config, sim=None) -> policy`` and a flag telling whether its
pipeline fuses.
A policy has ``act(obs, graspability: PipelineOutput) -> action``.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, replace
from typing import Literal

import numpy as np

from gamma.eval.methods import METHODS
from gamma.eval.settings import EvalSettings
from gamma.geometry.camera import DepthView
from gamma.pipeline import GraspabilityPipeline, PipelineConfig
from gamma.pipeline.config import STATE_SHAPING_FIELDS
from gamma.seeding import derive_seed

CLUTTER_NAMES = {"noncluttered": "non-cluttered", "cluttered": "cluttered"}


@dataclass(frozen=True)
class EvalConfig(EvalSettings):
    """One evaluation run: a method on consecutive episodes of a fixed evaluation set (and
    the EvalSettings it shares with the run's other methods, robots and sets)."""

    method: str = "spa-fused"
    """A name in ``METHODS``."""
    robot: str = "fetch"
    """Robot name (gamma.sim.robots)."""
    kind: Literal["noncluttered", "cluttered"] = "noncluttered"
    """Evaluation set kind (gamma.sim.episodes)."""
    n_episodes: int = 20
    """How many episodes: ``start`` .. ``start + n_episodes - 1`` of the set."""
    start: int = 0
    """The first episode's index in the set."""
    traces: bool = True
    """Keep the per-step n_valid and D_gg traces in the records (Fig. 6)."""
    checkpoint: str | None = None
    """A learned method's ``policy.pt`` (gamma.rl); None: the one shipped for the method and
    robot (gamma.rl.agent.default_checkpoint)."""


def _make_detector(config: EvalConfig, sim, seed: int):
    if config.detector in ("oracle", "standin"):
        from gamma.sim.tasks.grasps import privileged_detector

        # The mesh annotations know no support surface: like a real detector's collision
        # check against the scene, the oracle only reports the feasible grasps, those whose
        # fingers clear the surface the target stands on and that do not approach from below
        # (PickSim.feasible_grasps, gamma.sim.tasks.solvable.support_clear; about 1-5% of a
        # small object's annotations), which are also the grasps GraspSR is measured against;
        # with the in-loop drop-out and visibility radius, as in training (the stand-in as
        # in training too)
        return privileged_detector(config.detector, sim, seed)
    if config.detector == "cgn":
        # one network per process (loading its weights takes seconds); seeded per episode
        if "cgn" not in _DETECTORS:
            from gamma.perception.cgn import ContactGraspNetDetector

            _DETECTORS["cgn"] = ContactGraspNetDetector()
        detector = _DETECTORS["cgn"]
        detector.seed = seed
        return detector
    from gamma.perception.detector import WITH_WALL_PRIOR, AntipodalDetector

    if config.detector == "antipodal-prior":
        return AntipodalDetector(WITH_WALL_PRIOR)
    return AntipodalDetector()


_SIMS: dict = {}
_DETECTORS: dict = {}


def _sim(robot: str, mode: str, depth_size: tuple[int, int] = (64, 64)):
    """One PickSim per (robot, mode, image size) per process, reused across episodes."""
    from gamma.sim.depth import DepthConfig
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickConfig, PickSim

    key = (robot, mode, tuple(depth_size))
    if key not in _SIMS:
        depth = DepthConfig(width=depth_size[0], height=depth_size[1])
        _SIMS[key] = PickSim(get_robot(robot), PickConfig(mode=mode, depth=depth))
    return _SIMS[key]


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def planned_grasp_error(policy, sim) -> float | None:
    """Angle from the grasp a policy planned to the nearest annotated grasp within the GraspSR
    distance, degrees (symmetric, as GraspSR); None when it planned none or none is near.

    A measurement of the planner's grasp quality apart from whether the arm got there; it
    reads the annotations, so only the harness calls it, never a policy."""
    from gamma.geometry.rotations import matrix_to_quat
    from gamma.sim.tasks import success

    T = getattr(policy, "T_grasp", None)
    grasps = sim.target_grasps()
    if not getattr(policy, "plan_ok", False) or T is None or grasps is None or not len(grasps):
        return None
    dist, angle = success.grasp_errors(T[None, :3, 3], matrix_to_quat(T[:3, :3])[None],
                                       grasps.positions[None], grasps.quaternions[None])
    near = dist[0] < sim.config.grasp_max_distance
    return float(np.degrees(angle[0][near].min())) if near.any() else None


def episode_failure_cause(policy, info: dict, called: bool) -> str | None:
    """Why an episode failed (gamma.baselines.scripted.FAILURE_CAUSES), None on success.

    A planner's own ``outcome`` says where its plan broke ("no-plan", "path-blocked",
    "arm-blocked", ...); a policy without one (a learned policy) failed by "grasp-missed" when
    it called the grasp and by "time" when it ran out of steps.
    """
    from gamma.baselines.scripted import failure_cause

    outcome = getattr(policy, "outcome", None) or ("called" if called else "time")
    return failure_cause(outcome, info)


def method_pipeline(config: EvalConfig) -> PipelineConfig:
    """The pipeline an episode of ``config.method`` runs: ``config.pipeline`` with the
    method's ``use_fusion`` and, for a method with its own fusion settings (a learned one:
    its checkpoint's), those."""
    method = METHODS[config.method]
    cfg = replace(config.pipeline, use_fusion=method.use_fusion)
    if method.pipeline is not None and config.pipeline_from_checkpoint:
        cfg = replace(cfg, **method.pipeline(config))
    return cfg


def start_episode(config: EvalConfig, index: int, detector=None):
    """Reset the simulator to episode ``index`` of the configured set and build the method's
    pipeline (E = 1) and policy for it.

    Args:
        config: the evaluation; its ``method`` must be registered.
        index: episode index in the fixed set.
        detector: the pipeline's grasp detector (default: ``config.detector``'s, seeded from
            ``config.seed`` and ``index``).

    Returns:
        (sim, episode, pipeline, policy, first observation).
    """
    from gamma.sim.episodes import eval_episode

    method = METHODS[config.method]
    sim = _sim(config.robot, config.mode, config.depth_size)
    episode = eval_episode(config.robot, config.kind, index, config.set_version)
    obs, _ = sim.reset(episode)
    seed = derive_seed(config.seed, index)
    if detector is None:
        detector = _make_detector(config, sim, seed)
    pipeline = GraspabilityPipeline(detector, 1, method_pipeline(config), seed)
    pipeline.reset([0], [sim.goal()])
    # only a privileged method (gamma.eval.methods.privileged) is given the simulator
    given = sim if getattr(method.make, "privileged", False) else None
    return sim, episode, pipeline, method.make(sim.robot, pipeline, config, sim=given), obs


def detector_view(sim, obs: dict, pipeline, perception: bool) -> DepthView:
    """The gripper image for this step's pipeline call (one environment): the simulator's
    perception image when ``perception`` and the pipeline runs its detector this step
    (rendered only then), else the observation's own gripper image (which the pipeline
    reads only on detection steps)."""
    if perception and pipeline.detects_next()[0]:
        return sim.perception_image()
    return DepthView(obs["gripper_depth"], obs["gripper_intrinsics"],
                     obs["gripper_camera_pose"])


class EpisodeRun:
    """One episode of an evaluation, stepped by its caller: ``step()`` runs the pipeline on
    the current gripper image and then the method's action, until ``done``.

    Attributes:
        config, index: the evaluation and the episode index in its set.
        sim, episode, pipeline, policy: as ``start_episode`` returns them.
        obs: the latest PickSim observation.
        info: the latest step's info dict (None before the first step).
        terminated, truncated: the latest step's flags (a grasp call, the step limit).
        max_contact_force: physics mode: the largest ``info["contact_force"]`` so far (the
            robot's contact force with the scene, N); None in kinematic mode.
    """

    def __init__(self, config: EvalConfig, index: int, detector=None):
        self.config, self.index = config, index
        self.sim, self.episode, self.pipeline, self.policy, self.obs = start_episode(
            config, index, detector)
        self.info: dict | None = None
        self.terminated = self.truncated = False
        self.max_contact_force: float | None = None

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated

    def step(self):
        """One step: the pipeline on this step's gripper image, then the policy's action.
        Returns (the gripper image the pipeline processed (gamma.geometry.camera.DepthView),
        its PipelineOutput, which the action was chosen on)."""
        if self.done:
            raise RuntimeError("step: the episode has ended")
        view = detector_view(self.sim, self.obs, self.pipeline, self.config.perception_image)
        g = self.pipeline.step(view.depth[None], view.intrinsics, view.camera_pose[None],
                               self.obs["gripper_pose"][None])
        self.obs, _, self.terminated, self.truncated, self.info = self.sim.step(
            self.policy.act(self.obs, g))
        force = self.info.get("contact_force")
        if force is not None:
            self.max_contact_force = max(self.max_contact_force or 0.0, float(force))
        return view, g


def run_episode(config: EvalConfig, index: int, on_step: Callable | None = None) -> dict:
    """Run episode ``index`` of the configured set; returns its record.

    ``on_step(pipeline, view, output)``, if given, is called after every step with the
    episode's pipeline, the gripper image it processed (gamma.geometry.camera.DepthView) and
    its PipelineOutput.
    """
    t0 = time.perf_counter()
    run = EpisodeRun(config, index)
    n_valid, dgg = [], []
    while not run.done:
        view, g = run.step()
        if on_step is not None:
            on_step(run.pipeline, view, g)
        n_valid.append(int(g.n_valid[0]))
        dgg.append(_finite_or_none(g.dgg[0]))
    sim, episode, pipeline, policy, info = run.sim, run.episode, run.pipeline, run.policy, run.info
    terminated = run.terminated
    record = {
        "method": config.method,
        "robot": config.robot,
        "clutter": CLUTTER_NAMES[config.kind],
        "set": config.kind,
        "set_version": config.set_version,
        "episode": index,
        "seed": int(episode.seed),
        "target_kind": episode.target_object.kind,
        "target_instance": int(episode.target_object.instance),
        "detector": config.detector,
        "detect_views": config.pipeline.detect_views,
        "mode": config.mode,
        "depth_size": list(config.depth_size),
        "detector_image": list(sim.config.perception_size if config.perception_image
                               else config.depth_size),
        "gaze_success": bool(info.get("gaze_success", False)),
        "grasp_success": bool(info.get("grasp_success", False)),
        "lift_success": info.get("lift_success"),
        "grasp_match_distance": _finite_or_none(info.get("grasp_match_distance", math.nan)),
        "grasp_match_angle_deg": _finite_or_none(info.get("grasp_match_angle_deg", math.nan)),
        "gaze_distance": _finite_or_none(info.get("gaze_distance", math.nan)),
        "gaze_angle_deg": _finite_or_none(info.get("gaze_angle_deg", math.nan)),
        "goal_in_gripper": (None if info.get("goal_in_gripper") is None
                            else [round(float(v), 6) for v in info["goal_in_gripper"]]),
        "grasp_called": bool(terminated),
        "steps": int(info["steps"]),
        "collisions": int(info["collisions"]),
        "max_contact_force": run.max_contact_force,
        "path_length": float(info["path_length"]),
        "final_n_valid": n_valid[-1] if n_valid else 0,
        "planned_grasp_error_deg": planned_grasp_error(policy, sim),
        "failure_cause": episode_failure_cause(policy, info, terminated),
        "seconds": time.perf_counter() - t0,
        "pipeline_seconds_per_step": pipeline.time_per_step(),
    }
    if config.traces:
        record["trace_n_valid"] = n_valid
        record["trace_dgg"] = dgg
    return record


def _run_inline(config: EvalConfig, index: int, on_step: Callable) -> dict:
    """``run_episode`` in this process with torch on one thread, as in a worker (so that the
    record is the same)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return run_episode(config, index, on_step)
    finally:
        torch.set_num_threads(threads)


def config_digest(config: EvalConfig) -> str:
    """16 hex digits naming what an episode's record depends on: the configuration (without
    the episode count and the worker count, which select and schedule episodes but do not
    change one), the set version, and the content of a learned method's checkpoint file."""
    import hashlib
    import json

    d = config_dict(config)
    for k in ("n_episodes", "start", "workers", "checkpoint"):
        d.pop(k)
    # the image the detector reads, resolved; the policy's image is what runs without the
    # option did, so it leaves their digests as they were
    d.pop("detector_image")
    if config.perception_image:
        d["detector_image"] = "perception"
    d["set_version"] = config.set_version
    # the pipeline settings the episodes run with (a learned method's fusion, RoI and detector
    # period are its checkpoint's); its use_fusion, the method's, is named by the method
    ran = method_pipeline(config)
    d["pipeline"]["fusion"] = asdict(ran.fusion)
    for k in STATE_SHAPING_FIELDS:
        d["pipeline"][k] = getattr(ran, k)
    # which settings ran is in pipeline above; the switch itself names nothing
    d.pop("pipeline_from_checkpoint")
    # one view is what runs before the option did: their digests stay as they were
    views = d["pipeline"].pop("detect_views")
    if views != 1:
        d["detect_views"] = views
    if config.checkpoint is not None:
        d["checkpoint_sha256"] = hashlib.sha256(open(config.checkpoint, "rb").read()).hexdigest()
    text = json.dumps(d, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _worker(args) -> dict:
    config, index = args
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    return run_episode(config, index)


def evaluate(config: EvalConfig, progress: bool = True, skip: Iterable[int] = (),
             on_record: Callable[[dict], None] | None = None, ray: bool = False,
             inline: dict[int, Callable] | None = None) -> list[dict]:
    """Run the episodes of the configured set; the new records in episode order.

    Episodes run in ``config.workers`` processes (0: all cores), or as Ray tasks
    (``ray=True``, gamma.eval.cluster), with a progress bar. Each record carries
    ``config_digest`` (``config_digest(config)``).

    Args:
        config: the evaluation.
        progress: show a progress bar.
        skip: episode indices not to run (already recorded under the same digest).
        on_record: called with each record as its episode ends (in completion order), e.g.
            to append it to a file at once.
        ray: run the episodes on the Ray cluster of gamma.eval.cluster.connect (a local one
            is started if none is connected).
        inline: episode index -> ``on_step`` hook (see ``run_episode``): these episodes run
            in this process with the hook, before the others (e.g. to gather a figure's data
            without running the episode twice); their records are the same.
    """
    if config.method not in METHODS:
        raise ValueError(f"method: expected one of {sorted(METHODS)}, got {config.method!r}")
    if config.n_episodes < 1:
        raise ValueError(f"n_episodes: must be >= 1, got {config.n_episodes}")
    if config.start < 0:
        raise ValueError(f"start: must be >= 0, got {config.start}")
    if config.workers < 0:
        raise ValueError(f"workers: must be >= 0 (0: one per core), got {config.workers}")
    from tqdm import tqdm

    digest = config_digest(config)
    workers = config.workers or os.cpu_count() or 1
    skip = set(skip)
    stop = config.start + config.n_episodes
    jobs = [(config, i) for i in range(config.start, stop) if i not in skip]
    bar = tqdm(total=len(jobs), desc=f"{config.method} {config.robot} {config.kind}",
               disable=not progress or not jobs, unit="ep")
    records = []

    def done(rec: dict) -> None:
        rec["config_digest"] = digest
        records.append(rec)
        if on_record is not None:
            on_record(rec)
        bar.update()

    inline = {i: hook for i, hook in (inline or {}).items() if i not in skip}
    for i, hook in sorted(inline.items()):
        if config.start <= i < stop:
            done(_run_inline(config, i, hook))
    jobs = [job for job in jobs if job[1] not in inline]
    if ray:
        from gamma.eval import cluster

        cluster.run(_worker, jobs, done)
    elif workers == 1 or len(jobs) <= 1:
        for job in jobs:
            done(_worker(job))
    elif jobs:
        ctx = mp.get_context("spawn")  # torch and numba are not fork-safe
        with ctx.Pool(min(workers, len(jobs))) as pool:
            for rec in pool.imap_unordered(_worker, jobs):
                done(rec)
    bar.close()
    return sorted(records, key=lambda r: r["episode"])


def config_dict(config: EvalConfig) -> dict:
    """The configuration as plain data, for the run's metadata file."""
    d = asdict(config)
    d["pipeline"]["fusion"] = asdict(config.pipeline.fusion)
    return d


def summary_line(records: list[dict]) -> str:
    """One line: success rates and the mean episode time."""
    n = len(records)
    g = np.mean([r["gaze_success"] for r in records])
    s = np.mean([r["grasp_success"] for r in records])
    t = np.mean([r["seconds"] for r in records])
    err = [r["planned_grasp_error_deg"] for r in records
           if r.get("planned_grasp_error_deg") is not None]
    planned = (f", planned-grasp error median {np.median(err):.1f} deg ({len(err)} plans)"
               if err else "")
    return (f"{n} episodes: GazeSR {100 * g:.1f}%, GraspSR {100 * s:.1f}%{planned}, "
            f"{t:.2f} s/episode")


__all__ = ["METHODS", "EpisodeRun", "EvalConfig", "EvalSettings", "config_dict",
           "config_digest", "episode_failure_cause", "evaluate", "planned_grasp_error",
           "run_episode", "start_episode", "summary_line"]
