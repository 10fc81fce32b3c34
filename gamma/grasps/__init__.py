"""Grasp sets (the interchange type) and GraspNet array conversion."""

from gamma.grasps.grasp_set import GraspSet

__all__ = ["GraspSet"]
