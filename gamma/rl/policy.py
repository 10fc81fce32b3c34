"""Encoders and the actor-critic of the GAMMA policy (Sec. V-A), as skrl models.

- ``GraspEncoder`` (S_grasp, Eq. (4)): a PointNet over the K grasp rows: three shared MLP
  layers applied to every row, then max-pooling over the rows (order-free).
- ``DepthEncoder`` (S_visual): a CNN over the (2, H, W) head and gripper depth images.
- ``StateEncoder`` (S_state): an MLP over the proprioceptive and goal vector.
- ``ActorCritic``: the concatenated features through a shared trunk into a Gaussian policy over
  the (3 + n_arm + 1,) action in [-1, 1] (base velocity, arm joint residuals, gripper switch;
  the mean through tanh, samples clipped to the box) and a value head. It is one skrl model
  with the roles ``"policy"`` and ``"value"``; the value call reuses the features of the
  policy call on the same inputs.

Every encoder is usable on its own: ``GraspEncoder(cfg)(rows)`` with rows (B, K, 10).
"""

from __future__ import annotations

import gymnasium as gym
import torch
from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
from skrl.utils.spaces.torch import unflatten_tensorized_space
from torch import nn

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

    def __init__(self, observation_space: gym.spaces.Dict, action_space: gym.spaces.Box,
                 device="cpu", config: PolicyConfig | None = None):
        Model.__init__(self, observation_space=observation_space, action_space=action_space,
                       device=device)
        GaussianMixin.__init__(self, clip_actions=True, clip_log_std=True, min_log_std=-5.0,
                               max_log_std=1.0, role="policy")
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
        mean, _ = self.compute({"observations": x}, role="policy")
        self._cache = None
        return mean

    def act(self, inputs, *, role: str = ""):
        if role == "policy":
            return GaussianMixin.act(self, inputs, role=role)
        return DeterministicMixin.act(self, inputs, role=role)

    def compute(self, inputs, role: str = ""):
        x = inputs["observations"]
        if role == "policy":
            h = self.flat_features(x)
            self._cache = (x, h)
            # tanh keeps the mean inside the action box: with clipped samples and an unbounded
            # mean, the mean drifted outside [-1, 1], where the density of the clipped
            # actions falls off, and a training run diverged (policy loss 2.6e7, KL 900)
            return torch.tanh(self.mean(h)), {"log_std": self.log_std.expand(h.shape[0], -1)}
        if self._cache is not None and self._cache[0] is x:
            h = self._cache[1]
        else:
            h = self.flat_features(x)
        self._cache = None
        return self.value_head(h), {}
