"""The graspability state input of Eq. (4) and its reachability fallback of Eq. (5).

Each of the K = 128 rows of the state is one grasp: ``[position (3), 6D rotation (6), score]``,
10 features. The PointNet that consumes it is order-invariant and max-pools over rows, so the
rows are an unordered sample of the valid fused grasps:

- more than K valid grasps: K drawn uniformly without replacement;
- at most K: every valid grasp once, the remaining rows repeat randomly chosen ones (the paper's
  "allowing repetition"). A max-pool is unchanged by repeats, so the encoded state is then
  exactly that of the whole valid set, whatever the draw;
- none: the reachability rows of Eq. (5), p_goal with K uniformly random orientations and score
  s_reach = 0.1.

Sampling noise: the draw is redone only when the set of valid grasps changes (the fusion map is
updated every ``detect_every`` steps), not at every step, and the reachability orientations are
drawn once per episode. Between map updates the state then changes only because the gripper
moves, so the policy sees the consequence of its own actions rather than sampling noise (the
paper's public code redraws 64 grasps every step). Each environment has its own seeded
generator, so a run is reproducible.

Frame: positions and rotations are expressed in the gripper frame (GraspNet axes, origin at
the grasp point between the fingers): a row is the pose of a grasp relative to the gripper, so
driving the gripper to a grasp means driving that row's position to 0 and its rotation to the
identity. ``frame="world"`` gives the paper's notation literally (world frame), ``"base"`` the
robot base frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from gamma.geometry.rotations import random_quaternions
from gamma.geometry.transforms import check_pose
from gamma.grasps import GraspSet

N_FEATURES = 10


@dataclass(frozen=True)
class GraspStateConfig:
    """Parameters of the graspability state (Sec. V-A)."""

    n_grasps: int = 128
    """K, rows of the state (Sec. V-B implementation details: 128)."""
    reach_score: float = 0.1
    """s_reach, the score of the reachability rows of Eq. (5) (0.1)."""
    frame: Literal["gripper", "base", "world"] = "gripper"
    """Frame of the rows' positions and rotations (see the module docstring)."""
    score_feature: Literal["fused", "log1p"] = "fused"
    """Score column: the fused score as in Eq. (4), or log(1 + s), which keeps the order of
    accumulated evidence while bounding its growth with the number of merges."""

    def __post_init__(self):
        if self.n_grasps < 1:
            raise ValueError(f"GraspStateConfig.n_grasps: must be >= 1, got {self.n_grasps}")
        if self.frame not in ("gripper", "base", "world"):
            raise ValueError(f"GraspStateConfig.frame: invalid value {self.frame!r}")
        if self.score_feature not in ("fused", "log1p"):
            raise ValueError(f"GraspStateConfig.score_feature: invalid {self.score_feature!r}")
        if self.reach_score < 0:
            raise ValueError("GraspStateConfig.reach_score: must be non-negative")


def reachability_grasps(goal, n: int, rng, score: float = 0.1) -> GraspSet:
    """The reachability 'grasps' of Eq. (5): p_goal with n uniformly random orientations.

    Args:
        goal: (3,) p_goal, world frame, metres.
        n: K.
        rng: numpy Generator or seed.
        score: s_reach.

    Returns:
        GraspSet of n grasps at ``goal``.
    """
    goal = np.asarray(goal, dtype=np.float64)
    if goal.shape != (3,):
        raise ValueError(f"goal: expected shape (3,), got {goal.shape}")
    return GraspSet(random_quaternions(n, rng), np.repeat(goal[None], n, axis=0),
                    np.full(n, float(score)))


def grasp_features(grasps: GraspSet, frame_pose=None, score_feature: str = "fused") -> np.ndarray:
    """Rows ``[position, 6D rotation, score]`` of grasps, expressed in a frame.

    Args:
        grasps: N grasps, world frame.
        frame_pose: (4, 4) rigid ``T_world_frame`` (metres, checked by ``check_pose``) of the
            frame to express them in, or None for world.
        score_feature: "fused" (as is) or "log1p".

    Returns:
        (N, 10) float32.
    """
    if score_feature not in ("fused", "log1p"):
        raise ValueError(f"score_feature: expected 'fused' or 'log1p', got {score_feature!r}")
    T = None
    if frame_pose is not None:
        T = np.asarray(check_pose(frame_pose, "frame_pose"), dtype=np.float64)
        if T.shape != (4, 4):
            raise ValueError(f"frame_pose: expected shape (4, 4), got {T.shape}")
        T = T[None]
    return _features(grasps.rotations[None], grasps.positions[None], grasps.scores[None], T,
                     score_feature)[0]


def _features(R: np.ndarray, p: np.ndarray, s: np.ndarray, T: np.ndarray | None,
              score_feature: str) -> np.ndarray:
    """(B, N, 10) float32 rows of B sets of N grasps: rotations R (B, N, 3, 3), positions
    p (B, N, 3), scores s (B, N), world frame, expressed in the frames T (B, 4, 4) (rigid,
    unchecked; None: world)."""
    if T is not None:
        Rf = T[:, :3, :3]
        p = np.matmul(p - T[:, None, :3, 3], Rf)  # = Rf^T (p - t)
        R = np.einsum("bji,bnjk->bnik", Rf, R)  # Rf^T R
    s = s if score_feature == "fused" else np.log1p(s)
    out = np.empty((*p.shape[:2], N_FEATURES), dtype=np.float32)
    out[..., :3] = p
    out[..., 3:6] = R[..., :, 0]
    out[..., 6:9] = R[..., :, 1]
    out[..., 9] = s
    return out


