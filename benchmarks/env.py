"""Environment steps per second: robot x mode x resolution, cluttered, on all cores.

For every setting it prints the median over repeats of batched-environment steps/s (E
environments over one worker process per core, random actions with the grasp switch off, so
episodes run to the step limit and resets are included), and, measured in the same run on the
same scene, the physics-only rate (``mj_step`` of that scene's model, one process per core) as
the baseline. It also times one depth image per backend (rasteriser vs ``mj_multiRay``).

    python benchmarks/env.py              # full table
    python benchmarks/env.py --quick      # fewer steps, 64x64 only
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time
import warnings

import numpy as np
from hardware import describe


def _no_grasps(obj):
    return None


def _physics_worker(args) -> float:
    robot, seed, seconds = args
    import mujoco

    from gamma.sim.model import build_model
    from gamma.sim.robots import get_robot
    from gamma.sim.scenes.generator import generate_episode

    r = get_robot(robot)
    model, ix = build_model(r, generate_episode(seed, robot, r.base_radius, True))
    data = mujoco.MjData(model)
    data.qpos[ix.base_qpos] = generate_episode(seed, robot, r.base_radius, True).start
    data.qpos[ix.arm_qpos] = r.arm_home
    data.ctrl[ix.arm_ctrl] = r.arm_home
    for _ in range(200):
        mujoco.mj_step(model, data)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            mujoco.mj_step(model, data)
        n += 100
    return n / (time.perf_counter() - t0)


def physics_rate(robot: str, seed: int, workers: int, seconds: float) -> float:
    """Total mj_step/s of one cluttered scene over ``workers`` processes."""
    with mp.get_context("forkserver").Pool(workers) as pool:
        return float(sum(pool.map(_physics_worker, [(robot, seed, seconds)] * workers)))


def env_rate(robot: str, mode: str, res: int, num_envs: int, workers: int, steps: int,
             repeats: int) -> tuple[float, list[float]]:
    """Median batched env steps/s (and all repeats) for one setting."""
    from gamma.sim.depth import DepthConfig
    from gamma.sim.tasks.pick import PickConfig
    from gamma.sim.vector import BatchedPickEnv

    cfg = PickConfig(mode=mode, depth=DepthConfig(width=res, height=res))
    env = BatchedPickEnv(num_envs, robot, cluttered=True, config=cfg, num_workers=workers,
                         seed=0, grasp_source=_no_grasps)
    rng = np.random.default_rng(0)
    try:
        env.reset()
        rates = []
        for rep in range(repeats + 1):  # the first round warms up (numba, caches)
            t0 = time.perf_counter()
            for _ in range(steps):
                a = rng.uniform(-1, 1, (num_envs, env.action_dim))
                a[:, -1] = -1.0
                env.step(a)
            rate = steps * num_envs / (time.perf_counter() - t0)
            if rep:
                rates.append(rate)
        return float(np.median(rates)), rates
    finally:
        env.close()


def depth_backends(robot: str, res: int, n: int = 200) -> dict:
    """Median ms per head-camera image for each depth backend on one cluttered scene."""
    from gamma.sim.depth import DepthConfig, make_cameras
    from gamma.sim.robots import get_robot
    from gamma.sim.scenes.generator import generate_episode
    from gamma.sim.tasks.pick import PickSim

    r = get_robot(robot)
    sim = PickSim(r, grasp_source=_no_grasps)
    sim.reset(generate_episode(0, robot, r.base_radius, True))
    ix = sim.index
    out = {}
    for backend in ("raster", "raycast"):
        (cam,) = make_cameras(sim.model, [(ix.head_cam, r.head_camera.fovy_deg,
                                           ix.head_exclude)],
                              DepthConfig(width=res, height=res, backend=backend))
        cam.render(sim.data)
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            cam.render(sim.data)
            times.append(time.perf_counter() - t0)
        out[backend] = 1e3 * float(np.median(times))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--envs", type=int, default=8, help="batched environments E")
    parser.add_argument("--workers", type=int, default=os.cpu_count())
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import importlib.util

    robots = ["b1z1"] + (["fetch"] if importlib.util.find_spec("gymnasium_robotics") else [])
    resolutions = [64] if args.quick else [64, 128]
    kin_steps, phys_steps, repeats = (100, 10, 2) if args.quick else (400, 30, 3)
    print(f"hardware: {describe('mujoco', 'numba')}")
    print(f"batched env: E={args.envs}, workers={args.workers}, cluttered, random actions, "
          f"median of {repeats} repeats after a warm-up round")
    print(f"{'robot':6} {'mode':9} {'res':>5} {'env steps/s':>12} {'physics-only mj_step/s':>23} "
          f"{'env/physics':>11}")
    for robot in robots:
        phys = physics_rate(robot, 0, args.workers, 1.0 if args.quick else 2.0)
        for mode in ("kinematic", "physics"):
            for res in resolutions:
                steps = kin_steps if mode == "kinematic" else phys_steps
                rate, _ = env_rate(robot, mode, res, args.envs, args.workers, steps, repeats)
                print(f"{robot:6} {mode:9} {res:>3}^2 {rate:12.0f} {phys:23.0f} "
                      f"{rate / phys:11.3f}", flush=True)
    for robot in robots:
        for res in resolutions:
            ms = depth_backends(robot, res)
            print(f"depth image {robot} {res}x{res}: raster {ms['raster']:.3f} ms, raycast "
                  f"(mj_multiRay) {ms['raycast']:.3f} ms, "
                  f"ratio {ms['raycast'] / ms['raster']:.1f}x")
    print("target: >= 1000 env steps/s, kinematic, both cameras 64x64, on 2 cores")


if __name__ == "__main__":
    main()
