"""Evaluation: success metrics (GazeSR, GraspSR, LiftSR, path length) as pure functions."""

from gamma.eval.metrics import (
    gaze_errors,
    gaze_success,
    grasp_errors,
    grasp_success,
    lift_success,
    pad_grasps,
    path_length,
)

__all__ = ["gaze_errors", "gaze_success", "grasp_errors", "grasp_success", "lift_success",
           "pad_grasps", "path_length"]
