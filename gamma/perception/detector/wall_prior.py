"""A learned prior for unseen contact walls: how likely a candidate grasp whose contact wall
on one side was not observed is a good grasp, read from the points around it.

A single view of a polyhedron rarely shows two opposite faces. The hand-made tests of
``hidden_walls`` drop candidates whose unseen wall what is seen does not support; on random
convex hulls about half of what they drop is good, and no single feature of a candidate
tells which (docs/perception.md). This module puts a small PointNet (Qi et al., 2017: a
shared per-point MLP, max-pooled) on the ``K`` downsampled points nearest each such
candidate, in the grasp's frame, with a few candidate features; it is trained on single
views of ``gamma.perception.shapes``'s procedurally generated shapes, each candidate
labelled good or not against the true mesh (``gamma.perception.quality``): see
``gamma.perception.detector.wall_prior_training``, which writes the shipped weights.

Inputs, per candidate (columns of its rotation: approach a, closing b, height c; the grasp
point is the re-centred one, between the observed extremes):

- ``patch`` (C, K, 7): the K nearest points, (a, b, c) coordinates / ``PATCH_SCALE``, their
  unit normals in the same frame (zero where unreliable) and a reliability flag; mirrored
  along b so that the unseen side is +b (both unseen: as is);
- ``features`` (C, 8): the ray from the camera to the grasp point in the grasp frame (unit,
  mirrored alike), opening / ``gripper.max_width``, depth / ``gripper.finger_depth``, the
  friction coefficient the candidate needs as estimated, its unseen sides (1 or 2) and its
  seen sides (0 or 1).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import torch
from torch import nn

from gamma.grasps.gripper import GripperModel
from gamma.perception.normals import knn_indices

#: Metres: point coordinates in the grasp frame are divided by this.
PATCH_SCALE = 0.05
#: Channels per point of ``patch`` and candidate features of ``features``.
PATCH_CHANNELS, N_FEATURES = 7, 8
#: The weights shipped with the package (written by ``wall_prior_training``).
SHIPPED_WEIGHTS = Path(__file__).with_name("wall_prior.pt")


def prior_inputs(points: torch.Tensor, normals: torch.Tensor, normal_ok: torch.Tensor,
                 positions: torch.Tensor, rotations: torch.Tensor, widths: torch.Tensor,
                 depths: torch.Tensor, mu: torch.Tensor, hidden: torch.Tensor,
                 plus_unseen: torch.Tensor, camera_position: torch.Tensor, k: int,
                 gripper: GripperModel) -> tuple[torch.Tensor, torch.Tensor]:
    """The network's inputs for C candidates (see the module docstring).

    Args:
        points: (N, 3) downsampled RoI points, world frame, metres.
        normals: (N, 3) their unit normals, oriented towards the camera.
        normal_ok: (N,) bool, reliable normals.
        positions: (C, 3) re-centred grasp points, world frame, metres.
        rotations: (C, 3, 3) grasp rotations (columns approach, closing, height).
        widths, depths: (C,) opening and finger reach past the grasp point, metres.
        mu: (C,) friction coefficient each candidate needs, as estimated.
        hidden: (C,) int64 unseen contact sides (0 to 2).
        plus_unseen: (C,) bool, the +closing side's contact wall was not observed.
        camera_position: (3,) camera centre, world frame, metres.
        k: points per patch (clipped to N).
        gripper: gripper dimensions (the scales of opening and depth).

    Returns:
        patch (C, min(k, N), 7) and features (C, 8), the dtype of ``points``.
    """
    c = positions.shape[0]
    nb = knn_indices(positions, points, k)                                # (C, K)
    kk = nb.shape[1]
    local = torch.bmm(points.index_select(0, nb.reshape(-1)).reshape(c, kk, 3)
                      - positions[:, None], rotations)
    ok = normal_ok.index_select(0, nb.reshape(-1)).reshape(c, kk, 1).to(points.dtype)
    nl = torch.bmm(normals.index_select(0, nb.reshape(-1)).reshape(c, kk, 3), rotations) * ok
    # Mirror along the closing axis where only the -b side is unseen: the unseen side is +b.
    flip = torch.where((hidden == 1) & ~plus_unseen, -1.0, 1.0).to(points.dtype)
    mirror = torch.stack([torch.ones_like(flip), flip, torch.ones_like(flip)], 1)[:, None]
    ray = torch.bmm((positions - camera_position)[:, None], rotations)[:, 0]
    ray = ray / ray.norm(dim=1, keepdim=True).clamp_min(1e-12) * mirror[:, 0]
    patch = torch.cat([local * mirror / PATCH_SCALE, nl * mirror, ok], 2)
    h = hidden.to(points.dtype)
    features = torch.cat([ray, (widths / gripper.max_width)[:, None],
                          (depths / gripper.finger_depth)[:, None],
                          mu.clamp(0, 1)[:, None], h[:, None], (2 - h)[:, None]], 1)
    return patch, features


class WallPriorNet(nn.Module):
    """PointNet over a candidate's patch plus its features -> logit of a good grasp.

    Args:
        point_width: channels of the per-point MLP's output (max-pooled).
        head_width: hidden channels of the head.
    """

    def __init__(self, point_width: int = 128, head_width: int = 64):
        super().__init__()
        self.points = nn.Sequential(nn.Linear(PATCH_CHANNELS, 64), nn.ReLU(),
                                    nn.Linear(64, point_width), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(point_width + N_FEATURES, head_width), nn.ReLU(),
                                  nn.Linear(head_width, 1))

    def forward(self, patch: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """(C, K, 7), (C, 8) -> (C,) logits."""
        return self.head(torch.cat([self.points(patch).amax(1), features], 1))[:, 0]


class WallPrior:
    """A trained ``WallPriorNet`` as a function (patch, features) -> (C,) probabilities.

    Args:
        path: a file written by ``wall_prior_training.save``.

    Attributes:
        meta: the file's metadata (training seeds, epochs, ...).
        points: points per patch the network was trained with (``meta["patch_points"]``).
    """

    def __init__(self, path: str | Path):
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"path: no wall-prior weights at {path}")
        blob = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(blob, dict) or "state_dict" not in blob or "meta" not in blob:
            raise ValueError(f"path: {path} is not a wall-prior file (state_dict and meta)")
        self.meta = dict(blob["meta"])
        self.net = WallPriorNet(**self.meta.get("widths", {}))
        self.net.load_state_dict(blob["state_dict"])
        self.net.eval()
        self.points = int(self.meta["patch_points"])

    def __call__(self, patch: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return torch.sigmoid(self.net(patch.float(), features.float())).to(patch.dtype)


@lru_cache(maxsize=4)
def load_wall_prior(path: str = "") -> WallPrior:
    """The prior at ``path`` ("" : the shipped weights), loaded once per path."""
    return WallPrior(path or SHIPPED_WEIGHTS)
