"""Damped least-squares inverse kinematics on MuJoCo's site Jacobians.

Used by the physics-mode lift check, the scripted policy and the end-effector controller
(gamma.sim.control). ``mink`` (PyPI) solves the same
problem as a QP; one damped step per control step is all these uses need, and it keeps the
project free of a QP-solver dependency.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gamma.geometry.rotations import rotation_log


def rotation_error(R_target: np.ndarray, R_current: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors (axis * angle, world frame, rad) taking R_current to
    R_target, both (..., 3, 3)."""
    return rotation_log(R_target @ np.swapaxes(R_current, -1, -2))


def dls_twist(model: mujoco.MjModel, data: mujoco.MjData, site_id: int, dof: np.ndarray,
              dp: np.ndarray, drot: np.ndarray | None = None, damping: float = 0.05,
              rot_weight: float = 0.3) -> np.ndarray:
    """Joint increments of one damped least-squares step moving a site by a small twist.

    Args:
        model, data: MuJoCo model and data after mj_kinematics and mj_comPos.
        site_id: the controlled site.
        dof: (n,) dof addresses of the joints that may move.
        dp: (3,) translation of the site, world frame, m.
        drot: (3,) rotation vector of the site, world frame, rad; None for position only.
        damping: lambda of ``J^T (J J^T + lambda^2 I)^-1 e``.
        rot_weight: metres per radian weighting rotation against translation.

    Returns:
        (n,) joint increments, rad (or m), not clipped.
    """
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, site_id)
    return dls_twists(jacp[None][:, :, dof], None if drot is None else jacr[None][:, :, dof],
                      np.asarray(dp, dtype=np.float64)[None],
                      None if drot is None else np.asarray(drot, dtype=np.float64)[None],
                      damping, rot_weight)[0]


def dls_twists(jacp: np.ndarray, jacr: np.ndarray | None, dp: np.ndarray,
               drot: np.ndarray | None, damping: float = 0.05,
               rot_weight: float = 0.3) -> np.ndarray:
    """``dls_twist`` of B sites from their Jacobians.

    Args:
        jacp: (B, 3, n) translational Jacobians of the site over the joints that may move.
        jacr: (B, 3, n) rotational Jacobians, or None (with ``drot``) for position only.
        dp: (B, 3) translations, world frame, m.
        drot: (B, 3) rotation vectors, world frame, rad, or None.
        damping, rot_weight: as ``dls_twist``.

    Returns:
        (B, n) joint increments, not clipped.
    """
    if drot is None:
        J, e = jacp, dp
    else:
        J = np.concatenate([jacp, rot_weight * jacr], axis=1)
        e = np.concatenate([dp, rot_weight * drot], axis=1)
    Jt = np.swapaxes(J, 1, 2)
    A = np.matmul(J, Jt) + damping**2 * np.eye(J.shape[1])
    return np.matmul(Jt, np.linalg.solve(A, e[:, :, None]))[:, :, 0]


def dls_step(model: mujoco.MjModel, data: mujoco.MjData, site_id: int, dof: np.ndarray,
             target_pos: np.ndarray, target_rot: np.ndarray | None = None,
             damping: float = 0.05, rot_weight: float = 0.3) -> np.ndarray:
    """One damped least-squares step towards a site pose (state must be up to date).

    Args:
        model, data: MuJoCo model and data after mj_kinematics and mj_comPos.
        site_id: the controlled site.
        dof: (n,) dof addresses of the joints that may move.
        target_pos: (3,) world position, m.
        target_rot: (3, 3) world orientation, or None for position only.
        damping, rot_weight: as ``dls_twist``.

    Returns:
        (n,) joint increments, rad (or m), not clipped.
    """
    dp = np.asarray(target_pos) - data.site_xpos[site_id]
    drot = (None if target_rot is None
            else rotation_error(target_rot, data.site_xmat[site_id].reshape(3, 3)))
    return dls_twist(model, data, site_id, dof, dp, drot, damping, rot_weight)
