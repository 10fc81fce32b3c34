"""gamma.sim.motion: the arm's IK solves, alone and stepped together."""

import numpy as np
import pytest

from gamma.sim.motion import ArmKinematics, pregrasp_pose
from gamma.sim.robot_model import build_robot_model, robot_qpos
from gamma.sim.robots import get_robot


@pytest.fixture(scope="module", params=["fetch", "b1z1"])
def kinematics(request):
    robot = get_robot(request.param)
    model, index = build_robot_model(robot)
    return robot, ArmKinematics(model, index, robot, qpos=robot_qpos(model, index, robot))


def _fk(kin, base, q):
    d = kin.scratch(base, q)
    T = np.eye(4)
    T[:3, :3] = d.site_xmat[kin.index.ee_site].reshape(3, 3)
    T[:3, 3] = d.site_xpos[kin.index.ee_site]
    return T


def _reachable_targets(robot, kin, n, rng):
    """Poses the arm reaches (forward kinematics of joints drawn inside the limits, half way
    around the home pose), from base poses spread over the floor."""
    lo, hi = np.asarray(robot.arm_lower), np.asarray(robot.arm_upper)
    home = np.asarray(robot.arm_home, float)
    bases = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n),
                             rng.uniform(-np.pi, np.pi, n)])
    qs = np.clip(home + 0.5 * rng.uniform(lo - home, hi - home, (n, len(home))), lo, hi)
    return bases, np.stack([_fk(kin, b, q) for b, q in zip(bases, qs)])


def test_solves_stepped_together_are_each_solve_alone_bit_for_bit(kinematics):
    robot, kin = kinematics
    rng = np.random.default_rng(0)
    bases, targets = _reachable_targets(robot, kin, 7, rng)
    targets[5, :3, 3] += [3.0, 0.0, 0.0]  # out of reach: runs every iteration
    home = np.broadcast_to(np.asarray(robot.arm_home, float), (7, robot.n_arm))
    q, pos_err, rot_err = kin.solve_many(bases, targets, home)
    for i in range(7):
        qi, pi, ri = kin.solve(bases[i], targets[i], home[i])
        np.testing.assert_array_equal(q[i], qi)
        assert (pos_err[i], rot_err[i]) == (pi, ri)


def test_solves_reach_poses_the_arm_can_reach_and_report_true_errors(kinematics):
    """The reported errors are the forward kinematics' distance to the target; most targets
    drawn from the arm's own forward kinematics solve within the IK tolerances; one beyond
    reach does not, and stays within the joint limits."""
    robot, kin = kinematics
    rng = np.random.default_rng(1)
    bases, targets = _reachable_targets(robot, kin, 12, rng)
    targets[0, :3, 3] += [0.0, 0.0, 5.0]
    home = np.broadcast_to(np.asarray(robot.arm_home, float), (12, robot.n_arm))
    q, pos_err, rot_err = kin.solve_many(bases, targets, home)
    for i in range(12):
        T = _fk(kin, bases[i], q[i])
        assert pos_err[i] == pytest.approx(np.linalg.norm(T[:3, 3] - targets[i, :3, 3]))
    assert np.all(q >= np.asarray(robot.arm_lower)) and np.all(q <= np.asarray(robot.arm_upper))
    solved = (pos_err < kin.config.ik_pos_tol) & (rot_err < kin.config.ik_rot_tol)
    assert not solved[0] and pos_err[0] > 4.0
    assert solved[1:].mean() >= 0.7


def test_grasp_solves_from_several_bases_match_one_base_at_a_time(kinematics):
    robot, kin = kinematics
    rng = np.random.default_rng(2)
    bases, targets = _reachable_targets(robot, kin, 1, rng)
    T = targets[0]
    spread = bases[0] + np.array([[0, 0, 0], [0.05, 0, 0], [0, -0.1, 0.2], [2.0, 2.0, 0]])
    home = np.asarray(robot.arm_home, float)
    T_pre = pregrasp_pose(T, kin.config.pregrasp)
    together = kin.solve_grasps(spread, T, T_pre, home)
    assert together[3] is None  # 2.8 m away
    for base, got in zip(spread, together):
        alone = kin.solve_grasp(base, T, T_pre, home)
        assert (alone is None) == (got is None)
        if alone is not None:
            np.testing.assert_array_equal(alone[0], got[0])
            np.testing.assert_array_equal(alone[1], got[1])


def test_solve_many_refuses_mismatched_batches(kinematics):
    robot, kin = kinematics
    with pytest.raises(ValueError, match="one of each"):
        kin.solve_many(np.zeros((2, 3)), np.broadcast_to(np.eye(4), (3, 4, 4)),
                       np.zeros((2, robot.n_arm)))