class GraspStateEncoder:
    """Per-environment sampler of the graspability state; keeps the draw until the set changes.

    Args:
        config: GraspStateConfig.
        n_envs: E.
        seed: base seed; environment e uses ``seed + e``.
    """

    def __init__(self, config: GraspStateConfig | None = None, n_envs: int = 1, seed: int = 0):
        self.config = config if config is not None else GraspStateConfig()
        self.n_envs = n_envs
        self._rngs = [np.random.default_rng(seed + e) for e in range(n_envs)]
        self._rows: list[GraspSet | None] = [None] * n_envs
        self._reach: list[GraspSet | None] = [None] * n_envs
        self._version = [-1] * n_envs

    def reset(self, env: int, goal, seed: int | None = None) -> None:
        """New episode: draw the reachability orientations at ``goal`` (3,), world frame;
        ``seed`` restarts the environment's sampler (else it continues)."""
        cfg = self.config
        if seed is not None:
            self._rngs[env] = np.random.default_rng(seed)
        self._reach[env] = reachability_grasps(goal, cfg.n_grasps, self._rngs[env],
                                               cfg.reach_score)
        self._rows[env] = None
        self._version[env] = -1

    def is_current(self, env: int, version: int) -> bool:
        """Whether the draw of ``env`` was made at this version (``select`` then needs no set)."""
        return self._version[env] == version

    def select(self, env: int, valid: GraspSet | None, version: int) -> tuple[GraspSet, bool]:
        """The K grasps of the state: (GraspSet of K grasps, world frame; True if reachability).

        Args:
            env: environment index.
            valid: the valid grasps now; may be None when ``is_current(env, version)``.
            version: a counter that changes whenever ``valid`` may have changed (e.g. the
                number of map updates); the draw is kept while it is unchanged.
        """
        if self._reach[env] is None:
            raise ValueError(f"env: environment {env} was not reset with a goal")
        if version == self._version[env]:
            rows = self._rows[env]
            return (self._reach[env], True) if rows is None else (rows, False)
        if valid is None:
            raise ValueError("valid: required when the version changed")
        self._version[env] = version
        if len(valid) == 0:
            self._rows[env] = None
            return self._reach[env], True
        k, n = self.config.n_grasps, len(valid)
        rng = self._rngs[env]
        if n > k:
            idx = rng.choice(n, size=k, replace=False)
        else:
            idx = np.concatenate([rng.permutation(n), rng.integers(0, n, k - n)])
        self._rows[env] = valid[idx]
        return self._rows[env], False

    def encode(self, env: int, valid: GraspSet | None, version: int, gripper_pose=None,
               base_pose=None) -> tuple[np.ndarray, bool]:
        """(K, 10) float32 state rows of one environment and whether they are reachability rows.

        Args:
            gripper_pose: (4, 4) ``T_world_gripper``, needed when ``frame == "gripper"``.
            base_pose: (4, 4) ``T_world_base``, needed when ``frame == "base"``.
        """
        frame = {"gripper": gripper_pose, "base": base_pose, "world": None}[self.config.frame]
        if self.config.frame != "world":
            if frame is None:
                raise ValueError(f"{self.config.frame}_pose: required for frame="
                                 f"{self.config.frame!r}")
            name = f"{self.config.frame}_pose"
            frame = np.asarray(check_pose(frame, name), dtype=np.float64)
            if frame.shape != (4, 4):
                raise ValueError(f"{name}: expected shape (4, 4), got {frame.shape}")
            frame = frame[None]
        rows, reach = self.encode_many([env], [valid], [version], frame)
        return rows[0], bool(reach[0])

    def encode_many(self, envs, valids, versions, frame_poses=None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """The state rows of several environments at once (what ``encode`` gives each).

        Args:
            envs: (B,) environment indices.
            valids: B valid-grasp sets (entries may be None where ``is_current``).
            versions: (B,) the sets' versions (see ``select``).
            frame_poses: (B, 4, 4) rigid ``T_world_frame`` of ``config.frame`` (the gripper's
                or the base's), None for ``"world"``; not validated here (``encode`` and the
                pipeline validate theirs; a caller with poses from elsewhere checks them with
                gamma.geometry.transforms.check_pose).

        Returns:
            (B, K, 10) float32 rows, (B,) bool reachability flags.
        """
        if self.config.frame != "world" and frame_poses is None:
            raise ValueError(f"frame_poses: required for frame={self.config.frame!r}")
        chosen = [self.select(e, v, ver) for e, v, ver in zip(envs, valids, versions)]
        if not chosen:
            return (np.zeros((0, self.config.n_grasps, N_FEATURES), np.float32),
                    np.zeros(0, bool))
        R = np.stack([g.rotations for g, _ in chosen])
        p = np.stack([g.positions for g, _ in chosen])
        s = np.stack([g.scores for g, _ in chosen])
        T = (None if self.config.frame == "world"
             else np.asarray(frame_poses, dtype=np.float64))
        rows = _features(R, p, s, T, self.config.score_feature)
        return rows, np.array([r for _, r in chosen], dtype=bool)
