"""PPO training of the learned methods with skrl, resumable from its checkpoints.

``train(TrainConfig(...))`` builds the learning environment (gamma.rl.env.GammaVecEnv), the
actor-critic (gamma.rl.policy.ActorCritic) and skrl's PPO agent, and steps them in a plain
loop: act, step, record the transition (the final observation of ended episodes for the
bootstrap), update every ``rollouts`` steps. Written in the output folder:

- ``config.json``: the whole configuration (method, preset, robot, seeds, versions);
- ``checkpoint.pt``: everything to resume (network, optimizer, observation and value
  scalers, step counters, torch RNG), written atomically every ``checkpoint_every`` updates,
  with ``env_state.pkl`` beside it: the environments in flight (simulators, pipelines,
  episode generators, observations; gamma.rl.env.GammaVecEnv.get_state) and the running
  returns of their episodes;
- ``policy.pt``: what evaluation needs (network, observation scaler, configuration);
- ``train_log.jsonl``: one line per update (env steps, wall time, steps/s, episodes ended,
  GraspSR / GazeSR of the ended episodes, return, episode length, every reward term's mean,
  losses, approximate KL, ``episodes_cut``: episodes that ended without an outcome, 0 but
  where a run resumed without its environments' state);
- ``tb/``: TensorBoard scalars (skrl's and the same per-update values).

A checkpoint does not touch the environments: their episodes carry on, and every episode is
counted in the log when it ends (by a grasp call or the step limit). Resuming is exact: the
resumed run restores the environments from ``env_state.pkl`` and repeats what the
uninterrupted run did after the checkpoint (with in-process environments,
``num_workers=0``; with workers, up to the order in which numba and MuJoCo finish
floating-point sums, which does not change here). A checkpoint without its environments'
state (written before they were saved) restarts them explicitly from a seed of the update
count, and the first log row after the resume counts the E episodes cut there. A kill loses
at most ``checkpoint_every`` updates.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from skrl.utils.spaces.torch import flatten_tensorized_space

from gamma.pipeline import PipelineConfig
from gamma.rewards import RewardConfig
from gamma.rl.bc import fit_critic, warm_start
from gamma.rl.config import PolicyConfig
from gamma.rl.env import GammaVecEnv, LearningEnvConfig
from gamma.rl.policy import ActorCritic
from gamma.rl.presets import DEFAULT_PRESET, DEFAULT_STEPS, METHODS, PRESETS, TrainPreset
from gamma.rl.rollout import Rollout
from gamma.seeding import derive_seed
from gamma.sim.episodes import TRAIN_SEED_LIMIT, training_pool_size, training_seed_limit
from gamma.sim.tasks.pick import PickConfig

CHECKPOINT = "checkpoint.pt"
ENV_STATE = "env_state.pkl"
#: A write interval skrl never reaches: its writer is opened, ``train`` writes the scalars.
_NEVER = 2**62
POLICY = "policy.pt"
LOG = "train_log.jsonl"
WARM_START_LOG = "warm_start_log.jsonl"
WARM_START_POLICY = "policy_warm_start.pt"
SNAPSHOTS = "snapshots"


#: Runs of at least this many env steps annotate every object of the training pool before
#: they start (their episodes draw all of them); a shorter run's workers annotate the objects
#: of the few episodes it draws when they first draw them.
EAGER_ANNOTATION_STEPS = 100_000


def snapshot_path(out: str | Path, env_steps: int) -> Path:
    """``OUT/snapshots/policy-STEPS.pt``: the policy after ``env_steps`` env steps."""
    return Path(out) / SNAPSHOTS / f"policy-{env_steps:010d}.pt"


def snapshots(out: str | Path) -> list[tuple[int, Path]]:
    """(env steps, path) of a run's kept policies, in training order."""
    folder = Path(out) / SNAPSHOTS
    found = []
    for path in sorted(folder.glob("policy-*.pt")) if folder.is_dir() else []:
        stem = path.stem.removeprefix("policy-")
        if stem.isdigit():
            found.append((int(stem), path))
    return found


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        method: a name in gamma.rl.presets.METHODS.
        robot: ``"fetch"`` or ``"b1z1"``.
        cluttered: train on cluttered (True) or non-cluttered training episodes.
        steps: environment steps (all environments together).
        preset: a name in gamma.rl.presets.PRESETS, or a TrainPreset.
        num_envs: overrides the preset's E when set.
        num_workers: overrides the preset's worker count when set (0: in-process).
        seed: seed of the networks, the action noise and the episode draws.
        out: output folder.
        device: torch device (``"cuda"`` where a GPU exists).
    """

    method: str = "gamma"
    robot: str = "fetch"
    cluttered: bool = False
    steps: int = DEFAULT_STEPS
    preset: str | TrainPreset = DEFAULT_PRESET
    num_envs: int | None = None
    num_workers: int | None = None
    seed: int = 0
    out: str = "runs/gamma"
    device: str = "cpu"
    checkpoint_every: int | None = None
    """Overrides the preset's updates between checkpoints when set."""
    pipeline: PipelineConfig | None = None
    """The training pipeline's settings (the detector's period, the RoI, the fusion map's
    merge angle, voxel size and support, the state's frame, ...); None: PipelineConfig()'s.
    Its state's K is the preset's ``n_grasps`` (a pipeline that asks for another K is
    refused), its ``use_fusion`` the method's."""
    snapshot_every: int | None = 250
    """Updates between the policies kept in ``OUT/snapshots/`` (``policy-STEPS.pt``, STEPS the
    env steps; for choosing a checkpoint on validation episodes, gamma.eval.select); None:
    none kept."""
    training_pool: int | None = None
    """Draw the episodes from the first this many seeds of the pinned training pool (None:
    all of it); recorded, with the pool's size, as ``training_pool``."""
    init_policy: str | None = None
    """A policy file (``policy.pt`` of an earlier run) whose network weights and observation
    scaler PPO starts from, in place of the preset's warm start (a fine-tune); its network
    must be the preset's. Recorded with the file's SHA-256."""
    init_critic_steps: int = 16_384
    """With ``init_policy``: env steps the policy is rolled out for before PPO to fit its
    value head to this run's perception and reward (gamma.rl.bc.fit_critic; one DAgger
    round's worth); 0: none (the file's value head as it is)."""

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method: expected one of {sorted(METHODS)}, got {self.method!r}")
        if isinstance(self.preset, str) and self.preset not in PRESETS:
            raise ValueError(f"preset: expected one of {sorted(PRESETS)}, got {self.preset!r}")
        if self.steps < 1:
            raise ValueError(f"steps: must be >= 1, got {self.steps}")
        if self.pipeline is not None:
            k, default = self.pipeline.state.n_grasps, PipelineConfig().state.n_grasps
            if k not in (default, self.train_preset.n_grasps):
                raise ValueError(f"pipeline.state.n_grasps: the state's K is the preset's "
                                 f"n_grasps ({self.train_preset.n_grasps}), got {k}")
            if not self.pipeline.use_fusion:
                raise ValueError("pipeline.use_fusion: the method fuses or not as it is "
                                 "defined (gamma-nofusion does not); drop --no-use-fusion")
        if self.init_policy is not None and not Path(self.init_policy).is_file():
            raise ValueError(f"init_policy: no file {self.init_policy}")
        if self.init_critic_steps < 0:
            raise ValueError(f"init_critic_steps: must be >= 0, got {self.init_critic_steps}")
        if self.training_pool is not None:
            try:
                training_seed_limit(self.robot, self.cluttered, self.training_pool)
            except ValueError as err:
                raise ValueError(f"training_pool: {str(err).removeprefix('pool: ')}") from None
        if self.snapshot_every is not None and self.snapshot_every < 1:
            raise ValueError(f"snapshot_every: must be >= 1 or None, got {self.snapshot_every}")
        p = self.train_preset
        if p.warm_start is not None and (p.arm_control != "ee" or not p.nearest_grasp_state):
            raise ValueError("preset: a warm start needs arm_control='ee' and "
                             "nearest_grasp_state")

    @property
    def train_preset(self) -> TrainPreset:
        p = PRESETS[self.preset] if isinstance(self.preset, str) else self.preset
        if self.num_envs is not None:
            p = replace(p, num_envs=self.num_envs)
        if self.num_workers is not None:
            p = replace(p, num_workers=self.num_workers)
        if self.checkpoint_every is not None:
            p = replace(p, checkpoint_every=self.checkpoint_every)
        return p

    def env_config(self) -> LearningEnvConfig:
        p, m = self.train_preset, METHODS[self.method]
        base = self.pipeline or PipelineConfig()
        pipeline = replace(base, state=replace(base.state, n_grasps=p.n_grasps))
        use_depth = p.use_depth or m.needs_depth
        return LearningEnvConfig(
            robot=self.robot, cluttered=self.cluttered, num_envs=p.num_envs,
            num_workers=p.num_workers, seed=self.seed, pick=PickConfig(head_camera=use_depth),
            pipeline=pipeline,
            grasp_state=m.grasp_state, use_depth=use_depth, reward=m.reward,
            reward_config=p.reward, arm_control=p.arm_control,
            nearest_grasp_state=p.nearest_grasp_state, start_curriculum=p.start_curriculum,
            perception=p.perception, training_pool=self.training_pool)


