"""Annotated grasps of scene objects, for GraspSR and the scripted policy (privileged).

The default source is the mesh annotation of gamma.perception.annotation (imported lazily, so
the simulator works before that module exists): ``annotate(mesh, seed=0)`` returns dense
grasps in the object's mesh frame, which ``world_grasps`` brings into the world with
``GraspSet.transform(T_world_object)``. Results are cached per object geometry (a hash of its
parts) in memory, and on disk by the annotator (its default cache folder). Annotating one mesh
takes seconds, which is why scenes draw objects from a finite pool of instances
(SceneConfig.object_pool): ``annotate_pool`` fills the cache for all of them.
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Callable

import numpy as np

from gamma.grasps import GraspSet
from gamma.sim.scenes.types import SceneObject

#: A grasp source: SceneObject -> GraspSet in the object frame, or None when unavailable.
GraspSource = Callable[[SceneObject], "GraspSet | None"]

_MEMORY: dict[str, GraspSet] = {}
_WARNED = []


def object_geometry_key(obj: SceneObject) -> str:
    """SHA-256 of an object's parts (its geometry in the object frame), a cache key."""
    h = hashlib.sha256()
    for p in obj.parts:
        h.update(p.type.encode())
        for a in (p.size, p.pos, p.quat) + ((p.vertices,) if p.vertices is not None else ()):
            h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


def mesh_annotation_source(obj: SceneObject) -> GraspSet | None:
    """Grasps of ``obj`` from gamma.perception.annotation (object frame), cached.

    Returns None (and warns once) when the annotation module is not installed. The annotator
    keeps its on-disk cache in its default folder (``$GAMMA_CACHE/annotations``).
    """
    key = object_geometry_key(obj)
    if key in _MEMORY:
        return _MEMORY[key]
    try:
        from gamma.perception.annotation import annotate
    except ImportError as err:
        if not _WARNED:
            warnings.warn(f"gamma.perception.annotation unavailable ({err}); GraspSR is False "
                          "and info['grasps_available'] is False", stacklevel=2)
            _WARNED.append(True)
        return None
    grasps = annotate(obj.mesh, seed=0)
    _MEMORY[key] = grasps
    return grasps


def privileged_detector(name: str, sim, seed: int):
    """The privileged detector ``name`` of the episode running in ``sim`` (a PickSim): it
    reads the target's annotation (GraspSR's feasible grasps, none without annotations).

    ``"oracle"``: the in-loop oracle (gamma.perception.oracle.in_loop_oracle); ``"standin"``:
    the stand-in calibrated to the built-in detector (gamma.perception.standin, with the
    robot's settings: ``standin_config``), which also reports the target's infeasible
    grasps. ``seed``: its generator's. ValueError otherwise."""
    feasible = sim.feasible_grasps()
    feasible = GraspSet.empty() if feasible is None else feasible
    if name == "oracle":
        from gamma.perception.oracle import in_loop_oracle

        return in_loop_oracle(feasible, seed)
    if name == "standin":
        from gamma.perception.standin import StandInDetector, standin_config

        return StandInDetector(feasible, sim.infeasible_grasps(),
                               standin_config(sim.robot.name), seed=seed,
                               target_kind=sim.episode.target_object.kind)
    raise ValueError(f"name: expected 'oracle' or 'standin', got {name!r}")


def world_grasps(obj: SceneObject, source: GraspSource = mesh_annotation_source,
                 pose: np.ndarray | None = None) -> GraspSet | None:
    """The grasps of ``obj`` in the world frame.

    Args:
        obj: the object.
        source: object-frame grasp source.
        pose: (4, 4) current ``T_world_object``; the episode's initial pose when None.

    Returns:
        GraspSet (world frame) or None when the source has none.
    """
    local = source(obj)
    if local is None:
        return None
    return local.transform(obj.pose if pose is None else pose)


