"""The learning environment: simulator + graspability pipeline + reward, batched, torch out.

``GammaVecEnv`` runs E PickSims in worker processes (gamma.sim.vector.BatchedPickEnv) and,
inside the same workers, each environment's graspability pipeline (gamma.pipeline: gripper
depth -> RoI -> oracle detector every 10 steps -> fusion or latest-only -> the 128 grasp rows
of Eq. (4), or the reachability rows of Eq. (5)); the parent turns the per-step summaries into
the reward terms with gamma.rewards and returns torch tensors.

Gymnasium ``VectorEnv`` conventions, autoreset mode ``SAME_STEP``: when environment i ends
(grasp call or step limit) ``step`` returns the ended episode's reward and flags at index i
and the *next* episode's first observation in ``obs``; the ended episode's last observation
is ``info["final_obs"]`` (same keys, rows valid where ``info["_final_obs"]``).
``terminated`` is the grasp call, ``truncated`` the step limit (``info["time_out"]``, for
bootstrapping).

Observation (one environment; ``single_observation_space``), float32:
- ``"grasps"`` (K, 10): the graspability rows ``[position (3), 6D rotation (6), score]`` in
  the gripper frame (metres), reachability rows when nothing is valid; absent for methods
  without a grasp state (``LearningEnvConfig.grasp_state == "none"``);
- ``"depth"`` (2, H, W): head and gripper z-depth, metres (0: no return); only when
  ``use_depth``;
- ``"state"`` (n_arm + 17,), gamma.rl.state: arm joints (rad), p_goal in the base frame (3)
  and in the grasp frame (3), the grasp frame's position (3) and 6D rotation (6) in the base
  frame, t / t_max, and 1.0 when the grasp rows are reachability rows (no valid grasp); with
  ``nearest_grasp_state`` 11 more: the grasp row nearest to the gripper
  (gamma.rl.state.nearest_grasp: position (3) and 6D rotation (6) in the gripper frame, of the
  twin pose closer to the gripper's, its distance in m and angle in rad), p_goal with the
  identity rotation when the rows are reachability rows.

What a policy reads is what its robot observes (depth, joints, the target's known location,
the perception pipeline's output); the oracle detector that stands in for a learned detector
reads the target's annotations, as in every table of the evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode

from gamma.grasps import GraspSet
from gamma.pipeline import GraspabilityPipeline, PipelineConfig
from gamma.rewards import RewardConfig, goal_distance_reward, observe_to_grasp_reward, task_reward
from gamma.rl.contract import GraspStateKind, PolicyIO, grasp_state_kind
from gamma.rl.state import STATE_FIELDS
from gamma.seeding import derive_seed, stream_seed
from gamma.sim.control import ARM_CONTROLS, EndEffectorConfig
from gamma.sim.curriculum import StartCurriculum
from gamma.sim.robots import get_robot
from gamma.sim.tasks.pick import PickConfig
from gamma.sim.vector import BatchedPickEnv

#: The grasp-state kinds' names (gamma.rl.contract.GraspStateKind).
GRASP_STATES = tuple(k.value for k in GraspStateKind)
_EMPTY = GraspSet.empty()
REWARDS = ("observe_to_grasp", "goal_distance")
#: The detectors a learning environment runs (``LearningEnvConfig.perception``).
PERCEPTIONS = ("oracle", "standin")


@dataclass(frozen=True)
class LearningEnvConfig:
    """What one learning environment batch runs.

    Attributes:
        robot: ``"fetch"`` or ``"b1z1"``.
        cluttered: training episode kind (gamma.sim.episodes training pools, v1).
        num_envs: E.
        num_workers: worker processes (0: in the calling process).
        seed: base seed of the episode draws, the detector noise and the state sampling.
        pick: task settings (kinematic by default; the robot's step limit).
        pipeline: the graspability pipeline (its ``use_fusion`` follows ``grasp_state``).
        grasp_state: ``"fused"`` (GAMMA), ``"latest"`` (the latest detector call only, the
            paper's ablation), ``"reach"`` (reachability rows of Eq. (5) only, ReachMM) or
            ``"none"`` (no grasp rows, the Habitat baseline).
        use_depth: put the head and gripper depth images in the observation.
        reward: ``"observe_to_grasp"`` (Eq. (6)-(8) on the pipeline's G and D_gg) or
            ``"goal_distance"`` (approach to p_goal, for the baselines without grasp state);
            both add r_success and r_slack (gamma.rewards.task_reward).
        reward_config: weights of the terms.
        goal_distance_weight: factor of the ``goal_distance`` reward, per metre.
        arm_control: what the arm part of the action is: ``"joint"`` (n_arm joint
            increments, the paper's) or ``"ee"`` (a 6-D end-effector twist in the grasp frame,
            turned into joint increments by gamma.sim.control.EndEffectorController on the
            robot's own kinematics).
        end_effector: scales of the ``"ee"`` twist.
        nearest_grasp_state: append the nearest grasp row (gamma.rl.state.nearest_grasp) to
            the state.
        start_curriculum: training episodes that start nearer the target at first
            (gamma.sim.curriculum.StartCurriculum), or None (the benchmark's 1-2.5 m).
        perception: the pipeline's detector in every environment: ``"oracle"`` (the in-loop
            oracle, gamma.perception.oracle.in_loop_oracle) or ``"standin"`` (the stand-in
            calibrated to the built-in detector, gamma.perception.standin); both privileged
            (they read the target's annotation), both fed the policy's gripper image.
        training_pool: the episodes are drawn from the first this many seeds of the pinned
            training pool (None: all of it; gamma.sim.episodes.training_seed_limit).
    """

    robot: str = "fetch"
    cluttered: bool = False
    num_envs: int = 16
    num_workers: int = 2
    seed: int = 0
    pick: PickConfig = field(default_factory=PickConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    grasp_state: GraspStateKind = GraspStateKind.FUSED
    use_depth: bool = True
    reward: Literal["observe_to_grasp", "goal_distance"] = "observe_to_grasp"
    reward_config: RewardConfig = field(default_factory=RewardConfig)
    goal_distance_weight: float = 5.0
    arm_control: Literal["joint", "ee"] = "joint"
    end_effector: EndEffectorConfig = field(default_factory=EndEffectorConfig)
    nearest_grasp_state: bool = False
    start_curriculum: StartCurriculum | None = None
    perception: Literal["oracle", "standin"] = "oracle"
    training_pool: int | None = None

    def __post_init__(self):
        get_robot(self.robot)
        if self.perception not in PERCEPTIONS:
            raise ValueError(f"perception: expected one of {PERCEPTIONS}, got "
                             f"{self.perception!r}")
        if self.arm_control not in ARM_CONTROLS:
            raise ValueError(f"arm_control: expected one of {ARM_CONTROLS}, got "
                             f"{self.arm_control!r}")
        object.__setattr__(self, "grasp_state", grasp_state_kind(self.grasp_state))
        if self.reward not in REWARDS:
            raise ValueError(f"reward: expected one of {REWARDS}, got {self.reward!r}")
        if self.reward == "observe_to_grasp" and not self.grasp_state.uses_map:
            raise ValueError("reward: the observe-to-grasp reward needs fused or latest grasps")
        if self.num_envs < 1 or self.num_workers < 0:
            raise ValueError("num_envs: must be >= 1; num_workers: must be >= 0")
        if self.pick.mode != "kinematic":
            raise ValueError("pick.mode: learning runs in kinematic mode")

    @property
    def max_steps(self) -> int:
        """The episode step limit."""
        return self.pick.max_steps or get_robot(self.robot).episode_steps

    @property
    def pipeline_config(self) -> PipelineConfig:
        """The pipeline with fusion on or off as ``grasp_state`` says."""
        return replace(self.pipeline, use_fusion=self.grasp_state.use_fusion)


def episode_seed(seed: int, env: int, episode: int) -> int:
    """The seed of the detector noise and the row sampling of an episode (scene seed
    ``episode``) in environment ``env`` of a learning environment seeded ``seed``: set by the
    episode, not by what came before it."""
    return stream_seed(seed, env, episode)


def _ee_to_goal(obs: dict) -> float:
    return float(np.linalg.norm(np.asarray(obs["goal_gripper"], dtype=np.float64)))


class GraspabilityExtension:
    """The per-environment pipeline and policy observation, run inside BatchedPickEnv's
    workers (gamma.sim.vector.WorkerExtension)."""

    def __init__(self, config: LearningEnvConfig):
        self.config = config
        c, K = config, config.pipeline.state.n_grasps
        h, w = c.pick.depth.height, c.pick.depth.width
        n = PolicyIO.of_env(c).state_size
        self.fields = {
            "x_grasps": ((K, 10), np.float32), "x_state": ((n,), np.float32),
            "x_final_grasps": ((K, 10), np.float32), "x_final_state": ((n,), np.float32),
            "x_final_depth": ((2, h, w), np.float32),
            # the step's transition: graspability, D_gg and D_ee after and before it
            "x_g": ((), np.float64), "x_g_prev": ((), np.float64),
            "x_dgg": ((), np.float64), "x_dgg_prev": ((), np.float64),
            "x_ee": ((), np.float64), "x_ee_prev": ((), np.float64),
            "x_n_valid": ((), np.float64),
        }
        # the batch's action width: a twist policy's actions are converted in the workers
        self.action_dim = (PolicyIO.of_env(c).action_space.shape[0] if c.arm_control == "ee"
                           else None)

    def start(self, lo, hi, sims, views, seed):
        return _ExtensionWorker(self.config, lo, hi, sims, views, seed)


class _ExtensionWorker:
    """The graspability pipeline of a worker's environments, batched: one pipeline (or one
    reachability encoder) for all of them, environment lo + j at index j."""

    def __init__(self, config: LearningEnvConfig, lo, hi, sims, views, seed):
        from gamma.encoding.graspability_state import GraspStateEncoder

        self.c, self.lo, self.sims, self.v, self.seed = config, lo, sims, views, seed
        self.io = PolicyIO.of_env(config)
        n = hi - lo
        self.pipe = self.reach = None  # the pipeline, or the reachability rows alone
        if config.grasp_state.uses_map:
            self.pipe = GraspabilityPipeline([_NoDetector()] * n, n, config.pipeline_config,
                                             derive_seed(seed, lo))
        else:
            self.reach = GraspStateEncoder(config.pipeline.state, n, derive_seed(seed, lo))
        self.prev = [(0.0, np.inf, 0.0)] * n  # (G, D_gg, D_ee) after the last step
        self.controller = self.io.controller()
        self._schedule_gripper_images()

    def _schedule_gripper_images(self) -> None:
        """Render the gripper camera only for the steps that read it: every step for a policy
        with depth input, else the detector's steps (none for a reachability or no grasp
        state); about a fifth of a step's time without depth input."""
        if self.c.use_depth:
            return
        detects = (self.pipe.detects_next() if self.pipe is not None
                   else np.zeros(len(self.sims), bool))
        for sim, flag in zip(self.sims, detects.tolist()):
            sim.render_gripper = flag

    def get_state(self) -> dict:
        """What the worker keeps between steps: the pipeline (maps, samplers, detectors with
        their generators) or the reachability encoder, and the last step's (G, D_gg, D_ee)."""
        return {"pipe": self.pipe, "reach": self.reach, "prev": list(self.prev)}

    def set_state(self, state: dict) -> None:
        """Continue from ``get_state``."""
        self.pipe, self.reach, self.prev = state["pipe"], state["reach"], list(state["prev"])

    def _states(self, obs: list[dict], steps, rows: np.ndarray, reach: np.ndarray):
        """(n, D) ``"state"`` of the observations ``obs`` (gamma.rl.contract.PolicyIO.state)."""
        return self.io.state({k: np.stack([o[k] for o in obs]) for k in STATE_FIELDS}, steps,
                             rows, reach)

    def before_step(self, actions: np.ndarray) -> np.ndarray:
        """The PickSim actions (n, A_sim) of the worker's environments from the batch's
        ``actions`` (n, A): twists -> joint increments at the observed joints
        (``arm_control="ee"``)."""
        if self.controller is None:
            return actions
        # the joints as the robot reports them (the observation's, float32), as in evaluation
        joints = self.v["arm_joints"][self.lo:self.lo + len(self.sims)]
        return self.controller.joint_actions(actions, joints)

    def _process(self, js: list[int], obs: list[dict]):
        """Pipeline step of the environments lo + js on their observations ``obs``: (rows
        (n, K, 10), reachability (n,), G (n,), D_gg (n,), n_valid (n,))."""
        n = len(js)
        if self.pipe is None:  # reachability rows only, or no grasp state at all
            grips = np.stack([o["gripper_pose"] for o in obs]).astype(np.float64)
            rows, _ = self.reach.encode_many(js, [_EMPTY] * n, [0] * n, grips)
            return rows, np.ones(n, bool), np.zeros(n), np.full(n, np.inf), np.zeros(n, int)
        out = self.pipe.step(np.stack([o["gripper_depth"] for o in obs]),
                             np.stack([o["gripper_intrinsics"] for o in obs]),
                             np.stack([o["gripper_camera_pose"] for o in obs]),
                             np.stack([o["gripper_pose"] for o in obs]), env_ids=js)
        g = (out.mean_score_sum if self.c.reward_config.graspability == "mean_score_sum"
             else out.score_sum)
        return out.state, out.reachability, g, out.dgg, out.n_valid

    def after_reset(self, js: list[int], obs: list[dict]) -> None:
        goals, seeds = [], []
        for j, o in zip(js, obs):
            e, sim = self.lo + j, self.sims[j]
            goal = np.asarray(o["goal_world"], dtype=np.float64)
            seed = episode_seed(self.seed, e, sim.episode.seed)
            if self.pipe is not None:
                self.pipe.detectors[j] = self._detector(sim, seed)
            else:
                self.reach.reset(j, goal, seed)
            goals.append(goal)
            seeds.append(seed)
        if self.pipe is not None:
            self.pipe.reset(js, np.stack(goals), seeds)
        rows, reach, g, dgg, _ = self._process(js, obs)
        states = self._states(obs, np.zeros(len(js)), rows, reach)
        e = self.lo + np.asarray(js)
        self.v["x_grasps"][e] = rows
        self.v["x_state"][e] = states
        for k, (j, o) in enumerate(zip(js, obs)):
            self.prev[j] = (float(g[k]), float(dgg[k]), _ee_to_goal(o))
        self._schedule_gripper_images()

    def _detector(self, sim, seed: int):
        """The episode's detector (``LearningEnvConfig.perception``) on its target's
        annotation."""
        from gamma.sim.tasks.grasps import privileged_detector

        if sim.feasible_grasps() is None:
            return _NoDetector()
        return privileged_detector(self.c.perception, sim, seed)

    def after_step(self, js: list[int], obs: list[dict], infos: list[dict],
                   dones: list[bool]) -> None:
        v = self.v
        rows, reach, g, dgg, n_valid = self._process(js, obs)
        states = self._states(obs, [info["steps"] for info in infos], rows, reach)
        e = self.lo + np.asarray(js)
        done = np.asarray(dones, dtype=bool)
        ee = np.array([_ee_to_goal(o) for o in obs])
        prev = np.array([self.prev[j] for j in js])
        v["x_g_prev"][e], v["x_dgg_prev"][e], v["x_ee_prev"][e] = prev.T
        v["x_g"][e], v["x_dgg"][e], v["x_ee"][e] = g, dgg, ee
        v["x_n_valid"][e] = n_valid
        for k, j in enumerate(js):
            self.prev[j] = (float(g[k]), float(dgg[k]), float(ee[k]))
        live = e[~done]
        v["x_grasps"][live] = rows[~done]
        v["x_state"][live] = states[~done]
        for k in np.flatnonzero(done):
            v["x_final_grasps"][e[k]] = rows[k]
            v["x_final_state"][e[k]] = states[k]
            v["x_final_depth"][e[k], 0] = obs[k]["head_depth"]
            v["x_final_depth"][e[k], 1] = obs[k]["gripper_depth"]
        self._schedule_gripper_images()


class _NoDetector:
    """A detector that finds nothing (before an episode's oracle is set, or without
    annotations)."""

    def detect(self, points, camera_pose, *, scene_points=None):
        return _EMPTY


class GammaVecEnv(gym.vector.VectorEnv):
    """E learning environments; see the module docstring for observations and autoreset.

    Args:
        config: LearningEnvConfig.
        device: torch device of the returned tensors.

    Attributes:
        num_envs, single_observation_space (Dict), single_action_space (Box in [-1, 1]),
        observation_space, action_space (batched), max_steps.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012 (gymnasium API)

    def __init__(self, config: LearningEnvConfig | None = None, device: str = "cpu"):
        self.config = c = config or LearningEnvConfig()
        self.device = torch.device(device)
        self.num_envs = c.num_envs
        self.max_steps = c.max_steps
        self.io = PolicyIO.of_env(c)
        self.single_observation_space = self.io.observation_space
        self.single_action_space = self.io.action_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              c.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, c.num_envs)
        self.env = BatchedPickEnv(c.num_envs, c.robot, c.cluttered, c.pick, c.num_workers,
                                  c.seed, extension=GraspabilityExtension(c),
                                  start_curriculum=c.start_curriculum,
                                  training_pool=c.training_pool)
        self.x = self.env.extra

    def _obs(self, final: bool = False) -> dict[str, torch.Tensor]:
        x, io = self.x, self.io
        depth = None
        if io.use_depth:
            depth = x["x_final_depth"] if final else io.depth(self.env.obs)
        out = io.assemble(x["x_final_grasps" if final else "x_grasps"] if io.grasp_state.has_rows
                          else None, depth, x["x_final_state" if final else "x_state"])
        return {k: torch.as_tensor(np.array(a), device=self.device) for k, a in out.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start new episodes in every environment; ``seed`` reseeds their episode draws
        (environment i draws from (seed, i)). Returns (obs, info)."""
        self.env.reset(seed=seed)
        return self._obs(), {}

    def step(self, actions):
        """Step all environments with (E, A) actions in [-1, 1] (tensor or array): base
        velocity (3), the arm part (``arm_control``: n_arm joint increments or a 6-D twist),
        the gripper switch.

        Returns:
            obs: dict of (E, ...) tensors (next episodes' first observations where done).
            reward: (E,) float32 tensor, the weighted total.
            terminated: (E,) bool tensor (grasp call).
            truncated: (E,) bool tensor (step limit).
            info: ``terms`` (dict of (E,) float64 arrays: every reward term),
                ``final_obs`` / ``_final_obs``, ``time_out`` (E,) bool, and the episode
                statistics of gamma.sim.vector.INFO_KEYS as (E,) arrays (flags of ended
                episodes: ``grasp_success``, ``gaze_success``, ``grasp_called``), ``n_valid``.
        """
        a = actions.detach().cpu().numpy() if torch.is_tensor(actions) else np.asarray(actions)
        # (an end-effector twist becomes joint increments in the workers, beside each sim)
        _, _, term, trunc, info = self.env.step(a)
        terms = self.reward_terms(info, term)
        done = term | trunc
        out_info = dict(info)
        out_info["terms"] = terms
        out_info["time_out"] = trunc.copy()
        out_info["n_valid"] = self.x["x_n_valid"].copy()
        out_info["_final_obs"] = done
        out_info["final_obs"] = self._obs(final=True)
        return (self._obs(), torch.as_tensor(terms["total"], dtype=torch.float32,
                                             device=self.device),
                torch.as_tensor(term, device=self.device),
                torch.as_tensor(trunc, device=self.device), out_info)

    def reward_terms(self, info: dict, terminated: np.ndarray) -> dict[str, np.ndarray]:
        """Every reward term of the step (E,) and the weighted ``total``."""
        c, x = self.config, self.x
        called = terminated.astype(bool)
        success = info["grasp_success"] > 0.5
        if c.reward == "observe_to_grasp":
            t = observe_to_grasp_reward(
                graspability=x["x_g"], graspability_prev=x["x_g_prev"], dgg=x["x_dgg"],
                dgg_prev=x["x_dgg_prev"], step=info["steps"], ee_to_goal=x["x_ee"],
                ee_to_goal_prev=x["x_ee_prev"],
                grasp_called=called, contact_force=np.nan_to_num(info["contact_force"]),
                grasp_success=success, config=replace(c.reward_config, t_max=self.max_steps))
            terms = {k: np.asarray(val, dtype=np.float64) for k, val in t.as_dict().items()}
            terms["r_o2g_weighted"] = c.reward_config.o2g_weight * terms["r_o2g"]
            return terms
        # the grasp call happens before the step's motion: D_ee of the call is x_ee_prev
        sparse = task_reward(ee_to_goal=x["x_ee_prev"], grasp_called=called,
                             grasp_success=success, config=c.reward_config)
        approach = goal_distance_reward(x["x_ee"], x["x_ee_prev"], c.goal_distance_weight)
        approach = np.where(called, 0.0, approach)
        slack = np.full(self.num_envs, -c.reward_config.slack_penalty)
        return {"goal_distance": approach, "success": sparse - slack, "slack": slack,
                "total": approach + sparse}

    def get_state(self) -> dict:
        """Every environment in flight (gamma.sim.vector.BatchedPickEnv.get_state: simulators,
        pipelines, episode generators, the current observations), picklable: ``set_state``
        on a GammaVecEnv of the same configuration continues exactly from here."""
        return self.env.get_state()

    def set_state(self, state: dict) -> dict[str, torch.Tensor]:
        """Continue from ``get_state``; returns the observation there (as ``reset`` does)."""
        self.env.set_state(state)
        return self._obs()

    def close(self, **kwargs) -> None:
        """Stop the workers."""
        self.env.close()