#: TrainPreset fields added after checkpoints were shipped, with the value such a
#: checkpoint's run had.
_PRESET_FIELDS_ADDED = {"arm_control": "joint", "nearest_grasp_state": False,
                        "warm_start": None, "update_threads": 1, "start_curriculum": None,
                        "perception": "oracle",
                        "reward": json.loads(json.dumps(asdict(RewardConfig())))}
#: PolicyConfig fields added after checkpoints were shipped, with the value such a run had.
_POLICY_FIELDS_ADDED = {"switch_head": "gaussian", "call_prior": PolicyConfig().call_prior}


def completed_preset(recorded: dict) -> dict:
    """A recorded preset (``_plain(TrainPreset)``) with the fields added since it was written
    set to the values its run had."""
    out = {**_PRESET_FIELDS_ADDED, **recorded}
    if isinstance(out.get("policy"), dict):
        out["policy"] = {**_POLICY_FIELDS_ADDED, **out["policy"]}
    return out


def _atomic_save(obj, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _identity(train: dict) -> dict:
    """What must match for a run to resume a checkpoint: its recorded training configuration
    without the step budget (which a resume may extend), the update's thread count and the
    snapshots kept (which change no update)."""
    preset = {k: v for k, v in train["preset"].items() if k != "update_threads"}
    return {k: v for k, v in train.items() if k != "snapshot_every"} | {"steps": 0,
                                                                         "preset": preset}


#: Preset fields that TrainConfig overrides and records beside the preset.
_OVERRIDDEN = ("num_envs", "num_workers", "checkpoint_every", "update_threads")


def _pinned_seed_limit(robot: str, cluttered: bool) -> int:
    """gamma.sim.episodes.training_seed_limit of the package's v1 pool alone: what a run that
    did not record its pool drew from."""
    kind = "cluttered" if cluttered else "noncluttered"
    return training_pool_size(robot, kind, "v1", pinned=True) or TRAIN_SEED_LIMIT


def recorded_run(out: str | Path) -> dict | None:
    """The training configuration a run folder records, or None when it holds none: its
    checkpoint's (which a resume with a larger budget rewrites), else ``config.json``'s
    (written when the run began)."""
    ckpt, path = Path(out) / CHECKPOINT, Path(out) / "config.json"
    try:
        if ckpt.is_file():
            return torch.load(ckpt, map_location="cpu", weights_only=True)["config"]["train"]
        if path.is_file():
            return json.loads(path.read_text())["train"]
    except Exception as err:  # torch raises pickle, zip and runtime errors alike
        raise ValueError(f"{ckpt if ckpt.is_file() else path}: not a run's configuration "
                         f"({type(err).__name__})") from None
    return None


def preset_name(recorded: dict) -> str | None:
    """The name in PRESETS of a recorded preset (``recorded_run(out)["preset"]``: its values,
    the overrides TrainConfig records beside it aside), or None for a preset of its own."""
    want = {k: v for k, v in completed_preset(recorded).items() if k not in _OVERRIDDEN}
    for name, preset in PRESETS.items():
        if {k: v for k, v in _plain(preset).items() if k not in _OVERRIDDEN} == want:
            return name
    return None


def _atomic_pickle(obj, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(obj, fh, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)


def _load_env_state(path: Path, updates: int) -> dict | None:
    """The environments' state saved with the checkpoint of ``updates`` updates, or None
    when there is none for it (a checkpoint written without it, or before a warm start's PPO
    began). The file is this run's own output (pickle: load run folders you trust)."""
    if not path.exists():
        return None
    with open(path, "rb") as fh:
        state = pickle.load(fh)
    return state if state.get("updates") == updates else None


def _plain(x):
    """JSON-able copy of a config (tuples to lists, dataclasses to dicts)."""
    def default(o):
        return asdict(o) if hasattr(o, "__dataclass_fields__") else str(o)

    return json.loads(json.dumps(x, default=default))


def make_agent(env: GammaVecEnv, preset: TrainPreset, device: str, total_steps: int,
               out: Path | None):
    """skrl's PPO agent with the ActorCritic for ``env`` (model shared by both roles)."""
    from skrl.agents.torch import ExperimentCfg
    from skrl.agents.torch.ppo import PPO, PPO_CFG
    from skrl.memories.torch import RandomMemory
    from skrl.resources.preprocessors.torch import RunningStandardScaler

    ppo = preset.ppo
    model = ActorCritic(env.single_observation_space, env.single_action_space, device,
                        preset.policy)
    cfg = PPO_CFG(
        rollouts=ppo.rollouts, learning_epochs=ppo.learning_epochs,
        mini_batches=ppo.mini_batches, discount_factor=ppo.discount_factor,
        gae_lambda=ppo.gae_lambda, learning_rate=ppo.learning_rate, ratio_clip=ppo.ratio_clip,
        value_clip=ppo.value_clip, value_loss_scale=ppo.value_loss_scale,
        entropy_loss_scale=ppo.entropy_loss_scale, grad_norm_clip=ppo.grad_norm_clip,
        kl_threshold=ppo.kl_threshold,
        time_limit_bootstrap=ppo.time_limit_bootstrap,
        observation_preprocessor=RunningStandardScaler if ppo.normalize_observations else None,
        observation_preprocessor_kwargs={"size": env.single_observation_space,
                                         "device": device},
        value_preprocessor=RunningStandardScaler if ppo.normalize_values else None,
        value_preprocessor_kwargs={"size": 1, "device": device},
        # the scalars are written by ``train`` after each update (write_tracking_data), at
        # the env step count; a positive interval makes skrl open its writer
        experiment=ExperimentCfg(directory=str(out) if out else "",
                                 experiment_name="tb",
                                 write_interval=_NEVER if out else 0,
                                 checkpoint_interval=0))
    memory = RandomMemory(memory_size=ppo.rollouts, num_envs=env.num_envs, device=device)
    agent = PPO(models={"policy": model, "value": model}, memory=memory,
                observation_space=env.single_observation_space,
                action_space=env.single_action_space, device=device, cfg=cfg)
    agent.init(trainer_cfg=None)
    agent.enable_training_mode(True)
    return agent, model


def _truncate_log(path: Path, updates: int) -> None:
    """Keep the log rows of updates 1..``updates`` (those the checkpoint holds): the rows a
    killed run wrote after its last checkpoint are run again on resume, not kept twice."""
    if not path.exists():
        return
    rows = []
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:  # a line cut short by the kill
            continue
        if row.get("update", 0) <= updates:
            rows.append(line)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(r + "\n" for r in rows))
    os.replace(tmp, path)


def _approx_kl(agent, model, n: int = 512) -> float:
    """Approximate KL between the policy that collected the last rollout and the updated one,
    on up to ``n`` of its samples (skrl logs none without a KL-adaptive schedule)."""
    mem = agent.memory
    obs = mem.get_tensor_by_name("observations").reshape(-1, mem.get_tensor_by_name(
        "observations").shape[-1])
    act = mem.get_tensor_by_name("actions").reshape(obs.shape[0], -1)
    old = mem.get_tensor_by_name("log_prob").reshape(-1, 1)
    idx = torch.randperm(obs.shape[0], generator=torch.Generator().manual_seed(0))[:n]
    scaler = agent.checkpoint_modules.get("observation_preprocessor")
    x = obs[idx] if scaler is None else scaler(obs[idx])
    with torch.no_grad():
        inputs = {"observations": x, "taken_actions": act[idx]}
        _, out = model.act(inputs, role="policy")
        ratio = out["log_prob"] - old[idx]
        return float(((torch.exp(ratio) - 1) - ratio).mean())


def _state(agent) -> dict:
    return {name: m.state_dict() for name, m in agent.checkpoint_modules.items()
            if m is not None and name != "value"}


def _load_state(agent, state: dict) -> None:
    for name, sd in state.items():
        agent.checkpoint_modules[name].load_state_dict(sd)


def device_problem(device: str) -> str | None:
    """Why torch cannot run on ``device`` (one line), or None when it can."""
    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError) as err:
        return f"{device!r} is not a torch device ({str(err).splitlines()[0]})"
    if parsed.type == "cuda" and not torch.cuda.is_available():
        return (f"{device!r}: this torch ({torch.__version__}) sees no CUDA device "
                f"(a CPU build, or no GPU here)")
    if parsed.type == "cuda" and (parsed.index or 0) >= torch.cuda.device_count():
        return f"{device!r}: this machine has {torch.cuda.device_count()} CUDA device(s)"
    if parsed.type not in ("cpu", "cuda"):
        return f"{device!r}: expected cpu or cuda[:N]"
    return None


