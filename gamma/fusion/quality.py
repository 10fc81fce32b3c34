"""Precision and recall of fused grasps against known true grasps (pure functions)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gamma.grasps import GraspSet
from gamma.grasps.symmetry import grasp_angle


def grasp_angles(a, b, symmetric: bool = True) -> np.ndarray:
    """Pairwise rotation angles between grasps, radians.

    Args:
        a: (N, 4) quaternions (w, x, y, z).
        b: (M, 4) quaternions.
        symmetric: also compare with each grasp of ``b`` turned 180 degrees about its approach
            axis and keep the smaller angle (parallel-jaw symmetry).

    Returns:
        (N, M) angles in [0, pi].
    """
    return grasp_angle(np.asarray(a, dtype=np.float64)[:, None],
                       np.asarray(b, dtype=np.float64)[None], symmetric)


def match_matrix(a: GraspSet, b: GraspSet, position_tol: float = 0.02,
                 angle_tol: float = math.radians(22.5), symmetric: bool = True) -> np.ndarray:
    """(len(a), len(b)) bool: grasp i of ``a`` is within ``position_tol`` metres and
    ``angle_tol`` radians of grasp j of ``b`` (both in the same frame)."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)), dtype=bool)
    dist = np.linalg.norm(a.positions[:, None] - b.positions[None], axis=-1)
    return (dist <= position_tol) & (grasp_angles(a.quaternions, b.quaternions, symmetric)
                                     <= angle_tol)


@dataclass(frozen=True)
class FusionQuality:
    """Quality of a fused grasp set.

    Attributes:
        precision: fraction of output grasps that match a true grasp (nan with no output).
        recall: fraction of the observed true grasps matched by an output grasp.
        per_true: output grasps per observed true grasp (redundancy).
        n_output: number of output grasps.
        n_true: number of observed true grasps.
    """

    precision: float
    recall: float
    per_true: float
    n_output: int
    n_true: int


def fusion_quality(output: GraspSet, truth: GraspSet, observed=None, *,
                   position_tol: float = 0.02, angle_tol: float = math.radians(22.5),
                   symmetric: bool = True) -> FusionQuality:
    """Precision, recall and redundancy of ``output`` against the true grasps.

    Args:
        output: fused grasps, world frame.
        truth: true grasps, world frame.
        observed: (len(truth),) bool, the true grasps that were ever reported (recall is
            measured over these); None for all.
        position_tol: metres (default 2 cm).
        angle_tol: radians (default 22.5 degrees).
        symmetric: honour the parallel-jaw symmetry when comparing orientations.
    """
    observed = np.ones(len(truth), dtype=bool) if observed is None else np.asarray(observed)
    if observed.shape != (len(truth),):
        raise ValueError(f"observed: expected shape ({len(truth)},), got {observed.shape}")
    m = match_matrix(output, truth, position_tol, angle_tol, symmetric)
    n_true = int(observed.sum())
    precision = float(m.any(axis=1).mean()) if len(output) else math.nan
    recall = float(m[:, observed].any(axis=0).mean()) if n_true else math.nan
    return FusionQuality(precision=precision, recall=recall,
                         per_true=len(output) / n_true if n_true else math.nan,
                         n_output=len(output), n_true=n_true)
