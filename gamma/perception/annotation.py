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

import contextlib
import hashlib
import math
import os
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import trimesh

from gamma.grasps.grasp_set import GraspSet
from gamma.grasps.gripper import GripperModel
from gamma.perception.candidates import pair_frames
from gamma.perception.collision import collision_free
from gamma.perception.detector import (
    AntipodalConfig,
    CandidateConfig,
    CollisionConfig,
    ContactConfig,
    ScoringConfig,
    evaluate_groups,
    nms,
)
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
    """``$GAMMA_CACHE/annotations`` or ``~/.cache/gamma/annotations``
    (gamma.outputs.cache_root)."""
    from gamma.outputs import cache_root

    return cache_root() / "annotations"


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
    if cache_dir is False:
        return _annotate_now(mesh, grip, seed, config)
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"{mesh_key(mesh, grip, seed, config)}.npz"
    grasps = load_cached(path)
    if grasps is not None:
        return grasps
    folder.mkdir(parents=True, exist_ok=True)
    with _file_lock(path):  # a second process waits here and then reads the first's result
        grasps = load_cached(path)
        if grasps is None:
            grasps = _annotate_now(mesh, grip, seed, config)
            _store(path, grasps)
    return grasps


def _annotate_now(mesh, grip: GripperModel, seed: int, config: AnnotationConfig) -> GraspSet:
    previous = torch.get_num_threads()
    torch.set_num_threads(1)   # small tensors: extra OpenMP threads only hurt on a busy CPU
    try:
        return _annotate(mesh, grip, seed, config)
    finally:
        torch.set_num_threads(previous)


def _checksum_path(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_cached(path) -> GraspSet | None:
    """The cache entry at ``path`` (``.npz``), or None when there is none or it is damaged.

    An entry is its ``.npz`` and a ``.npz.sha256`` beside it holding the file's SHA-256,
    written after it. A file that fails to load or fails its checksum (truncated,
    bit-flipped, replaced, half written) is reported by path with a warning and removed, so
    that the caller recomputes it. An entry without a checksum (written before checksums
    existed, or by a process killed between the two renames) is kept if it loads and holds
    grasps, and its checksum is written then; an empty one is recomputed."""
    path = Path(path)
    if not path.exists():
        return None
    side = _checksum_path(path)
    try:
        if not side.exists():
            grasps = GraspSet.load(path)
            if len(grasps) == 0:
                raise ValueError("it holds no grasps and has no checksum")
            _write_checksum(side, _file_sha256(path))
            return grasps
        if _file_sha256(path) != side.read_text().strip():
            raise ValueError(f"its SHA-256 differs from {side.name}")
        return GraspSet.load(path)
    except Exception as err:  # any damage (zip, pickle, shape errors): recompute it
        warnings.warn(f"annotation cache: {path} is unusable ({type(err).__name__}: {err}); "
                      "it is recomputed", stacklevel=2)
        path.unlink(missing_ok=True)
        side.unlink(missing_ok=True)
        return None


def _store(path: Path, grasps: GraspSet) -> None:
    """Write an entry atomically: the ``.npz`` by rename, then its checksum by rename (a
    crash between the two leaves an entry without checksum, which is recomputed)."""
    tmp = path.with_name(path.stem + f".tmp{os.getpid()}.npz")
    grasps.save(tmp)
    digest = _file_sha256(tmp)
    tmp.replace(path)
    _write_checksum(_checksum_path(path), digest)


def _write_checksum(side: Path, digest: str) -> None:
    tmp = side.with_name(side.name + f".tmp{os.getpid()}")
    tmp.write_text(digest + "\n")
    tmp.replace(side)


@contextlib.contextmanager
def _file_lock(path: Path):
    """An exclusive lock on ``<path>.lock`` while computing the entry (POSIX ``flock``;
    without ``fcntl`` no lock is taken and two processes may both compute it)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(path.with_name(path.name + ".lock"), "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _annotate(mesh, grip: GripperModel, seed: int, cfg: AnnotationConfig) -> GraspSet:
    pts, face = trimesh.sample.sample_surface(mesh, cfg.n_samples, seed=seed)
    P = torch.as_tensor(np.asarray(pts), dtype=torch.float64)
    N = torch.as_tensor(np.asarray(mesh.face_normals)[face], dtype=torch.float64)
    rng = np.random.default_rng(seed)
    seeds = torch.as_tensor(rng.choice(len(P), size=min(cfg.n_seeds, len(P)), replace=False))
    # Candidate settings of the annotation's own, not the single-view detector's defaults
    # (exact normals: the best-aligned one near the extreme; the ground-truth test below
    # decides). Changing them changes every annotation: bump ANNOTATION_VERSION.
    det_cfg = AntipodalConfig(
        candidates=CandidateConfig(depths=cfg.depths),
        contacts=ContactConfig(min_inner_points=3, contact_normal="aligned", extreme_tol=0.003),
        scoring=ScoringConfig(friction_max=1.0, hidden_friction_max=0.4),
        collision=CollisionConfig(corridor=cfg.corridor))
    pos, rot, dep, mid = pair_frames(P, N, seeds, min_distance=grip.min_width + 0.002,
                                     max_distance=grip.max_width - 2 * det_cfg.contacts.clearance,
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
    grasps = GraspSet.from_matrices(rot[idx].cpu().numpy(), res["positions"][idx].cpu().numpy(),
                                    res["scores"][idx].cpu().numpy(),
                                    widths=res["widths"][idx].cpu().numpy(),
                                    heights=np.full(idx.numel(), grip.finger_height),
                                    depths=dep[idx].cpu().numpy())
    # Duplicates first: the ground-truth test below is a per-grasp loop.
    # torch.tensor copies: GraspSet arrays are read-only, which torch cannot share.
    keep = nms(torch.tensor(grasps.positions), torch.tensor(grasps.rotations),
               torch.tensor(grasps.scores), cfg.nms_distance,
               math.radians(cfg.nms_angle_deg), cfg.max_grasps)
    grasps = grasps[keep.cpu().numpy()]
    truth = MeshTruth(mesh, density=cfg.truth_density, seed=seed, plane_z=None)
    # The fingers, palm and corridor were checked against the samples above.
    return grasps[truth.check(grasps, grip, friction=cfg.friction, collisions=False).good]
