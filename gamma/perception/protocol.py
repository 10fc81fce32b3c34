"""The ``GraspDetector`` interface every detector (built-in, adapters, oracle) implements."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gamma.geometry.arrays import check_shape, real_array
from gamma.grasps.grasp_set import GraspSet


@runtime_checkable
class GraspDetector(Protocol):
    """Anything that turns an observed RoI cloud into world-frame grasps (Eq. (2))."""

    def detect(self, points, camera_pose, *, scene_points=None) -> GraspSet:
        """Detect grasps.

        Args:
            points: (N, 3) RoI points, world frame, metres (Eq. (1)); non-finite rows are
                removed and counted; an empty or tiny cloud gives an empty GraspSet.
            camera_pose: (4, 4) ``T_world_camera`` of the view (OpenCV optical frame).
            scene_points: (M, 3) the rest of the observed cloud, world frame, for collision
                checks, or None.

        Returns:
            Grasps in the world frame, scores in [0, 1].
        """
        ...


@dataclass(frozen=True)
class View:
    """One depth view of the target, for a detection on several views (``detect_views``).

    Attributes:
        points: (N, 3) the view's RoI points, world frame, metres.
        camera_pose: (4, 4) ``T_world_camera`` of the view (OpenCV optical frame, metres).
        scene_points: (M, 3) the view's other points, world frame, metres, or None.
    """

    points: Any
    camera_pose: Any
    scene_points: Any = None


def detect_views(detector, views) -> GraspSet:
    """Grasps from several views of one target, the last the current one.

    A detector with its own ``detect_views`` (the built-in one: normals, occlusion and
    single-view tests per view) is given the views; any other ``GraspDetector`` sees their
    union as one cloud taken from the last view's camera.

    Args:
        detector: a ``GraspDetector``.
        views: a non-empty sequence of ``View``, oldest first.

    Returns:
        The detector's grasps, world frame.

    Raises:
        ValueError: for no views.
    """
    views = list(views)
    if not views:
        raise ValueError("views: need at least one view")
    own = getattr(detector, "detect_views", None)
    if callable(own):
        return own(views)
    if len(views) == 1:
        v = views[0]
        return detector.detect(v.points, v.camera_pose, scene_points=v.scene_points)
    scenes = [np.asarray(v.scene_points, dtype=np.float64).reshape(-1, 3) for v in views
              if v.scene_points is not None]
    return detector.detect(np.concatenate([np.asarray(v.points, dtype=np.float64).reshape(-1, 3)
                                           for v in views]),
                           views[-1].camera_pose,
                           scene_points=np.concatenate(scenes) if scenes else None)


def clean_points(points, name: str = "points") -> tuple[np.ndarray, int, int]:
    """Validate a cloud's shape and drop non-finite rows.

    Args:
        points: (N, 3) array-like, metres (an empty input may have any shape with size 0).
        name: argument name for error messages.

    Returns:
        finite: (M, 3) float64 finite rows.
        n_input: N.
        n_removed: N - M rows that had a NaN or infinite coordinate.

    Raises:
        ValueError: for a ragged sequence or a shape other than (N, 3); TypeError: for
            strings, complex numbers, bools or objects (not coerced); both name ``name``.
    """
    a = real_array(points, name)
    if a.size == 0:
        return np.zeros((0, 3)), 0, 0
    check_shape(a, (None, 3), name)
    finite = np.all(np.isfinite(a), axis=1)
    return a[finite], a.shape[0], int((~finite).sum())
