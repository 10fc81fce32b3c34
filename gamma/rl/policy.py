"""Encoders and the actor-critic of the GAMMA policy (Sec. V-A), as skrl models.

- ``GraspEncoder`` (S_grasp, Eq. (4)): a PointNet over the K grasp rows: three shared MLP
  layers applied to every row, then max-pooling over the rows (order-free).
- ``DepthEncoder`` (S_visual): a CNN over the (2, H, W) head and gripper depth images.
- ``StateEncoder`` (S_state): an MLP over the proprioceptive and goal vector.
- ``ActorCritic``: the concatenated features through a shared trunk into a Gaussian policy over
  the (3 + n_arm + 1,) action in [-1, 1] (base velocity, arm joint residuals, gripper switch;
  the mean through tanh, samples clipped to the box) and a value head. With
  ``PolicyConfig.switch_head="bernoulli"`` the switch is instead a Bernoulli call with
  probability sigmoid(logit), emitted as +1 (call) or -1: its log-probability and entropy add
  to the Gaussian's over the other dimensions. It is one skrl model
  with the roles ``"policy"`` and ``"value"``; the value call reuses the features of the
  policy call on the same inputs.

Every encoder is usable on its own: ``GraspEncoder(cfg)(rows)`` with rows (B, K, 10).
"""

from __future__ import annotations

import math

import gymnasium as gym
import torch
from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
from skrl.utils.spaces.torch import unflatten_tensorized_space
from torch import nn
from torch.distributions import Bernoulli, Normal

from gamma.rl.config import PolicyConfig


class GraspEncoder(nn.Module):
    """S_grasp: rows (B, K, 10) -> (B, pointnet[-1]) features, invariant to row order."""

    def __init__(self, config: PolicyConfig | None = None, in_features: int = 10):
        super().__init__()
        cfg = config or PolicyConfig()
        layers, n = [], in_features
        for width in cfg.pointnet:
            layers += [nn.Linear(n, width), nn.ReLU()]
            n = width
        self.mlp = nn.Sequential(*layers)
        self.out_features = n

    def forward(self, rows: torch.Tensor) -> torch.Tensor:
        if rows.dim() != 3:
            raise ValueError(f"rows: expected shape (B, K, F), got {tuple(rows.shape)}")
        return self.mlp(rows).max(dim=1).values


class DepthEncoder(nn.Module):
    """S_visual: depth (B, C, H, W) in metres -> (B, visual_features)."""

    def __init__(self, config: PolicyConfig | None = None, in_channels: int = 2,
                 image_size: tuple[int, int] = (64, 64)):
        super().__init__()
        cfg = config or PolicyConfig()
        c1, c2, c3 = cfg.cnn_channels
        self.conv = nn.Sequential(
            nn.Conv2d(in_channels, c1, 8, stride=4), nn.ReLU(),
            nn.Conv2d(c1, c2, 4, stride=2), nn.ReLU(),
            nn.Conv2d(c2, c3, 3, stride=1), nn.ReLU(), nn.Flatten())
        with torch.no_grad():
            n = self.conv(torch.zeros(1, in_channels, *image_size)).shape[1]
        self.fc = nn.Sequential(nn.Linear(n, cfg.visual_features), nn.ReLU())
        self.out_features = cfg.visual_features

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv(depth))


class StateEncoder(nn.Module):
    """S_state: (B, D) -> (B, state_features)."""

    def __init__(self, in_features: int, config: PolicyConfig | None = None):
        super().__init__()
        w = (config or PolicyConfig()).state_features
        self.mlp = nn.Sequential(nn.Linear(in_features, w), nn.ReLU(), nn.Linear(w, w),
                                 nn.ReLU())
        self.out_features = w

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return self.mlp(state)


