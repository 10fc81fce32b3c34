"""A trained policy as an evaluation method: ``policy.pt`` -> ``act(obs, graspability)``.

``LearnedPolicy`` rebuilds the network and observation scaler a training run saved
(gamma.rl.train.save_policy) and acts deterministically (the Gaussian's mean, clipped to
[-1, 1]) on one PickSim observation and the evaluation pipeline's map: it encodes the valid
fused (or latest) grasps into its own K rows with the same encoder as in training
(gamma.encoding.GraspStateEncoder, gripper frame), reachability rows when there are none,
and builds the observation through the same contract (gamma.rl.contract.PolicyIO). It reads
nothing privileged.
"""

from __future__ import annotations

import functools
import zipfile
from dataclasses import fields
from pathlib import Path

import numpy as np
import torch
from skrl.utils.spaces.torch import flatten_tensorized_space

from gamma.encoding.graspability_state import GraspStateConfig, GraspStateEncoder
from gamma.fusion.config import FusionConfig
from gamma.grasps import GraspSet
from gamma.pipeline.config import STATE_SHAPING_FIELDS
from gamma.rl.contract import PolicyIO
from gamma.rl.policy import ActorCritic, PolicyConfig

#: Where the shipped checkpoints live (package data): ``<method>-<robot>/policy.pt``.
CHECKPOINT_DIR = Path(__file__).parent / "checkpoints"


def default_checkpoint(method: str, robot: str) -> Path:
    """The shipped ``policy.pt`` of a learned method on a robot.

    Raises:
        FileNotFoundError: none ships for that pair (train one with ``gamma train`` and pass
            its ``policy.pt`` as the checkpoint).
    """
    path = CHECKPOINT_DIR / f"{method}-{robot}" / "policy.pt"
    if not path.exists():
        shipped = sorted(p.name for p in CHECKPOINT_DIR.glob("*") if (p / "policy.pt").exists())
        raise FileNotFoundError(
            f"checkpoint: no shipped checkpoint for {method} on {robot} (shipped: "
            f"{', '.join(shipped) or 'none'}); train one with `gamma train --method {method} "
            f"--robot {robot}` and pass its policy.pt with --checkpoint")
    return path


def read_policy_file(path: str | Path, device: str = "cpu") -> dict:
    """The contents of a ``policy.pt`` (gamma.rl.train.save_policy): ``model`` (the network's
    state dict), ``observation_scaler`` (a state dict or None) and ``config`` (the run's
    configuration as plain values).

    Loaded with ``torch.load(weights_only=True)``: tensors, containers and plain values
    only, so a checkpoint from elsewhere cannot run code.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: the file is not a policy checkpoint (the message names it).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint: {path} does not exist")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive
        raise ValueError(f"checkpoint: {path} is not a policy checkpoint (not a torch.save "
                         f"archive)")
    try:
        blob = torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # torch raises pickle, zip and runtime errors alike here
        lines = str(err).strip().splitlines()
        raise ValueError(f"checkpoint: {path} is not a policy checkpoint "
                         f"({type(err).__name__}: {lines[0] if lines else ''})") from None
    if not isinstance(blob, dict) or not {"model", "config"} <= blob.keys():
        raise ValueError(f"checkpoint: {path} is not a policy checkpoint (no model and "
                         f"config in it)")
    return blob


#: The pipeline settings a learned method runs with from its checkpoint beside its fusion
#: (gamma.pipeline.config.STATE_SHAPING_FIELDS: those that shaped the grasp state it was
#: trained on).
CHECKPOINT_PIPELINE_FIELDS = STATE_SHAPING_FIELDS


@functools.lru_cache(maxsize=16)
def _checkpoint_pipeline(path: str, mtime_ns: int) -> dict:
    recorded = read_policy_file(path)["config"]["env"]["pipeline"]
    out = {k: recorded[k] for k in CHECKPOINT_PIPELINE_FIELDS if recorded.get(k) is not None}
    return {**out, "fusion": _dataclass_from(FusionConfig, recorded["fusion"])}


def checkpoint_pipeline(path: str | Path) -> dict:
    """The pipeline settings a ``policy.pt`` was trained with: ``fusion`` (FusionConfig) and
    the ``CHECKPOINT_PIPELINE_FIELDS`` (its ``env.pipeline``); gamma eval runs it so. The file
    is read once per path and modification time (every episode of an evaluation asks)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint: {path} does not exist")
    return dict(_checkpoint_pipeline(str(path.resolve()), path.stat().st_mtime_ns))


def checkpoint_fusion(path: str | Path) -> FusionConfig:
    """The fusion settings a ``policy.pt`` was trained with (its ``env.pipeline.fusion``):
    its grasp state was fused so, and so it is evaluated."""
    return checkpoint_pipeline(path)["fusion"]


def _dataclass_from(cls, d: dict):
    names = {f.name for f in fields(cls)}
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in names})


