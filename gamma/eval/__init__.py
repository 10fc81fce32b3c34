"""Evaluation: methods on the fixed sets, tables and figures. The success tests themselves
(GazeSR, GraspSR, LiftSR, path length) belong to the task (gamma.sim.tasks.success) and are
re-exported here."""

from gamma.sim.tasks.success import (
    gaze_errors,
    gaze_success,
    grasp_errors,
    grasp_match,
    grasp_success,
    lift_success,
    pad_grasps,
    path_length,
)

__all__ = ["gaze_errors", "gaze_success", "grasp_errors", "grasp_match", "grasp_success",
           "lift_success", "pad_grasps", "path_length"]
