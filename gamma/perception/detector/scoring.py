"""The score of a candidate and the friction it may need (GraspNet-1Billion's convention).

mu = tan(the larger contact angle) is the smallest friction coefficient that holds the
grasp; the score is min(1, 1.1 - mu), times ``hidden_penalty`` per unseen contact side.
"""

from __future__ import annotations

import torch

from gamma.perception.detector.config import AntipodalConfig


def friction_ok(mu: torch.Tensor, hidden: torch.Tensor, cfg: AntipodalConfig) -> torch.Tensor:
    """(C,) bool: candidates whose friction need is within their limit: ``friction_max``,
    or ``hidden_friction_max`` where a contact wall is unseen (its angle is read from the
    outline, a coarser estimate: a tighter cone).

    Args:
        mu: (C,) friction coefficient needed (inf: no contact found).
        hidden: (C,) int64 unseen contact walls, 0 to 2.
        cfg: detector settings (``scoring``).
    """
    s = cfg.scoring
    return mu <= torch.where(hidden > 0, s.hidden_friction_max, s.friction_max)


def antipodal_scores(mu: torch.Tensor, hidden: torch.Tensor,
                     cfg: AntipodalConfig) -> torch.Tensor:
    """(C,) scores in [0, 1]: clamp(1.1 - mu, 0, 1) * ``hidden_penalty`` ** hidden.

    Args:
        mu: (C,) friction coefficient needed (inf, or anything above 10, scores 0).
        hidden: (C,) int64 unseen contact walls, 0 to 2.
        cfg: detector settings (``scoring``).
    """
    return (1.1 - mu.clamp_max(10)).clamp(0, 1) * \
        cfg.scoring.hidden_penalty ** hidden.to(mu.dtype)
