"""``AntipodalDetector``: the stages of the package run in order on one RoI cloud.

Clean and downsample (``surface``), normals (``surface``), seeds and candidates
(``proposals``), opening, contacts and score (``contacts``, ``scoring``), single-view
hidden-wall tests (``hidden_walls``); then, best first and a batch at a time, occlusion
(``visibility``), collisions (``gamma.perception.collision``) and suppression
(``suppression``) until ``top_k`` grasps remain.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from gamma.geometry.transforms import check_pose
from gamma.grasps.grasp_set import GraspSet
from gamma.grasps.gripper import GripperModel
from gamma.perception.candidates import voxel_downsample
from gamma.perception.collision import MultiViewOcclusion, collision_free
from gamma.perception.detector.config import AntipodalConfig
from gamma.perception.detector.contacts import evaluate_groups
from gamma.perception.detector.hidden_walls import unsupported_hidden_walls
from gamma.perception.detector.proposals import propose, select_seeds
from gamma.perception.detector.scoring import friction_ok
from gamma.perception.detector.suppression import nms, similar
from gamma.perception.detector.surface import (
    grid_pitch,
    needs_pitch,
    normal_radius,
    surface_normals,
)
from gamma.perception.detector.visibility import (
    fingers_visible,
    observing_cameras,
    occlusion_grid,
)
from gamma.perception.detector.wall_prior import load_wall_prior, prior_inputs
from gamma.perception.protocol import View, clean_points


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
    prior: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(G,) the wall prior's probability of a good grasp for the returned grasps it kept
    (``wall_prior.learned``), NaN for the others (which passed the hand-made tests)."""
    prior_inputs: tuple = ()
    """The prior's inputs of the returned grasps it kept, (patch (P, K, 7), features (P, 8))
    numpy arrays in their order (``wall_prior.prior_inputs``); () without the prior."""


#: The default settings (frozen: one instance serves every detector).
DEFAULT_CONFIG = AntipodalConfig()


