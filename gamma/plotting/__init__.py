"""Figures shared by the demos and the evaluation: grasps drawn as gripper outlines."""

from gamma.plotting.grasps import draw_grasps, gripper_outlines

__all__ = ["draw_grasps", "gripper_outlines"]
