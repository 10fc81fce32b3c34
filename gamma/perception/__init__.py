"""Perception: grasp detectors (built-in antipodal, adapters for learned ones, a noisy oracle),
grasp annotation of object meshes, and the test shapes and renderer they are measured on.

Every detector follows ``GraspDetector``: ``detect(points, camera_pose, *, scene_points=None)
-> GraspSet`` with world-frame points in and world-frame grasps out.

Modules, in data-flow order: ``protocol`` (the interface), ``normals``, ``candidates``,
``collision``, ``detector`` (a package: ``AntipodalDetector``, its settings and its stages),
``adapters`` (GraspNet arrays, pose + score models, replay of recordings), ``annotation``
(dense mesh grasps, cached), ``oracle`` (``OracleDetector``), ``quality`` (ground-truth
checks), ``shapes`` and ``render`` (test geometry), ``demo`` (``gamma grasps-demo``).
Submodules import torch / trimesh; this package does not.
"""

from gamma.perception.protocol import GraspDetector, clean_points

__all__ = ["GraspDetector", "clean_points"]
