"""Robots: each module builds one RobotSpec (model, limits, home pose, grasp frame, cameras).

- ``fetch``: Fetch from gymnasium-robotics' MJCF and meshes, differential drive.
- ``b1z1``: Unitree B1 + Z1 from published dimensions, holonomic base, legs fixed.

``get_robot(name)`` returns the spec; ``ROBOTS`` maps names to their builders. Adding a robot
means adding a module and one line here, and nothing in the task code.
"""

from __future__ import annotations

from collections.abc import Callable

from gamma.sim.robots.base import CameraSpec, RobotSpec

#: robot name -> builder of its RobotSpec (each cached after the first call)
ROBOTS: dict[str, Callable[[], RobotSpec]] = {}


def _fetch() -> RobotSpec:
    from gamma.sim.robots.fetch import fetch

    return fetch()


def _b1z1() -> RobotSpec:
    from gamma.sim.robots.b1z1 import b1z1

    return b1z1()


ROBOTS.update(fetch=_fetch, b1z1=_b1z1)


def get_robot(name: str) -> RobotSpec:
    """The RobotSpec of a registered robot (``"fetch"`` or ``"b1z1"``)."""
    if name not in ROBOTS:
        raise ValueError(f"robot: expected one of {sorted(ROBOTS)}, got {name!r}")
    return ROBOTS[name]()


__all__ = ["ROBOTS", "CameraSpec", "RobotSpec", "get_robot"]
