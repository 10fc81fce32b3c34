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
from gamma.fusion.fusion import FusionSummary
from gamma.grasps import GraspSet


class LatestGrasps:
    """E environments' latest predictions.

    Args:
        config: FusionConfig; only ``beta1``, ``beta2`` and ``symmetric`` (for D_gg) are used.
        centers: (E, 3) world-frame p_goal (kept for the interface; not used).
    """

    def __init__(self, config: FusionConfig | None = None, centers=None):
        self.config = config if config is not None else FusionConfig()
        c = np.asarray(centers, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"centers: expected shape (E, 3), got {c.shape}")
        self._centers = c.copy()
        self._latest = [GraspSet.empty() for _ in range(len(c))]
        self._frames = np.zeros(len(c), dtype=np.int64)

    @property
    def n_envs(self) -> int:
        return len(self._latest)

    @property
    def frames(self) -> np.ndarray:
        """(E,) number of non-empty updates since the last reset."""
        return self._frames.copy()

    def update(self, grasps: Sequence[GraspSet | None]) -> None:
        """Replace each environment's grasps by this frame's (None keeps the previous ones)."""
        if len(grasps) != self.n_envs:
            raise ValueError(f"grasps: expected {self.n_envs} entries, got {len(grasps)}")
        for e, g in enumerate(grasps):
            if g is not None:
                self._latest[e] = g
                self._frames[e] += 1

    def grasps(self, env: int, *, valid_only: bool = True) -> GraspSet:
        return self._latest[env]

    def summary(self) -> FusionSummary:
        n = np.array([len(g) for g in self._latest], dtype=np.int64)
        s = np.array([g.scores.sum() for g in self._latest])
        return FusionSummary(n_valid=n, score_sum=s, n_fused=n, mean_score_sum=s.copy())

    def distance_to_grasps(self, gripper_q, gripper_p) -> np.ndarray:
        """(E,) D_gg of Eq. (7) over each environment's latest predictions."""
        cfg = self.config
        return np.array([distance_to_grasps(g, q, p, beta1=cfg.beta1, beta2=cfg.beta2,
                                            symmetric=cfg.symmetric)
                         for g, q, p in zip(self._latest, gripper_q, gripper_p)])

    def reset(self, env_ids=None, centers=None) -> None:
        ids = np.arange(self.n_envs) if env_ids is None else np.asarray(env_ids, dtype=np.int64)
        for e in ids:
            self._latest[e] = GraspSet.empty()
        self._frames[ids] = 0
        if centers is not None:
            self._centers[ids] = np.asarray(centers, dtype=np.float64)
