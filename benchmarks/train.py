"""Throughput of the training loop against raw MuJoCo on the same scene, in one run.

    python benchmarks/train.py [--preset cpu] [--envs 16] [--workers 2] [--updates 6]
    python benchmarks/train.py --table          # + the loop rate against E and workers

prints, measured one after the other on the same machine (with ``uptime`` before and after):
0. raw MuJoCo: ``mj_kinematics`` + ``mj_collision`` per second, one thread, on a Fetch
   cluttered evaluation scene (episode 0, the simulator of gamma.eval.runner.start_episode):
   the reference every rate below is divided by (a kinematic step needs one such call when
   nothing blocks, up to eight when a move is blocked);
1. the raw BatchedPickEnv (random actions, no pipeline, both cameras): env steps/s over
   ``--env-rollouts`` rollouts (192 steps of E environments by default);
2. the learning environment (simulator + graspability pipeline + oracle in the workers,
   rewards, torch tensors; random actions): env steps/s, the same way;
3. the whole PPO training loop (2. + policy forward passes + skrl PPO updates): env steps/s
   over ``--updates`` updates after one warm-up update, and the share of env stepping and
   updates in its wall time;
each with its ratio to 0. With ``--table``: 3. for E in ``--table-envs`` and workers in
``--table-workers`` (``--table-updates`` updates each).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from dataclasses import replace

from hardware import uptime

os.environ.setdefault("OMP_NUM_THREADS", "1")


def raw_mujoco_rate(seconds: float = 1.0, repeats: int = 3) -> float:
    """``mj_kinematics`` + ``mj_collision`` calls per second (best of ``repeats``), one
    thread, on the Fetch cluttered evaluation scene of episode 0."""
    import mujoco

    from gamma.sim.episodes import eval_episode
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickSim

    sim = PickSim(get_robot("fetch"))
    sim.reset(eval_episode("fetch", "cluttered", 0))
    m, d = sim.model, sim.data
    best = 0.0
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(200):
                mujoco.mj_kinematics(m, d)
                mujoco.mj_collision(m, d)
            n += 200
        best = max(best, n / (time.perf_counter() - t0))
    return best


def loop_rate(cfg, updates: int) -> tuple[float, float, float]:
    """(env steps/s, env share, update share) of the PPO loop over ``updates`` updates after
    one warm-up update (no warm start; the run's final update, which writes its checkpoint,
    is not timed)."""
    from gamma.rl.train import train

    E, steps = cfg.train_preset.num_envs, cfg.train_preset.ppo.rollouts
    with tempfile.TemporaryDirectory() as out:
        run = replace(cfg, out=out, checkpoint_every=10**6,
                      preset=replace(cfg.train_preset, warm_start=None))
        train(run, progress=False, max_updates=updates + 2)
        rows = [json.loads(line) for line in open(os.path.join(out, "train_log.jsonl"))][1:-1]
    wall = sum(steps * E / r["steps_per_second"] for r in rows)
    return (len(rows) * steps * E / wall, sum(r["env_seconds"] for r in rows) / wall,
            sum(r["update_seconds"] for r in rows) / wall)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--method", default="gamma")
    parser.add_argument("--envs", type=int, default=None)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--updates", type=int, default=6)
    parser.add_argument("--robot", default="fetch")
    parser.add_argument("--env-rollouts", type=int, default=3,
                        help="rollouts of random steps timed for 1. and 2. (repeats of one "
                             "rollout varied up to 2x on a 2-core VM)")
    parser.add_argument("--table", action="store_true",
                        help="also the loop rate against E and workers")
    parser.add_argument("--table-envs", type=int, nargs="+", default=[16, 32, 64, 128, 256])
    parser.add_argument("--table-workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--table-updates", type=int, default=2)
    args = parser.parse_args()

    import numpy as np
    import torch

    from gamma.rl.env import GammaVecEnv
    from gamma.rl.train import TrainConfig
    from gamma.sim.vector import BatchedPickEnv

    torch.set_num_threads(1)
    cfg = TrainConfig(method=args.method, robot=args.robot, preset=args.preset,
                      num_envs=args.envs, num_workers=args.workers, steps=10**9)
    env_cfg = cfg.env_config()
    E, W = env_cfg.num_envs, env_cfg.num_workers
    steps = cfg.train_preset.ppo.rollouts
    print(f"before: {uptime()}")
    print(f"E = {E}, {W} workers, {steps}-step rollouts, preset {args.preset}")
    rng = np.random.default_rng(0)

    def rate(env, n_actions: int, to_action) -> float:
        """Env steps/s of ``env_rollouts`` rollouts of random steps (grasp switch off) after
        20 of warm-up."""
        a = rng.uniform(-1, 1, (E, n_actions))
        a[:, -1] = -1.0
        a = to_action(a)
        for _ in range(20):
            env.step(a)
        n = args.env_rollouts * steps
        t0 = time.perf_counter()
        for _ in range(n):
            env.step(a)
        return n * E / (time.perf_counter() - t0)

    mj = raw_mujoco_rate()
    print(f"0. raw MuJoCo (kinematics + collision, 1 thread): {mj:7.0f} calls/s")

    def line(name: str, value: float, extra: str = "") -> None:
        print(f"{name:34s} {value:7.0f} env steps/s = {100 * value / mj:5.2f}% of raw MuJoCo"
              + extra, flush=True)

    with BatchedPickEnv(E, args.robot, num_workers=W) as raw:
        raw.reset(seed=0)
        line("1. raw BatchedPickEnv:", rate(raw, raw.action_dim, lambda a: a.astype(np.float32)))

    env = GammaVecEnv(env_cfg)
    try:
        env.reset(seed=0)
        line("2. learning env (+ pipeline):", rate(
            env, env.single_action_space.shape[0],
            lambda a: torch.as_tensor(a, dtype=torch.float32)))
    finally:
        env.close()

    sps, env_share, upd_share = loop_rate(cfg, args.updates)
    line("3. PPO training loop:", sps, f" (env stepping {100 * env_share:.0f}%, updates "
         f"{100 * upd_share:.0f}% of its time)")
    if args.table:
        print(f"PPO loop env steps/s ({args.table_updates} updates after one of warm-up; % of "
              f"raw MuJoCo)")
        print(f"{'E':>5} " + " ".join(f"{f'{w} workers':>17}" for w in args.table_workers))
        for n in args.table_envs:
            cells = []
            for w in args.table_workers:
                r, _, _ = loop_rate(replace(cfg, num_envs=n, num_workers=w), args.table_updates)
                cells.append(f"{r:8.0f} ({100 * r / mj:4.1f}%)")
            print(f"{n:5d} " + " ".join(f"{c:>17}" for c in cells), flush=True)
    print(f"0. raw MuJoCo again: {raw_mujoco_rate():7.0f} calls/s")
    print(f"after: {uptime()}")


if __name__ == "__main__":
    main()