def load_policy(path: str | Path, device: str = "cpu"):
    """(model, observation scaler or None, config dict) from a ``policy.pt``."""
    blob = read_policy_file(path, device)
    cfg = blob["config"]
    io = PolicyIO.of_checkpoint(cfg["env"])
    obs_space, act_space = io.observation_space, io.action_space
    policy_cfg = _dataclass_from(PolicyConfig, cfg["train"]["preset"]["policy"])
    model = ActorCritic(obs_space, act_space, device, policy_cfg)
    model.load_state_dict(blob["model"])
    model.eval()
    scaler = None
    if blob.get("observation_scaler") is not None:
        from skrl.resources.preprocessors.torch import RunningStandardScaler

        scaler = RunningStandardScaler(size=obs_space, device=device)
        scaler.load_state_dict(blob["observation_scaler"])
        scaler.eval()
    return model, scaler, cfg


class PolicyObservation:
    """The learning environment's observation (gamma.rl.contract.PolicyIO) of one PickSim
    observation and an evaluation pipeline's map (E = 1).

    Args:
        pipeline: the episode's GraspabilityPipeline (E = 1), reset; None for methods
            without rows from a map.
        io: the policy's PolicyIO (its grasp state, K, depth, state parts).
        state_config: the grasp rows' GraspStateConfig (K rows, reachability rows).
        seed: seed of the row sampling.
    """

    def __init__(self, pipeline, io: PolicyIO, state_config: GraspStateConfig, seed: int = 0):
        self.pipeline = pipeline
        self.io = io
        self.encoder = GraspStateEncoder(state_config, 1, seed)
        self._goal = None

    def _rows(self, obs) -> tuple[np.ndarray, bool]:
        goal = np.asarray(obs["goal_world"], dtype=np.float64)
        if self._goal is None or not np.array_equal(goal, self._goal):
            self.encoder.reset(0, goal)
            self._goal = goal
        if self.io.grasp_state.uses_map and self.pipeline is not None:
            version = int(self.pipeline.maps.frames[0])
            valid = None if self.encoder.is_current(0, version) else self.pipeline.maps.grasps(0)
        else:
            version, valid = 0, (None if self.encoder.is_current(0, 0) else GraspSet.empty())
        return self.encoder.encode(0, valid, version, gripper_pose=obs["gripper_pose"])

    def __call__(self, obs) -> dict[str, np.ndarray]:
        """(1, ...) float32 arrays keyed as the policy's observation space."""
        rows, reach = self._rows(obs)
        step = int(np.asarray(obs["step"]).reshape(-1)[0])
        batch = {k: np.asarray(v)[None] for k, v in obs.items()}
        return self.io.observe(batch, [step], rows[None], np.array([reach]))


class LearnedPolicy:
    """A trained policy acting in one evaluation episode.

    Args:
        checkpoint: path of a ``policy.pt``.
        pipeline: the episode's GraspabilityPipeline (E = 1), reset; its map (fused or
            latest, as the method was trained) is what the grasp rows are drawn from.
        seed: seed of the row sampling (and of the action noise when stochastic).
        device: torch device.
        deterministic: act with the policy's mean action (default), else sample from it
            as in training.
    """

    def __init__(self, checkpoint, pipeline=None, seed: int = 0, device: str = "cpu",
                 deterministic: bool = True):
        self.model, self.scaler, self.config = load_policy(checkpoint, device)
        env = self.config["env"]
        self.io = PolicyIO.of_checkpoint(env)
        self.observe = PolicyObservation(
            pipeline, self.io, _dataclass_from(GraspStateConfig, env["pipeline"]["state"]), seed)
        self.device = device
        self.deterministic = deterministic
        self._noise = torch.Generator().manual_seed(seed)
        self.controller = self.io.controller()

    def observation(self, obs) -> dict[str, torch.Tensor]:
        """The policy's (1, ...) observation tensors of a PickSim observation."""
        return {k: torch.as_tensor(v, device=self.device) for k, v in self.observe(obs).items()}

    def act(self, obs, graspability=None) -> np.ndarray:
        """PickSim's (3 + n_arm + 1,) action in [-1, 1]: the mean, or a sample when not
        deterministic (an end-effector policy's twist turned into joint increments)."""
        x = flatten_tensorized_space(self.observation(obs))
        if self.scaler is not None:
            x = self.scaler(x)
        with torch.no_grad():
            a = (self.model.policy_mean(x) if self.deterministic
                 else self.model.sample(x, self._noise))[0]
        a = np.clip(a.cpu().numpy(), -1.0, 1.0).astype(np.float64)
        if self.controller is not None:  # the policy's twist -> joint increments
            a = self.controller.joint_action(a, obs["arm_joints"])
        return a


__all__ = [
    "CHECKPOINT_DIR",
    "CHECKPOINT_PIPELINE_FIELDS",
    "LearnedPolicy",
    "PolicyObservation",
    "checkpoint_pipeline",
    "default_checkpoint",
    "load_policy",
    "read_policy_file",
]
