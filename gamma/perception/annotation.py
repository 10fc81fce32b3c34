"""Dense grasp annotation of complete object meshes, cached on disk by mesh content.

These grasps play the role of the "densely annotated grasping poses" of the paper's GraspSR
metric (Sec. VI-A, "Metrics"): an episode succeeds when the gripper is within 10 cm and 10
degrees of one.
They are made by the detector's pair mode on exact surface samples (true face normals): an
opposing point inside the friction cone, approach directions all around the closing axis, a
few depths; then the opening from the extent between the fingers, a collision check of the
fingers, palm and approach corridor against the mesh's dense samples, the ground-truth
antipodal test of ``gamma.perception.quality``, and a light non-maximum suppression.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import trimesh

from gamma.grasps.grasp_set import GraspSet
from gamma.grasps.gripper import GripperModel
from gamma.perception.candidates import pair_frames
from gamma.perception.collision import collision_free
from gamma.perception.detector import AntipodalConfig, evaluate_groups, nms
from gamma.perception.normals import knn_indices
from gamma.perception.quality import MeshTruth

#: Bump when the algorithm changes, so that old cache entries are not reused.
ANNOTATION_VERSION = 2


@dataclass(frozen=True)
class AnnotationConfig:
    """Settings of ``annotate``."""

    n_samples: int = 3000
    """Surface samples the contacts are chosen from."""
    n_seeds: int = 250
    """Samples used as first contacts (drawn with the seed)."""
    n_approaches: int = 24
    """Approach directions about each closing axis (15 degree steps: any approach is within
    7.5 degrees of an annotated one, inside GraspSR's 10 degree tolerance)."""
    depths: tuple[float, ...] = (0.01, 0.02, 0.03)
    """Finger reach past the grasp point, metres."""
    friction: float = 0.4
    """Friction coefficient of the annotation (cone half-angle atan(0.4) = 21.8 degrees)."""
    neighbourhood: int = 768
    """Samples around each contact pair that the opening is measured on."""
    corridor: float = 0.05
    """Approach corridor checked behind the palm, metres."""
    nms_distance: float = 0.005
    """Duplicates closer than this (metres) ..."""
    nms_angle_deg: float = 7.5
    """... and within this angle of a better grasp are dropped (below the approach step)."""
    max_grasps: int = 6000
    """Cap on the annotation's size (best scores kept)."""
    truth_density: float = 0.6
    """Surface samples per square millimetre of the final ground-truth test."""


def default_cache_dir() -> Path:
    """``$GAMMA_CACHE/annotations`` or ``~/.cache/gamma/annotations``."""
    root = os.environ.get("GAMMA_CACHE")
    return Path(root) / "annotations" if root else Path.home() / ".cache" / "gamma" / "annotations"


def mesh_key(mesh: trimesh.Trimesh, gripper: GripperModel, seed: int,
             config: AnnotationConfig) -> str:
    """Cache key: SHA-256 of the vertices, faces, gripper, seed, settings and version."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    h.update(repr((asdict(gripper), seed, asdict(config), ANNOTATION_VERSION)).encode())
    return h.hexdigest()[:32]


def annotate(mesh: trimesh.Trimesh, gripper: GripperModel | None = None, seed: int = 0, *,
             cache_dir=None, config: AnnotationConfig = AnnotationConfig()) -> GraspSet:
    """Dense antipodal, collision-free grasps of a complete mesh, in the mesh's own frame.

    Args:
        mesh: watertight object mesh, metres (no support plane is assumed: place the grasps
            in the scene and drop those that hit the support there).
        gripper: gripper dimensions (default ``GripperModel()``).
        seed: sampling seed; the result is deterministic for a seed.
        cache_dir: folder of the on-disk cache (default ``default_cache_dir()``); False
            disables caching.
        config: annotation settings.

    Returns:
        GraspSet in the mesh frame with widths, heights and depths; scores are GraspNet's
        1.1 - mu (mu the smallest friction coefficient that holds the grasp, clipped to 1).
    """
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError("mesh: expected a non-empty trimesh.Trimesh")
    grip = gripper or GripperModel()
    path = None
    if cache_dir is not False:
        folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        path = folder / f"{mesh_key(mesh, grip, seed, config)}.npz"
        if path.exists():
            return GraspSet.load(path)
    previous = torch.get_num_threads()
    torch.set_num_threads(1)   # small tensors: extra OpenMP threads only hurt on a busy CPU
    try:
        grasps = _annotate(mesh, grip, seed, config)
    finally:
        torch.set_num_threads(previous)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + f".tmp{os.getpid()}.npz")
        grasps.save(tmp)
        tmp.replace(path)   # atomic: parallel workers never read half a file
    return grasps


def _annotate(mesh, grip: GripperModel, seed: int, cfg: AnnotationConfig) -> GraspSet:
    pts, face = trimesh.sample.sample_surface(mesh, cfg.n_samples, seed=seed)
    P = torch.as_tensor(np.asarray(pts), dtype=torch.float64)
    N = torch.as_tensor(np.asarray(mesh.face_normals)[face], dtype=torch.float64)
    rng = np.random.default_rng(seed)
    seeds = torch.as_tensor(rng.choice(len(P), size=min(cfg.n_seeds, len(P)), replace=False))
    # Candidate settings of the annotation's own, not the single-view detector's defaults
    # (exact normals: the best-aligned one near the extreme; the ground-truth test below
    # decides). Changing them changes every annotation: bump ANNOTATION_VERSION.
    det_cfg = AntipodalConfig(depths=cfg.depths, corridor=cfg.corridor, friction_max=1.0,
                              min_inner_points=3, contact_normal="aligned", extreme_tol=0.003,
                              hidden_friction_max=0.4)
    pos, rot, dep, mid = pair_frames(P, N, seeds, min_distance=grip.min_width + 0.002,
                                     max_distance=grip.max_width - 2 * det_cfg.clearance,
                                     friction=cfg.friction, n_approaches=cfg.n_approaches,
                                     depths=cfg.depths)
    if pos.shape[0] == 0:
        return GraspSet.empty()
    nb = knn_indices(mid, P, cfg.neighbourhood)
    chunks = []
    for i in range(0, pos.shape[0], 32):
        sl = slice(i, i + 32)
        chunks.append(evaluate_groups(P, N, pos[sl], rot[sl], dep[sl], nb[sl], grip, det_cfg,
                                      n_depths=len(cfg.depths)))
    res = {k: torch.cat([c[k] for c in chunks]) for k in chunks[0]}
    rot, dep = rot.reshape(-1, 3, 3), dep.reshape(-1)
    idx = torch.nonzero(res["valid"])[:, 0]
    free = collision_free(P, res["positions"][idx], rot[idx], res["widths"][idx], dep[idx],
                          grip, cfg.corridor)
    idx = idx[free]
    if idx.numel() == 0:
        return GraspSet.empty()
    grasps = GraspSet.from_matrices(rot[idx].numpy(), res["positions"][idx].numpy(),
                                    res["scores"][idx].numpy(),
                                    widths=res["widths"][idx].numpy(),
                                    heights=np.full(idx.numel(), grip.finger_height),
                                    depths=dep[idx].numpy())
    # Duplicates first: the ground-truth test below is a per-grasp loop.
    keep = nms(torch.as_tensor(grasps.positions), torch.as_tensor(grasps.rotations),
               torch.as_tensor(grasps.scores), cfg.nms_distance,
               math.radians(cfg.nms_angle_deg), cfg.max_grasps)
    grasps = grasps[keep.numpy()]
    truth = MeshTruth(mesh, density=cfg.truth_density, seed=seed, plane_z=None)
    # The fingers, palm and corridor were checked against the samples above.
    return grasps[truth.check(grasps, grip, friction=cfg.friction, collisions=False).good]
