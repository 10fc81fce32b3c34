"""The end-effector twist controller against the robot's forward kinematics."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gamma.sim.control import (
    EndEffectorConfig,
    EndEffectorController,
    action_size,
    twist_of,
)
from gamma.sim.robots import get_robot


@pytest.fixture(scope="module", params=["fetch", "b1z1"])
def controller(request):
    return EndEffectorController(get_robot(request.param))


def _commanded(c, tw):
    cfg = c.config
    return np.concatenate([cfg.max_translation * tw[:3], cfg.max_rotation * tw[3:]])


def _pose_change(c, q, tw):
    dq = c.joint_increments(q, tw)
    return twist_of(c.pose(q), c.pose(q + dq)), dq


def _generic(r):
    """Joints away from the home pose, where B1Z1's 6-joint arm has its wrist joints aligned
    (a singularity, at which the damped step trades accuracy for bounded joint speeds)."""
    off = np.array([0.2, 0.1, -0.2, 0.3, 0.5, 0.2, 0.1])[:r.n_arm]
    return np.clip(np.asarray(r.arm_home, dtype=np.float64) + off, r.arm_lower, r.arm_upper)


def test_small_twists_move_the_gripper_as_commanded(controller):
    c, r = controller, controller.robot
    q = _generic(r)
    rng = np.random.default_rng(0)
    for _ in range(5):
        # small enough that no joint saturates: the motion is the twist to first order
        tw = rng.uniform(-1, 1, 6) * 0.05
        got, dq = _pose_change(c, q, tw)
        assert np.abs(dq).max() < r.max_joint_step
        want = _commanded(c, tw)
        assert np.linalg.norm(got - want) < 0.1 * np.linalg.norm(want)


def test_saturated_twists_keep_their_direction_and_respect_the_joint_step(controller):
    c, r = controller, controller.robot
    q = _generic(r)
    for axis in range(6):
        tw = np.zeros(6)
        tw[axis] = 1.0
        got, dq = _pose_change(c, q, tw)
        assert np.abs(dq).max() <= r.max_joint_step * (1 + 1e-9)
        want = _commanded(c, tw)
        cos = got @ want / (np.linalg.norm(got) * np.linalg.norm(want))
        assert cos > 0.95, (axis, got, want)  # damping bends it slightly


def test_twist_of_is_the_displacement_in_the_first_frame():
    rng = np.random.default_rng(1)
    A = np.eye(4)
    A[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    A[:3, 3] = rng.normal(size=3)
    d = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    B = np.eye(4)
    B[:3, :3] = A[:3, :3] @ Rotation.from_rotvec(d[3:]).as_matrix()
    B[:3, 3] = A[:3, 3] + A[:3, :3] @ d[:3]
    np.testing.assert_allclose(twist_of(A, B), d, atol=1e-12)
    np.testing.assert_allclose(twist_of(A, A), np.zeros(6), atol=1e-12)


def test_joint_action_layout_and_bad_input():
    r = get_robot("fetch")
    c = EndEffectorController(r)
    assert action_size(r, "joint") == 3 + r.n_arm + 1 and action_size(r, "ee") == 10
    a = np.array([0.5, 0.0, -0.2, 0, 0, 0, 0, 0, 0, 0.7])
    out = c.joint_action(a, r.arm_home)
    assert out.shape == (3 + r.n_arm + 1,)
    np.testing.assert_array_equal(out[:3], a[:3])
    assert out[-1] == 0.7 and not np.any(out[3:-1])  # no twist: the arm stays
    with pytest.raises(ValueError, match="action"):
        c.joint_action(np.zeros(11), r.arm_home)
    with pytest.raises(ValueError, match="arm_control"):
        action_size(r, "cartesian")
    with pytest.raises(ValueError, match="max_rotation"):
        EndEffectorConfig(max_rotation=0.0)


def test_learning_env_with_twist_actions_moves_the_gripper_along_its_approach():
    from test_rl import _env

    env = _env(arm_control="ee", num_envs=1)
    try:
        assert env.single_action_space.shape == (10,)
        env.reset(seed=0)
        T0 = np.array(env.env.obs["gripper_pose"][0], dtype=np.float64)
        a = np.zeros((1, 10))
        a[0, 3] = 0.5  # forward along the grasp frame's approach (x) axis, base still
        env.step(a)
        T1 = np.array(env.env.obs["gripper_pose"][0], dtype=np.float64)
        d = twist_of(T0, T1)
        assert d[0] > 0.002 and np.linalg.norm(d[1:3]) < 0.3 * d[0]
        with pytest.raises(ValueError, match="actions"):
            env.step(np.zeros((1, 11)))
    finally:
        env.close()
