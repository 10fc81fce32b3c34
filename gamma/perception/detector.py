"""The built-in antipodal grasp detector: geometric, vectorized on torch, no learned weights.

Stands in for GSNet (Sec. IV-A, Eq. (2)) where its weights are not available. Pipeline:

1. drop non-finite points (counted), voxel-downsample, PCA normals over voxel-hashed
   neighbourhoods, oriented towards the camera; points on edges (high surface variation) have
   blended normals and points whose neighbourhood is a line (sparse grazing walls) have none:
   they are neither seeds nor contact walls;
2. seeds by farthest-point sampling, off the dominant plane (the table); candidates in
   single-view mode (approach along the inward normal, closing axes turned about it) and pair
   mode (an opposing point inside the friction cone, approaches all around the closing axis),
   at a few depths;
3. per candidate, the opening from the *observed* extent of the points between the fingers
   (the grasp is re-centred between the extremes, plus a clearance): the far side of an object
   is usually not seen, so the extent is what the camera shows;
4. the contact angle on each side: the normal of the outermost wall point at the extreme;
   if there is no wall point there (the side is not seen), the wall is assumed to run along
   the approach axis and its tilt across the finger height is read from the outline;
5. reject candidates whose opening exceeds the gripper, with too few points between the jaws,
   needing more friction than ``friction_max``, whose fingers or palm lie in space hidden
   behind the observed surface (single views), or whose fingers, palm or approach corridor hit
   any observed point (RoI and scene); single views also reject, where both walls are seen,
   hidden space just beyond a contact (the object may widen there, out of sight), and an
   unseen contact wall whose assumed direction what is seen does not support: one that faces
   away from the camera (closing axis near the line of sight) unless the candidate is
   prismatic (nothing oblique around, the seen opposite wall square: a box), and one among
   visible faces tilted in the closing plane (a polyhedron, whose hidden face may widen or
   narrow) unless the side is a smooth silhouette seen square (a cylinder's side);
6. score = min(1, 1.1 - mu) with mu = tan(the larger contact angle), the smallest friction
   coefficient that holds the grasp (GraspNet-1Billion's convention), times
   ``hidden_penalty`` per unseen side; non-maximum suppression; top-k.

Measured in benchmarks/detector.py (quality against the true meshes, speed on one core).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from gamma.geometry.transforms import check_pose
from gamma.grasps.grasp_set import GraspSet
from gamma.grasps.gripper import GripperModel
from gamma.grasps.symmetry import symmetric_trace
from gamma.perception.candidates import (
    farthest_point_sampling,
    pair_frames,
    single_view_frames,
    voxel_downsample,
)
from gamma.perception.collision import OcclusionGrid, collision_free
from gamma.perception.normals import (
    knn_indices,
    masked_pca,
    orient_towards,
    pca_normals,
    voxel_neighbours,
)
from gamma.perception.protocol import clean_points


@dataclass(frozen=True)
class AntipodalConfig:
    """Settings of ``AntipodalDetector`` (single views; ``FULL_CLOUD`` for complete clouds).
    What the defaults reach is measured by benchmarks/detector.py; the figures quoted per
    field were measured when the field got its default, with the other defaults of then."""

    n_seeds: int = 64
    """Seed points per call (farthest-point sampling over the downsampled RoI)."""
    neighbourhood: int = 384
    """Points around each seed (or contact pair) whose extent and normals a candidate is
    judged on; the final grasps are collision-checked against every observed point."""
    n_rotations: int = 6
    """Single-view closing-axis angles per seed over [0, 180) degrees (30 degree steps)."""
    n_approaches: int = 8
    """Pair-mode approach directions per contact pair over 360 degrees."""
    depths: tuple[float, ...] = (0.01, 0.02, 0.03)
    """Finger reach past the grasp point, metres (GraspNet samples 0.01 to 0.04)."""
    single_view: bool = True
    """Propose single-view candidates (approach along the inward normal)."""
    pair: bool = True
    """Propose pair candidates (needs both contact sides observed: full clouds, meshes)."""
    voxel_size: float = 0.004
    """Voxel edge of the downsampled cloud used for everything after cleaning, metres."""
    normal_radius: int = 2
    """Radius of the PCA normals' neighbourhood, in voxels."""
    sparse_spacing: float = 0.0
    """If > 0: clouds from a depth image whose neighbouring points lie farther apart than
    this at their median depth (``grid_pitch``), metres, get ``normal_radius + 1``. Off by
    default: it trades recall on curved shapes for precision on polyhedra. Measured with
    0.0025 (benchmarks/detector.py --width W, seeds 17 23 31, against off): 160x120 images
    (3.1 mm) hulls 70.9 -> 79.4 %, boxes 97.6 -> 99.2 %, but sphere views with a grasp
    64 -> 38 of 90; 96x72 (5.2 mm) hulls 35.1 -> 40.7 %, cylinders 92.6 -> 98.4 %, boxes
    92.8 -> 88.5 %, sphere views with a grasp 53 -> 13 of 90; 240x180 (2.1 mm) unchanged."""
    normal_orientation: str = "camera"
    """'camera': normals towards the camera (single views); 'centroid': away from the
    cloud's centroid (complete clouds of one convex-ish object)."""
    clearance: float = 0.0065
    """Opening added on each side of the observed extent, metres."""
    occlusion_check: bool = True
    """Reject grasps whose fingers lie in space hidden behind the observed surface (single
    views; off for complete clouds, which have no single camera)."""
    occlusion_tol: float = 0.01
    """Depth behind the observed surface a finger sample may lie at, metres."""
    occlusion_cell: float = 0.002
    """Cell size of the occlusion z-buffer at the cloud's median depth, metres (finer cells
    keep space just beside a silhouette free; empty cells count as free)."""
    occlusion_pixels: float = 1.0
    """... but at least this many pixels of the depth image the cloud came from, when its
    points lie on a pixel grid as seen from ``camera_pose`` (``grid_pitch``): cells finer
    than the pixels leave holes in the z-buffer, which count as free. Measured on 120 views
    per family (0 -> 1): 96x72 images (5 mm between points) boxes 79 -> 92 %, cylinders
    77 -> 87 %, spheres 60 -> 77 %, convex hulls 30 -> 31 %, with about half the grasps;
    240x180 (2 mm) hulls 84 -> 85 %, the rest unchanged. 1.5 gains 2 points on hulls at
    240x180 but costs a quarter of the cylinder grasps. 0 disables it."""
    corridor: float = 0.05
    """Approach distance behind the palm checked for collisions, metres (GraspNet: 5 cm)."""
    min_inner_points: int = 8
    """Downsampled points needed between the jaws."""
    friction_max: float = 0.4
    """Candidates needing a larger friction coefficient are dropped. GraspNet grades mu up to
    1.0; 0.4, the friction the benchmark's ground truth assumes, trades recall for precision
    (the contact angles of single views are estimates; see benchmarks/detector.py)."""
    pair_friction: float = 0.5
    """Friction cone used to find pair partners."""
    wall_angle_deg: float = 20.0
    """A normal within this angle of the approach axis faces the gripper and is not a contact
    wall: a side with only such points at its extreme is treated as unseen (hidden)."""
    max_curvature: float = 0.02
    """Points with a larger surface variation (edges, corners) have blended normals and do not
    count as observed contact walls. Measured against 0.03 with the earlier defaults
    (benchmarks/detector.py, 30 shapes per family and seed, seeds 2024 7 99 5 11 13): hulls
    82.4 -> 83.6 %, boxes 96.3 -> 97.6 %; on seeds 17 23 31 37 41 43 hulls 83.0 -> 83.1 %."""
    min_planarity: float = 0.2
    """Points whose neighbourhood's second variance is below this fraction of the first (a
    line of points, e.g. the one or two scan lines a grazing wall gets) fix no normal: their
    PCA normal is arbitrary about the line, yet their surface variation is ~0, so without
    this test they pass as walls and the best-aligned of them decides the contact angle."""
    hidden_view_max: float = 0.45
    """Single views: a candidate with an unseen contact wall is dropped when its closing axis
    is more aligned with the camera ray than this (|cos|): that wall then faces away from
    the camera, the object's shadow behind it is deep and the assumed wall along the approach
    axis is a guess; near-grazing closing axes leave a thin shadow. Measured on 40 random
    convex hulls: such grasps were 79 % good at |cos| < 0.27, 38 % at |cos| > 0.6; 0.3 gains
    ~3 points of precision there but halves the grasps on boxes; 1 disables the test.
    Prismatic candidates (``prismatic_view_max``) are held to a looser limit."""
    hidden_oblique_max: float = 0.02
    """Single views: a candidate with an unseen contact wall is dropped when more than this
    fraction of the reliable normals among its ``neighbourhood`` points are oblique in its
    closing plane (``oblique_fraction``, ``oblique_range_deg``). The unseen wall is assumed
    to run along the approach axis; that holds on prismatic surfaces (boxes; cylinders
    from above or along their axis), whose visible faces are parallel or perpendicular to
    the approach, and is a guess where the visible faces around are tilted (polyhedra):
    there the face hidden behind the silhouette may widen or narrow by anything the shadow
    allows. Measured on the views of benchmarks/detector.py (300 random convex hulls, 10
    seeds), top-20 grasps with an unseen wall and more than 2 % oblique normals around:
    56 % good on the hulls (467 of 827), versus 1 of 558 such grasps on 90 boxes; on
    cylinders and spheres (90 % and 96 % good) ``silhouette_turn_deg`` keeps most of them.
    1 disables the test."""
    oblique_range_deg: tuple[float, float] = (25.0, 65.0)
    """Tilts of a normal from the approach axis, in the closing plane, that count as oblique,
    degrees: away from faces that face the gripper (0) and walls along the approach (90),
    with a margin for PCA noise and rounded edges."""
    silhouette_turn_deg: float = 45.0
    """Exception to ``hidden_oblique_max``: kept where, on every unseen side, a reliable normal
    within two ``extreme_tol`` of the observed extreme is tilted more than this from the
    approach axis and none at the extreme faces the gripper: the visible surface turns
    towards the approach there, a smooth silhouette (a cylinder's side, a sphere) whose
    hidden rest continues the turn, not a crease into an unknown face. 90 disables it."""
    silhouette_view_max: float = 0.2
    """... and only where the closing axis is within this |cos| of square to the camera ray:
    the shadow behind a silhouette, where the surface may still widen, opens with it."""
    prismatic_view_max: float = 1.0
    """``hidden_view_max`` for prismatic candidates: one unseen wall, at most
    ``prismatic_oblique_max`` oblique normals around and a seen wall within
    ``prismatic_seen_angle_deg`` of square to the closing axis (a box's opposite faces):
    there the assumed wall is supported by what is seen, so a deep shadow is no reason to
    drop it. Measured (benchmarks/detector.py, seeds 2024 and 7): boxes return 9.2 and 9.5
    grasps per view instead of 7.8 and 7.6, 97 % and 95 % good as before."""
    prismatic_oblique_max: float = 0.02
    """Largest oblique fraction (``oblique_fraction``) of a prismatic candidate."""
    prismatic_seen_angle_deg: float = 10.0
    """Largest angle between a prismatic candidate's seen contact normal and its closing
    axis, degrees."""
    probe_offset: float = 0.002
    """Single views, both contact walls observed: space this far beyond each observed
    extreme (at half and full finger depth) must not hide behind the surface, metres; if it
    does, the object may widen there, out of sight, and the true contact lies elsewhere."""
    hidden_friction_max: float = 0.3
    """``friction_max`` for candidates with an unseen contact wall, whose angle is only
    read from the outline (a coarser estimate: a margin under the 0.4 the benchmark's
    ground truth assumes). Measured against 0.4 with the earlier defaults (seeds as
    ``max_curvature``): hulls +1.8 and +1.6 points, boxes 96.3 -> 98.2 %, 11 % fewer cylinder
    grasps."""
    probe_tol: float = 0.003
    """Depth behind the observed surface a probe may lie at, metres."""
    support_plane_fraction: float = 0.3
    """A plane holding at least this fraction of the RoI points (the table) gives no seeds
    (it stays an obstacle); 1 disables the test."""
    single_quarter_slope: float = 1.0
    """Assumed outline slope of an unseen wall seen in only one quarter of the finger height
    (a corner or a thin edge: the contact's orientation is unknown, so mu = 1)."""
    hidden_penalty: float = 0.9
    """Score factor per contact side whose wall was not observed."""
    extreme_tol: float = 0.002
    """Points within this of the extreme along the closing axis count as the contact, m
    (half the voxel: the points of the extreme's own layer)."""
    contact_normal: str = "extreme"
    """Which normal of a seen contact wall gives its contact angle: 'extreme', that of the
    wall point farthest out along the closing axis (the finger touches there first; on a
    polyhedron the best-aligned normal near the extreme is often a neighbouring face that
    the finger does not reach); 'aligned', the best-aligned wall normal within
    ``extreme_tol`` of the extreme (optimistic; what mesh annotation uses, whose normals
    are exact and whose grasps the ground-truth test filters). Measured against 'aligned'
    with the earlier defaults (360 hulls, seeds as ``max_curvature``): hulls 82.7 -> 84.8 %
    for 19 % fewer hull grasps."""
    nms_distance: float = 0.01
    """Non-maximum suppression: grasps closer than this (metres) ..."""
    nms_angle_deg: float = 30.0
    """... and within this rotation angle (half-turn symmetric) of a better one are dropped."""
    top_k: int = 50
    """Grasps returned, best first."""
    min_points: int = 30
    """Clouds with fewer finite points give an empty GraspSet."""
    scene_margin: float = 0.06
    """Scene points farther than this from the RoI's bounding box are ignored, metres."""
    dtype: str = "float32"
    """Torch dtype of the computation ('float32' or 'float64')."""
    device: str = "cpu"
    """Torch device."""
    num_threads: int | None = 1
    """Torch CPU threads while detecting (restored after): the tensors are small, a second
    thread gains ~10 %, and on a busy CPU OpenMP threads slow the call down up to 4x (measured
    with two competing processes on two cores); None leaves torch's setting."""

    def __post_init__(self):
        if self.num_threads is not None and self.num_threads < 1:
            raise ValueError(f"num_threads: must be >= 1 or None, got {self.num_threads}")
        for name in ("n_seeds", "neighbourhood", "n_rotations", "n_approaches", "normal_radius",
                     "top_k", "min_points"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: must be >= 1, got {getattr(self, name)}")
        if not self.depths or any(d <= 0 for d in self.depths):
            raise ValueError(f"depths: need positive depths, got {self.depths}")
        if self.normal_orientation not in ("camera", "centroid"):
            raise ValueError("normal_orientation: expected 'camera' or 'centroid', got "
                             f"{self.normal_orientation!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype: expected 'float32' or 'float64', got {self.dtype!r}")
        if not 0 <= self.min_planarity <= 1:
            raise ValueError(f"min_planarity: must be in [0, 1], got {self.min_planarity}")
        if not 0 <= self.hidden_view_max <= 1:
            raise ValueError(f"hidden_view_max: must be in [0, 1], got {self.hidden_view_max}")
        for name in ("hidden_oblique_max", "silhouette_view_max", "prismatic_view_max",
                     "prismatic_oblique_max"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name}: must be in [0, 1], got {getattr(self, name)}")
        for name in ("silhouette_turn_deg", "prismatic_seen_angle_deg"):
            if not 0 <= getattr(self, name) <= 90:
                raise ValueError(f"{name}: must be in [0, 90], got {getattr(self, name)}")
        lo, hi = self.oblique_range_deg
        if not 0 <= lo < hi <= 90:
            raise ValueError(f"oblique_range_deg: expected 0 <= low < high <= 90, got "
                             f"{self.oblique_range_deg}")
        for name in ("probe_offset", "probe_tol", "friction_max", "hidden_friction_max",
                     "occlusion_pixels", "sparse_spacing"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")
        if self.contact_normal not in ("extreme", "aligned"):
            raise ValueError("contact_normal: expected 'extreme' or 'aligned', got "
                             f"{self.contact_normal!r}")
        if not (self.single_view or self.pair):
            raise ValueError("single_view, pair: enable at least one candidate mode")


#: Full clouds (fused views, mesh samples): normals away from the centroid.
FULL_CLOUD = AntipodalConfig(normal_orientation="centroid", occlusion_check=False)


@dataclass
class DetectionInfo:
    """What the last ``detect`` call did (counts and seconds per stage)."""

    n_input: int = 0
    """Rows of ``points`` received."""
    n_nonfinite: int = 0
    """Rows dropped for NaN or infinite coordinates."""
    n_points: int = 0
    """Points after voxel downsampling."""
    n_candidates: int = 0
    """Candidate grasps scored."""
    n_valid: int = 0
    """Candidates whose opening, inner points and friction passed (before collisions)."""
    seconds: dict = field(default_factory=dict)
    """Wall time per stage, seconds."""
    pixel_pitch: float = 0.0
    """Pixel pitch of the depth image the cloud came from, radians (``grid_pitch``; 0: the
    points are not on a pixel grid as seen from ``camera_pose``, or no setting needed it:
    ``sparse_spacing`` and ``occlusion_pixels`` both off)."""
    normal_radius: int = 0
    """Radius of the normals' neighbourhood used, voxels (``sparse_spacing``)."""
    mu: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(G,) friction coefficient each returned grasp needs, as estimated (best first)."""
    hidden: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """(G,) contact walls of each returned grasp that were not observed (0 to 2)."""
    pair: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    """(G,) bool, returned grasps proposed by the pair mode (else single-view mode)."""


class AntipodalDetector:
    """Weights-free antipodal grasp detector (a ``GraspDetector``).

    Args:
        config: detector settings.
        gripper: gripper dimensions (default ``GripperModel()``).
    """

    def __init__(self, config: AntipodalConfig = AntipodalConfig(),
                 gripper: GripperModel | None = None):
        if not isinstance(config, AntipodalConfig):
            raise ValueError(f"config: expected an AntipodalConfig, got {type(config).__name__}")
        self.config = config
        self.gripper = gripper or GripperModel()
        if max(config.depths) > self.gripper.finger_depth:
            raise ValueError(f"config.depths: must not exceed gripper.finger_depth "
                             f"{self.gripper.finger_depth}, got {config.depths}")
        self.dtype = getattr(torch, config.dtype)
        self.last_info = DetectionInfo()

    def _tensor(self, a) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(a), dtype=self.dtype,
                               device=self.config.device)

    def detect(self, points, camera_pose, *, scene_points=None) -> GraspSet:
        """Detect grasps on a region-of-interest cloud (``GraspDetector.detect``).

        Args:
            points: (N, 3) RoI points, world frame, metres. Non-finite rows are dropped and
                counted in ``last_info.n_nonfinite``.
            camera_pose: (4, 4) rigid ``T_world_camera`` (OpenCV optical frame, metres) of
                the view, checked by ``check_pose``: its position orients the normals, the
                whole pose projects points for the occlusion check.
            scene_points: (M, 3) other observed points, world frame: obstacles for the
                collision check and part of the occlusion z-buffer.

        Returns:
            Up to ``config.top_k`` grasps, world frame, best first, with widths, heights
            (finger height) and depths; empty if fewer than ``config.min_points`` remain.

        Raises:
            ValueError naming ``points``, ``camera_pose`` or ``scene_points``; ``last_info``
                is left as it was.
        """
        n = self.config.num_threads
        if n is None:
            return self._detect(points, camera_pose, scene_points)
        previous = torch.get_num_threads()
        torch.set_num_threads(n)
        try:
            return self._detect(points, camera_pose, scene_points)
        finally:
            torch.set_num_threads(previous)

    def _detect(self, points, camera_pose, scene_points) -> GraspSet:
        """``detect`` with torch threads set."""
        cfg, grip = self.config, self.gripper
        t_start = time.perf_counter()
        info = DetectionInfo()
        # Every input is checked before last_info changes: a rejected call leaves no trace.
        pts, info.n_input, info.n_nonfinite = clean_points(points, "points")
        pose = np.asarray(check_pose(camera_pose, "camera_pose"), dtype=np.float64)
        if pose.shape != (4, 4):
            raise ValueError(f"camera_pose: expected shape (4, 4), got {pose.shape}")
        scene_clean = None if scene_points is None else clean_points(scene_points,
                                                                    "scene_points")[0]
        self.last_info = info
        if pts.shape[0] < cfg.min_points:
            return GraspSet.empty()
        t0 = t_start
        P = voxel_downsample(self._tensor(pts), cfg.voxel_size)
        info.n_points = P.shape[0]
        if P.shape[0] < cfg.min_points:
            return GraspSet.empty()
        obstacles, scene = P, None
        if scene_clean is not None:
            scene = scene_clean
            lo, hi = pts.min(0) - cfg.scene_margin, pts.max(0) + cfg.scene_margin
            scene = scene[np.all((scene > lo) & (scene < hi), axis=1)]
            if len(scene):
                # Scene points only stop the gripper: a coarser grid is enough (a plane still
                # puts a point in every finger-sized box) and keeps the check cheap.
                obstacles = torch.cat([P, voxel_downsample(self._tensor(scene),
                                                           2 * cfg.voxel_size)])
        t1 = time.perf_counter()
        # The image's pixel pitch, if the cloud came from one (0 otherwise); only the
        # settings that use it pay for it (full clouds skip both).
        pitch = 0.0
        if cfg.sparse_spacing > 0 or (cfg.occlusion_check and cfg.occlusion_pixels > 0):
            pitch = grid_pitch(pts, pose)
        radius = cfg.normal_radius
        if cfg.sparse_spacing > 0 and pitch > 0:
            depth = float(np.median((pts - pose[:3, 3]) @ pose[:3, 2]))
            radius += int(pitch * depth > cfg.sparse_spacing)
        info.pixel_pitch, info.normal_radius = pitch, radius
        frames, evals, _ = masked_pca(P, voxel_neighbours(P, cfg.voxel_size, radius))
        curvature = evals[:, 2] / evals.sum(-1).clamp_min(1e-20)
        normals = frames[:, :, 2]
        if cfg.normal_orientation == "camera":
            normals = orient_towards(normals, P, self._tensor(pose[:3, 3]))
        else:
            normals = -orient_towards(normals, P, P.mean(0))
        t2 = time.perf_counter()
        seedable = torch.ones(P.shape[0], dtype=torch.bool, device=P.device)
        if cfg.support_plane_fraction < 1:
            seedable = ~dominant_plane(P, cfg.voxel_size, cfg.support_plane_fraction)
            if int(seedable.sum()) < cfg.min_points:
                seedable[:] = True
        # Blended normals on edges are neither a face nor a contact wall: no seeds there, and
        # such points do not count as observed contact walls.
        normal_ok = (curvature < cfg.max_curvature) & \
            (evals[:, 1] >= cfg.min_planarity * evals[:, 0])
        if int((seedable & normal_ok).sum()) >= cfg.min_points:
            seedable &= normal_ok
        seed_pool = torch.nonzero(seedable)[:, 0]
        seeds = seed_pool[farthest_point_sampling(P[seed_pool], cfg.n_seeds)]
        groups = []
        if cfg.single_view:
            # Closing axes start from the main axis of a patch the size of the gripper, so
            # that one of the turns lines up with a face's edges.
            nb = knn_indices(P[seeds], P, cfg.neighbourhood)
            tangent = pca_normals(P, nb)[0][:, :, 0]
            pos, rot, dep, _ = single_view_frames(P[seeds], normals[seeds], tangent,
                                                  cfg.n_rotations, cfg.depths)
            groups.append((pos, rot, dep, nb))
        if cfg.pair:
            pos, rot, dep, mid = pair_frames(
                P, normals, seeds, min_distance=grip.min_width + 0.002,
                max_distance=grip.max_width - 2 * cfg.clearance, friction=cfg.pair_friction,
                n_approaches=cfg.n_approaches, depths=cfg.depths)
            if pos.shape[0]:
                groups.append((pos, rot, dep, knn_indices(mid, P, cfg.neighbourhood)))
        t3 = time.perf_counter()
        if not groups:
            return GraspSet.empty()
        results = [evaluate_groups(P, normals, *g, grip, cfg, normal_ok,
                                   n_depths=len(cfg.depths)) for g in groups]
        res = {k: torch.cat([r[k] for r in results]) for k in results[0]}
        rot = torch.cat([g[1].reshape(-1, 3, 3) for g in groups])
        dep = torch.cat([g[2].reshape(-1) for g in groups])
        info.n_candidates = rot.shape[0]
        valid = res["valid"]
        if cfg.occlusion_check:
            valid = valid & ~self._unsupported_hidden_walls(
                P, normals, normal_ok, groups, res, rot, dep, valid, self._tensor(pose[:3, 3]))
        info.n_valid = int(valid.sum())
        t4 = time.perf_counter()
        # Collision and occlusion checks cost most per candidate, so they run on the best
        # candidates first, a batch at a time, until NMS has top_k grasps.
        order = torch.nonzero(valid)[:, 0]
        order = order[torch.argsort(res["scores"][order], descending=True, stable=True)]
        grid = None
        pool = torch.zeros(0, dtype=torch.int64, device=P.device)
        keep = pool
        angle = math.radians(cfg.nms_angle_deg)
        for start in range(0, order.numel(), 2 * cfg.top_k):
            idx = order[start:start + 2 * cfg.top_k]
            if keep.numel():
                # Greedy NMS keeps what it kept from a prefix of the score order, so batch
                # members next to a kept grasp are suppressed whatever their collisions.
                near = similar(res["positions"][idx], rot[idx], res["positions"][keep],
                               rot[keep], cfg.nms_distance, angle).any(1)
                idx = idx[~near]
            if cfg.occlusion_check and idx.numel():
                grid = grid or self._occlusion_grid(pts, scene, pose, pitch)
                idx = idx[self._fingers_visible(grid, res["positions"][idx], rot[idx],
                                                res["widths"][idx], dep[idx],
                                                res["hidden"][idx] == 0)]
            ok = collision_free(obstacles, res["positions"][idx], rot[idx], res["widths"][idx],
                                dep[idx], grip, cfg.corridor)
            pool = torch.cat([keep, idx[ok]])
            keep = pool[nms(res["positions"][pool], rot[pool], res["scores"][pool],
                            cfg.nms_distance, angle, cfg.top_k)]
            if keep.numel() >= cfg.top_k:
                break
        idx = keep
        t5 = time.perf_counter()
        info.seconds = {"clean_downsample": t1 - t0, "normals": t2 - t1,
                        "candidates": t3 - t2, "evaluate": t4 - t3, "collision_nms": t5 - t4}
        if idx.numel() == 0:
            return GraspSet.empty()
        n = idx.numel()
        n_single = groups[0][1].shape[0] * groups[0][1].shape[1] if cfg.single_view else 0
        info.mu = res["mu"][idx].double().cpu().numpy()
        info.hidden = res["hidden"][idx].cpu().numpy()
        info.pair = idx.cpu().numpy() >= n_single
        return GraspSet.from_matrices(
            rot[idx].double().cpu().numpy(), res["positions"][idx].double().cpu().numpy(),
            res["scores"][idx].double().cpu().numpy(),
            widths=res["widths"][idx].double().cpu().numpy(),
            heights=np.full(n, grip.finger_height), depths=dep[idx].double().cpu().numpy())


    def _unsupported_hidden_walls(self, P, normals, normal_ok, groups, res, rot, dep, valid,
                                  camera_position) -> torch.Tensor:
        """(C,) bool: valid single-view candidates with an unseen contact wall whose assumed
        direction (along the approach axis) what is seen does not support: a deep shadow
        (``hidden_view_max``) unless prismatic (``prismatic_view_max``), or oblique normals
        around (``hidden_oblique_max``) unless a smooth silhouette (``silhouette_turn_deg``,
        ``silhouette_view_max``). Judged on the candidates' ``neighbourhood`` points."""
        cfg = self.config
        out = torch.zeros_like(valid)
        sel = torch.nonzero(valid & (res["hidden"] > 0))[:, 0]
        if sel.numel() == 0:
            return out
        # The neighbourhood of each selected candidate: the groups' candidates are
        # concatenated, J per group.
        nbs, start = [], 0
        for g in groups:
            n_group, j = g[1].shape[:2]
            m = (sel >= start) & (sel < start + n_group * j)
            nbs.append(g[3][torch.div(sel[m] - start, j, rounding_mode="floor")])
            start += n_group * j
        nb = torch.cat(nbs)
        pos, r, hidden = res["positions"][sel], rot[sel], res["hidden"][sel]
        b = r[:, :, 1]
        oblique = oblique_fraction(normals, nb, r, normal_ok, cfg.oblique_range_deg)
        deep = deep_unseen_wall(pos, b, hidden, camera_position, cfg.hidden_view_max)
        # The contact sides decide the two exceptions; only their candidates need them.
        maybe_prismatic = deep & (oblique <= cfg.prismatic_oblique_max) & (hidden == 1) & \
            ~deep_unseen_wall(pos, b, hidden, camera_position, cfg.prismatic_view_max)
        tilted = oblique > cfg.hidden_oblique_max
        maybe_smooth = tilted & ~deep & ~deep_unseen_wall(pos, b, hidden, camera_position,
                                                          cfg.silhouette_view_max)
        ask = torch.nonzero(maybe_prismatic | maybe_smooth)[:, 0]
        if ask.numel():
            seen_angle, smooth = contact_sides(P, normals, normal_ok, pos[ask], r[ask],
                                               res["widths"][sel[ask]], dep[sel[ask]], nb[ask],
                                               self.gripper, cfg)
            square = (seen_angle >= 0) & \
                (seen_angle <= math.radians(cfg.prismatic_seen_angle_deg))
            deep[ask[maybe_prismatic[ask] & square]] = False
            tilted[ask[maybe_smooth[ask] & smooth]] = False
        out[sel[deep | tilted]] = True
        return out

    def _occlusion_grid(self, pts, scene, pose, pitch: float) -> OcclusionGrid:
        """z-buffer of every observed point, cells ``occlusion_cell`` wide at median depth and
        at least ``occlusion_pixels`` of the image's pixel ``pitch`` (radians)."""
        cfg = self.config
        cloud_t = self._tensor(pts if scene is None else np.concatenate([pts, scene]))
        pose_t = self._tensor(pose)
        depth = ((cloud_t - pose_t[:3, 3]) @ pose_t[:3, 2]).median().clamp_min(0.05)
        cell = float(cfg.occlusion_cell / depth)
        if cfg.occlusion_pixels > 0:
            cell = max(cell, cfg.occlusion_pixels * pitch)
        return OcclusionGrid(cloud_t, pose_t, cell)

    def _fingers_visible(self, grid, positions, rotations, widths, depths, probe):
        """(V,) bool: no finger sample of each grasp hides behind the observed surface, nor,
        where ``probe`` (V,) bool is set, a probe just beyond an observed contact."""
        cfg, grip = self.config, self.gripper
        # 11 samples per grasp: each finger's centre line at mid and full depth at +-h/4, and
        # the palm's centre line at its middle and ends (a palm in unseen space may sit in
        # the object's hidden back).
        fx = torch.stack([depths / 2, depths], -1)                        # (V, 2)
        fy = torch.stack([-(widths / 2 + grip.finger_width / 2),
                          widths / 2 + grip.finger_width / 2], -1)        # (V, 2)
        fz = torch.tensor([-grip.finger_height / 4, grip.finger_height / 4], dtype=fx.dtype,
                          device=fx.device)
        fingers = torch.stack(torch.broadcast_tensors(
            fx[:, :, None, None], fy[:, None, :, None], fz[None, None, None, :]), -1)
        px = (depths - grip.finger_depth - grip.palm_depth / 2)[:, None].expand(-1, 3)
        py = widths[:, None] * torch.tensor([-0.5, 0.0, 0.5], dtype=fx.dtype, device=fx.device)
        palm = torch.stack([px, py, torch.zeros_like(px)], -1)            # (V, 3, 3)
        local = torch.cat([fingers.reshape(positions.shape[0], -1, 3), palm], 1)
        world = positions[:, None] + local @ rotations.transpose(1, 2)
        hidden = grid.occluded(world.reshape(-1, 3), cfg.occlusion_tol)
        out = ~hidden.reshape(positions.shape[0], -1).any(1)
        if bool(probe.any()):
            # The re-centred opening is the observed extent plus ``clearance`` per side.
            off = cfg.probe_offset - cfg.clearance
            sel = torch.nonzero(probe)[:, 0]
            qy = torch.stack([-(widths[sel] / 2 + off), widths[sel] / 2 + off], -1)
            qx = torch.stack([depths[sel] / 2, depths[sel]], -1)
            q = torch.stack(torch.broadcast_tensors(
                qx[:, :, None, None], qy[:, None, :, None], fz[None, None, None, :]), -1)
            q = positions[sel, None] + q.reshape(sel.numel(), -1, 3) @ \
                rotations[sel].transpose(1, 2)
            behind = grid.occluded(q.reshape(-1, 3), cfg.probe_tol)
            out[sel] &= ~behind.reshape(sel.numel(), -1).any(1)
        return out


def grid_pitch(points: np.ndarray, camera_pose: np.ndarray, min_gaps: int = 20) -> float:
    """Pixel pitch of a cloud back-projected from a depth image, radians (0 if none shows).

    The points of a depth image lie on rays through a pixel grid: their normalised image
    coordinates x/z, y/z take a few distinct values one pitch apart. Sorted, the gaps
    between distinct values are the pitch (or multiples, where columns are empty); a cloud
    from elsewhere (fused views, mesh samples, a wrong pose) has no such gaps and gives 0.

    Args:
        points: (N, 3) world frame, metres.
        camera_pose: (4, 4) ``T_world_camera`` (OpenCV optical frame).
        min_gaps: fewer distinct coordinate steps than this give 0.

    Returns:
        The median gap between distinct image coordinates (both axes), radians at the
        optical axis (tan of the pixel angle).
    """
    local = (np.asarray(points, dtype=np.float64) - camera_pose[:3, 3]) @ camera_pose[:3, :3]
    local = local[local[:, 2] > 1e-6]
    gaps = []
    for axis in (0, 1):
        c = np.sort(local[:, axis] / local[:, 2])
        d = np.diff(c)
        # Points of one pixel column share the coordinate up to rounding (~1e-7 here): a
        # pixel of a 4,000-pixel-wide image at 90 degrees is 5e-4.
        gaps.append(d[d > 1e-5])
    gaps = np.concatenate(gaps)
    if gaps.size < min_gaps:
        return 0.0
    pitch = float(np.median(gaps))
    # A grid has most gaps at one pitch; scattered points have gaps of every size.
    return pitch if np.mean(np.abs(gaps - pitch) < 0.05 * pitch) > 0.5 else 0.0


def deep_unseen_wall(positions: torch.Tensor, closing: torch.Tensor, hidden: torch.Tensor,
                     camera_position: torch.Tensor, max_cos: float) -> torch.Tensor:
    """(C,) bool: candidates with an unseen contact wall whose closing axis is more aligned
    with the camera ray than ``max_cos``.

    Such a wall faces away from the camera, behind a deep shadow of the object: what it
    looks like (the detector assumes a wall along the approach axis) is a guess. A closing
    axis across the line of sight leaves unseen walls near grazing, with a thin shadow.

    Args:
        positions: (C, 3) grasp points, world frame, metres.
        closing: (C, 3) unit closing axes, world frame.
        hidden: (C,) unseen contact walls per candidate (0 to 2).
        camera_position: (3,) camera centre, world frame, metres.
        max_cos: largest allowed |cos| between the closing axis and the ray to the camera.
    """
    ray = positions - camera_position
    cos = ((ray * closing).sum(1) / ray.norm(dim=1).clamp_min(1e-12)).abs()
    return (hidden > 0) & (cos > max_cos)


def oblique_fraction(normals: torch.Tensor, neighbours: torch.Tensor, rotations: torch.Tensor,
                     normal_ok: torch.Tensor, range_deg: tuple[float, float]) -> torch.Tensor:
    """Fraction of the reliable normals around each grasp that are tilted in its closing
    plane: neither facing the gripper nor a wall along the approach axis.

    A normal's tilt is the angle of its projection on the (approach, closing) plane from the
    approach axis; normals nearly along the height axis (projection below half their length)
    do not count, so that a surface curved only about the closing axis (a cylinder grasped
    along its axis) reads as prismatic.

    Args:
        normals: (N, 3) unit normals (sign ignored).
        neighbours: (C, K) indices of the points around each grasp.
        rotations: (C, 3, 3) grasp rotations (columns approach, closing, height).
        normal_ok: (N,) bool, points whose normal is reliable.
        range_deg: (low, high) tilts that count as oblique, degrees.

    Returns:
        (C,) fraction in [0, 1] (0 where a grasp has no reliable normal around).
    """
    c, k = neighbours.shape
    flat = neighbours.reshape(-1)
    nb = normals.index_select(0, flat).reshape(c, k, 3)
    ok = normal_ok.index_select(0, flat).reshape(c, k)
    ab = torch.bmm(nb, rotations[:, :, :2]).abs()                     # (C, K, 2)
    na, nc = ab[..., 0], ab[..., 1]
    # tan(low) < |n.b| / |n.a| < tan(high), without the division.
    lo, hi = (math.tan(math.radians(a)) for a in range_deg)
    oblique = (nc > lo * na) & (nc < hi * na) & (na * na + nc * nc > 0.25) & ok
    return oblique.sum(-1).to(normals.dtype) / ok.sum(-1).clamp_min(1).to(normals.dtype)


def contact_sides(points, normals, normal_ok, positions, rotations, widths, depths,
                  neighbours, gripper: GripperModel,
                  cfg: AntipodalConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Per grasp, the observed contact walls' worst angle and whether every unseen side is a
    smooth silhouette; the sides as ``evaluate_groups`` judges them (a side is seen if a
    reliable wall normal lies within ``extreme_tol`` of its extreme).

    Args:
        points: (N, 3) downsampled RoI points, world frame, metres.
        normals: (N, 3) their unit normals.
        normal_ok: (N,) bool, reliable normals.
        positions: (C, 3) re-centred grasp points; rotations: (C, 3, 3); widths, depths:
            (C,) metres, as ``evaluate_groups`` returns them.
        neighbours: (C, K) indices of the points each grasp was judged on.
        gripper: gripper dimensions.
        cfg: detector settings (``wall_angle_deg``, ``extreme_tol``, ``silhouette_turn_deg``).

    Returns:
        seen_angle: (C,) the larger angle between a seen wall's best-aligned normal and the
            closing axis, radians (-1 where no wall is seen);
        smooth: (C,) bool, on every unseen side a reliable normal within two
            ``extreme_tol`` of the extreme is tilted more than ``silhouette_turn_deg`` from
            the approach axis and none at the extreme faces the gripper.
    """
    c, k = neighbours.shape
    flat = neighbours.reshape(-1)
    local = torch.bmm(points.index_select(0, flat).reshape(c, k, 3) - positions[:, None],
                      rotations)
    nl = torch.bmm(normals.index_select(0, flat).reshape(c, k, 3), rotations)
    ok = normal_ok.index_select(0, flat).reshape(c, k)
    x, y, z = local.unbind(-1)
    inside = (z.abs() < gripper.finger_height / 2) & (y.abs() < widths[:, None] / 2) & \
        (x > (depths - gripper.finger_depth)[:, None]) & (x < depths[:, None])
    na, nb = nl[..., 0].abs(), nl[..., 1].abs()
    wall = ok & (na < math.cos(math.radians(cfg.wall_angle_deg)))
    turned = ok & (na < math.cos(math.radians(cfg.silhouette_turn_deg)))
    smooth = torch.ones(c, dtype=torch.bool, device=points.device)
    seen_angle = torch.full((c,), -1.0, dtype=points.dtype, device=points.device)
    for sy in (y, -y):
        ext = ((sy + _BIG) * inside.to(sy.dtype)).amax(-1, keepdim=True) - _BIG
        at = inside & (sy >= ext - cfg.extreme_tol)
        best = ((nb + 1.0) * (at & wall).to(nb.dtype)).amax(-1) - 1.0
        seen = best > -1.0
        seen_angle = torch.where(seen, torch.maximum(seen_angle,
                                                     torch.arccos(best.clamp(0, 1))), seen_angle)
        turns = (inside & turned & (sy >= ext - 2 * cfg.extreme_tol)).any(-1)
        # A reliable normal facing the gripper at the extreme: a face ends there (a crease).
        crease = (at & ok & ~wall).any(-1)
        smooth &= seen | (turns & ~crease)
    return seen_angle, smooth


def dominant_plane(points: torch.Tensor, tol: float, min_fraction: float,
                   iterations: int = 64) -> torch.Tensor:
    """Inliers of the largest plane of a cloud (deterministic RANSAC), if it is large enough.

    Args:
        points: (N, 3) metres.
        tol: inlier distance, metres.
        min_fraction: the plane must hold at least this fraction of the points.
        iterations: random triples tried (seeded: the same cloud gives the same plane).

    Returns:
        (N,) bool inlier mask; all False when no plane is large enough.
    """
    n = points.shape[0]
    gen = torch.Generator().manual_seed(0)
    tri = torch.randint(0, n, (iterations, 3), generator=gen).to(points.device)
    p0, p1, p2 = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    normal = torch.cross(p1 - p0, p2 - p0, dim=1)
    norm = normal.norm(dim=1, keepdim=True)
    normal = normal / norm.clamp_min(1e-12)
    dist = ((points[None] - p0[:, None]) * normal[:, None]).sum(-1).abs()   # (I, N)
    inliers = (dist < tol) & (norm > 1e-9)
    counts = inliers.sum(1)
    best = int(counts.argmax())
    if counts[best] < min_fraction * n:
        return torch.zeros(n, dtype=torch.bool, device=points.device)
    return inliers[best]


#: Metres: an offset that turns a masked max into a product, (v + _BIG) * mask (torch.where
#: is slow on the CPU); empty masks give -_BIG.
_BIG = 1e3


def evaluate_groups(points, normals, positions, rotations, depths, neighbours,
                    gripper: GripperModel, cfg: AntipodalConfig,
                    normal_ok: torch.Tensor | None = None, n_depths: int = 1) -> dict:
    """Opening, re-centred position, contact score and validity of grouped candidates.

    The fingers close on ``points``; only each group's ``neighbours`` are looked at (the
    caller checks the final grasps against every observed point with ``collision_free``).

    Args:
        points: (N, 3) RoI points, world frame, metres.
        normals: (N, 3) their unit normals (sign ignored).
        positions: (G, J, 3) candidate grasp points before re-centring.
        rotations: (G, J, 3, 3) candidate rotations (columns approach, closing, height).
        depths: (G, J) finger reach past the grasp point, metres.
        neighbours: (G, K) indices of the points around each group.
        gripper: gripper dimensions.
        cfg: detector settings (clearance, friction, wall angle, ...).
        normal_ok: (N,) bool, points whose normal is reliable (flat neighbourhood); None: all.
        n_depths: J = R * n_depths with the depth fastest, as ``single_view_frames`` and
            ``pair_frames`` return them: the candidates of one rotation share their axes and
            differ only along the approach axis, so point coordinates are computed once per
            rotation (checked).

    Returns:
        dict of flat (G * J) tensors: ``positions`` (., 3) re-centred grasp points,
        ``widths``, ``scores`` in [0, 1], ``mu`` (friction needed), ``hidden`` (unseen
        contact walls, 0 to 2), ``valid`` (opening, inner points and friction; collisions
        with the whole scene are not yet checked).
    """
    g, j = depths.shape
    k = neighbours.shape[1]
    nd = n_depths
    if j % nd:
        raise ValueError(f"n_depths: must divide the {j} candidates per group, got {nd}")
    nr = j // nd
    rot4 = rotations.reshape(g, nr, nd, 3, 3)
    pos4 = positions.reshape(g, nr, nd, 3)
    rot_r, pos_r = rot4[:, :, 0], pos4[:, :, 0]                         # (G, R, ...)
    if nd > 1 and not torch.allclose(rot4, rot_r[:, :, None].expand_as(rot4)):
        raise ValueError("rotations: candidates of one rotation must share it across depths")
    flat = neighbours.reshape(-1)
    nbp = points.index_select(0, flat).reshape(g, k, 3)
    nbn = normals.index_select(0, flat).reshape(g, k, 3)
    axes = rot_r.transpose(2, 3).reshape(g, 3 * nr, 3)                # rows a, b, c per rot.
    # (G, R, 3, K) layout: every reduction below runs over the contiguous last axis.
    local = torch.bmm(axes, nbp.transpose(1, 2)).reshape(g, nr, 3, k)
    local = local - (pos_r[:, :, None, :] @ rot_r).reshape(g, nr, 3, 1)
    x, y, z = (local[:, :, i].contiguous() for i in range(3))           # (G, R, K)
    nl = torch.bmm(axes, nbn.transpose(1, 2)).reshape(g, nr, 3, k)
    na, nb = nl[:, :, 0].abs(), nl[:, :, 1].abs()
    hh = gripper.finger_height / 2
    reach = gripper.max_width / 2 + gripper.finger_width
    # Depth d moves the grasp point along the approach axis: x_d = x + shift_d.
    shift = ((pos_r[:, :, None] - pos4) * rot_r[:, :, None, :, 0]).sum(-1)  # (G, R, D)
    dep = depths.reshape(g, nr, nd)
    lo = (dep - gripper.finger_depth - shift)[..., None]
    hi = (dep - shift)[..., None]
    # Masks stay bool (& is nearly free) and become float once: float x bool products take a
    # slow path in torch on the CPU, float x float ones do not.
    band = (z.abs() < hh) & (y.abs() < reach)                          # (G, R, K)
    xd = x[:, :, None]
    inside = band[:, :, None] & (xd > lo) & (xd < hi)                   # (G, R, D, K)
    inside_f = inside.to(y.dtype)
    count = inside_f.sum(-1)                                            # (G, R, D)
    ymax = ((y + _BIG)[:, :, None] * inside_f).amax(-1) - _BIG
    ymin = _BIG - ((_BIG - y)[:, :, None] * inside_f).amax(-1)
    width = ymax - ymin + 2 * cfg.clearance
    centre = (ymax + ymin) / 2
    ok = (count >= cfg.min_inner_points) & (width <= gripper.max_width) & \
        (width >= gripper.min_width)
    # Contact angles only for the candidates whose opening fits (rows of a flat (C, K) view;
    # row // D is the row of its rotation).
    rows = torch.nonzero(ok.reshape(-1))[:, 0]
    mu = torch.full((g * j,), float("inf"), dtype=y.dtype, device=y.device)
    hidden = torch.zeros(g * j, dtype=torch.int64, device=y.device)
    if rows.numel():
        rrows = torch.div(rows, nd, rounding_mode="floor")

        def pick(t):
            return t.reshape(g * nr, k).index_select(0, rrows)

        wall = na < math.cos(math.radians(cfg.wall_angle_deg))
        if normal_ok is not None:
            wall = wall & normal_ok.index_select(0, flat).reshape(g, 1, k)
        ins = inside.reshape(g * j, k).index_select(0, rows)
        m_sub, h_sub = _contact_friction(pick(y), pick(z), pick(nb), ins, pick(wall) & ins,
                                         ymax.reshape(-1)[rows], ymin.reshape(-1)[rows], hh,
                                         cfg)
        mu[rows], hidden[rows] = m_sub, h_sub
    # An unseen wall's angle is read from the outline, a coarser estimate: a tighter cone.
    ok = ok.reshape(-1) & (mu <= torch.where(hidden > 0, cfg.hidden_friction_max,
                                             cfg.friction_max))
    score = (1.1 - mu.clamp_max(10)).clamp(0, 1) * cfg.hidden_penalty ** hidden.to(mu.dtype)
    ok_f = ok.to(mu.dtype)
    new_pos = positions.reshape(-1, 3) + (centre.reshape(-1) * ok_f)[:, None] * \
        rotations.reshape(-1, 3, 3)[:, :, 1]
    return {"positions": new_pos, "widths": width.reshape(-1) * ok_f, "scores": score * ok_f,
            "mu": mu, "hidden": hidden, "valid": ok}


def _contact_friction(y, z, nb, inside, wall, ymax, ymin, hh: float, cfg: AntipodalConfig):
    """Friction needed and number of unseen contact walls, (C, K) rows -> (C,), (C,).

    Args:
        y, z: (C, K) closing and height coordinates of the points, metres.
        nb: (C, K) |normal . closing axis| of the points.
        inside: (C, K) bool, points in the closing region.
        wall: (C, K) bool, inside points whose normal can be a contact wall.
        ymax, ymin: (C,) extremes of y over the closing region.
        hh: half the finger height, metres.
        cfg: detector settings.

    Per side: the normal of the wall point farthest out (``contact_normal='extreme'``) or
    the best-aligned wall normal (``'aligned'``) among the points within ``extreme_tol`` of
    the extreme; with no wall point there, the wall is unseen and assumed to run along the
    approach axis, its tilt across the finger height taken from the outline: the extremes in
    the outermost occupied quarters of the finger band.
    """
    quarter = ((z + hh) * (2 / hh)).floor_().clamp_(0, 3).long()
    inside_f = inside.to(y.dtype)
    qi = torch.arange(4, dtype=y.dtype, device=y.device)
    angles, hidden = [], torch.zeros(y.shape[0], dtype=torch.int64, device=y.device)
    for ext, sign in ((ymax, 1.0), (ymin, -1.0)):
        sy = y if sign > 0 else -y
        near = (wall & (sy >= (sign * ext)[:, None] - cfg.extreme_tol)).to(y.dtype)
        best = ((nb + 1.0) * near).amax(-1) - 1.0
        seen = best > -1.0
        if cfg.contact_normal == "extreme":
            # The wall point farthest out (rows without one keep best = -1: unseen).
            outer = ((sy + _BIG) * near).argmax(-1, keepdim=True)
            best = torch.where(seen, nb.gather(-1, outer)[:, 0], best)
        # Extreme per quarter in one scatter; empty quarters stay at 0, i.e. -_BIG after.
        shifted = (sy + _BIG) * inside_f
        qext = torch.zeros((y.shape[0], 4), dtype=y.dtype, device=y.device).scatter_reduce_(
            1, quarter, shifted, reduce="amax") - _BIG
        occupied = qext > -_BIG / 2
        first = torch.where(occupied, qi, torch.full_like(qi, 9.0)).amin(-1)
        last = torch.where(occupied, qi, torch.full_like(qi, -9.0)).amax(-1)
        e_first = qext.gather(-1, first.clamp(0, 3).long()[:, None])[:, 0]
        e_last = qext.gather(-1, last.clamp(0, 3).long()[:, None])[:, 0]
        span = (last - first) * (hh / 2)
        slope = torch.where(span > 0, (e_last - e_first) / span.clamp_min(1e-9),
                            torch.full_like(span, cfg.single_quarter_slope))
        angles.append(torch.where(seen, torch.arccos(best.clamp(0, 1)), torch.atan(slope.abs())))
        hidden = hidden + (~seen).to(hidden.dtype)
    return torch.tan(torch.maximum(angles[0], angles[1])), hidden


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