class AntipodalDetector:
    """Weights-free antipodal grasp detector (a ``GraspDetector``).

    Args:
        config: detector settings.
        gripper: gripper dimensions (default ``GripperModel()``).
        wall_prior: with ``config.wall_prior.learned``, a function (patch (C, K, 7),
            features (C, 8)) -> (C,) probabilities of a good grasp
            (``wall_prior.WallPrior``) and its patch size, as ``(function, K)``; None: the
            weights of ``config.wall_prior.prior_weights`` (default: shipped).
    """

    def __init__(self, config: AntipodalConfig = DEFAULT_CONFIG,
                 gripper: GripperModel | None = None,
                 wall_prior: tuple[Callable, int] | None = None):
        if not isinstance(config, AntipodalConfig):
            raise ValueError(f"config: expected an AntipodalConfig, got {type(config).__name__}")
        self.config = config
        self.gripper = gripper or GripperModel()
        depths = config.candidates.depths
        if max(depths) > self.gripper.finger_depth:
            raise ValueError(f"config.depths: must not exceed gripper.finger_depth "
                             f"{self.gripper.finger_depth}, got {depths}")
        self.dtype = getattr(torch, config.compute.dtype)
        self.last_info = DetectionInfo()
        self.wall_prior = None
        if config.wall_prior.learned:
            if wall_prior is None:
                prior = load_wall_prior(config.wall_prior.prior_weights)
                wall_prior = (prior, prior.points)
            self.wall_prior = wall_prior

    def _tensor(self, a) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(a), dtype=self.dtype,
                               device=self.config.compute.device)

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
            Up to ``config.suppression.top_k`` grasps, world frame, best first, with widths,
            heights (finger height) and depths; empty if fewer than
            ``config.surface.min_points`` remain.

        Raises:
            ValueError naming ``points``, ``camera_pose`` or ``scene_points``; ``last_info``
                is left as it was.
        """
        return self._threaded([View(points, camera_pose, scene_points)], "")

    def detect_views(self, views) -> GraspSet:
        """Detect grasps on the RoI clouds of several views of one target, the last the
        current one (``gamma.perception.protocol.detect_views``).

        The views' RoI points are one cloud; each normal faces a camera that observed its
        point; space counts as hidden only where it lies behind the observed surface in
        every view (so a finger may go where an earlier view saw past the target); every
        view's points are obstacles. The pixel pitch, the normals' neighbourhood and the
        single-view tests of unseen contact walls are those of the last view. One view is
        ``detect``.

        Args:
            views: a non-empty sequence of ``gamma.perception.protocol.View`` (points (N, 3),
                camera_pose (4, 4), scene_points (M, 3) or None; world frame, metres).

        Returns:
            As ``detect``; ``last_info.n_input`` counts the rows of every view.

        Raises:
            ValueError naming ``views[k].points``, ``.camera_pose`` or ``.scene_points``, or
                for no views; ``last_info`` is left as it was.
        """
        views = list(views)
        if not views:
            raise ValueError("views: need at least one view")
        return self._threaded(views, "views[{k}].")

    def _threaded(self, views, prefix: str) -> GraspSet:
        """``_detect`` with torch on ``compute.num_threads`` threads."""
        n = self.config.compute.num_threads
        if n is None:
            return self._detect(views, prefix)
        previous = torch.get_num_threads()
        torch.set_num_threads(n)
        try:
            return self._detect(views, prefix)
        finally:
            torch.set_num_threads(previous)

    def _detect(self, views, prefix: str) -> GraspSet:
        """``detect_views`` with torch threads set; ``prefix`` names a view in errors."""
        cfg, grip = self.config, self.gripper
        min_points = cfg.surface.min_points
        t_start = time.perf_counter()
        info = DetectionInfo()
        # Every input is checked before last_info changes: a rejected call leaves no trace.
        clouds, poses, scenes = [], [], []
        for k, view in enumerate(views):
            name = prefix.format(k=k)
            pts, n_in, n_bad = clean_points(view.points, name + "points")
            pose = np.asarray(check_pose(view.camera_pose, name + "camera_pose"),
                              dtype=np.float64)
            if pose.shape != (4, 4):
                raise ValueError(f"{name}camera_pose: expected shape (4, 4), got {pose.shape}")
            scenes.append(None if view.scene_points is None else
                          clean_points(view.scene_points, name + "scene_points")[0])
            clouds.append(pts)
            poses.append(pose)
            info.n_input += n_in
            info.n_nonfinite += n_bad
        self.last_info = info
        pts, pose = np.concatenate(clouds), poses[-1]
        if pts.shape[0] < min_points:
            return GraspSet.empty()
        t0 = t_start
        P = voxel_downsample(self._tensor(pts), cfg.surface.voxel_size)
        info.n_points = P.shape[0]
        if P.shape[0] < min_points:
            return GraspSet.empty()
        # Scene points only matter near the RoI: as obstacles and in the z-buffers.
        margin = cfg.collision.scene_margin
        lo, hi = pts.min(0) - margin, pts.max(0) + margin
        scenes = [None if s is None else s[np.all((s > lo) & (s < hi), axis=1)] for s in scenes]
        near = [s for s in scenes if s is not None and len(s)]
        obstacles = P
        if near:
            # Scene points only stop the gripper: a coarser grid is enough (a plane still
            # puts a point in every finger-sized box) and keeps the check cheap.
            obstacles = torch.cat([P, voxel_downsample(self._tensor(np.concatenate(near)),
                                                       2 * cfg.surface.voxel_size)])
        t1 = time.perf_counter()
        pitches = [grid_pitch(c, p) if needs_pitch(cfg) else 0.0 for c, p in zip(clouds, poses)]
        pitch = pitches[-1]
        radius = normal_radius(clouds[-1], pose, pitch, cfg)
        info.pixel_pitch, info.normal_radius = pitch, radius
        camera = self._tensor(pose[:3, 3])
        hidden = None

        def hidden_space():
            # z-buffers are built once, when first needed (most single views never get there).
            nonlocal hidden
            if hidden is None:
                grids = [occlusion_grid(c, s, p, q, cfg, self.dtype)
                         for c, s, p, q in zip(clouds, scenes, poses, pitches)]
                hidden = grids[0] if len(grids) == 1 else MultiViewOcclusion(grids)
            return hidden

        viewpoints = camera
        if len(views) > 1:
            viewpoints = observing_cameras(P, hidden_space().grids, self._tensor(np.stack(
                [p[:3, 3] for p in poses])), cfg.surface.voxel_size)
        normals, normal_ok = surface_normals(P, radius, viewpoints, cfg)
        t2 = time.perf_counter()
        groups = propose(P, normals, select_seeds(P, normal_ok, cfg), grip, cfg)
        t3 = time.perf_counter()
        if not groups:
            return GraspSet.empty()
        n_depths = len(cfg.candidates.depths)
        use_prior = self.wall_prior is not None and cfg.visibility.occlusion_check
        ecfg = cfg
        if use_prior:
            # The prior's candidates need their opening and contacts evaluated up to its
            # friction limit; the hand-made limit is applied again below.
            limit = max(cfg.scoring.hidden_friction_max, cfg.wall_prior.prior_friction_max)
            ecfg = dataclasses.replace(cfg, scoring=dataclasses.replace(
                cfg.scoring, hidden_friction_max=limit))
        results = [evaluate_groups(P, normals, *g, grip, ecfg, normal_ok, n_depths=n_depths)
                   for g in groups]
        res = {k: torch.cat([r[k] for r in results]) for k in results[0]}
        rot = torch.cat([g.rotations.reshape(-1, 3, 3) for g in groups])
        dep = torch.cat([g.depths.reshape(-1) for g in groups])
        info.n_candidates = rot.shape[0]
        valid = res["valid"]
        if use_prior:
            relaxed = valid & (res["hidden"] > 0)
            valid = valid & friction_ok(res["mu"], res["hidden"], cfg)
        if cfg.visibility.occlusion_check:
            valid = valid & ~unsupported_hidden_walls(P, normals, normal_ok, groups, res, rot,
                                                      dep, valid, camera, grip, cfg)
        info.n_valid = int(valid.sum())
        prior = prior_p = None
        if use_prior:
            fn, k = self.wall_prior
            prior_p = torch.full((rot.shape[0],), float("nan"), dtype=self.dtype,
                                 device=rot.device)

            def inputs(sel):
                return prior_inputs(P, normals, normal_ok, res["positions"][sel], rot[sel],
                                    res["widths"][sel], dep[sel], res["mu"][sel],
                                    res["hidden"][sel], res["plus_unseen"][sel], camera, k,
                                    grip)

            def judge(sel):
                prior_p[sel] = fn(*inputs(sel)).to(self.dtype).reshape(-1)
                return prior_p[sel]

            # Candidates the hand-made tests dropped go to the prior.
            prior = (relaxed & ~valid, judge)
        t4 = time.perf_counter()
        idx = self._select(res, rot, dep, valid, obstacles,
                           hidden_space if cfg.visibility.occlusion_check else None, prior)
        t5 = time.perf_counter()
        info.seconds = {"clean_downsample": t1 - t0, "normals": t2 - t1,
                        "candidates": t3 - t2, "evaluate": t4 - t3, "collision_nms": t5 - t4}
        if idx.numel() == 0:
            return GraspSet.empty()
        n = idx.numel()
        n_single = groups[0].rotations.shape[0] * groups[0].rotations.shape[1] \
            if cfg.candidates.single_view else 0
        info.mu = res["mu"][idx].double().cpu().numpy()
        info.hidden = res["hidden"][idx].cpu().numpy()
        info.pair = idx.cpu().numpy() >= n_single
        info.prior = np.full(n, np.nan)
        if use_prior:
            info.prior = prior_p[idx].double().cpu().numpy()
            kept = idx[~torch.isnan(prior_p[idx])]
            info.prior_inputs = tuple(t.double().cpu().numpy() for t in inputs(kept))
        return GraspSet.from_matrices(
            rot[idx].double().cpu().numpy(), res["positions"][idx].double().cpu().numpy(),
            res["scores"][idx].double().cpu().numpy(),
            widths=res["widths"][idx].double().cpu().numpy(),
            heights=np.full(n, grip.finger_height), depths=dep[idx].double().cpu().numpy())

    def _select(self, res, rot, dep, valid, obstacles, hidden, prior=None) -> torch.Tensor:
        """Indices of the returned grasps, best first: the valid candidates in score order,
        a batch of 2 ``top_k`` at a time, through the wall prior, occlusion (single views),
        collisions and NMS until ``top_k`` are kept. These checks cost most per candidate,
        so they run on the best candidates first. ``hidden``: a function giving the views'
        z-buffers (``OcclusionGrid`` or ``MultiViewOcclusion``), None without the occlusion
        check. ``prior``: None, or (C,) bool candidates on probation and a function of their
        indices giving their probabilities of a good grasp: those below
        ``prior_threshold`` are dropped, the others' scores (in ``res``) multiplied by it."""
        cfg, grip = self.config, self.gripper
        sup = cfg.suppression
        order = torch.nonzero(valid if prior is None else valid | prior[0])[:, 0]
        order = order[torch.argsort(res["scores"][order], descending=True, stable=True)]
        pool = torch.zeros(0, dtype=torch.int64, device=order.device)
        keep = pool
        angle = math.radians(sup.nms_angle_deg)
        for start in range(0, order.numel(), 2 * sup.top_k):
            idx = order[start:start + 2 * sup.top_k]
            if keep.numel():
                # Greedy NMS keeps what it kept from a prefix of the score order, so batch
                # members next to a kept grasp are suppressed whatever their collisions.
                near = similar(res["positions"][idx], rot[idx], res["positions"][keep],
                               rot[keep], sup.nms_distance, angle).any(1)
                idx = idx[~near]
            if prior is not None and idx.numel():
                on = prior[0][idx]
                if on.any():
                    p = prior[1](idx[on])
                    res["scores"][idx[on]] = res["scores"][idx[on]] * p
                    keep_on = torch.ones_like(on)
                    keep_on[on] = p >= cfg.wall_prior.prior_threshold
                    idx = idx[keep_on]
            if hidden is not None and idx.numel():
                idx = idx[self._fingers_visible(hidden(), res["positions"][idx], rot[idx],
                                                res["widths"][idx], dep[idx],
                                                res["hidden"][idx] == 0)]
            ok = collision_free(obstacles, res["positions"][idx], rot[idx], res["widths"][idx],
                                dep[idx], grip, cfg.collision.corridor)
            pool = torch.cat([keep, idx[ok]])
            keep = pool[nms(res["positions"][pool], rot[pool], res["scores"][pool],
                            sup.nms_distance, angle, sup.top_k)]
            if keep.numel() >= sup.top_k:
                break
        return keep

    def _fingers_visible(self, grid, positions, rotations, widths, depths, probe):
        """(V,) bool: ``fingers_visible`` with this detector's gripper and settings."""
        return fingers_visible(grid, positions, rotations, widths, depths, probe,
                               self.gripper, self.config)
