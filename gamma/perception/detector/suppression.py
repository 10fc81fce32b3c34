"""Non-maximum suppression of grasps, half-turn symmetric about the approach axis (a
parallel jaw is the same grasp turned by 180 degrees)."""

from __future__ import annotations

import math

import numpy as np
import torch

from gamma.grasps.symmetry import symmetric_trace


def similar(p1: torch.Tensor, r1: torch.Tensor, p2: torch.Tensor, r2: torch.Tensor,
            distance: float, angle: float) -> torch.Tensor:
    """(A, B) bool: grasp pairs closer than ``distance`` (metres) and ``angle`` (radians),
    half-turn symmetric about the approach axis.

    Args:
        p1, r1: (A, 3) positions and (A, 3, 3) rotations.
        p2, r2: (B, 3) positions and (B, 3, 3) rotations.
    """
    close = torch.cdist(p1, p2) < distance
    dots = torch.einsum("aik,bik->kab", r1, r2)               # per column: (3, A, B)
    return close & (symmetric_trace(dots[0], dots[1], dots[2]) > 1 + 2 * math.cos(angle))


def nms(positions: torch.Tensor, rotations: torch.Tensor, scores: torch.Tensor,
        distance: float, angle: float, top_k: int, block: int = 256) -> torch.Tensor:
    """Greedy non-maximum suppression of grasps, half-turn symmetric about the approach axis.

    Candidates are visited best first in blocks: each block is compared with the grasps kept
    so far and with itself, so memory stays (block x kept) for any number of candidates.

    Args:
        positions: (V, 3) grasp points, metres.
        rotations: (V, 3, 3) rotations (columns approach, closing, height).
        scores: (V,) scores.
        distance: grasps closer than this (metres) ...
        angle: ... and within this rotation angle (radians) of a kept one are suppressed.
        top_k: grasps to keep at most.
        block: candidates compared at a time.

    Returns:
        (<= top_k,) int64 indices into the inputs, best score first.
    """
    order = torch.argsort(scores, descending=True, stable=True)
    kept: list[int] = []
    for start in range(0, order.numel(), block):
        blk = order[start:start + block]
        p, r = positions[blk], rotations[blk]
        sup = np.zeros(blk.numel(), dtype=bool)
        if kept:
            k = torch.as_tensor(kept, dtype=torch.int64, device=order.device)
            sup |= similar(p, r, positions[k], rotations[k], distance, angle).any(1).cpu().numpy()
        sim = similar(p, r, p, r, distance, angle).cpu().numpy()
        ids = blk.cpu().numpy()
        for i in range(blk.numel()):
            if sup[i]:
                continue
            kept.append(int(ids[i]))
            if len(kept) >= top_k:
                return torch.as_tensor(kept, dtype=torch.int64, device=order.device)
            sup |= sim[i]
    return torch.as_tensor(kept, dtype=torch.int64, device=order.device)
