"""Adapters that make learned detectors (GSNet, AnyGrasp, Contact-GraspNet) ``GraspDetector``s.

Plugging in GSNet (its weights are the user's)::

    net = ...  # a function (N, 3) camera-frame cloud -> (M, 17) GraspGroup array
    detector = GraspNetArrayDetector(lambda cloud: gsnet_infer(net, cloud))
    grasps = detector.detect(roi_world_points, T_world_camera)   # world-frame GraspSet
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gamma.geometry.transforms import check_pose, invert_pose, transform_points
from gamma.grasps.grasp_set import GraspSet
from gamma.perception.protocol import clean_points


def _check_counts(min_points, top_k) -> None:
    """``min_points`` an integer >= 0, ``top_k`` None or an integer >= 1 (a negative top_k
    would slice off the last grasps, 0 would return none)."""
    if isinstance(min_points, bool) or not isinstance(min_points, (int, np.integer)) \
            or min_points < 0:
        raise ValueError(f"min_points: expected an integer >= 0, got {min_points!r}")
    if top_k is not None and (isinstance(top_k, bool) or not isinstance(top_k, (int, np.integer))
                              or top_k < 1):
        raise ValueError(f"top_k: expected None or an integer >= 1, got {top_k!r}")


def _camera_points(points, camera_pose, min_points: int):
    """(camera-frame finite points or None if too few, pose, number of non-finite rows)."""
    pts, _, removed = clean_points(points, "points")
    pose = check_pose(camera_pose, "camera_pose")
    if pts.shape[0] < min_points:
        return None, pose, removed
    return transform_points(invert_pose(pose), pts), pose, removed


class GraspNetArrayDetector:
    """Wraps a callable returning GraspNet (N, 17) arrays in the camera frame (GSNet, AnyGrasp).

    Args:
        model: ``model(points) -> array``; ``points`` (N, 3) float32 RoI cloud in the OpenCV
            camera frame, metres; ``array`` (M, 17) ``[score, width, height, depth, R (9),
            t (3), object_id]`` in the same frame.
        min_points: clouds with fewer finite points give an empty set without calling model.
        top_k: keep the best this many (None: all; else an integer >= 1).

    ``detect`` refuses a non-rigid ``camera_pose`` (``check_pose``) and model rows whose
    rotation entries are not a proper rotation (``GraspSet.from_graspnet_array``).
    """

    def __init__(self, model: Callable, min_points: int = 30, top_k: int | None = None):
        if not callable(model):
            raise ValueError("model: expected a callable")
        _check_counts(min_points, top_k)
        self.model, self.min_points, self.top_k = model, min_points, top_k
        self.n_nonfinite = 0   # non-finite rows dropped by the last call

    def detect(self, points, camera_pose, *, scene_points=None) -> GraspSet:
        """``GraspDetector.detect``; ``scene_points`` are not passed to the model."""
        cam, pose, self.n_nonfinite = _camera_points(points, camera_pose, self.min_points)
        if cam is None:
            return GraspSet.empty()
        grasps = GraspSet.from_graspnet_array(self.model(cam.astype(np.float32)))
        grasps = grasps.transform(pose).sorted_by_score()
        return grasps if self.top_k is None else grasps[: self.top_k]


@dataclass(frozen=True)
class PoseConvention:
    """How a detector's (4, 4) grasp poses map to gamma's gripper frame.

    Attributes:
        approach_axis: pose column (0, 1, 2 = x, y, z) that is the approach direction.
        closing_axis: pose column that is the closing direction.
        approach_offset: distance from the pose origin to the grasp point along the approach
            axis, metres (the grasp point is ``origin + offset * approach``).
    """

    approach_axis: int = 0
    closing_axis: int = 1
    approach_offset: float = 0.0

    def __post_init__(self):
        if {self.approach_axis, self.closing_axis} - {0, 1, 2} or \
                self.approach_axis == self.closing_axis:
            raise ValueError("approach_axis, closing_axis: two different axes in {0, 1, 2}, got "
                             f"{self.approach_axis}, {self.closing_axis}")


#: GraspNet poses (x approach, y closing, origin at the grasp point).
GRASPNET_POSES = PoseConvention(0, 1, 0.0)
#: Contact-GraspNet poses: z approach, x closing (the baseline), origin at the Franka hand's
#: base, 0.1034 m behind the contact midpoint (its ``build_6d_grasp``'s gripper depth).
CONTACT_GRASPNET_POSES = PoseConvention(2, 0, 0.1034)


def poses_to_grasps(poses, scores, convention: PoseConvention, widths=None) -> GraspSet:
    """GraspSet from (N, 4, 4) poses in some convention (same frame as the poses).

    Args:
        poses: (N, 4, 4) grasp poses.
        scores: (N,) non-negative scores.
        convention: axis mapping and origin offset.
        widths: (N,) openings in metres, or None.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    check_pose(poses, "poses")
    a = poses[:, :3, convention.approach_axis]
    b = poses[:, :3, convention.closing_axis]
    c = np.cross(a, b)
    rot = np.stack([a, b, c], axis=-1)
    pos = poses[:, :3, 3] + convention.approach_offset * a
    return GraspSet.from_matrices(rot, pos, np.asarray(scores, dtype=np.float64).reshape(-1),
                                  widths=widths)


