"""Training presets (PPO values, network sizes, batch shapes) as typed, documented
configurations, beside the learned methods they train (gamma.rl.methods, re-exported here).

Methods, as the rows of the paper's Table I:

- ``gamma``: fused grasps (S_grasp of Eq. (4)), the observe-to-grasp reward;
- ``gamma-nofusion``: the latest detector call's grasps only, the same reward computed on
  them (the paper's "GAMMA without fusion");
- ``reachmm``: reachability rows only (S_reach of Eq. (5)), a distance-to-goal reward;
- ``hb``: no grasp state (depth and state), a Habitat-style pick reward (distance to goal,
  success, slack).

Training presets:

- ``paper``: the paper's public PPO values (clip 0.2, 2 epochs, 2 minibatches, value loss 0.5,
  entropy 1e-3, lr 3e-4, grad norm 0.2, 128-step rollouts, gamma 0.99, lambda 0.95) and its
  network shapes (PointNet 10-64-128-256 over 128 rows, the depth CNN, 256x2 trunk);
- ``cpu``: for this project's 2-core machine: 32 grasp rows through a PointNet 10-32-64-128,
  no depth CNN, a 128x2 trunk, 32 environments on 2 workers with 64-step rollouts (the same
  2,048 samples per update as 16 x 128, from twice as many episodes), 4 epochs of 4
  minibatches (8 gradient steps per update instead of 4) stopped early beyond an approximate
  KL of 0.05, torch on one thread; the paper's other PPO values. These are choices for this
  machine, not tuned by learning curves; docs/learning.md gives what a run with them
  measured.
- ``cpu-paper``: ``cpu`` with the paper's reward as Sec. V-B writes it
  (``RewardConfig.paper()``: G the uncapped sum of fused scores, r_gg unscaled, no approach
  term, r_success at D_ee < 15 cm): PPO from the paper's reward alone, no teacher;
- ``cpu-paper-curriculum``: ``cpu-paper`` whose training episodes start 0.8-1.2 m from the
  target at first, the range widening linearly to the benchmark's 1-2.5 m over the first 4M
  env steps (gamma.sim.curriculum.StartCurriculum): a grasp call with the grasp point 15 cm
  or more from p_goal does nothing, and from 1-2.5 m the policy rarely gets that near;
- ``cpu-paper-bernoulli``: ``cpu-paper`` with the gripper switch a Bernoulli call
  (PolicyConfig.switch_head) that starts at a call probability of 0.005 per step, instead of
  a Gaussian dimension thresholded at 0, whose call probability is tied to a tanh-bounded
  mean and a state-independent log std (at least 10% per step at the pilot's final std);
- ``cpu-dagger``: ``cpu`` with end-effector twist actions, the nearest grasp in the state, a
  warm start by DAgger from the observation-only servo teacher (gamma.rl.bc,
  gamma.rl.teacher; 5 rounds of 16,384 steps) and then PPO at a learning rate of 1e-4 (the
  warm-started policy is not to be thrown away by the first updates);
- ``cpu-dagger-standin``: ``cpu-dagger`` whose training pipeline (the teacher's and the
  policy's) reads the stand-in calibrated to the built-in detector
  (gamma.perception.standin: misses, infeasible grasps and grasps off the target, as the
  built-in detector reports them in the loop) instead of the in-loop oracle (docs/learning.md
  gives what its first run measured).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from gamma.rewards import RewardConfig
from gamma.rl.config import PolicyConfig, WarmStartConfig
from gamma.rl.methods import METHODS, MethodPreset
from gamma.sim.curriculum import StartCurriculum


@dataclass(frozen=True)
class PPOConfig:
    """PPO values (skrl's PPO; names as its configuration)."""

    rollouts: int = 128
    learning_epochs: int = 2
    mini_batches: int = 2
    discount_factor: float = 0.99
    gae_lambda: float = 0.95
    learning_rate: float = 3e-4
    ratio_clip: float = 0.2
    value_clip: float = 0.2
    value_loss_scale: float = 0.5
    entropy_loss_scale: float = 1e-3
    grad_norm_clip: float = 0.2
    kl_threshold: float = 0.0
    """Stop an update's epoch early once the approximate KL to the rollout's policy exceeds
    this (0: never, as the paper)."""
    time_limit_bootstrap: bool = True
    """Bootstrap the value of the final observation at the step limit (a time-out is not an
    end of the task)."""
    normalize_observations: bool = True
    """Running mean / std of the observations (skrl's RunningStandardScaler)."""
    normalize_values: bool = True
    """Running mean / std of the returns the value head learns (reward normalisation)."""


@dataclass(frozen=True)
class TrainPreset:
    """Everything of a training run but the method, robot and length."""

    ppo: PPOConfig = field(default_factory=PPOConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    num_envs: int = 16
    num_workers: int = 2
    n_grasps: int = 128
    """K, grasp rows in the observation."""
    use_depth: bool = True
    torch_threads: int = 1
    """torch threads; 1 beside env workers on a 2-core machine (2 threads ran 2-30x slower
    there, oversubscribed)."""
    update_threads: int = 2
    """torch threads during each PPO update and the warm start's fits, while the env workers
    wait (1.4x faster PPO updates than one thread on this 2-core machine)."""
    checkpoint_every: int = 10
    """Updates between checkpoints."""
    arm_control: Literal["joint", "ee"] = "joint"
    """The arm action: joint increments (the paper's) or an end-effector twist in the grasp
    frame (gamma.sim.control), the frame the grasp rows are given in."""
    nearest_grasp_state: bool = False
    """Append the grasp row nearest to the gripper to the state (gamma.rl.state.nearest_grasp):
    with twist actions, the arm command that reaches it is then a linear function of the
    state."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The reward's weights and terms (gamma.rewards.RewardConfig): this project's defaults,
    or ``RewardConfig.paper()`` (Sec. V-B as written)."""
    warm_start: WarmStartConfig | None = None
    """DAgger from the observation-only servo teacher before PPO (gamma.rl.bc); needs
    ``arm_control="ee"`` and ``nearest_grasp_state`` (for ``reachmm`` and ``hb``, whose state
    holds no grasp, the teacher approaches p_goal: ServoConfig.goal_approach)."""
    start_curriculum: StartCurriculum | None = None
    """Training episodes that start nearer the target at first, widening to the benchmark's
    1-2.5 m (gamma.sim.curriculum.StartCurriculum); None: the benchmark's from the start."""
    perception: Literal["oracle", "standin"] = "oracle"
    """The training pipeline's detector: the in-loop oracle, or the stand-in calibrated to
    the built-in detector (gamma.perception.standin); both privileged."""

    def __post_init__(self):
        if self.warm_start is not None and self.policy.switch_head != "gaussian":
            raise ValueError("TrainPreset: the warm start fits the Gaussian switch "
                             "(policy.switch_head='gaussian'); got "
                             f"{self.policy.switch_head!r}")


PRESETS: dict[str, TrainPreset] = {
    "paper": TrainPreset(),
    "cpu": TrainPreset(ppo=PPOConfig(rollouts=64, learning_epochs=4, mini_batches=4,
                                     kl_threshold=0.05),
                       policy=PolicyConfig(pointnet=(32, 64, 128), trunk=(128, 128)),
                       num_envs=32, num_workers=2, n_grasps=32, use_depth=False),
}
PRESETS["cpu-paper"] = replace(PRESETS["cpu"], reward=RewardConfig.paper())
PRESETS["cpu-paper-curriculum"] = replace(PRESETS["cpu-paper"],
                                          start_curriculum=StartCurriculum())
PRESETS["cpu-paper-bernoulli"] = replace(
    PRESETS["cpu-paper"], policy=replace(PRESETS["cpu"].policy, switch_head="bernoulli"))
PRESETS["cpu-dagger"] = replace(
    PRESETS["cpu"], ppo=replace(PRESETS["cpu"].ppo, learning_rate=1e-4), arm_control="ee",
    nearest_grasp_state=True, warm_start=WarmStartConfig())

PRESETS["cpu-dagger-standin"] = replace(PRESETS["cpu-dagger"], perception="standin")

#: The preset a run uses when none is named: the shipped policies' recipe.
DEFAULT_PRESET = "cpu-dagger"
#: Environment steps of a run when none are named: the shipped policies' budget.
DEFAULT_STEPS = 600_000


__all__ = ["DEFAULT_PRESET", "DEFAULT_STEPS", "METHODS", "PRESETS", "MethodPreset", "PPOConfig",
           "TrainPreset"]
