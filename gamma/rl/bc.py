"""A warm start for PPO: DAgger from the servo teacher (gamma.rl.teacher).

PPO from a random policy has to find, by its action noise, a 10 cm / 10 degree grasp pose
reached through a base drive of 1-2.5 m and a 7-joint arm; at this project's CPU budget
(a few million steps; the paper trained 3e7) it does not (docs/learning.md). The warm start
gives it a policy that already reaches grasps, then PPO improves that policy on the task's
reward.

``warm_start`` runs ``rounds`` rounds of DAgger (Ross et al., 2011) in the training
environments: round 0 acts with the teacher, later rounds with the student (its mean plus
Gaussian noise of ``student_noise``); every visited state is labelled with the teacher's
action, the labels are aggregated, and after each round the policy's mean (the tanh output of
gamma.rl.policy.ActorCritic) is fitted to them by mean squared error on the observation
scaler's normalised inputs, which are fitted to the same states. The teacher reads only the
policy's own state vector, so nothing privileged enters the student. Last, the value head
(linear on the trunk's features) is fitted by least squares to the discounted returns of the
rounds' episodes, so that PPO's first advantages are not those of a random critic.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from skrl.utils.spaces.torch import flatten_tensorized_space

from gamma.rl.config import WarmStartConfig
from gamma.rl.rollout import Rollout
from gamma.rl.teacher import ServoTeacher


def _fit(model, scaler, x: torch.Tensor, y: torch.Tensor, config: WarmStartConfig,
         generator: torch.Generator) -> float:
    """Fit the policy mean to labels y (N, A) on raw flat observations x (N, D); returns the
    last epoch's mean loss."""
    params = [p for n, p in model.named_parameters() if not n.startswith(("value_head",
                                                                            "log_std"))]
    opt = torch.optim.Adam(params, lr=config.learning_rate)
    n, loss_sum, batches = x.shape[0], 0.0, 0
    # per-sample weights of the switch dimension: calls hold call_share of it
    calls = y[:, -1] > 0
    n_call = int(calls.sum())
    w_switch = torch.ones(n, device=y.device)
    if 0 < n_call < n:
        w_switch[calls] = config.call_share * n / n_call
        w_switch[~calls] = (1 - config.call_share) * n / (n - n_call)
    for _ in range(config.epochs):
        loss_sum, batches = 0.0, 0
        order = torch.randperm(n, generator=generator)
        for i in range(0, n, config.batch_size):
            idx = order[i:i + config.batch_size]
            xb = scaler(x[idx]) if scaler is not None else x[idx]
            mean = model.policy_mean(xb)
            err = (mean - y[idx]) ** 2
            loss = (err[:, :-1].sum(dim=1) + w_switch[idx] * err[:, -1]).mean() / err.shape[1]
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += loss.item()
            batches += 1
    return loss_sum / max(batches, 1)


