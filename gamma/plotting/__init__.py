"""Figures shared by the demos and the evaluation: grasps drawn as gripper outlines, and
writing a figure to a file."""

from gamma.plotting.figures import save_figure
from gamma.plotting.grasps import draw_grasps, draw_grasps_on_image, gripper_outlines

__all__ = ["draw_grasps", "draw_grasps_on_image", "gripper_outlines", "save_figure"]
