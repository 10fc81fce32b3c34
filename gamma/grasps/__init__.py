"""Grasp sets (the interchange type), GraspNet array conversion and the gripper model."""

from gamma.grasps.grasp_set import GraspSet
from gamma.grasps.gripper import GripperModel

__all__ = ["GraspSet", "GripperModel"]
