"""Camera mounts for the gaze test (GazeSR), as fixed poses in the grasp frame.

GazeSR (paper Sec. VI) tests the arm camera at the grasp call: within 15 cm of p_goal and its
optical axis within 10 degrees of the camera-to-p_goal ray. The paper fixes the test, not the
camera's mount. A camera fixed to the gripper is a position and an optical axis in the grasp
frame (the ``ee_site``: GraspNet axes, x approach, y closing, z height, origin at the grasp
point), so the test of any such mount follows from p_goal in the grasp frame at the call, which
every episode record keeps (``goal_in_gripper``): ``success.gaze_errors(mount.position[None],
mount.axis[None], goal_in_gripper[None])``.

Mounts:
- ``perception``: the robot's own gripper depth camera (the one the policy and the detector
  see through, and the one ``PickSim`` scores GazeSR with), read from the MuJoCo model.
- ``habitat-as-defined`` (Fetch): the arm camera of the paper's simulator, Habitat's
  ``FetchRobot`` (habitat-lab ``articulated_agents/robots/fetch_robot.py``): attached to link
  22 (``gripper_link``, the link our ``ee_site`` sits on), placed at (0, 0, 0.1) m, oriented
  by ``look_at((0, 0, 0.1), (0.1, 0, 0), up=(0, 1, 0))`` followed by the relative transform
  ``rotation_y(-90 deg) @ rotation_z(90 deg)``: its optical axis (the camera's -z) comes out as
  (1, 0, 1) / sqrt(2) in ``gripper_link`` axes, forward and up, 96 degrees from Habitat's own
  end-effector point (0.08, 0, 0).
- ``habitat-look-at`` (Fetch): the same position, its optical axis through the look-at point
  (0.1, 0, 0) of ``gripper_link`` (the relative transform left out).
- ``habitat-ee-relative`` (Fetch): Habitat's camera placed relative to Habitat's end-effector
  point (``ee_offset`` (0.08, 0, 0) of ``gripper_link``) as it is there, carried over to our
  grasp point: at (-0.08, 0, 0.1) from it, aimed at (0.02, 0, 0) from it (the look-at point),
  12.8 cm from the grasp point and 6.3 degrees off it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gamma.sim.tasks.success import gaze_errors, gaze_passes

#: Habitat's Fetch arm camera in ``gripper_link`` coordinates (habitat-lab FetchRobot params).
HABITAT_FETCH_CAMERA_POS = (0.0, 0.0, 0.1)
HABITAT_FETCH_LOOK_AT = (0.1, 0.0, 0.0)
HABITAT_FETCH_EE_OFFSET = (0.08, 0.0, 0.0)


@dataclass(frozen=True)
class GazeMount:
    """A camera fixed to the gripper, in the grasp frame.

    Attributes:
        name: mount name.
        position: (3,) camera centre, grasp frame, m.
        axis: (3,) unit optical axis, grasp frame.
        source: where the mount comes from.
    """

    name: str
    position: np.ndarray
    axis: np.ndarray
    source: str

    def errors(self, goal_in_gripper) -> tuple[np.ndarray, np.ndarray]:
        """(distance (N,) m, angle (N,) degrees) of the gaze test for p_goal at
        ``goal_in_gripper`` ((N, 3) or (3,), grasp frame, m)."""
        d, a = self._errors(goal_in_gripper)
        return d, np.degrees(a)

    def passes(self, goal_in_gripper) -> np.ndarray:
        """(N,) bool: GazeSR (gamma.sim.tasks.success.gaze_passes) of this camera for p_goal
        at ``goal_in_gripper`` ((N, 3) or (3,), grasp frame, m)."""
        return gaze_passes(*self._errors(goal_in_gripper))

    def _errors(self, goal_in_gripper) -> tuple[np.ndarray, np.ndarray]:
        g = np.atleast_2d(np.asarray(goal_in_gripper, dtype=np.float64))
        n = len(g)
        return gaze_errors(np.repeat(self.position[None], n, 0),
                           np.repeat(self.axis[None], n, 0), g)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _look_at_rotation(eye, target, up) -> np.ndarray:
    """(3, 3) rotation of Magnum's ``Matrix4.look_at``: columns right, up, backward (the
    object's -z points from ``eye`` to ``target``)."""
    backward = _unit(np.subtract(eye, target))
    right = _unit(np.cross(up, backward))
    return np.stack([right, np.cross(backward, right), backward], axis=1)


def _rot_y(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def habitat_fetch_mounts(grasp_x: float) -> list[GazeMount]:
    """The three readings of Habitat's Fetch arm camera in our grasp frame, whose origin is
    ``grasp_x`` m ahead of ``gripper_link`` along its x axis (same axes)."""
    shift = np.array([grasp_x, 0.0, 0.0])
    pos = np.array(HABITAT_FETCH_CAMERA_POS)
    rot = (_look_at_rotation(pos, HABITAT_FETCH_LOOK_AT, (0.0, 1.0, 0.0))
           @ _rot_y(-90.0) @ _rot_z(90.0))
    src = "habitat-lab FetchRobot 'robot_arm' camera (link 22 = gripper_link)"
    ee = np.array(HABITAT_FETCH_EE_OFFSET)
    return [
        GazeMount("habitat-as-defined", pos - shift, -rot[:, 2], src + ", as composed there"),
        GazeMount("habitat-look-at", pos - shift, _unit(np.subtract(HABITAT_FETCH_LOOK_AT, pos)),
                  src + ", axis through its look-at point"),
        GazeMount("habitat-ee-relative", pos - ee,
                  _unit(np.subtract(HABITAT_FETCH_LOOK_AT, pos)),
                  src + ", placed relative to its ee point (0.08 m) as relative to ours"),
    ]


def perception_mount(robot: str) -> GazeMount:
    """The robot's gripper depth camera in the grasp frame, read from the MuJoCo model (both
    are fixed to the gripper, so any state gives the same pose; here the first episode of the
    robot's non-cluttered evaluation set)."""
    from gamma.sim.episodes import eval_episode
    from gamma.sim.robots import get_robot
    from gamma.sim.tasks.pick import PickSim

    sim = PickSim(get_robot(robot))
    sim.reset(eval_episode(robot, "noncluttered", 0))
    cam = sim.gripper.pose(sim.data)          # T_world_camera, OpenCV (+z optical axis)
    T = sim.gripper_pose()
    R = T[:3, :3].T
    return GazeMount("perception", R @ (cam[:3, 3] - T[:3, 3]), _unit(R @ cam[:3, 2]),
                     f"the {robot} gripper depth camera of gamma.sim.robots")


def gaze_mounts(robot: str) -> list[GazeMount]:
    """Every mount defined for ``robot``: ``perception`` first, then Habitat's for Fetch."""
    mounts = [perception_mount(robot)]
    if robot == "fetch":
        from gamma.sim.robots.fetch import FETCH_GRASP_X

        mounts += habitat_fetch_mounts(FETCH_GRASP_X)
    return mounts