def analytic_grasps(obj: SceneObject, n_yaw: int = 12, max_width: float = 0.075,
                    depth: float = 0.02, finger_reach: float = 0.04,
                    pad_half_height: float = 0.015) -> GraspSet:
    """Analytic grasps of an object (object frame): a stand-in source for tests and for the
    scripted policy until mesh annotations are available; not the paper's annotation.

    Two families, each with closing axes across which the object is narrower than
    ``max_width`` m:
    - top-down: approach -z through the object's z axis, the grasp point ``depth`` below the
      top but at least ``finger_reach`` (how far the pads extend beyond the grasp point) above
      the bottom; closing axis turning about z in ``n_yaw`` steps over 180 degrees;
    - side: approach horizontal towards the z axis from ``n_yaw`` directions over 360 degrees,
      closing horizontal, height +z; the grasp point on the axis at mid-height, raised so the
      pads (half height ``pad_half_height``) clear the support.

    Returns:
        GraspSet, object frame, scores 1 (top-down) and 0.9 (side).
    """
    v = np.asarray(obj.mesh.vertices)
    top, bottom = float(v[:, 2].max()), float(v[:, 2].min())
    rots, pos, scores = [], [], []
    z_top = min(top, max(top - depth, bottom + finger_reach))
    z_side = max(0.5 * (top + bottom), bottom + pad_half_height + 0.005)
    up = np.array([0.0, 0.0, 1.0])
    for k in range(n_yaw):
        t = np.pi * k / n_yaw
        closing = np.array([np.cos(t), np.sin(t), 0.0])
        if np.ptp(v @ closing) <= max_width:
            approach = -up
            rots.append(np.stack([approach, closing, np.cross(approach, closing)], axis=1))
            pos.append([0.0, 0.0, z_top])
            scores.append(1.0)
    for k in range(n_yaw):
        t = 2 * np.pi * k / n_yaw
        approach = np.array([np.cos(t), np.sin(t), 0.0])
        closing = np.cross(up, approach)  # so that approach x closing = +z (height up)
        if np.ptp(v @ closing) <= max_width:
            rots.append(np.stack([approach, closing, up], axis=1))
            pos.append([0.0, 0.0, z_side])
            scores.append(0.9)
    if not rots:
        return GraspSet.empty()
    return GraspSet.from_matrices(np.array(rots), np.array(pos), np.array(scores))


def pool_instances(pool: int | None = None, first: int = 0) -> list[tuple[str, int]]:
    """(kind, library index) of the instances ``first .. first + pool - 1`` of every kind
    (default pool: SceneConfig().object_pool, the instances training scenes draw)."""
    from gamma.sim.scenes.generator import SceneConfig
    from gamma.sim.scenes.objects import OBJECT_KINDS

    n = SceneConfig().object_pool if pool is None else pool
    return [(k, i) for k in OBJECT_KINDS for i in range(first, first + n)]


def cached_instances(instances) -> list[tuple[str, int]]:
    """The (kind, index) pairs of ``instances`` whose annotation the on-disk cache holds."""
    return [(str(k), int(i)) for k, i in instances if _is_cached((str(k), int(i)))]


def annotate_pool(pool: int | None = None, workers: int = 1, progress: bool = False,
                  missing_only: bool = False, first: int = 0, instances=None) -> dict:
    """Fill the annotation cache for every library instance scenes can draw.

    Args:
        pool: instances per kind (default SceneConfig().object_pool).
        first: the first instance's library index (v2's evaluation instances:
            gamma.sim.episodes.V2_INSTANCES["eval"]).
        instances: (kind, index) pairs to annotate instead of ``pool`` and ``first``.
        workers: processes.
        progress: show a progress bar.
        missing_only: annotate only instances without an on-disk cache entry (the others
            are reported as ``"cached"``).

    Returns:
        dict (kind, index) -> number of grasps (or the error text when annotation failed).
    """
    from tqdm import tqdm

    from gamma.sim.scenes.objects import OBJECT_KINDS

    jobs = (pool_instances(pool, first) if instances is None
            else [(str(k), int(i)) for k, i in instances])
    unknown = [job for job in jobs if job[0] not in OBJECT_KINDS or job[1] < 0]
    if unknown:
        raise ValueError(f"instances: expected (kind, index >= 0) with a kind of "
                         f"{OBJECT_KINDS}, got {unknown[:3]}")
    result = {}
    if missing_only:
        result = {job: "cached" for job in jobs if _is_cached(job)}
        jobs = [job for job in jobs if job not in result]
    bar = tqdm(total=len(jobs), desc="annotating the object pool", unit="object",
               disable=not progress or not jobs)
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            result[job] = _annotate_instance(job)
            bar.update()
    else:
        import multiprocessing as mp

        with mp.get_context("forkserver").Pool(workers) as p:
            for job, value in zip(jobs, p.imap(_annotate_instance, jobs, chunksize=1)):
                result[job] = value
                bar.update()
    bar.close()
    return result