class ActorCritic(GaussianMixin, DeterministicMixin, Model):
    """The policy and value networks over a GammaVecEnv's Dict observation (skrl model).

    Args:
        observation_space: the env's ``single_observation_space`` (Dict with ``"state"`` and
            optionally ``"grasps"`` and ``"depth"``).
        action_space: the env's ``single_action_space``.
        device: torch device.
        config: PolicyConfig.
    """

    LOG_STD_RANGE = (-5.0, 1.0)
    """The policy's log standard deviation is clipped to this range."""

    def __init__(self, observation_space: gym.spaces.Dict, action_space: gym.spaces.Box,
                 device="cpu", config: PolicyConfig | None = None):
        Model.__init__(self, observation_space=observation_space, action_space=action_space,
                       device=device)
        GaussianMixin.__init__(self, clip_actions=True, clip_log_std=True,
                               min_log_std=self.LOG_STD_RANGE[0],
                               max_log_std=self.LOG_STD_RANGE[1], role="policy")
        DeterministicMixin.__init__(self, clip_actions=False, role="value")
        cfg = config or PolicyConfig()
        keys = observation_space.spaces
        self.grasp = GraspEncoder(cfg) if "grasps" in keys else None
        self.depth = (DepthEncoder(cfg, keys["depth"].shape[0], keys["depth"].shape[1:])
                      if "depth" in keys else None)
        self.state = StateEncoder(keys["state"].shape[0], cfg)
        n = self.state.out_features + sum(e.out_features for e in (self.grasp, self.depth)
                                          if e is not None)
        layers = []
        for width in cfg.trunk:
            layers += [nn.Linear(n, width), nn.ReLU()]
            n = width
        self.trunk = nn.Sequential(*layers)
        self.mean = nn.Linear(n, self.num_actions)
        self.log_std = nn.Parameter(torch.full((self.num_actions,), cfg.init_log_std))
        self.value_head = nn.Linear(n, 1)
        self.bernoulli_switch = cfg.switch_head == "bernoulli"
        if self.bernoulli_switch:  # the call logit starts at the prior, whatever the state
            with torch.no_grad():
                self.mean.weight[-1].zero_()
                self.mean.bias[-1] = math.log(cfg.call_prior / (1 - cfg.call_prior))
        self._switch_dists = None
        self._cache = None
        self.to(self.device)

    def features(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, trunk[-1]) trunk features of a Dict observation batch."""
        parts = [self.state(obs["state"])]
        if self.grasp is not None:
            parts.append(self.grasp(obs["grasps"]))
        if self.depth is not None:
            parts.append(self.depth(obs["depth"]))
        return self.trunk(torch.cat(parts, dim=-1))

    def flat_features(self, x: torch.Tensor) -> torch.Tensor:
        """(B, trunk[-1]) trunk features of flat (normalised) observations ``x`` (B, D)."""
        return self.features(unflatten_tensorized_space(self.observation_space, x))

    def policy_mean(self, x: torch.Tensor) -> torch.Tensor:
        """(B, A) the policy's mean action in [-1, 1] for flat (normalised) observations
        ``x`` (B, D); keeps no features for a following value call."""
        out, _ = self.compute({"observations": x}, role="policy")
        self._cache = None
        return self._mean_action(out)

    def sample(self, x: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """(B, A) actions sampled from the policy for flat (normalised) observations ``x``
        (B, D), drawn with ``generator`` (on the CPU); not clipped to the box."""
        out, outputs = self.compute({"observations": x}, role="policy")
        self._cache = None
        std = outputs["log_std"].clamp(*self.LOG_STD_RANGE).exp()
        mean = self._mean_action(out)
        noise = torch.randn(mean.shape, generator=generator).to(mean.device)
        a = mean + std * noise
        if self.bernoulli_switch:
            u = torch.rand(out.shape[0], generator=generator).to(out.device)
            a[:, -1] = torch.where(u < torch.sigmoid(out[:, -1]), 1.0, -1.0)
        return a

    def _mean_action(self, out: torch.Tensor) -> torch.Tensor:
        """The deterministic action of the policy head's output: the Gaussian's mean, and for
        a Bernoulli switch a call (+1) where its probability exceeds 1/2."""
        if not self.bernoulli_switch:
            return out
        return torch.cat([out[:, :-1], torch.where(out[:, -1:] > 0, 1.0, -1.0)], dim=-1)

    def act(self, inputs, *, role: str = ""):
        if role == "policy":
            if self.bernoulli_switch:
                return self._act_bernoulli(inputs)
            return GaussianMixin.act(self, inputs, role=role)
        return DeterministicMixin.act(self, inputs, role=role)

    def _act_bernoulli(self, inputs):
        out, outputs = self.compute(inputs, role="policy")
        log_std = outputs["log_std"].clamp(*self.LOG_STD_RANGE)
        normal = Normal(out[:, :-1], log_std[:, :-1].exp())
        switch = Bernoulli(logits=out[:, -1])
        self._switch_dists = (normal, switch)
        actions = torch.cat([normal.rsample().clamp(-1.0, 1.0),
                             switch.sample()[:, None] * 2.0 - 1.0], dim=-1)
        taken = inputs.get("taken_actions", actions)
        log_prob = (normal.log_prob(taken[:, :-1]).sum(dim=-1)
                    + switch.log_prob((taken[:, -1] > 0).to(out.dtype)))
        outputs.update(log_std=log_std, log_prob=log_prob[:, None],
                       mean_actions=self._mean_action(out),
                       call_probability=torch.sigmoid(out[:, -1]))
        return actions, outputs

    def get_entropy(self, *, role: str = "") -> torch.Tensor:
        """(B, 1) entropy of the last ``act``'s distribution, summed over the action
        dimensions (as skrl's Gaussian's): the Gaussian's and the Bernoulli switch's."""
        if self.bernoulli_switch and role == "policy":
            normal, switch = self._switch_dists
            return (normal.entropy().sum(dim=-1) + switch.entropy())[:, None]
        return GaussianMixin.get_entropy(self, role=role)

    def distribution(self, *, role: str = ""):
        """The last ``act``'s Gaussian (over the continuous dimensions only with a Bernoulli
        switch)."""
        if self.bernoulli_switch and role == "policy":
            return self._switch_dists[0]
        return GaussianMixin.distribution(self, role=role)

    def compute(self, inputs, role: str = ""):
        x = inputs["observations"]
        if role == "policy":
            h = self.flat_features(x)
            self._cache = (x, h)
            # tanh keeps the mean inside the action box: with clipped samples and an unbounded
            # mean, the mean drifted outside [-1, 1], where the density of the clipped
            # actions falls off, and a training run diverged (policy loss 2.6e7, KL 900)
            out = self.mean(h)
            if self.bernoulli_switch:  # the switch's logit stays unbounded
                out = torch.cat([torch.tanh(out[:, :-1]), out[:, -1:]], dim=-1)
            else:
                out = torch.tanh(out)
            return out, {"log_std": self.log_std.expand(h.shape[0], -1)}
        if self._cache is not None and self._cache[0] is x:
            h = self._cache[1]
        else:
            h = self.flat_features(x)
        self._cache = None
        return self.value_head(h), {}
