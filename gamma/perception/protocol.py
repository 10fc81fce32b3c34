"""The ``GraspDetector`` interface every detector (built-in, adapters, oracle) implements."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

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