class PoseScoreDetector:
    """Wraps a callable returning (N, 4, 4) grasp poses and (N,) scores (Contact-GraspNet style).

    Args:
        model: ``model(points) -> (poses, scores)`` or ``(poses, scores, widths)``; points
            (N, 3) float32 in the camera frame (OpenCV), poses in the camera frame.
        convention: the poses' axis convention (``CONTACT_GRASPNET_POSES``, ...).
        min_points: clouds with fewer finite points give an empty set.
        top_k: keep the best this many (None: all; else an integer >= 1).
    """

    def __init__(self, model: Callable, convention: PoseConvention = CONTACT_GRASPNET_POSES,
                 min_points: int = 30, top_k: int | None = None):
        if not callable(model):
            raise ValueError("model: expected a callable")
        if not isinstance(convention, PoseConvention):
            raise ValueError("convention: expected a PoseConvention")
        _check_counts(min_points, top_k)
        self.model, self.convention = model, convention
        self.min_points, self.top_k = min_points, top_k
        self.n_nonfinite = 0   # non-finite rows dropped by the last call

    def detect(self, points, camera_pose, *, scene_points=None) -> GraspSet:
        """``GraspDetector.detect``; ``scene_points`` are not passed to the model."""
        cam, pose, self.n_nonfinite = _camera_points(points, camera_pose, self.min_points)
        if cam is None:
            return GraspSet.empty()
        out = self.model(cam.astype(np.float32))
        widths = out[2] if len(out) > 2 else None
        grasps = poses_to_grasps(out[0], out[1], self.convention, widths)
        grasps = grasps.transform(pose).sorted_by_score()
        return grasps if self.top_k is None else grasps[: self.top_k]


class ReplayDetector:
    """Replays recorded predictions: one GraspNet ``.npy`` per frame plus camera poses.

    Folder layout (``ReplayDetector.write`` makes it): ``frame_000000.npy``, ... (M_i, 17)
    camera-frame arrays, and ``camera_poses.npy`` (F, 4, 4) ``T_world_camera``.
    Each ``detect`` call returns the next frame, in the world frame by its *recorded* pose;
    the ``camera_pose`` argument is only checked against it (``pose_tol``), since recorded
    predictions belong to the recorded view.

    Args:
        folder: the recording.
        pose_tol: maximum allowed difference (any entry) between the passed and recorded
            camera poses; None skips the check.
        loop: start again after the last frame (else: empty sets).
    """

    def __init__(self, folder, pose_tol: float | None = None, loop: bool = False):
        self.folder = Path(folder)
        if not (self.folder / "camera_poses.npy").exists():
            raise ValueError(f"folder: no camera_poses.npy in {self.folder}")
        self.poses = np.load(self.folder / "camera_poses.npy")
        self.files = sorted(self.folder.glob("frame_*.npy"))
        if len(self.files) != len(self.poses):
            raise ValueError(f"folder: {len(self.files)} frame files but {len(self.poses)} "
                             "camera poses")
        self.pose_tol, self.loop, self.cursor = pose_tol, loop, 0

    def __len__(self) -> int:
        return len(self.files)

    def frame(self, i: int) -> tuple[np.ndarray, GraspSet]:
        """(camera pose (4, 4), world-frame GraspSet) of recorded frame ``i``."""
        pose = self.poses[i]
        return pose, GraspSet.from_graspnet_array(np.load(self.files[i])).transform(pose)

    def detect(self, points=None, camera_pose=None, *, scene_points=None) -> GraspSet:
        """The next recorded frame's grasps, world frame (``points`` are not used)."""
        if self.cursor >= len(self):
            if not self.loop or len(self) == 0:
                return GraspSet.empty()
            self.cursor = 0
        if camera_pose is not None:
            camera_pose = check_pose(camera_pose, "camera_pose")
            if camera_pose.shape != (4, 4):
                raise ValueError(f"camera_pose: expected shape (4, 4), got {camera_pose.shape}")
        pose, grasps = self.frame(self.cursor)
        if camera_pose is not None and self.pose_tol is not None:
            diff = np.abs(camera_pose - pose).max()
            if diff > self.pose_tol:
                raise ValueError(f"camera_pose: differs from recorded frame {self.cursor} by "
                                 f"{diff:.3g} (> pose_tol {self.pose_tol})")
        self.cursor += 1
        return grasps

    @staticmethod
    def write(folder, arrays, camera_poses) -> Path:
        """Record frames: ``arrays`` a list of (M_i, 17) camera-frame GraspNet arrays,
        ``camera_poses`` (F, 4, 4) ``T_world_camera``. Returns the folder."""
        folder = Path(folder)
        poses = check_pose(np.asarray(camera_poses, dtype=np.float64).reshape(-1, 4, 4),
                           "camera_poses")
        if len(arrays) != len(poses):
            raise ValueError(f"arrays: {len(arrays)} frames but {len(poses)} camera_poses")
        folder.mkdir(parents=True, exist_ok=True)
        for i, a in enumerate(arrays):
            np.save(folder / f"frame_{i:06d}.npy", GraspSet.from_graspnet_array(a)
                    .to_graspnet_array())
        np.save(folder / "camera_poses.npy", poses)
        return folder
