"""The online graspability pipeline in the loop (Sec. IV and V-A), batched over E environments.

Every step, per environment: gripper depth image -> world points (Eq. (1) RoI sphere around
p_goal) -> every ``detect_every`` steps a grasp detector -> the fusion map (or, for the "GAMMA
without fusion" ablation, only the latest predictions) -> the graspability state of Eq. (4) or
the reachability state of Eq. (5), plus the graspability summary for the reward (G and D_gg).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from gamma.encoding.graspability_state import GraspStateEncoder
from gamma.fusion.fusion import BatchedGraspFusion, check_centers, check_env_ids
from gamma.fusion.latest import LatestGrasps
from gamma.geometry.camera import depth_to_world_points
from gamma.geometry.rotations import matrix_to_quat
from gamma.geometry.transforms import check_pose
from gamma.grasps import GraspSet
from gamma.perception.protocol import View, detect_views
from gamma.pipeline.config import PipelineConfig

STAGES = ("backproject", "detect", "fuse", "encode")


@dataclass(frozen=True)
class PipelineOutput:
    """One step of the pipeline for E environments.

    Attributes:
        state: (E, K, 10) float32 graspability (or reachability) state rows
            ``[position (3), 6D rotation (6), score]`` in ``config.state.frame``.
        reachability: (E,) bool, the rows are the reachability fallback of Eq. (5).
        n_valid: (E,) int valid grasps.
        score_sum: (E,) fused-score sum of the valid grasps (the paper's G).
        mean_score_sum: (E,) mean-score sum of the valid grasps (the default G).
        dgg: (E,) D_gg of Eq. (7) at the current gripper pose (+inf: no valid grasp).
        detected: (E,) bool, the detector ran this step.
        n_roi_points: (E,) int RoI points this step.
        n_predictions: (E,) int grasps the detector returned this step.
        seconds: time spent this step per stage, all environments together.
    """

    state: np.ndarray
    reachability: np.ndarray
    n_valid: np.ndarray
    score_sum: np.ndarray
    mean_score_sum: np.ndarray
    dgg: np.ndarray
    detected: np.ndarray
    n_roi_points: np.ndarray
    n_predictions: np.ndarray
    seconds: dict[str, float]


def _stack(x, n_envs: int, shape: tuple, name: str) -> np.ndarray:
    """(E, *shape) float64 of ``x`` given per environment or once for all."""
    try:
        a = np.asarray(x)
    except ValueError:
        raise ValueError(f"{name}: expected shape ({n_envs}, {', '.join(map(str, shape))}) or "
                         f"{shape}, got a ragged sequence") from None
    if a.dtype.kind not in "fiu":
        raise TypeError(f"{name}: expected real numbers, got dtype {a.dtype}")
    a = a.astype(np.float64)
    if a.shape == shape:
        a = np.broadcast_to(a, (n_envs, *shape))
    if a.shape != (n_envs, *shape):
        raise ValueError(f"{name}: expected shape ({n_envs}, {', '.join(map(str, shape))})"
                         f" or {shape}, got {a.shape}")
    return a


def _check_intrinsics(K: np.ndarray) -> None:
    """(E, 3, 3) pinhole intrinsics: finite, positive focal lengths."""
    if not np.all(np.isfinite(K)):
        raise ValueError("intrinsics: must be finite")
    if np.any(K[:, 0, 0] <= 0) or np.any(K[:, 1, 1] <= 0):
        raise ValueError("intrinsics: focal lengths K[0, 0] and K[1, 1] must be positive")


class GraspabilityPipeline:
    """Perception side of GAMMA for E environments.

    Args:
        detector: any ``GraspDetector`` (``detect(points, camera_pose, *, scene_points=None)
            -> GraspSet`` in the world frame): the built-in detector, the oracle or an adapter.
            A list of E detectors gives each environment its own (e.g. oracles that know their
            environment's object).
        n_envs: E.
        config: PipelineConfig.
        seed: seed of the state sampling (environment e uses seed + e).
    """

    def __init__(self, detector, n_envs: int = 1, config: PipelineConfig | None = None,
                 seed: int = 0):
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs: expected an integer >= 1, got {n_envs!r}")
        self.config = config if config is not None else PipelineConfig()
        self.n_envs = n_envs
        detectors = detector if isinstance(detector, (list, tuple)) else [detector] * n_envs
        if len(detectors) != n_envs:
            raise ValueError(f"detector: expected one detector or {n_envs}, got "
                             f"{len(detectors)}")
        for k, d in enumerate(detectors):
            if not callable(getattr(d, "detect", None)):
                raise TypeError(f"detector: entry {k} ({type(d).__name__}) has no detect() "
                                "method; expected a GraspDetector")
        self.detectors = list(detectors)
        centers = np.zeros((n_envs, 3))
        cls = BatchedGraspFusion if self.config.use_fusion else LatestGrasps
        self.maps = cls(self.config.fusion, centers)
        self.encoder = GraspStateEncoder(self.config.state, n_envs, seed)
        self._goals = np.full((n_envs, 3), np.nan)
        self._steps = np.zeros(n_envs, dtype=np.int64)
        self._views = [deque(maxlen=self.config.detect_views) for _ in range(n_envs)]
        self.total_seconds = dict.fromkeys(STAGES, 0.0)
        self.total_steps = 0

    @property
    def goals(self) -> np.ndarray:
        """(E, 3) p_goal of each environment's episode, world frame."""
        return self._goals.copy()

    def reset(self, env_ids, goals, seeds=None) -> None:
        """Start new episodes.

        Args:
            env_ids: (K,) distinct integer environment indices in [0, E) (a scalar for one).
            goals: (K, 3) world-frame target positions p_goal, metres ((3,) for one
                environment).
            seeds: (K,) optional non-negative integer seeds of the episodes' state sampling
                (then an episode's rows do not depend on the episodes before it).

        Raises:
            TypeError / ValueError naming ``env_ids``, ``goals`` or ``seeds``; nothing is reset
                then.
        """
        if not isinstance(env_ids, (list, tuple)) and np.ndim(env_ids) == 0:
            env_ids = [env_ids]  # one environment given as a scalar
        ids = check_env_ids(env_ids, self.n_envs)
        if len(ids) == 1:
            g = np.array(_stack(goals, 1, (3,), "goals"))
        else:
            g = check_centers(np.zeros((0, 3)) if np.size(goals) == 0 else goals, len(ids),
                              "goals")
        if not np.all(np.isfinite(g)):
            raise ValueError("goals: must be finite")
        seed_list = None
        if seeds is not None:
            s = np.atleast_1d(np.asarray(seeds))
            if s.shape != (len(ids),):
                raise ValueError(f"seeds: expected {len(ids)} seeds, got shape {s.shape}")
            if s.size and (s.dtype.kind not in "iu" or s.min() < 0):
                raise ValueError(f"seeds: expected non-negative integers, got {s.tolist()}")
            seed_list = [int(x) for x in s]
        self.maps.reset(ids, g)
        for k, (e, goal) in enumerate(zip(ids, g)):
            seed = None if seed_list is None else seed_list[k]
            self.encoder.reset(int(e), goal, seed)
        self._goals[ids] = g
        self._steps[ids] = 0
        for e in ids:
            self._views[int(e)].clear()

    def detects_next(self) -> np.ndarray:
        """(E,) bool: the environments whose next ``step`` runs the detector (every
        ``detect_every`` steps from an episode's first; it is skipped there only when the RoI
        holds fewer than ``min_roi_points``). A caller can render the detector's image only
        for those steps: ``step`` reads ``depth`` of no other environment."""
        return self._steps % self.config.detect_every == 0

    def _check_step_inputs(self, ids, depth, intrinsics, camera_poses, gripper_poses,
                           base_poses):
        """Every input of ``step`` for the environments ``ids``, validated before anything
        changes: (depth, K, cams, grips, bases)."""
        n = len(ids)
        if np.isnan(self._goals[ids]).any():
            raise ValueError("reset: every environment needs a goal before step()")
        try:
            depth = np.asarray(depth)
        except ValueError:
            raise ValueError(f"depth: expected shape ({n}, H, W), got a ragged sequence"
                             ) from None
        if depth.ndim != 3 or depth.shape[0] != n:
            raise ValueError(f"depth: expected shape ({n}, H, W), got {depth.shape}")
        if depth.dtype.kind not in "fiu":
            raise TypeError(f"depth: expected real numbers, got dtype {depth.dtype}")
        K = _stack(intrinsics, n, (3, 3), "intrinsics")
        _check_intrinsics(K)
        cams = check_pose(_stack(camera_poses, n, (4, 4), "camera_poses"), "camera_poses")
        grips = check_pose(_stack(gripper_poses, n, (4, 4), "gripper_poses"), "gripper_poses")
        bases = None
        if base_poses is not None:
            bases = check_pose(_stack(base_poses, n, (4, 4), "base_poses"), "base_poses")
        elif self.config.state.frame == "base":
            raise ValueError('base_poses: required for PipelineConfig.state.frame == "base"')
        return depth, K, cams, grips, bases

    def step(self, depth, intrinsics, camera_poses, gripper_poses, base_poses=None, *,
             env_ids=None) -> PipelineOutput:
        """Process one step of every environment, or of the environments ``env_ids``.

        Every input is validated, and every detector's output checked, before the maps, the
        state sampler, the kept views or the step counters change: a rejected call leaves the
        pipeline as it was (detectors with internal state, e.g. a replay cursor, may have advanced).

        Args:
            depth: (E, H, W) gripper-camera z-depth images, metres (0 or non-finite: no return).
            intrinsics: (E, 3, 3) or (3, 3) pinhole intrinsics of the gripper camera, pixels.
            camera_poses: (E, 4, 4) rigid ``T_world_camera`` of the gripper camera's OpenCV
                optical frame, metres.
            gripper_poses: (E, 4, 4) rigid ``T_world_gripper`` (GraspNet axes, origin at the
                grasp point, metres), for D_gg and the gripper-frame state.
            base_poses: (E, 4, 4) rigid ``T_world_base``, needed only for
                ``state.frame == "base"``.
            env_ids: (K,) distinct environment indices in [0, E) to step, or None for all;
                the other environments are left as they are (their steps are not counted).
                The inputs and the output's arrays then have K rows, in this order.

        Returns:
            PipelineOutput.

        Raises:
            ValueError / TypeError naming the argument (poses are checked by ``check_pose``:
                finite, orthonormal, det +1, last row 0 0 0 1), or naming the detector whose
                ``detect`` did not return a GraspSet.
        """
        E = self.n_envs
        ids = np.arange(E) if env_ids is None else check_env_ids(env_ids, E)
        depth, K, cams, grips, bases = self._check_step_inputs(
            ids, depth, intrinsics, camera_poses, gripper_poses, base_poses)
        n = len(ids)
        cfg = self.config
        seconds = dict.fromkeys(STAGES, 0.0)
        detect_now = self._steps[ids] % cfg.detect_every == 0
        n_roi = np.zeros(n, dtype=np.int64)
        n_pred = np.zeros(n, dtype=np.int64)
        detected = np.zeros(n, dtype=bool)
        predictions: list[GraspSet | None] = [None] * E
        r2 = cfg.roi_radius ** 2
        new_views = []
        for k in np.flatnonzero(detect_now):
            e = int(ids[k])
            t0 = time.perf_counter()
            points, _ = depth_to_world_points(depth[k], K[k], cams[k])
            inside = np.sum((points - self._goals[e]) ** 2, axis=1) < r2  # Eq. (1)
            roi, scene = points[inside], points[~inside]
            n_roi[k] = len(roi)
            if cfg.detect_views > 1:
                # kept even when too small to detect on (what it saw past is free space),
                # once every detector's output has passed its check
                views = [*self._views[e], View(roi, cams[k], scene)][-cfg.detect_views:]
                new_views.append((e, views[-1]))
            t1 = time.perf_counter()
            seconds["backproject"] += t1 - t0
            if len(roi) >= cfg.min_roi_points:
                if cfg.detect_views > 1:
                    g = detect_views(self.detectors[e], views)
                else:
                    g = self.detectors[e].detect(roi, cams[k], scene_points=scene)
                if not isinstance(g, GraspSet):
                    raise TypeError(
                        f"detector: detectors[{e}] ({type(self.detectors[e]).__name__}).detect "
                        f"returned {type(g).__name__}, expected a GraspSet (world frame; "
                        "GraspSet.empty() for no grasps)")
                predictions[e] = g
                n_pred[k] = len(g)
                detected[k] = True
            seconds["detect"] += time.perf_counter() - t1
        for e, view in new_views:
            self._views[e].append(view)
        t0 = time.perf_counter()
        if cfg.use_fusion:
            if any(p is not None and len(p) for p in predictions):
                self.maps.update(predictions)
        else:
            self.maps.update(predictions)
        summary = self.maps.summary()
        # D_gg is computed for every map; the maps not stepped get the identity pose
        gq = np.zeros((E, 4))
        gq[:, 0] = 1.0
        gp = np.zeros((E, 3))
        gq[ids] = matrix_to_quat(grips[:, :3, :3])
        gp[ids] = grips[:, :3, 3]
        dgg = self.maps.distance_to_grasps(gq, gp)[ids]
        t1 = time.perf_counter()
        seconds["fuse"] += t1 - t0
        frames = self.maps.frames
        id_list = ids.tolist()
        versions = [int(frames[e]) for e in id_list]
        valids = [None if self.encoder.is_current(e, v) else self.maps.grasps(e)
                  for e, v in zip(id_list, versions)]
        frame = {"gripper": grips, "base": bases, "world": None}[cfg.state.frame]
        state, reach = self.encoder.encode_many(id_list, valids, versions, frame)
        seconds["encode"] += time.perf_counter() - t1
        self._steps[ids] += 1
        self.total_steps += 1
        for k, v in seconds.items():
            self.total_seconds[k] += v
        return PipelineOutput(state=state, reachability=reach, n_valid=summary.n_valid[ids],
                              score_sum=summary.score_sum[ids],
                              mean_score_sum=summary.mean_score_sum[ids], dgg=dgg,
                              detected=detected, n_roi_points=n_roi, n_predictions=n_pred,
                              seconds=seconds)

    def time_per_step(self) -> dict[str, float]:
        """Mean seconds per pipeline step (all E environments) of each stage so far."""
        n = max(self.total_steps, 1)
        return {k: v / n for k, v in self.total_seconds.items()}
