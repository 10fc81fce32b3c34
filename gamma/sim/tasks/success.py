"""Episode success metrics as pure functions of batched arrays (the paper's Sec. VI).

One function computes each flag; the environment (gamma.sim.tasks.pick) and every evaluation
table call these same functions. Batch dimension E first; world frame, metres, radians unless
stated. Grasp orientations follow gamma.grasps.GraspSet: rotation columns are approach,
closing, height (GraspNet axes).

- ``gaze_success``: GazeSR, the gripper camera within 15 cm of the target and the angle between
  its optical axis and the camera-to-target ray below 10 degrees.
- ``grasp_success``: GraspSR, the gripper pose within 10 cm and 10 degrees of one annotated
  grasp (the same grasp meeting both). A parallel-jaw gripper is unchanged by a half turn about
  its approach axis, so by default a grasp also matches its twin rotated by 180 degrees about
  approach (``symmetric=True``); the paper does not say, its public code has no orientation
  check at all. ``grasp_match``: the distance and angle to the grasp the test matched.
- ``lift_success``: LiftSR (physics mode, beyond the paper): the object stayed lifted and in
  the gripper through the whole hold window.
- ``path_length``: base path length.
"""

from __future__ import annotations

import math

import numpy as np

from gamma.geometry.rotations import quat_normalize
from gamma.grasps.symmetry import grasp_angle

#: GazeSR thresholds (paper Sec. VI): distance, m, and angle, degrees.
GAZE_MAX_DISTANCE, GAZE_MAX_ANGLE_DEG = 0.15, 10.0
#: GraspSR thresholds (paper Sec. VI): distance, m, and angle, degrees.
GRASP_MAX_DISTANCE, GRASP_MAX_ANGLE_DEG = 0.10, 10.0
#: LiftSR: the gripper lifts by LIFT_HEIGHT; the object must stay at least LIFT_MIN_GAIN above
#: its start through the hold (2 cm of slip in the fingers allowed), m.
LIFT_HEIGHT, LIFT_MIN_GAIN, LIFT_HOLD_S = 0.10, 0.08, 1.0



def _arr(x, name: str, last: int | None = None, ndim: int | None = None) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if last is not None and (a.ndim == 0 or a.shape[-1] != last):
        raise ValueError(f"{name}: expected last dimension {last}, got shape {a.shape}")
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name}: expected {ndim} dimensions, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return a


def gaze_errors(camera_pos, camera_axis, target_pos) -> tuple[np.ndarray, np.ndarray]:
    """Distance and angle of the gaze check.

    Args:
        camera_pos: (E, 3) gripper-camera positions, world frame, m.
        camera_axis: (E, 3) optical axes (OpenCV +z of the camera), world frame, any length.
        target_pos: (E, 3) target positions (p_goal), world frame, m.

    Returns:
        distance: (E,) camera-to-target distance, m.
        angle: (E,) angle between the optical axis and the camera-to-target ray, rad (0 where
            the camera sits on the target).
    """
    p = _arr(camera_pos, "camera_pos", 3, 2)
    a = _arr(camera_axis, "camera_axis", 3, 2)
    t = _arr(target_pos, "target_pos", 3, 2)
    if not (p.shape == a.shape == t.shape):
        raise ValueError(f"camera_pos, camera_axis, target_pos: shapes differ "
                         f"{p.shape}, {a.shape}, {t.shape}")
    an = np.linalg.norm(a, axis=1)
    if np.any(an < 1e-12):
        raise ValueError("camera_axis: zero-length axis")
    ray = t - p
    dist = np.linalg.norm(ray, axis=1)
    cos = np.einsum("ij,ij->i", ray, a) / np.maximum(dist * an, 1e-12)
    angle = np.where(dist > 1e-9, np.arccos(np.clip(cos, -1.0, 1.0)), 0.0)
    return dist, angle


def gaze_success(camera_pos, camera_axis, target_pos, max_distance: float = GAZE_MAX_DISTANCE,
                 max_angle_deg: float = GAZE_MAX_ANGLE_DEG) -> np.ndarray:
    """GazeSR flags: distance < max_distance and angle < max_angle_deg (strict).

    Args: as ``gaze_errors``; max_distance in m, max_angle_deg in degrees.

    Returns:
        (E,) bool.
    """
    return gaze_passes(*gaze_errors(camera_pos, camera_axis, target_pos), max_distance,
                       max_angle_deg)


