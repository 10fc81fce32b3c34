"""The sense-plan-act baseline: its geometry, its gaze while observing, and whole episodes."""

import math

import numpy as np
import pytest

from gamma.baselines import SensePlanActPolicy, SPAConfig
from gamma.baselines.sense_plan_act import reach_grasp
from gamma.grasps import GraspSet
from gamma.sim.robots import get_robot


def test_reach_grasp_approaches_along_the_view():
    goal, cam = np.array([1.0, 2.0, 0.5]), np.array([0.7, 2.4, 0.9])
    g = reach_grasp(goal, cam)
    R = g.rotations[0]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 0], (goal - cam) / np.linalg.norm(goal - cam), atol=1e-9)
    assert abs(R[2, 1]) < 1e-9  # closing axis horizontal
    np.testing.assert_allclose(g.positions[0], goal)
    # straight down: any horizontal closing axis, still a rotation
    R = reach_grasp(goal, goal + [0, 0, 0.4]).rotations[0]
    np.testing.assert_allclose(R[:, 0], [0, 0, -1], atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.parametrize("field,value", [
    ("grasps", "all"), ("sweep_steps", 0), ("max_observe_steps", 0), ("track_tol", 0.0),
    ("n_rolls", 0), ("gaze_elevation_deg", ()), ("stuck_steps", 0), ("min_grasps", 0)])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        SPAConfig(**{field: value})


class _Nothing:
    """A detector that never finds a grasp."""

    def detect(self, points, camera_pose, *, scene_points=None):
        return GraspSet.empty()


def _episode(robot, index, grasps="fused", detector=None, kind="noncluttered"):
    """Run one episode; returns (policy, info, per-step (camera pose, goal, phase) list)."""
    import gamma.eval.methods  # noqa: F401
    from gamma.eval.runner import EvalConfig, start_episode

    config = EvalConfig(method=f"spa-{grasps}", robot=robot, kind=kind)
    sim, _, pipe, policy, obs = start_episode(config, index, detector)
    assert isinstance(policy, SensePlanActPolicy) and policy.spa.grasps == grasps
    trace, done = [], False
    while not done:
        g = pipe.step(obs["gripper_depth"][None], obs["gripper_intrinsics"],
                      obs["gripper_camera_pose"][None], obs["gripper_pose"][None])
        phase = policy.phase
        obs, _, term, trunc, info = sim.step(policy.act(obs, g))
        trace.append((obs["gripper_camera_pose"].copy(), sim.goal().copy(), phase))
        done = term or trunc
    return policy, info, trace


@pytest.fixture(scope="module")
def fused_episode():
    return _episode("fetch", 6)


def test_camera_stays_on_the_target_while_observing(fused_episode):
    _, _, trace = fused_episode
    angles, azimuths = [], []
    for T, goal, phase in trace:
        if phase != "observe":
            continue
        ray = goal - T[:3, 3]
        angles.append(math.degrees(math.acos(np.clip(ray @ T[:3, 2] / np.linalg.norm(ray),
                                                     -1, 1))))
        azimuths.append(math.atan2(-ray[1], -ray[0]))
    assert len(angles) >= 20
    # once the arm has caught up with the first viewpoint, the target stays well inside the
    # gripper camera's view (fovy 60 degrees: +-30 about the optical axis); the arm lags a
    # little behind the moving viewpoint
    settled = np.array(angles[len(angles) // 2:])
    assert settled.max() < 20.0 and np.median(settled) < 15.0
    sweep = np.degrees(np.ptp(np.unwrap(azimuths)))
    assert sweep > 0.5 * SPAConfig().sweep_deg  # the viewpoint travels along the arc


def test_fused_grasps_pick_the_target(fused_episode):
    policy, info, _ = fused_episode
    assert policy.plan_ok and info["grasp_called"] and info["grasp_success"]
    # the executed grasp is one of the fused grasps offered at planning time (or its half-turn
    # twin), not an annotation
    fused = policy.candidates
    T = policy.T_grasp
    d = np.linalg.norm(fused.positions - T[:3, 3], axis=1)
    k = int(np.argmin(d))
    assert d[k] < 1e-9
    R = fused.rotations[k]
    assert np.allclose(R, T[:3, :3]) or np.allclose(R @ np.diag([1, -1, -1]), T[:3, :3])


def test_nothing_detected_sweeps_again_then_gives_up():
    policy, info, trace = _episode("b1z1", 1, detector=_Nothing())
    assert policy.phase == "failed" and not policy.plan_ok
    assert info["grasp_called"] and not info["grasp_success"]
    # looked again (longer than one sweep may take), and gave up before the step limit
    assert sum(phase == "observe" for _, _, phase in trace) > SPAConfig().max_observe_steps
    assert len(trace) < get_robot("b1z1").episode_steps
