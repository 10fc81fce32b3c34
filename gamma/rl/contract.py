"""What a learned policy observes and emits: one definition for training and evaluation.

``PolicyIO`` is the contract between the simulator + graspability pipeline and the policy
network. The learning environment (gamma.rl.env, in its workers and in the parent), the
DAgger warm start and PPO (through the environment's spaces) and the evaluation wrapper of a
trained policy (gamma.rl.agent.LearnedPolicy) all build the network's inputs and read its
actions through it, from the same simulator observations and pipeline outputs.

Observation (``observation_space``, a Dict of float32 boxes; B environments, batched):
- ``"grasps"`` (B, K, 10): graspability rows ``[position (3), 6D rotation (6), score]`` in the
  gripper frame (metres), or the reachability rows of Eq. (5) when nothing is valid; only for
  a grasp state with rows (``GraspStateKind.has_rows``);
- ``"depth"`` (B, 2, H, W): head and gripper z-depth, metres (0: no return); only with
  ``use_depth``;
- ``"state"`` (B, D): gamma.rl.state.proprio_states (arm joints, p_goal in the base and grasp
  frames, the grasp frame in the base frame, t / t_max, the reachability flag, and with
  ``nearest_grasp_state`` the nearest grasp row).

Action (``action_space``): (B, 3 + arm + 1) in [-1, 1]: base velocity (3, fractions of the
robot's limits), the arm part (``arm_control``: n_arm joint increments as fractions of
``max_joint_step``, or a 6-D end-effector twist in the grasp frame turned into joint increments
by gamma.sim.control.EndEffectorController at the measured joints), the gripper switch.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from functools import cached_property

import gymnasium as gym
import numpy as np

from gamma.rl.state import STATE_FIELDS, proprio_states, state_size
from gamma.sim.control import ARM_CONTROLS, EndEffectorConfig, action_size
from gamma.sim.robots import get_robot


class GraspStateKind(StrEnum):
    """What the policy is told about graspability (a row of the paper's Table I each)."""

    FUSED = "fused"
    """The fusion map's valid grasps (GAMMA)."""
    LATEST = "latest"
    """The latest detector call's grasps only (GAMMA without fusion)."""
    REACH = "reach"
    """Reachability rows only (Eq. (5), ReachMM)."""
    NONE = "none"
    """No grasp rows (the Habitat baseline)."""

    @property
    def has_rows(self) -> bool:
        """The observation holds ``"grasps"`` rows."""
        return self is not GraspStateKind.NONE

    @property
    def uses_map(self) -> bool:
        """The rows are drawn from the pipeline's grasp map (fused or latest)."""
        return self in (GraspStateKind.FUSED, GraspStateKind.LATEST)

    @property
    def use_fusion(self) -> bool:
        """The pipeline fuses predictions over time (all but ``LATEST``)."""
        return self is not GraspStateKind.LATEST


def grasp_state_kind(value) -> GraspStateKind:
    """A GraspStateKind from itself or its name, with a clear error otherwise."""
    try:
        return GraspStateKind(value)
    except ValueError:
        names = ", ".join(repr(k.value) for k in GraspStateKind)
        raise ValueError(f"grasp_state: expected one of {names}, got {value!r}") from None


@dataclass(frozen=True)
class PolicyIO:
    """The observation and action contract of one learned policy.

    Attributes:
        robot: ``"fetch"`` or ``"b1z1"``.
        grasp_state: GraspStateKind (or its name).
        n_grasps: K, rows of ``"grasps"``.
        use_depth: ``"depth"`` in the observation.
        depth_size: (height, width) of the depth images, pixels.
        max_depth: the depth images' range, m (the box's upper bound).
        nearest_grasp_state: the nearest grasp row appended to ``"state"``.
        arm_control: ``"joint"`` or ``"ee"`` (see the module docstring).
        end_effector: the twist's scales (``arm_control="ee"``).
        max_steps: the episode step limit (the state's t / t_max).
    """

    robot: str
    grasp_state: GraspStateKind
    n_grasps: int
    use_depth: bool
    depth_size: tuple[int, int]
    max_depth: float
    nearest_grasp_state: bool
    arm_control: str
    end_effector: EndEffectorConfig
    max_steps: int

    def __post_init__(self):
        get_robot(self.robot)
        object.__setattr__(self, "grasp_state", grasp_state_kind(self.grasp_state))
        object.__setattr__(self, "depth_size", tuple(int(v) for v in self.depth_size))
        if self.arm_control not in ARM_CONTROLS:
            raise ValueError(f"arm_control: expected one of {ARM_CONTROLS}, got "
                             f"{self.arm_control!r}")
        if self.n_grasps < 1 or self.max_steps < 1:
            raise ValueError("n_grasps, max_steps: must be >= 1")

    @classmethod
    def of_env(cls, config) -> PolicyIO:
        """The contract of a gamma.rl.env.LearningEnvConfig."""
        depth = config.pick.depth
        return cls(config.robot, config.grasp_state, config.pipeline.state.n_grasps,
                   config.use_depth, (depth.height, depth.width), depth.max_depth,
                   config.nearest_grasp_state, config.arm_control, config.end_effector,
                   config.max_steps)

    @classmethod
    def of_checkpoint(cls, env: dict) -> PolicyIO:
        """The contract of a training run's environment configuration as a checkpoint records
        it (``config["env"]``, the LearningEnvConfig as a dict); fields added after a
        checkpoint was written take the value its run had."""
        depth = env["pick"]["depth"]
        ee = env.get("end_effector", {})
        known = EndEffectorConfig.__dataclass_fields__
        max_steps = env["pick"]["max_steps"] or get_robot(env["robot"]).episode_steps
        return cls(env["robot"], env["grasp_state"], env["pipeline"]["state"]["n_grasps"],
                   env["use_depth"], (depth["height"], depth["width"]), depth["max_depth"],
                   env.get("nearest_grasp_state", False), env.get("arm_control", "joint"),
                   EndEffectorConfig(**{k: v for k, v in ee.items() if k in known}), max_steps)

    # -- spaces -------------------------------------------------------------------------------

    @property
    def state_size(self) -> int:
        """D, the length of ``"state"``."""
        return state_size(self.robot, self.nearest_grasp_state)

    @cached_property
    def observation_space(self) -> gym.spaces.Dict:
        """One environment's observation space (see the module docstring; built once per
        contract)."""
        out = {}
        if self.grasp_state.has_rows:
            out["grasps"] = gym.spaces.Box(-np.inf, np.inf, (self.n_grasps, 10), np.float32)
        if self.use_depth:
            out["depth"] = gym.spaces.Box(0.0, self.max_depth, (2, *self.depth_size),
                                          np.float32)
        out["state"] = gym.spaces.Box(-np.inf, np.inf, (self.state_size,), np.float32)
        return gym.spaces.Dict(out)

    @property
    def action_space(self) -> gym.spaces.Box:
        """One environment's action space, [-1, 1]."""
        n = action_size(get_robot(self.robot), self.arm_control)
        return gym.spaces.Box(-1.0, 1.0, (n,), np.float32)

    # -- observations -------------------------------------------------------------------------

    def state(self, obs: dict, steps, rows: np.ndarray | None,
              reachability: np.ndarray) -> np.ndarray:
        """(B, D) float32 ``"state"`` of B PickSim observations (``obs``: their
        ``STATE_FIELDS`` stacked, (B, ...)), the steps taken (B,), the grasp rows
        (B, K, 10; read for the nearest grasp) and whether they are reachability rows (B,)."""
        near = rows if self.nearest_grasp_state else None
        return proprio_states({k: obs[k] for k in STATE_FIELDS}, np.asarray(steps),
                              self.max_steps, np.asarray(reachability, dtype=bool), near)

    def depth(self, obs: dict) -> np.ndarray:
        """(B, 2, H, W) float32 ``"depth"``: the head and gripper images of B observations."""
        return np.stack([obs["head_depth"], obs["gripper_depth"]], axis=1).astype(np.float32)

    def assemble(self, rows=None, depth=None, state=None) -> dict[str, np.ndarray]:
        """The observation dict from its parts (B, ...), keyed and ordered as
        ``observation_space``; the parts this contract has must be given."""
        parts = {"grasps": rows, "depth": depth, "state": state}
        out = {}
        for key, space in self.observation_space.spaces.items():
            value = parts[key]
            if value is None:
                raise ValueError(f"{key}: required by this policy's observation space")
            value = np.asarray(value, dtype=np.float32)
            if value.shape[1:] != space.shape:
                raise ValueError(f"{key}: expected shape (B, {', '.join(map(str, space.shape))})"
                                 f", got {value.shape}")
            out[key] = value
        return out

    def observe(self, obs: dict, steps, rows: np.ndarray | None,
                reachability: np.ndarray) -> dict[str, np.ndarray]:
        """The policy's (B, ...) observation of B stacked PickSim observations, their steps
        (B,) and grasp rows (B, K, 10) with their reachability flags (B,)."""
        return self.assemble(rows if self.grasp_state.has_rows else None,
                             self.depth(obs) if self.use_depth else None,
                             self.state(obs, steps, rows, reachability))

    # -- actions ------------------------------------------------------------------------------

    def controller(self):
        """The arm controller that turns a twist into joint increments
        (gamma.sim.control.EndEffectorController), or None for joint actions."""
        if self.arm_control != "ee":
            return None
        from gamma.sim.control import EndEffectorController

        return EndEffectorController(get_robot(self.robot), self.end_effector)


__all__ = ["GraspStateKind", "PolicyIO", "grasp_state_kind"]
