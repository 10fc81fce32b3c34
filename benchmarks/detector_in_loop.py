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
them alike, so the three columns are comparable call for call. Timing: milliseconds per
call of each.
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
    the other detectors' on the same view."""

    def __init__(self, inner, roi_radius):
        self.inner, self.roi_radius, self.run = inner, roi_radius, None
        self.calls = {"built-in": [], "oracle": [], "stand-in": []}
        self.seconds = {"built-in": 0.0, "oracle": 0.0, "stand-in": 0.0}
        self.others = None

    def detect(self, points, camera_pose, *, scene_points=None):
        from gamma.geometry.camera import depth_to_world_points, roi_mask
        from gamma.sim.tasks.detector_stats import score_call

        t0 = time.perf_counter()
        out = self.inner.detect(points, camera_pose, scene_points=scene_points)
        self.seconds["built-in"] += time.perf_counter() - t0
        sim, obs = self.run.sim, self.run.obs
        goal = sim.goal()
        # the policy's own gripper image: what the oracle and the stand-in read in training
        pts, _ = depth_to_world_points(obs["gripper_depth"], obs["gripper_intrinsics"],
                                       obs["gripper_camera_pose"])
        inside = roi_mask(pts, goal, self.roi_radius)
        roi, scene = pts[inside], pts[~inside]
        oracle, standin = self.others
        n_visible = int(oracle.visible(roi).sum()) if len(roi) else 0
        feasible, target = sim.feasible_grasps(), sim.target_grasps()
        cam = np.asarray(obs["gripper_camera_pose"], float)
        self.calls["built-in"].append(score_call(out, feasible, target, np.asarray(
            camera_pose, float), goal, n_visible))
        for name, det in (("oracle", oracle), ("stand-in", standin)):
            t0 = time.perf_counter()
            g = det.detect(roi, cam, scene_points=scene) if len(roi) else None
            self.seconds[name] += time.perf_counter() - t0
            if g is not None:
                self.calls[name].append(score_call(g, feasible, target, cam, goal, n_visible))
        return out


def _episode(job):
    import torch

    torch.set_num_threads(1)
    from gamma.eval.runner import EpisodeRun, EvalConfig
    from gamma.perception.detector import AntipodalDetector
    from gamma.sim.tasks.grasps import privileged_detector

    robot, kind, index, method = job
    config = EvalConfig(method=method, robot=robot, kind=kind, detector="antipodal",
                        n_episodes=1, start=index, traces=False)
    rec = _Recorder(AntipodalDetector(), config.pipeline.roi_radius)
    run = EpisodeRun(config, index, detector=rec)
    rec.run = run
    feasible = run.sim.feasible_grasps()
    if feasible is None or len(feasible) == 0:
        return None
    seed = 1000 + index
    rec.others = (privileged_detector("oracle", run.sim, seed),
                  privileged_detector("standin", run.sim, seed))
    while not run.done:
        run.step()
    return (rec.calls, rec.seconds, bool(run.info.get("grasp_success")))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="fetch")
    parser.add_argument("--kinds", nargs="+", default=["noncluttered", "cluttered"])
    parser.add_argument("--episodes", default="0:60", help="START:STOP of each set (v2; "
                        "validation episodes 0-199)")
    parser.add_argument("--method", default="gamma")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=None, help="JSON file of the summaries")
    args = parser.parse_args()

    from hardware import uptime

    from gamma.sim.tasks.detector_stats import repeat_share, summarize

    start, stop = (int(v) for v in args.episodes.split(":"))
    jobs = [(args.robot, k, i, args.method) for k in args.kinds for i in range(start, stop)]
    print(f"before: {uptime()}")
    t0 = time.perf_counter()
    with mp.get_context("forkserver").Pool(args.workers) as pool:
        results = [r for r in pool.imap(_episode, jobs, chunksize=1) if r is not None]
    wall = time.perf_counter() - t0
    names = ("built-in", "oracle", "stand-in")
    calls = {n: [c for r in results for c in r[0][n]] for n in names}
    seconds = {n: sum(r[1][n] for r in results) for n in names}
    summary = {n: summarize(calls[n]) for n in names}
    for n in names:  # per episode: the matched grasps matched again in a later call
        pairs = [repeat_share(r[0][n]) for r in results]
        total = sum(t for _, t in pairs)
        summary[n]["matched_again"] = sum(a for a, _ in pairs) / total if total else None
    for n in names:
        summary[n]["ms_per_call"] = 1e3 * seconds[n] / max(len(calls[n]), 1)
    report = {"robot": args.robot, "kinds": args.kinds, "episodes": args.episodes,
              "set_version": "v2", "method": args.method,
              "episodes_run": len(results),
              "policy_grasp_success": float(np.mean([r[2] for r in results])),
              "wall_s": wall, "summary": summary}
    keys = ["calls", "calls_with_any", "reported_per_call", "per_call", "visible_per_call",
            "recall", "position_std", "angle_rms_deg", "score_mean", "score_std",
            "off_goal_distance", "off_approach_to_ray_deg", "true_approach_to_ray_deg",
            "camera_distance", "given_any",
            "calls_with_any_by_distance", "matched_again", "ms_per_call"]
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