@contextlib.contextmanager
def _threads(n: int | None):
    """torch's intra-op threads set to ``n`` inside the block (None: unchanged)."""
    before = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def warm_start(env, agent, model, config: WarmStartConfig, seed: int = 0,
               log_path: Path | None = None, progress: bool = True,
               fit_threads: int | None = None) -> dict:
    """Run the DAgger rounds in ``env`` (a gamma.rl.env.GammaVecEnv with twist actions and the
    nearest-grasp state) on ``model``, the agent's ActorCritic; fits the agent's observation
    scaler too. Returns the last round's row (also appended to ``log_path`` per round).
    ``fit_threads``: torch threads for the fits between rounds, while the environment's
    workers wait (None: as set).

    Raises:
        ValueError: the environment's state has no nearest-grasp part, or its arm action is
            not a twist (the teacher reads and commands those).
    """
    from tqdm import tqdm

    ec = env.config
    if ec.arm_control != "ee" or not ec.nearest_grasp_state:
        raise ValueError("warm_start: the servo teacher needs arm_control='ee' and "
                         "nearest_grasp_state=True in the learning environment")
    # a state that never holds grasps (reachability rows only, or no rows): the teacher
    # approaches p_goal, which its state holds in both
    teacher_config = replace(config.teacher, goal_approach=not ec.grasp_state.uses_map)
    teacher = ServoTeacher(ec.robot, ec.end_effector, teacher_config)
    scaler = agent.checkpoint_modules.get("observation_preprocessor")
    E = env.num_envs
    per_round = math.ceil(config.steps_per_round / E)
    gen = torch.Generator().manual_seed(seed)
    xs, ys, rewards, dones = [], [], [], []
    row: dict = {}
    bar = tqdm(total=config.env_steps(E), unit="step", disable=not progress,
               desc="warm start (DAgger)")
    rollout = Rollout(env)
    rollout.reset(seed=seed)
    log = open(log_path, "a") if log_path is not None else None
    try:
        for r in range(config.rounds):
            t0 = time.perf_counter()
            rollout.stats.clear()
            for _ in range(per_round):
                obs = rollout.obs
                flat = flatten_tensorized_space(obs)
                label = teacher.act(obs["state"].cpu().numpy())
                if r == 0:
                    action = torch.as_tensor(label, dtype=torch.float32, device=flat.device)
                else:
                    with torch.no_grad():
                        x = scaler(flat) if scaler is not None else flat
                        mean = model.policy_mean(x)
                    noise = config.student_noise * torch.randn(mean.shape, generator=gen)
                    action = (mean + noise.to(mean.device)).clamp(-1.0, 1.0)
                xs.append(flat.clone())
                ys.append(torch.as_tensor(label, dtype=torch.float32, device=flat.device))
                step = rollout.step(action)
                rewards.append(step.reward.cpu().numpy().astype(np.float64))
                dones.append(step.done)
                bar.update(E)
            episodes = rollout.stats.row()
            ended = episodes["episodes"]
            if scaler is not None:  # running mean / var: every state once
                new = torch.cat(xs[-per_round:])
                for i in range(0, new.shape[0], 4096):
                    scaler(new[i:i + 4096], train=True)
            x, y = torch.cat(xs), torch.cat(ys).clamp(-config.target_clip, config.target_clip)
            with _threads(fit_threads):
                loss = _fit(model, scaler, x, y, config, gen)
            row = {"round": r, "actor": "teacher" if r == 0 else "student",
                   "samples": int(x.shape[0]), "episodes": ended,
                   "grasp_sr": episodes["grasp_sr"], "called": episodes["called"],
                   "bc_loss": loss,
                   "seconds": time.perf_counter() - t0}
            bar.set_postfix(round=r, grasp_sr=row["grasp_sr"], loss=f"{loss:.4f}")
            if log is not None:
                log.write(json.dumps(row) + "\n")
                log.flush()
    finally:
        bar.close()
        if log is not None:
            log.close()
    with torch.no_grad():
        model.log_std.fill_(config.log_std)
    with _threads(fit_threads):
        r2 = _fit_value(agent, model, scaler, torch.cat(xs), np.array(rewards),
                        np.array(dones), per_round)
    # the episodes still running when the rounds end have no outcome: PPO starts new ones
    in_flight = int(np.count_nonzero(rollout.stats.length))
    if log_path is not None:
        with open(log_path, "a") as f:
            f.write(json.dumps({"value_fit_r2": r2, "episodes_in_flight": in_flight}) + "\n")
    return row | {"value_fit_r2": r2, "episodes_in_flight": in_flight}