def gaze_passes(distance, angle, max_distance: float = GAZE_MAX_DISTANCE,
                max_angle_deg: float = GAZE_MAX_ANGLE_DEG) -> np.ndarray:
    """GazeSR flags of the errors ``gaze_errors`` returned: distance (E,) m < max_distance and
    angle (E,) rad < max_angle_deg (degrees), both strict.

    Returns:
        (E,) bool.
    """
    if max_distance <= 0 or not 0 < max_angle_deg <= 180:
        raise ValueError("max_distance, max_angle_deg: must be positive (angle <= 180)")
    return (np.asarray(distance) < max_distance) & \
        (np.asarray(angle) < math.radians(max_angle_deg))


def grasp_errors(gripper_pos, gripper_quat, grasp_pos, grasp_quat,
                 symmetric: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Position and orientation error between each gripper and each of its candidate grasps.

    Args:
        gripper_pos: (E, 3) grasp-frame origins of the grippers, world frame, m.
        gripper_quat: (E, 4) gripper grasp-frame orientations (w, x, y, z), GraspNet axes.
        grasp_pos: (E, N, 3) annotated grasp positions (padded), world frame, m.
        grasp_quat: (E, N, 4) annotated grasp orientations (w, x, y, z).
        symmetric: also compare against each grasp turned 180 degrees about its approach axis
            and keep the smaller angle.

    Returns:
        distance: (E, N) m.
        angle: (E, N) geodesic rotation angle, rad.
    """
    gp = _arr(gripper_pos, "gripper_pos", 3, 2)
    gq = quat_normalize(_arr(gripper_quat, "gripper_quat", 4, 2))
    ap = _arr(grasp_pos, "grasp_pos", 3, 3)
    aq = quat_normalize(_arr(grasp_quat, "grasp_quat", 4, 3))
    e = gp.shape[0]
    if gq.shape[0] != e or ap.shape[0] != e or aq.shape[:2] != ap.shape[:2]:
        raise ValueError(f"gripper_pos, gripper_quat, grasp_pos, grasp_quat: inconsistent "
                         f"shapes {gp.shape}, {gq.shape}, {ap.shape}, {aq.shape}")
    dist = np.linalg.norm(ap - gp[:, None, :], axis=-1)
    return dist, grasp_angle(gq[:, None, :], aq, symmetric)


def _grasp_matches(gripper_pos, gripper_quat, grasp_pos, grasp_quat, grasp_mask,
                   max_distance: float, max_angle_deg: float, symmetric: bool):
    """(distance (E, N) m, angle (E, N) rad, ok (E, N) bool): every annotated grasp's errors
    and whether it passes the GraspSR test (valid and within both tolerances)."""
    if max_distance <= 0 or not 0 < max_angle_deg <= 180:
        raise ValueError("max_distance, max_angle_deg: must be positive (angle <= 180)")
    dist, angle = grasp_errors(gripper_pos, gripper_quat, grasp_pos, grasp_quat, symmetric)
    ok = (dist < max_distance) & (angle < math.radians(max_angle_deg))
    if grasp_mask is not None:
        mask = np.asarray(grasp_mask, dtype=bool)
        if mask.shape != ok.shape:
            raise ValueError(f"grasp_mask: expected shape {ok.shape}, got {mask.shape}")
        ok &= mask
    return dist, angle, ok


def grasp_success(gripper_pos, gripper_quat, grasp_pos, grasp_quat, grasp_mask=None,
                  max_distance: float = GRASP_MAX_DISTANCE,
                  max_angle_deg: float = GRASP_MAX_ANGLE_DEG,
                  symmetric: bool = True) -> np.ndarray:
    """GraspSR flags: some valid grasp is within max_distance and max_angle_deg (strict).

    Args:
        gripper_pos, gripper_quat, grasp_pos, grasp_quat, symmetric: as ``grasp_errors``.
        grasp_mask: (E, N) bool, True for real (not padding) grasps; None = all valid. An
            episode with no valid grasp fails.
        max_distance: m; max_angle_deg: degrees.

    Returns:
        (E,) bool.
    """
    return _grasp_matches(gripper_pos, gripper_quat, grasp_pos, grasp_quat, grasp_mask,
                          max_distance, max_angle_deg, symmetric)[2].any(axis=1)


def grasp_match(gripper_pos, gripper_quat, grasp_pos, grasp_quat, grasp_mask=None,
                max_distance: float = GRASP_MAX_DISTANCE,
                max_angle_deg: float = GRASP_MAX_ANGLE_DEG,
                symmetric: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """How far the gripper is from the grasp the GraspSR test matched: of the valid grasps
    within both tolerances, the nearest in position. The test admits 10 cm; whether closing
    the fingers there holds the object depends on much less (LiftSR).

    Args: as ``grasp_success``.

    Returns:
        distance: (E,) m to that grasp; NaN where none matches (``grasp_success`` False).
        angle: (E,) its orientation error, degrees; NaN likewise.
    """
    return grasp_match_index(gripper_pos, gripper_quat, grasp_pos, grasp_quat, grasp_mask,
                             max_distance, max_angle_deg, symmetric)[1:]


def grasp_match_index(gripper_pos, gripper_quat, grasp_pos, grasp_quat, grasp_mask=None,
                      max_distance: float = GRASP_MAX_DISTANCE,
                      max_angle_deg: float = GRASP_MAX_ANGLE_DEG,
                      symmetric: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``grasp_match`` with the matched grasp's index: (index (E,) into each row's N grasps,
    -1 where none matches; distance (E,) m; angle (E,) degrees)."""
    dist, angle, ok = _grasp_matches(gripper_pos, gripper_quat, grasp_pos, grasp_quat,
                                     grasp_mask, max_distance, max_angle_deg, symmetric)
    e = ok.shape[0]
    if ok.shape[1] == 0:
        return np.full(e, -1), np.full(e, np.nan), np.full(e, np.nan)
    best = np.argmin(np.where(ok, dist, np.inf), axis=1)
    rows = np.arange(len(best))
    hit = ok.any(axis=1)
    return (np.where(hit, best, -1), np.where(hit, dist[rows, best], np.nan),
            np.where(hit, np.degrees(angle[rows, best]), np.nan))


def pad_grasps(grasp_sets) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stack E GraspSets of different lengths into padded arrays for ``grasp_success``.

    Args:
        grasp_sets: sequence of E GraspSet, world frame.

    Returns:
        positions (E, N, 3), quaternions (E, N, 4) (padding: identity at the origin) and
        mask (E, N) bool, N = the largest set (at least 1).
    """
    n = max([1, *(len(g) for g in grasp_sets)])
    e = len(grasp_sets)
    pos = np.zeros((e, n, 3))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (e, n, 1))
    mask = np.zeros((e, n), dtype=bool)
    for i, g in enumerate(grasp_sets):
        k = len(g)
        pos[i, :k], quat[i, :k], mask[i, :k] = g.positions, g.quaternions, True
    return pos, quat, mask


def lift_success(height_gain, in_contact, min_gain: float = LIFT_MIN_GAIN) -> np.ndarray:
    """LiftSR flags: through the hold window the object stayed >= min_gain above its start
    and in contact with the gripper.

    Args:
        height_gain: (E, T) object height above its height at the grasp call, m, sampled
            over the hold window (T samples; T = 0 fails).
        in_contact: (E, T) bool, object touching the gripper at each sample.
        min_gain: m.

    Returns:
        (E,) bool.
    """
    h = _arr(height_gain, "height_gain", ndim=2)
    c = np.asarray(in_contact, dtype=bool)
    if c.shape != h.shape:
        raise ValueError(f"in_contact: expected shape {h.shape}, got {c.shape}")
    if h.shape[1] == 0:
        return np.zeros(h.shape[0], dtype=bool)
    return np.all(h >= min_gain, axis=1) & np.all(c, axis=1)


def path_length(positions, valid=None) -> np.ndarray:
    """Length of base paths.

    Args:
        positions: (E, T, D) base positions over time (D = 2 or 3), m.
        valid: (E, T) bool, False after an episode ended; None = all valid. A segment counts
            when both its ends are valid.

    Returns:
        (E,) path lengths, m.
    """
    p = _arr(positions, "positions", ndim=3)
    seg = np.linalg.norm(np.diff(p, axis=1), axis=-1)
    if valid is not None:
        v = np.asarray(valid, dtype=bool)
        if v.shape != p.shape[:2]:
            raise ValueError(f"valid: expected shape {p.shape[:2]}, got {v.shape}")
        seg = seg * (v[:, 1:] & v[:, :-1])
    return seg.sum(axis=1)
