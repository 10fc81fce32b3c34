"""Stepping a learning environment with a policy: one implementation for DAgger and PPO.

``Rollout`` keeps a GammaVecEnv's current observation and the statistics of its episodes;
``step(actions)`` advances every environment once and returns a ``Transition`` with what
both learners record: the observation acted on, the reward and flags, and the bootstrap
observation (the ended episode's last observation where an episode ended, else the next one).
Every episode is counted when it ends, by a grasp call or at the step limit; episodes that end
without an outcome (their environments restarted: ``cut``) are counted apart, never dropped
silently. ``get_state`` / ``set_state`` save and restore the environments in flight and the
running sums of their episodes, so that a resumed run continues them exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


class EpisodeStats:
    """Ended episodes and reward terms since the last ``clear``, and the running return and
    length of the E episodes in flight.

    Args:
        num_envs: E.
    """

    def __init__(self, num_envs: int):
        self.ret = np.zeros(num_envs)
        self.length = np.zeros(num_envs)
        self.clear()

    def clear(self) -> None:
        """Forget the ended episodes and terms (the episodes in flight keep running)."""
        self.cut_episodes = 0
        self.success, self.gaze, self.called = [], [], []
        self.returns, self.lengths, self.terms = [], [], {}

    def add(self, reward: np.ndarray, done: np.ndarray, info: dict) -> None:
        """One step of the E environments: rewards (E,), episode ends (E,) bool and the
        environment's info (``terms``, ``grasp_success``, ``gaze_success``,
        ``grasp_called``)."""
        self.ret += reward
        self.length += 1
        for k, v in info["terms"].items():
            self.terms.setdefault(k, []).append(float(np.mean(v)))
        for i in np.flatnonzero(done):
            self.success.append(bool(info["grasp_success"][i] > 0.5))
            self.gaze.append(bool(info["gaze_success"][i] > 0.5))
            self.called.append(bool(info["grasp_called"][i] > 0.5))
            self.returns.append(float(self.ret[i]))
            self.lengths.append(float(self.length[i]))
        self.ret[done] = 0.0
        self.length[done] = 0

    def cut(self) -> None:
        """The episodes in flight end without an outcome (their environments restart):
        counted in ``cut_episodes``."""
        self.cut_episodes += int(np.count_nonzero(self.length))
        self.ret[:] = 0.0
        self.length[:] = 0

    def running(self) -> dict:
        """The running sums of the episodes in flight."""
        return {"ret": self.ret.copy(), "length": self.length.copy()}

    def restore(self, running: dict) -> None:
        """Continue the episodes in flight of ``running()``."""
        self.ret, self.length = np.array(running["ret"]), np.array(running["length"])

    def row(self) -> dict:
        """The log's episode columns: episodes ended, cut, GraspSR, GazeSR, share of grasp
        calls, mean return and length of the ended episodes, every reward term's mean."""
        def mean(x):
            return float(np.mean(x)) if len(x) else None

        return {"episodes": len(self.success), "episodes_cut": self.cut_episodes,
                "grasp_sr": mean(self.success), "gaze_sr": mean(self.gaze),
                "called": mean(self.called), "return": mean(self.returns),
                "episode_length": mean(self.lengths),
                **{f"term/{k}": float(np.mean(v)) for k, v in self.terms.items()}}


@dataclass(frozen=True)
class Transition:
    """One step of E environments.

    Attributes:
        obs: the observation acted on (dict of (E, ...) tensors).
        actions: (E, A) the actions taken, as given.
        reward: (E,) float32 tensor.
        terminated: (E,) bool tensor (grasp call).
        truncated: (E,) bool tensor (step limit).
        done: (E,) bool array, terminated or truncated.
        info: the environment's info of the step.
        next_obs: the observation to act on next (next episodes' first where done).
        bootstrap_obs: the ended episode's last observation where done, else ``next_obs``
            (what a value bootstrap reads).
    """

    obs: dict
    actions: object
    reward: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    done: np.ndarray
    info: dict
    next_obs: dict
    bootstrap_obs: dict


class Rollout:
    """A GammaVecEnv stepped by a learner.

    Args:
        env: the learning environment (gamma.rl.env.GammaVecEnv).

    Attributes:
        obs: the current observation (dict of (E, ...) tensors); None before ``reset``.
        stats: EpisodeStats of the episodes stepped here.
    """

    def __init__(self, env):
        self.env = env
        self.stats = EpisodeStats(env.num_envs)
        self.obs = None

    def reset(self, seed: int) -> dict:
        """Start new episodes in every environment (episode draws from ``seed``); episodes in
        flight are cut."""
        self.stats.cut()
        self.obs, _ = self.env.reset(seed=seed)
        return self.obs

    def step(self, actions) -> Transition:
        """Step every environment with (E, A) ``actions``."""
        obs = self.obs
        next_obs, reward, term, trunc, info = self.env.step(actions)
        done = (term | trunc).cpu().numpy()
        final = info["final_obs"]
        ended = torch.as_tensor(done, device=reward.device)
        boot = {k: torch.where(ended.reshape(-1, *[1] * (v.dim() - 1)), final[k], v)
                for k, v in next_obs.items()}
        self.stats.add(reward.cpu().numpy().astype(np.float64), done, info)
        self.obs = next_obs
        return Transition(obs, actions, reward, term, trunc, done, info, next_obs, boot)

    def get_state(self) -> dict:
        """The environments in flight and their episodes' running sums (picklable)."""
        return {"env": self.env.get_state(), "running": self.stats.running()}

    def set_state(self, state: dict) -> dict:
        """Continue from ``get_state``; returns the current observation."""
        self.obs = self.env.set_state(state["env"])
        self.stats.restore(state["running"])
        return self.obs


__all__ = ["EpisodeStats", "Rollout", "Transition"]
