"""The paper's "GAMMA without fusion" ablation: keep only the latest frame's predictions.

``LatestGrasps`` has the interface of ``BatchedGraspFusion`` that the pipeline uses, so the
ablation swaps one object. Every prediction of the latest detector call counts as valid: there
is no fused map to cluster.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gamma.fusion.config import FusionConfig
from gamma.fusion.distance import distance_to_grasps
from gamma.fusion.fusion import (
    FusionSummary,
    check_centers,
    check_env_ids,
    check_grasp_sequence,
    check_gripper_poses,
)
from gamma.grasps import GraspSet


class LatestGrasps:
    """E environments' latest predictions.

    Args:
        config: FusionConfig; only ``beta1``, ``beta2`` and ``symmetric`` (for D_gg) are used.
        centers: (E, 3) world-frame p_goal, metres (kept for the interface; not used).
    """

    def __init__(self, config: FusionConfig | None = None, centers=None):
        self.config = config if config is not None else FusionConfig()
        if centers is None:
            raise ValueError("centers: required, shape (E, 3)")
        self._centers = check_centers(centers)
        if len(self._centers) < 1:
            raise ValueError("centers: need at least one map")
        self._latest = [GraspSet.empty() for _ in range(len(self._centers))]
        self._frames = np.zeros(len(self._centers), dtype=np.int64)

    @property
    def n_envs(self) -> int:
        return len(self._latest)

    @property
    def frames(self) -> np.ndarray:
        """(E,) number of non-empty updates since the last reset."""
        return self._frames.copy()

    def update(self, grasps: Sequence[GraspSet | None]) -> None:
        """Replace each environment's grasps by this frame's (None keeps the previous ones).

        Args:
            grasps: E world-frame GraspSets or None.

        Raises:
            TypeError / ValueError naming ``grasps``; nothing is replaced then.
        """
        check_grasp_sequence(grasps, self.n_envs)
        for e, g in enumerate(grasps):
            if g is not None:
                self._latest[e] = g
                self._frames[e] += 1

    def grasps(self, env: int, *, valid_only: bool = True) -> GraspSet:
        """The latest predictions of environment ``env`` (all count as valid), world frame."""
        return self._latest[int(check_env_ids([env], self.n_envs, "env")[0])]

    def unconfirmed_grasps(self, env: int) -> GraspSet:
        """None of the latest predictions is unconfirmed: an empty GraspSet."""
        check_env_ids([env], self.n_envs, "env")
        return GraspSet.empty()

    def summary(self) -> FusionSummary:
        """(E,) number of latest predictions and their score sums (every one is valid)."""
        n = np.array([len(g) for g in self._latest], dtype=np.int64)
        s = np.array([g.scores.sum() for g in self._latest])
        return FusionSummary(n_valid=n, score_sum=s, n_fused=n, mean_score_sum=s.copy())

    def distance_to_grasps(self, gripper_q, gripper_p) -> np.ndarray:
        """(E,) D_gg of Eq. (7) over each environment's latest predictions.

        Args:
            gripper_q: (E, 4) gripper orientations (w, x, y, z), world frame.
            gripper_p: (E, 3) gripper grasp points, world frame, metres.
        """
        gq, gp = check_gripper_poses(gripper_q, gripper_p, self.n_envs)
        cfg = self.config
        return np.array([distance_to_grasps(g, q, p, beta1=cfg.beta1, beta2=cfg.beta2,
                                            symmetric=cfg.symmetric)
                         for g, q, p in zip(self._latest, gq, gp)])

    def reset(self, env_ids=None, centers=None) -> None:
        """Forget the predictions of environments ``env_ids`` ((K,) distinct integer indices,
        None for all); ``centers`` (K, 3) world frame, metres, replaces their p_goal.

        Raises:
            TypeError / ValueError naming ``env_ids`` or ``centers``; nothing is reset then.
        """
        ids = np.arange(self.n_envs) if env_ids is None else check_env_ids(env_ids,
                                                                            self.n_envs)
        c = None if centers is None else check_centers(centers, len(ids))
        for e in ids:
            self._latest[e] = GraspSet.empty()
        self._frames[ids] = 0
        if c is not None:
            self._centers[ids] = c