def fit_critic(env, agent, model, steps: int, seed: int = 0, log_path: Path | None = None,
               progress: bool = True, fit_threads: int | None = None) -> dict:
    """Fit the value head to the policy as it acts in ``env``: roll it out (sampled actions,
    as PPO's rollouts) for ``steps`` env steps and fit the value head by least squares to
    the discounted returns of the episodes that ended (``_fit_value``, the warm start's last
    step), so that a fine-tune's first advantages are those of its own perception and
    reward, not of the run its policy came from. The policy and the observation scaler are
    left as they are.

    Returns:
        ``{"critic_fit_steps", "episodes", "grasp_sr", "called", "value_fit_r2",
        "episodes_in_flight"}`` (also appended to ``log_path``).
    """
    from tqdm import tqdm

    scaler = agent.checkpoint_modules.get("observation_preprocessor")
    E = env.num_envs
    T = math.ceil(steps / E)
    gen = torch.Generator().manual_seed(seed)
    xs, rewards, dones = [], [], []
    rollout = Rollout(env)
    rollout.reset(seed=seed)
    bar = tqdm(total=T * E, unit="step", disable=not progress, desc="critic fit")
    try:
        for _ in range(T):
            flat = flatten_tensorized_space(rollout.obs)
            with torch.no_grad():
                action = model.sample(scaler(flat) if scaler is not None else flat, gen)
            xs.append(flat.clone())
            step = rollout.step(action.clamp(-1.0, 1.0))
            rewards.append(step.reward.cpu().numpy().astype(np.float64))
            dones.append(step.done)
            bar.update(E)
    finally:
        bar.close()
    episodes = rollout.stats.row()
    with _threads(fit_threads):
        r2 = _fit_value(agent, model, scaler, torch.cat(xs), np.array(rewards), np.array(dones),
                        T)
    row = {"critic_fit_steps": T * E, "episodes": episodes["episodes"],
           "grasp_sr": episodes["grasp_sr"], "called": episodes["called"],
           "value_fit_r2": r2, "episodes_in_flight": int(np.count_nonzero(rollout.stats.length))}
    if log_path is not None:
        with open(log_path, "a") as f:
            f.write(json.dumps(row) + "\n")
    return row


def _returns(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """Discounted returns (T, E) of reward / done sequences (T, E), and where they are known
    (an episode end follows within the sequence)."""
    G, known = np.zeros_like(rewards), np.zeros(rewards.shape, dtype=bool)
    g, k = np.zeros(rewards.shape[1]), np.zeros(rewards.shape[1], dtype=bool)
    for t in range(rewards.shape[0] - 1, -1, -1):
        g = rewards[t] + gamma * np.where(dones[t], 0.0, g)
        k = dones[t] | k
        G[t], known[t] = g, k
    return G, known


def _fit_value(agent, model, scaler, x: torch.Tensor, rewards: np.ndarray, dones: np.ndarray,
               per_round: int) -> float | None:
    """Least-squares fit of the value head (a linear map of the trunk's features, which the
    policy shares and which stay as they are) to the discounted returns of the warm start's
    episodes, in the agent's value normalisation; returns the fit's R^2."""
    gamma = agent.cfg.discount_factor
    G, known = [], []
    for r in range(0, rewards.shape[0], per_round):  # episodes in flight end with a round
        g, k = _returns(rewards[r:r + per_round], dones[r:r + per_round], gamma)
        G.append(g)
        known.append(k)
    G, known = np.concatenate(G).reshape(-1), np.concatenate(known).reshape(-1)
    if known.sum() < 2:
        return None
    target = torch.as_tensor(G[known], dtype=torch.float32, device=x.device).reshape(-1, 1)
    vs = agent.checkpoint_modules.get("value_preprocessor")
    if vs is not None:
        vs(target, train=True)
        target = vs(target)
    with torch.no_grad():
        xk = x[torch.as_tensor(known, device=x.device)]
        chunks = [xk[i:i + 4096] for i in range(0, xk.shape[0], 4096)]
        h = torch.cat([model.flat_features(scaler(c) if scaler is not None else c)
                       for c in chunks])
        A = torch.cat([h, torch.ones(h.shape[0], 1, device=h.device)], dim=1).double()
        # gelsd: A is rank-deficient (dead ReLU features), where the default driver fails
        sol = torch.linalg.lstsq(A, target.double(), driver="gelsd").solution
        model.value_head.weight.copy_(sol[:-1].T.float())
        model.value_head.bias.copy_(sol[-1].float())
        resid = target.double() - A @ sol
        return float(1.0 - resid.pow(2).mean() / target.double().var())


__all__ = ["WarmStartConfig", "fit_critic", "warm_start"]
