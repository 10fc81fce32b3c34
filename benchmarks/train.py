"""Throughput of the training loop against the raw batched simulator, in one run.

    python benchmarks/train.py [--preset cpu] [--envs 16] [--workers 2] [--updates 6]

prints, measured one after the other on the same machine (with ``uptime`` before and after):
1. the raw BatchedPickEnv (random actions, no pipeline): env steps/s over ``--env-rollouts``
   rollouts (192 steps of E environments by default);
2. the learning environment (simulator + graspability pipeline + oracle in the workers,
   rewards, torch tensors; random actions): env steps/s, the same way;
3. the whole PPO training loop (2. + policy forward passes + skrl PPO updates): env steps/s
   over ``--updates`` updates after one warm-up update, and the share of env stepping and
   updates in its wall time.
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
    args = parser.parse_args()

    import numpy as np
    import torch

    from gamma.rl.env import GammaVecEnv
    from gamma.rl.train import TrainConfig, train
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

    with BatchedPickEnv(E, args.robot, num_workers=W) as raw:
        raw.reset(seed=0)
        raw_rate = rate(raw, raw.action_dim, lambda a: a.astype(np.float32))
    print(f"1. raw BatchedPickEnv:            {raw_rate:7.0f} env steps/s")

    env = GammaVecEnv(env_cfg)
    try:
        env.reset(seed=0)
        learn_rate = rate(env, env.single_action_space.shape[0],
                          lambda a: torch.as_tensor(a, dtype=torch.float32))
    finally:
        env.close()
    print(f"2. learning env (+ pipeline):     {learn_rate:7.0f} env steps/s")

    with tempfile.TemporaryDirectory() as out:
        # the PPO loop alone: a warm start (cpu-dagger) would first run its DAgger rounds
        run = replace(cfg, out=out, checkpoint_every=1000,
                      preset=replace(cfg.train_preset, warm_start=None))
        train(run, progress=False, max_updates=args.updates + 1)
        rows = [json.loads(line) for line in open(os.path.join(out, "train_log.jsonl"))][1:]
    wall = sum(steps * E / r["steps_per_second"] for r in rows)
    sps = len(rows) * steps * E / wall
    env_share = sum(r["env_seconds"] for r in rows) / wall
    upd_share = sum(r["update_seconds"] for r in rows) / wall
    print(f"3. PPO training loop:             {sps:7.0f} env steps/s "
          f"(env stepping {100 * env_share:.0f}%, updates {100 * upd_share:.0f}% of its time)")
    print(f"after: {uptime()}")


if __name__ == "__main__":
    main()
