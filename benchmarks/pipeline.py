"""Time per environment step of the graspability pipeline, split into back-projection,
detection, fusion and encoding, for E = 1 and E = 16 environments, with the oracle on the
policy's 64x64 gripper image and the built-in detector on that image and on the perception
image (PickSim.perception_image, 448x448, rendered on detection steps only: its rendering is
the "render" column), there alone, with the last 7 detection views together
(``PipelineConfig.detect_views``) and alone with the learned wall prior
(``WITH_WALL_PRIOR``); the simulator's own step (kinematic, both 64x64
cameras) is timed in the same run as the baseline.

    python benchmarks/pipeline.py [--steps 100] [--robot b1z1]

Target: with the oracle detector the pipeline costs less than the simulator's step.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the gamma command (gamma/cli.py)

import numpy as np
import torch
from hardware import describe

from gamma.pipeline import GraspabilityPipeline, PipelineConfig


def rollout(robot: str, n_envs: int, steps: int, seed: int):
    """Observations of ``steps`` steps of ``n_envs`` episodes driven by the sense-plan-act
    baseline (which keeps the gripper camera on the target), the perception images of the
    detection steps ({step: DepthView} per episode), the simulator's mean seconds per
    environment step, and the perception images' rendering seconds per environment step."""
    from gamma.baselines import SensePlanActPolicy
    from gamma.perception.oracle import OracleDetector
    from gamma.sim.episodes import eval_episode
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickConfig, PickSim

    obs_per_env, views_per_env, grasps, sim_time, n_sim, render_time = [], [], [], 0.0, 0, 0.0
    for e in range(n_envs):
        sim = PickSim(get_robot(robot), PickConfig())
        ep = eval_episode(robot, "cluttered", seed + e)
        obs, _ = sim.reset(ep)
        grasps.append(sim.target_grasps())
        pipe = GraspabilityPipeline(OracleDetector(grasps[-1], seed=e), 1)
        pipe.reset([0], [sim.goal()])
        policy = SensePlanActPolicy(sim.robot, pipe)
        frames, views = [obs], {}
        for t in range(steps - 1):
            if pipe.detects_next()[0]:
                t0 = time.perf_counter()
                views[t] = sim.perception_image()
                render_time += time.perf_counter() - t0
            g = pipe.step(obs["gripper_depth"][None], obs["gripper_intrinsics"],
                          obs["gripper_camera_pose"][None], obs["gripper_pose"][None])
            a = policy.act(obs, g)
            a[-1] = -1.0  # never end the episode: we want `steps` observations
            t0 = time.perf_counter()
            obs, _, term, trunc, _ = sim.step(a)
            sim_time += time.perf_counter() - t0
            n_sim += 1
            frames.append(obs)
            if term or trunc:
                break
        while len(frames) < steps:
            frames.append(frames[-1])
        obs_per_env.append(frames)
        views_per_env.append(views)
    return (obs_per_env, views_per_env, grasps, sim_time / max(n_sim, 1),
            render_time / max(n_sim, 1))


def _image(o: dict, views: dict | None, t: int):
    """(depth, K, camera pose) the detector reads at step ``t``: the perception image where
    one was rendered (``views``), else the observation's gripper image."""
    if views is not None and t in views:
        return views[t]
    return o["gripper_depth"], o["gripper_intrinsics"], o["gripper_camera_pose"]


def time_pipeline(detector_name: str, obs_per_env, grasps, steps: int,
                  views_per_env=None, detect_views: int = 1) -> dict[str, float]:
    from gamma.perception.detector import WITH_WALL_PRIOR, AntipodalDetector
    from gamma.perception.oracle import OracleDetector

    E = len(obs_per_env)
    if detector_name == "oracle":
        detectors = [OracleDetector(g, seed=e) for e, g in enumerate(grasps)]
    elif detector_name == "antipodal-prior":
        detectors = [AntipodalDetector(WITH_WALL_PRIOR)] * E
    else:
        detectors = [AntipodalDetector()] * E
    pipe = GraspabilityPipeline(detectors, E, PipelineConfig(detect_views=detect_views), seed=0)
    # p_goal in the world from the observation (goal in the gripper frame, gripper pose)
    goals = [(o[0]["gripper_pose"] @ np.r_[o[0]["goal_gripper"], 1.0])[:3] for o in obs_per_env]
    pipe.reset(np.arange(E), np.array(goals))
    calls = 0
    for t in range(steps):
        o = [obs_per_env[e][t] for e in range(E)]
        # every environment detects on the same steps: one image size per step
        images = [_image(o[e], None if views_per_env is None else views_per_env[e], t)
                  for e in range(E)]
        calls += pipe.step(np.stack([x[0] for x in images]), np.stack([x[1] for x in images]),
                           np.stack([x[2] for x in images]),
                           np.stack([x["gripper_pose"] for x in o])).detected.sum()
    per_step = pipe.time_per_step()
    out = {k: v / E for k, v in per_step.items()}  # seconds per environment step
    out["calls"] = calls
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--robot", default="b1z1")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"hardware: {describe('torch', 'mujoco')}; torch on 1 thread")
    print(f"robot {args.robot}, cluttered evaluation episodes, {args.steps} steps, detector "
          f"every {PipelineConfig().detect_every} steps\n")
    rows = []
    for E in (1, 16):
        obs, views, grasps, sim_t, render_t = rollout(args.robot, E, args.steps, seed=1)
        for det, image, n_views in (("oracle", "64x64", 1), ("antipodal", "64x64", 1),
                                    ("antipodal", "448x448", 1), ("antipodal", "448x448", 7),
                                    ("antipodal-prior", "448x448", 1)):
            v = views if image == "448x448" else None
            # warm-up (JIT, caches)
            time_pipeline(det, [o[:12] for o in obs], grasps, 12,
                          None if v is None else [{0: x[0]} for x in v])
            t = time_pipeline(det, obs, grasps, args.steps, v, n_views)
            t["render"] = render_t if v is not None else 0.0
            rows.append((E, det, image, n_views, t, sim_t))
    stages = ("render", "backproject", "detect", "fuse", "encode")
    print(f"{'E':>3} {'detector':<15} {'image':<8} {'views':>5} " + " ".join(
        f"{k:>12}" for k in (*stages, "total")) + f" {'sim step':>10} {'ratio':>6} {'calls':>6}")
    for E, det, image, n_views, t, sim_t in rows:
        calls = t.pop("calls")
        total = sum(t.values())
        print(f"{E:>3} {det:<15} {image:<8} {n_views:>5} "
              + " ".join(f"{1e3 * t[k]:>10.3f}ms" for k in stages)
              + f" {1e3 * total:>10.3f}ms {1e3 * sim_t:>8.3f}ms {total / sim_t:>6.2f} {calls:>6}")
    print("\ntimes are per environment step (mean over steps; the detector runs at most on one"
          " step in ten, when the RoI holds points); render = the perception image, rendered on"
          " the detection steps only; views = PipelineConfig.detect_views, the detection"
          " views the detector sees together; calls = detector calls over all environments;"
          " ratio ="
          " pipeline (with render) / simulator step; target for the oracle: ratio < 1")
    return 0


if __name__ == "__main__":
    sys.exit(main())