def train(config: TrainConfig, resume: bool = False, progress: bool = True,
          max_updates: int | None = None) -> dict:
    """Run (or resume) a training run; returns the last log row.

    Args:
        config: TrainConfig.
        resume: continue from ``out/checkpoint.pt`` (its configuration must match).
        progress: show a progress bar (steps, steps/s, GraspSR of recent episodes).
        max_updates: stop after this many updates in total (for tests), checkpoint included.
    """
    from tqdm import tqdm

    preset = config.train_preset
    out = Path(config.out)
    problem = device_problem(config.device)
    if problem is not None:
        raise ValueError(f"device: {problem}")
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"out: {out} is a file, not a run folder")
    torch.set_num_threads(preset.torch_threads)
    # the training pool the episodes are drawn from (a user's extension of the pinned one,
    # gamma sets build --train, changes the draws: a run resumes only on the pool it began on)
    pool = training_seed_limit(config.robot, config.cluttered, config.training_pool)
    init = _init_record(config.init_policy)
    cfg_dict = _plain({"train": asdict(config) | {"preset": _plain(preset),
                                                  "training_pool": pool} | init,
                       "env": asdict(config.env_config()),
                       "versions": {"torch": torch.__version__}})
    ckpt_path = out / CHECKPOINT
    if resume:
        if not ckpt_path.exists():
            raise FileNotFoundError(f"resume: no {ckpt_path}")
        ckpt = torch.load(ckpt_path, map_location=config.device, weights_only=True)
        saved = dict(ckpt["config"]["train"])
        # preset fields a checkpoint written before they existed ran at these values
        saved["preset"] = completed_preset(saved["preset"])
        # a run saved before the pool was recorded drew from the pinned pool
        saved.setdefault("training_pool", _pinned_seed_limit(config.robot, config.cluttered))
        differ = sorted(k for k in set(saved) | set(cfg_dict["train"])
                        if _identity(saved).get(k) != _identity(cfg_dict["train"]).get(k))
        if differ:
            raise ValueError(f"resume: {ckpt_path} was written by another configuration "
                             f"(it differs in {', '.join(differ)})")
        # the update's thread count is how the run executes, not what it is: the resumed run
        # keeps the one it ran with (so that it repeats the uninterrupted run)
        threads = saved["preset"]["update_threads"]
        preset = replace(preset, update_threads=threads)
        cfg_dict["train"]["preset"]["update_threads"] = threads
        _truncate_log(out / LOG, ckpt["updates"])
    else:
        if ckpt_path.exists():
            raise FileExistsError(f"out: {out} holds a run already; pass resume=True (--resume)"
                                  " or choose another folder")
        ckpt = None
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.json").write_text(json.dumps(cfg_dict, indent=2) + "\n")
        (out / LOG).write_text("")
        (out / WARM_START_LOG).unlink(missing_ok=True)
    prepare(progress, workers=max(1, preset.num_workers),
            annotate=config.steps >= EAGER_ANNOTATION_STEPS)
    torch.manual_seed(config.seed)
    env = GammaVecEnv(config.env_config(), config.device)
    agent, model = make_agent(env, preset, config.device, config.steps, out)
    rollouts, E = preset.ppo.rollouts, env.num_envs
    updates = env_steps = 0
    wall = 0.0
    warm = preset.warm_start if config.init_policy is None else None
    if config.init_policy is not None:  # a fine-tune: its critic fit's steps
        warm_steps = math.ceil(config.init_critic_steps / E) * E
    else:
        warm_steps = warm.env_steps(E) if warm is not None else 0
    if ckpt is not None:
        _load_state(agent, ckpt["modules"])
        updates, env_steps, wall = ckpt["updates"], ckpt["env_steps"], ckpt["wall_seconds"]
        torch.set_rng_state(ckpt["torch_rng"])
    elif warm is not None or config.init_policy is not None:
        t0 = time.perf_counter()
        if config.init_policy is not None:  # a fine-tune: the file's network is the start
            _load_policy_file(agent, model, config.init_policy, config.device)
            if config.init_critic_steps > 0:
                fit_critic(env, agent, model, config.init_critic_steps, seed=config.seed,
                           log_path=out / WARM_START_LOG, progress=progress,
                           fit_threads=preset.update_threads)
        else:
            warm_start(env, agent, model, warm, seed=config.seed,
                       log_path=out / WARM_START_LOG, progress=progress,
                       fit_threads=preset.update_threads)
        env_steps, wall = warm_steps, time.perf_counter() - t0
        _atomic_save({"modules": _state(agent), "updates": 0, "env_steps": env_steps,
                      "wall_seconds": wall, "torch_rng": torch.get_rng_state(),
                      "config": cfg_dict}, ckpt_path)
        save_policy(agent, model, cfg_dict, out / POLICY)
        # kept, to compare: gamma select measures it beside the PPO policies
        save_policy(agent, model, cfg_dict, out / WARM_START_POLICY, env_steps)
    # a new agent starts at an update boundary, as every run and every resume does
    total_updates = math.ceil(max(config.steps - warm_steps, 0) / (rollouts * E))
    if max_updates is not None:
        total_updates = min(total_updates, max_updates)
    rollout = Rollout(env)
    env_state = _load_env_state(out / ENV_STATE, updates) if ckpt is not None else None
    if env_state is not None:  # the episodes in flight at the checkpoint carry on
        rollout.set_state(env_state)
    else:
        env.env.set_steps_taken(env_steps // E)  # a start curriculum's clock
        rollout.reset(seed=derive_seed(config.seed, updates))
        if ckpt is not None and updates > 0:  # resumed without them: their episodes are cut
            rollout.stats.cut_episodes = E
    stats = rollout.stats
    bar = tqdm(total=warm_steps + total_updates * rollouts * E, initial=env_steps, unit="step",
               disable=not progress, desc=f"train {config.method} {config.robot}")
    log = open(out / LOG, "a")
    row: dict = {}
    try:
        while updates < total_updates:
            t0 = time.perf_counter()
            t_env = 0.0
            for k in range(rollouts):
                t = updates * rollouts + k
                T = total_updates * rollouts
                flat = flatten_tensorized_space(rollout.obs)
                with torch.no_grad():
                    actions, _ = agent.act(flat, None, timestep=t, timesteps=T)
                te = time.perf_counter()
                step = rollout.step(actions)
                t_env += time.perf_counter() - te
                with torch.no_grad():
                    agent.record_transition(
                        observations=flat, states=None, actions=actions,
                        rewards=step.reward.reshape(-1, 1),
                        next_observations=flatten_tensorized_space(step.bootstrap_obs),
                        next_states=None, terminated=step.terminated.reshape(-1, 1),
                        truncated=step.truncated.reshape(-1, 1), infos=step.info, timestep=t,
                        timesteps=T)
                tu = time.perf_counter()
                if k == rollouts - 1:  # the update: the workers wait meanwhile
                    torch.set_num_threads(preset.update_threads)
                agent.post_interaction(timestep=t, timesteps=T)  # PPO update after a rollout
                torch.set_num_threads(preset.torch_threads)
            t_update = time.perf_counter() - tu
            kl = _approx_kl(agent, model)
            updates += 1
            env_steps += rollouts * E
            elapsed = time.perf_counter() - t0
            wall += elapsed
            row = {"update": updates, "env_steps": env_steps, "wall_seconds": round(wall, 2),
                   "steps_per_second": rollouts * E / elapsed,
                   "env_seconds": t_env, "update_seconds": t_update, "approx_kl": kl,
                   **stats.row()}
            if preset.start_curriculum is not None:  # the range of the episodes begun next
                span = preset.start_curriculum.distance_range(env_steps)
                row["start_distance"] = list(span or preset.start_curriculum.FAR)
            tracked = agent.tracking_data
            for k in ("Loss / Policy loss", "Loss / Value loss", "Loss / Entropy loss",
                      "Policy / Standard deviation"):
                if tracked.get(k):
                    row[k.split(" / ")[1].lower().replace(" ", "_")] = float(tracked[k][-1])
            if agent.write_interval > 0:  # skrl's scalars of the update, then ours
                agent.write_tracking_data(timestep=env_steps, timesteps=T)
                for k, v in row.items():
                    if isinstance(v, (int, float)) and v is not None:
                        agent.writer.add_scalar(tag=f"gamma/{k}", value=float(v),
                                                timestep=env_steps)
            else:
                tracked.clear()
            log.write(json.dumps(row) + "\n")
            log.flush()
            if not all(math.isfinite(row.get(k, 0.0)) for k in ("policy_loss", "value_loss")):
                raise RuntimeError(f"training diverged at update {updates} (non-finite loss); "
                                   f"the last checkpoint, {ckpt_path}, is from before it")
            stats.clear()
            bar.update(rollouts * E)
            bar.set_postfix(sps=f"{row['steps_per_second']:.0f}",
                            grasp_sr=row["grasp_sr"] if row["grasp_sr"] is not None else "-")
            if updates % preset.checkpoint_every == 0 or updates == total_updates:
                # the environments first: a checkpoint is only used with its own env state
                _atomic_pickle({"updates": updates, **rollout.get_state()}, out / ENV_STATE)
                _atomic_save({"modules": _state(agent), "updates": updates,
                              "env_steps": env_steps, "wall_seconds": wall,
                              "torch_rng": torch.get_rng_state(), "config": cfg_dict}, ckpt_path)
                save_policy(agent, model, cfg_dict, out / POLICY)
            if config.snapshot_every is not None and updates % config.snapshot_every == 0:
                (out / SNAPSHOTS).mkdir(exist_ok=True)
                save_policy(agent, model, cfg_dict, snapshot_path(out, env_steps))
    finally:
        log.close()
        bar.close()
        env.close()
    return row


def prepare(progress: bool = True, workers: int = 1, annotate: bool = True) -> None:
    """What would otherwise stall the first rollouts: the grasp annotations of the object pool
    (``annotate``: computed once, on ``workers`` processes, with a progress bar, into the
    on-disk cache) and the fusion kernels (compiled here into numba's on-disk cache, which the
    env workers then load)."""
    from gamma.fusion import BatchedGraspFusion, FusionConfig
    from gamma.geometry.rotations import random_quaternions
    from gamma.sim.tasks.grasps import annotate_pool

    if annotate:
        annotate_pool(workers=workers, progress=progress, missing_only=True)
    rng = np.random.default_rng(0)
    maps = BatchedGraspFusion(FusionConfig(), np.zeros((1, 3)))
    for _ in range(3):
        maps.update_arrays(np.zeros(8, dtype=np.int64), random_quaternions(8, rng),
                           rng.normal(0, 0.01, (8, 3)), np.full(8, 0.5))
    maps.summary()
    maps.distance_to_grasps(random_quaternions(1, rng), np.zeros((1, 3)))


def _init_record(path: str | None) -> dict:
    """What a run started from a policy file records of it: its SHA-256 (none without)."""
    if path is None:
        return {}
    return {"init_policy_sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest()}


def _load_policy_file(agent, model, path: str, device: str) -> None:
    """Load a policy file's network weights and observation scaler into a new agent."""
    saved = torch.load(path, map_location=device, weights_only=True)
    scaler = agent.checkpoint_modules.get("observation_preprocessor")
    if (scaler is None) != (saved.get("observation_scaler") is None):
        raise ValueError(f"init_policy: {path} and the preset differ in the observation "
                         f"scaler")
    try:
        model.load_state_dict(saved["model"])
        if scaler is not None:
            scaler.load_state_dict(saved["observation_scaler"])
    except RuntimeError as err:
        raise ValueError(f"init_policy: {path} holds another network or observation than "
                         f"the preset's ({str(err).splitlines()[-1].strip()})") from None


def save_policy(agent, model, cfg_dict: dict, path: Path, env_steps: int | None = None) -> None:
    """What evaluation loads: network weights, the observation scaler and the configuration
    (and the env steps the policy was trained for, where given)."""
    scaler = agent.checkpoint_modules.get("observation_preprocessor")
    _atomic_save({"model": model.state_dict(),
                  "observation_scaler": None if scaler is None else scaler.state_dict(),
                  "config": cfg_dict} | ({} if env_steps is None else {"env_steps": env_steps}),
                 path)


__all__ = ["TrainConfig", "make_agent", "save_policy", "snapshot_path", "snapshots", "train"]