def _is_cached(job) -> bool:
    from gamma.grasps import GripperModel
    from gamma.perception.annotation import (
        AnnotationConfig,
        default_cache_dir,
        load_cached,
        mesh_key,
    )
    from gamma.sim.scenes.objects import library_object

    kind, index = job
    parts, mass = library_object(kind, index)
    obj = SceneObject(f"{kind}{index}", kind, parts, np.zeros(3), np.array([1.0, 0, 0, 0]),
                      mass, instance=index)
    key = mesh_key(obj.mesh, GripperModel(), 0, AnnotationConfig())
    return load_cached(default_cache_dir() / f"{key}.npz") is not None


def _annotate_instance(job):
    from gamma.sim.scenes.objects import library_object

    kind, index = job
    parts, mass = library_object(kind, index)
    obj = SceneObject(f"{kind}{index}", kind, parts, np.zeros(3), np.array([1.0, 0, 0, 0]),
                      mass, instance=index)
    try:
        g = mesh_annotation_source(obj)
    except Exception as err:  # reported per instance, not fatal for the others
        return f"{type(err).__name__}: {err}"
    return -1 if g is None else len(g)


if __name__ == "__main__":
    import sys
    import time

    t0 = time.perf_counter()
    result = annotate_pool(workers=int(sys.argv[1]) if len(sys.argv) > 1 else 1)
    for key, value in result.items():
        print(key, value)
    print(f"{len(result)} instances in {time.perf_counter() - t0:.0f} s")


def _lowest_finger_height(grasps: GraspSet, finger_reach: float, finger_half_span: float,
                          finger_half_height: float) -> np.ndarray:
    """(N,) world height of the lowest corner of each grasp's open finger box, m."""
    R = grasps.rotations
    return (grasps.positions[:, 2] + np.minimum(0.0, R[:, 2, 0] * finger_reach)
            - np.abs(R[:, 2, 1]) * finger_half_span - np.abs(R[:, 2, 2]) * finger_half_height)


def clear_of_support(grasps: GraspSet, support_z: float, margin: float, finger_reach: float,
                     finger_half_span: float, finger_half_height: float) -> np.ndarray:
    """(N,) bool: the lowest corner of each grasp's open fingers stays ``margin`` metres above
    a horizontal support surface at height ``support_z`` (world frame, z up).

    The fingers are boxes reaching ``finger_reach`` past the grasp point along the approach
    axis, ``finger_half_span`` to each side along the closing axis and ``finger_half_height``
    along the height axis.
    """
    low = _lowest_finger_height(grasps, finger_reach, finger_half_span, finger_half_height)
    return low > support_z + margin


def support_backoff(grasps: GraspSet, support_z: float, margin: float, finger_reach: float,
                    finger_half_span: float, finger_half_height: float) -> np.ndarray:
    """(N,) the shortest retreat along each grasp's approach axis (the grasp point moved by
    ``-d * approach``), m, after which its open fingers are ``clear_of_support`` with the same
    arguments: 0 for a grasp already clear, ``inf`` for one whose approach does not descend
    (retreating does not lift it). A retreat leaves the orientation as it is and shortens how
    far the fingers reach past the object by ``d``."""
    low = _lowest_finger_height(grasps, finger_reach, finger_half_span, finger_half_height)
    need = support_z + margin - low
    down = -grasps.rotations[:, 2, 0]  # how much a unit retreat lifts the fingers
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(down > 0, need / down, np.inf)
    # the smallest step past the boundary, so that the strict test of clear_of_support holds
    d = np.where(need < 0, 0.0, d * (1 + 1e-9) + 1e-12)
    return d


def lowest_point(mesh, pose) -> float:
    """World height of a mesh's lowest vertex: ``mesh`` in its object frame, ``pose`` (4, 4)
    ``T_world_object``; for a resting object, the height of its support surface."""
    T = np.asarray(pose, dtype=np.float64)
    return float((np.asarray(mesh.vertices) @ T[:3, :3].T + T[:3, 3])[:, 2].min())
