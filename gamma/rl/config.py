"""The plain configuration of a learned policy: its network's sizes (``PolicyConfig``), its
warm start (``WarmStartConfig``) and the servo teacher's gains (``ServoConfig``). Values
only: the presets, the command line and checkpoints read them without loading torch."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal


@dataclass(frozen=True)
class ServoConfig:
    """Gains and thresholds of the servo teacher (metres, radians).

    Attributes:
        reach: distance of p_goal ahead of the base (xy) at which the base stops.
        heading_gain: yaw-rate action per radian of bearing to p_goal.
        drive_gain: forward action per metre beyond ``reach``.
        drive_bearing: bearing beyond which the base only turns.
        look_distance: gripper-to-p_goal distance held while nothing is fused.
        pregrasp: back-off along the grasp's approach axis before the final approach.
        align_lateral: lateral offset to the approach line below which the approach starts.
        align_angle: angle to the grasp below which the approach starts.
        call_distance: distance to the grasp below which the grasp is called.
        call_angle: angle to the grasp below which the grasp is called.
        gain: twist action per unit of the remaining error, in steps (1: cover the error in
            one step when the action limit allows).
        goal_approach: with reachability rows, approach and call at p_goal instead of
            holding ``look_distance`` (for states without grasps).
        goal_elevation: descent of that approach below the horizontal, rad (0.785: 45
            degrees, the sense-plan-act baseline's first viewing elevation).
    """

    reach: float = 0.75
    heading_gain: float = 2.0
    drive_gain: float = 3.0
    drive_bearing: float = 0.6
    look_distance: float = 0.3
    pregrasp: float = 0.08
    align_lateral: float = 0.015
    align_angle: float = 0.12
    call_distance: float = 0.03
    call_angle: float = 0.1
    gain: float = 1.0
    goal_approach: bool = False
    goal_elevation: float = 0.785


@dataclass(frozen=True)
class PolicyConfig:
    """Network sizes (the paper's shapes by default).

    Attributes:
        pointnet: widths of the three shared layers of S_grasp (10 -> 64 -> 128 -> 256).
        cnn_channels: channels of the three convolutions of S_visual.
        visual_features: S_visual's output width.
        state_features: S_state's width (two layers).
        trunk: widths of the shared trunk.
        init_log_std: initial log standard deviation of the Gaussian policy.
        switch_head: the gripper switch's distribution: ``"gaussian"`` (one more dimension
            of the Gaussian, a call when the sample is > 0) or ``"bernoulli"`` (a call with
            probability sigmoid(logit), the logit one more output of the policy head; the
            switch emitted is +1 for a call, -1 otherwise).
        call_prior: the Bernoulli head's per-step call probability at initialisation (the
            logit's bias; its weights start at 0).
    """

    pointnet: tuple[int, int, int] = (64, 128, 256)
    cnn_channels: tuple[int, int, int] = (16, 32, 32)
    visual_features: int = 128
    state_features: int = 64
    trunk: tuple[int, ...] = (256, 256)
    init_log_std: float = -0.5
    switch_head: Literal["gaussian", "bernoulli"] = "gaussian"
    call_prior: float = 0.005

    def __post_init__(self):
        if self.switch_head not in ("gaussian", "bernoulli"):
            raise ValueError(f"PolicyConfig.switch_head: expected 'gaussian' or 'bernoulli', "
                             f"got {self.switch_head!r}")
        if not 0 < self.call_prior < 1:
            raise ValueError(f"PolicyConfig.call_prior: must be in (0, 1), got "
                             f"{self.call_prior}")


@dataclass(frozen=True)
class WarmStartConfig:
    """DAgger rounds before PPO.

    Attributes:
        rounds: DAgger rounds (round 0 acts with the teacher).
        steps_per_round: environment steps per round, all environments together (rounded up
            to a multiple of E).
        epochs: passes over the aggregated labels after each round.
        batch_size: samples per gradient step.
        learning_rate: Adam's step size for the fit.
        student_noise: standard deviation of the Gaussian noise on the student's actions in
            rounds >= 1 (visits the states a noisy policy reaches, as PPO's will).
        log_std: the policy's log standard deviation after the warm start (PPO's exploration
            starts there).
        target_clip: teacher actions are clipped to +-this before the fit (tanh reaches +-1
            only at infinite inputs).
        call_share: share of the gripper switch's loss weight held by the states the teacher
            calls the grasp in (one in about 150 steps: unweighted, the student learns never
            to call).
        teacher: the servo teacher's gains and thresholds.
    """

    rounds: int = 5
    steps_per_round: int = 16_384
    epochs: int = 8
    batch_size: int = 256
    learning_rate: float = 1e-3
    student_noise: float = 0.1
    log_std: float = -1.6
    target_clip: float = 0.97
    call_share: float = 0.25
    teacher: ServoConfig = field(default_factory=ServoConfig)

    def __post_init__(self):
        if self.rounds < 1 or self.steps_per_round < 1 or self.epochs < 1:
            raise ValueError("WarmStartConfig: rounds, steps_per_round and epochs must be >= 1")
        if not 0 < self.call_share < 1:
            raise ValueError(f"WarmStartConfig.call_share: must be in (0, 1), got "
                             f"{self.call_share}")
        if not 0 < self.target_clip <= 1:
            raise ValueError(f"WarmStartConfig.target_clip: must be in (0, 1], got "
                             f"{self.target_clip}")

    def env_steps(self, num_envs: int) -> int:
        """Environment steps the warm start takes with E = ``num_envs``."""
        return self.rounds * math.ceil(self.steps_per_round / num_envs) * num_envs


__all__ = ["PolicyConfig", "ServoConfig", "WarmStartConfig"]
