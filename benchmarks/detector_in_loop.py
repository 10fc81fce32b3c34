"""What the built-in detector reports in the simulator's loop, and what a stand-in reports on
the same views: the calibration and the check of the training perception.

    python benchmarks/detector_in_loop.py --robot fetch --episodes 0:60 --workers 2 \
        --out docs/data/perception/in_loop_fetch.json

runs the shipped ``gamma`` policy with the built-in detector (``AntipodalDetector`` on the
perception image, as ``gamma eval --detector antipodal``) on validation episodes (v2, both
kinds) and scores every detector call (gamma.sim.tasks.detector_stats: true / infeasible /
off grasps against the target's annotation, errors, scores, the feasible grasps visible in
the policy's own gripper image). On the same views it runs the in-loop oracle and the
stand-in (gamma.perception.standin, on the policy's gripper image as in training) and scores
them alike, so the three columns are comparable call for call, and feeds each detector's
calls to its own fusion map (the pipeline's settings), scored after every call (the valid
fused grasps' classes, and the class of the one nearest the gripper: what the servo and the
state's nearest grasp point at). ``--variant NAME=JSON`` adds stand-ins with other
settings (StandInConfig overrides of the robot's) on the same views. Timing: milliseconds
per call of each.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")


class _Recorder:
    """The pipeline's detector: the built-in detector, recording every call's scores and
    the other detectors' on the same view, and each detector's own fused map after it.

    ``context``: the episode's annotation (feasible, infeasible and all target grasps, world
    frame) and p_goal; ``views``: every call's inputs and the built-in detector's output,
    kept to replay the other detectors on them (``--views``)."""

    def __init__(self, inner, pipeline_config, keep_views=False):
        self.inner, self.config, self.run = inner, pipeline_config, None
        self.others: dict = {}
        self.calls: dict[str, list] = {}
        self.fused: dict[str, list] = {}
        self.seconds: dict[str, float] = {}
        self.maps: dict = {}
        self.context: dict = {}
        self.views: list | None = [] if keep_views else None

    def start(self, context: dict, others: dict) -> None:
        from gamma.fusion.fusion import GraspFusion

        self.context, self.others = context, others
        for name in ("built-in", *others):
            self.calls[name], self.fused[name], self.seconds[name] = [], [], 0.0
            self.maps[name] = GraspFusion(self.config.fusion, center=context["goal"])

    def _record(self, name, grasps, camera_pose, n_visible, gripper_pose):
        from gamma.sim.tasks.detector_stats import score_call, score_fused

        c = self.context
        self.calls[name].append(score_call(grasps, c["feasible"], c["target"], camera_pose,
                                           c["goal"], n_visible))
        self.maps[name].update(grasps)
        self.fused[name].append(score_fused(self.maps[name].valid(), c["feasible"],
                                            c["target"], gripper_pose, len(self.maps[name])))

    def call(self, out, detector_camera, roi, camera, gripper_pose) -> None:
        """Score one call: the built-in detector's ``out`` (read from ``detector_camera``'s
        image) and the others' on ``roi``, the RoI points of the policy's gripper image
        (``camera``: its pose), all world frame."""
        if self.views is not None:
            self.views.append((out, detector_camera, roi, camera, gripper_pose))
        oracle = self.others["oracle"]
        n_visible = int(oracle.visible(roi).sum()) if len(roi) else 0
        self._record("built-in", out, detector_camera, n_visible, gripper_pose)
        for name, det in self.others.items():
            t0 = time.perf_counter()
            g = det.detect(roi, camera) if len(roi) else None
            self.seconds[name] += time.perf_counter() - t0
            if g is not None:
                self._record(name, g, camera, n_visible, gripper_pose)

    def detect(self, points, camera_pose, *, scene_points=None):
        from gamma.geometry.camera import depth_to_world_points, roi_mask

        t0 = time.perf_counter()
        out = self.inner.detect(points, camera_pose, scene_points=scene_points)
        self.seconds["built-in"] += time.perf_counter() - t0
        obs = self.run.obs
        # the policy's own gripper image: what the oracle and the stand-in read in training
        pts, _ = depth_to_world_points(obs["gripper_depth"], obs["gripper_intrinsics"],
                                       obs["gripper_camera_pose"])
        roi = pts[roi_mask(pts, self.context["goal"], self.config.roi_radius)]
        self.call(out, np.asarray(camera_pose, float), roi,
                  np.asarray(obs["gripper_camera_pose"], float),
                  np.asarray(obs["gripper_pose"], float))
        return out


def _others(robot, context, index, variants) -> dict:
    """The detectors run beside the built-in one: the in-loop oracle, the robot's stand-in
    and the ``variants`` (name -> StandInConfig overrides), seeded by the episode."""
    from gamma.perception.oracle import in_loop_oracle
    from gamma.perception.standin import StandInDetector, standin_config

    seed = 1000 + index
    others = {"oracle": in_loop_oracle(context["feasible"], seed)}
    for name, overrides in {"stand-in": {}, **variants}.items():
        others[name] = StandInDetector(context["feasible"], context["infeasible"],
                                       standin_config(robot), seed=seed,
                                       target_kind=context["target_kind"], **overrides)
    return others


def _config(robot, kind, index, method):
    from gamma.eval.runner import EvalConfig

    return EvalConfig(method=method, robot=robot, kind=kind, detector="antipodal",
                      n_episodes=1, start=index, traces=False)


def _episode(job):
    """Run one episode with the built-in detector (or, with saved views, replay it)."""
    import pickle

    import torch

    torch.set_num_threads(1)
    from gamma.eval.runner import EpisodeRun
    from gamma.perception.detector import AntipodalDetector

    robot, kind, index, method, variants, views_dir, replay = job
    config = _config(robot, kind, index, method)
    path = os.path.join(views_dir, f"{robot}_{kind}_{index}.pkl") if views_dir else None
    if replay:
        with open(path, "rb") as f:
            saved = pickle.load(f)
        if saved is None:
            return None
        rec = _Recorder(None, config.pipeline)
        rec.start(saved["context"], _others(robot, saved["context"], index, variants))
        for view in saved["views"]:
            rec.call(*view)
        rec.seconds["built-in"] = saved["built_in_seconds"]
        return rec.calls, rec.seconds, saved["success"], rec.fused
    rec = _Recorder(AntipodalDetector(), config.pipeline, keep_views=views_dir is not None)
    run = EpisodeRun(config, index, detector=rec)
    rec.run = run
    feasible = run.sim.feasible_grasps()
    saved = None
    result = None
    if feasible is not None and len(feasible):
        infeasible = run.sim.infeasible_grasps()
        context = {"feasible": feasible, "infeasible": infeasible,
                   "target": run.sim.target_grasps(), "goal": np.asarray(run.sim.goal()),
                   "target_kind": run.sim.episode.target_object.kind}
        rec.start(context, _others(robot, context, index, variants))
        while not run.done:
            run.step()
        success = bool(run.info.get("grasp_success"))
        result = rec.calls, rec.seconds, success, rec.fused
        saved = {"context": context, "views": rec.views, "success": success,
                 "built_in_seconds": rec.seconds["built-in"]}
    if path:
        with open(path, "wb") as f:
            pickle.dump(saved, f)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="fetch")
    parser.add_argument("--kinds", nargs="+", default=["noncluttered", "cluttered"])
    parser.add_argument("--episodes", default="0:60", help="START:STOP of each set (v2; "
                        "validation episodes 0-199)")
    parser.add_argument("--method", default="gamma")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None, help="JSON file of the summaries")
    parser.add_argument("--variant", action="append", default=[], metavar="NAME=JSON",
                        help="also score a stand-in with these StandInConfig overrides on "
                        "the same views, e.g. 'repeat=" + '{"wrong_repeat": 0.5}' + "'")
    parser.add_argument("--views", default=None, metavar="DIR",
                        help="keep every call's inputs and the built-in detector's output "
                        "in DIR (one file per episode)")
    parser.add_argument("--replay", action="store_true",
                        help="with --views: score the other detectors on the views kept "
                        "there instead of running the episodes (the built-in detector's "
                        "calls as kept; its ms per call as measured then)")
    args = parser.parse_args()

    from dataclasses import replace

    from hardware import uptime

    from gamma.perception.standin import standin_config
    from gamma.sim.tasks.detector_stats import (
        recurrence_share,
        repeat_share,
        summarize,
        summarize_fused,
    )

    variants = {}
    for v in args.variant:
        name, _, spec = v.partition("=")
        if not name or not spec or name in ("built-in", "oracle", "stand-in"):
            parser.error(f"--variant: expected NAME=JSON with a new name, got {v!r}")
        variants[name] = json.loads(spec)
        replace(standin_config(args.robot), **variants[name])  # checked before running

    start, stop = (int(v) for v in args.episodes.split(":"))
    if args.replay and not args.views:
        parser.error("--replay needs --views DIR")
    if args.views:
        os.makedirs(args.views, exist_ok=True)
    jobs = [(args.robot, k, i, args.method, variants, args.views, args.replay)
            for k in args.kinds for i in range(start, stop)]
    print(f"before: {uptime()}")
    t0 = time.perf_counter()
    with mp.get_context("forkserver").Pool(args.workers) as pool:
        results = [r for r in pool.imap(_episode, jobs, chunksize=1) if r is not None]
    wall = time.perf_counter() - t0
    names = ("built-in", "oracle", "stand-in", *variants)
    calls = {n: [c for r in results for c in r[0][n]] for n in names}
    seconds = {n: sum(r[1][n] for r in results) for n in names}
    summary = {n: summarize(calls[n]) for n in names}
    for n in names:  # per episode: the matched grasps matched again in a later call
        pairs = [repeat_share(r[0][n]) for r in results]
        total = sum(t for _, t in pairs)
        summary[n]["matched_again"] = sum(a for a, _ in pairs) / total if total else None
        pairs = [recurrence_share(r[0][n]) for r in results]
        total = sum(t for _, t in pairs)
        summary[n]["wrong_again"] = sum(a for a, _ in pairs) / total if total else None
        summary[n]["fused"] = summarize_fused([f for r in results for f in r[3][n]])
        # per episode: the share of its calls that report anything (a detector blind to
        # some targets has many episodes near 0)
        share = np.array([np.mean([len(c.classes) > 0 for c in r[0][n]]) for r in results
                          if r[0][n]])
        summary[n]["episodes_calls_with_any"] = {
            "quantiles_10_25_50_75_90": [float(v) for v in
                                         np.quantile(share, [0.1, 0.25, 0.5, 0.75, 0.9])],
            "below_20_percent": float(np.mean(share < 0.2))}
    for n in names:
        summary[n]["ms_per_call"] = 1e3 * seconds[n] / max(len(calls[n]), 1)
    report = {"robot": args.robot, "kinds": args.kinds, "episodes": args.episodes,
              "set_version": "v2", "method": args.method, "variants": variants,
              "replayed": bool(args.replay),
              "episodes_run": len(results),
              "policy_grasp_success": float(np.mean([r[2] for r in results])),
              "wall_s": wall, "summary": summary}
    keys = ["calls", "calls_with_any", "reported_per_call", "per_call", "visible_per_call",
            "recall", "position_std", "angle_rms_deg", "score_mean", "score_std",
            "off_goal_distance", "off_approach_to_ray_deg", "true_approach_to_ray_deg",
            "camera_distance", "given_any",
            "calls_with_any_by_distance", "matched_again", "wrong_again", "fused",
            "episodes_calls_with_any", "ms_per_call"]
    print(f"{args.robot} {args.kinds} v2[{args.episodes}], {len(results)} episodes of "
          f"{args.method} with the built-in detector, {wall:.0f} s")
    for k in keys:
        print(f"{k:26s} " + " | ".join(f"{n}: {_fmt(summary[n][k])}" for n in names))
    print(f"after: {uptime()}")
    if args.out:
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w") as f:
            json.dump(report, f, indent=1)


def _fmt(v):
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} {_fmt(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


if __name__ == "__main__":
    main()
