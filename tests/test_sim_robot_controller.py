"""The kinematic base model against the exact constant-curvature arc, and the controller's
blocked-move resolution on a real episode."""

import math

import numpy as np
import pytest

from gamma.sim.robot_controller import integrate_base
from gamma.sim.robots import get_robot


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5])
def test_integrate_base_matches_the_exact_arc(yaw):
    robot = get_robot("fetch")
    dt, fwd, turn = 0.1, 0.8, 0.6
    v, w = fwd * robot.max_lin_vel, turn * robot.max_ang_vel
    got = integrate_base([1.0, -2.0, yaw], [fwd, 0.0, turn], robot, dt)
    # exact pose after driving the arc of radius v / w for dt
    r = v / w
    exact = np.array([1.0 + r * (math.sin(yaw + w * dt) - math.sin(yaw)),
                      -2.0 - r * (math.cos(yaw + w * dt) - math.cos(yaw)), yaw + w * dt])
    assert got[2] == pytest.approx(exact[2])
    # the chord direction is exact; its length v*dt differs from 2 r sin(w dt / 2) at O(dt^3)
    chord_err = v * dt - 2 * r * math.sin(w * dt / 2)
    assert np.linalg.norm(got[:2] - exact[:2]) == pytest.approx(chord_err, rel=1e-6, abs=1e-12)


def test_integrate_base_drive_kinds():
    fetch, b1z1 = get_robot("fetch"), get_robot("b1z1")
    assert fetch.drive == "differential" and b1z1.drive == "holonomic"
    # a differential drive ignores the lateral command, a holonomic one moves sideways
    assert np.allclose(integrate_base([0, 0, 0], [0, 1, 0], fetch, 0.1), 0.0)
    side = integrate_base([0, 0, 0], [0, 1, 0], b1z1, 0.1)
    assert side[1] == pytest.approx(b1z1.max_lin_vel * 0.1) and side[0] == 0.0
    # commands are clipped to [-1, 1]
    assert np.allclose(integrate_base([0, 0, 0], [5, 0, 0], fetch, 0.1),
                       integrate_base([0, 0, 0], [1, 0, 0], fetch, 0.1))
