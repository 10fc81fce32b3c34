"""The graspability pipeline on an analytic depth image of a sphere, with a scripted detector."""

import numpy as np
import pytest

from gamma.fusion import FusionConfig
from gamma.geometry import intrinsics_from_fov, invert_pose, look_at, pixel_rays
from gamma.grasps import GraspSet
from gamma.pipeline import GraspabilityPipeline, PipelineConfig

GOAL = np.array([1.0, 0.5, 0.8])
RADIUS = 0.04
K = intrinsics_from_fov(64, 64, fovy_deg=60.0)


def sphere_depth(cam_pose, center=GOAL, radius=RADIUS):
    """z-depth image of a sphere (no other surface) seen by an OpenCV camera."""
    rays = pixel_rays(64, 64, K)  # z = 1
    d = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    oc = invert_pose(cam_pose)[:3, :3] @ center + invert_pose(cam_pose)[:3, 3]
    b = d @ oc
    disc = b**2 - (oc @ oc - radius**2)
    t = b - np.sqrt(np.maximum(disc, 0))
    return np.where(disc > 0, t * d[..., 2], 0.0)


class LineDetector:
    """Reports a line of three grasps through the RoI centroid; records its inputs."""

    def __init__(self):
        self.calls = []

    def detect(self, points, camera_pose, *, scene_points=None):
        self.calls.append((points, scene_points))
        c = points.mean(axis=0)
        pos = c + np.array([[-0.02, 0, 0], [0.01, 0, 0], [0.035, 0, 0]])  # 3 adjacent voxels
        return GraspSet(np.tile([1.0, 0, 0, 0], (3, 1)), pos, [0.5, 0.6, 0.7])


def run(pipe, n_steps, cam):
    outs = []
    for _ in range(n_steps):
        depth = sphere_depth(cam)[None].repeat(pipe.n_envs, 0)
        outs.append(pipe.step(depth, K, cam[None].repeat(pipe.n_envs, 0),
                              np.eye(4)[None].repeat(pipe.n_envs, 0)))
    return outs


def test_fused_pipeline_detects_every_k_steps_and_falls_back_to_reachability():
    det = LineDetector()
    pipe = GraspabilityPipeline(det, n_envs=1, config=PipelineConfig(detect_every=3))
    pipe.reset([0], [GOAL])
    cam = look_at(GOAL + [0.0, -0.3, 0.2], GOAL)
    outs = run(pipe, 5, cam)
    assert [bool(o.detected[0]) for o in outs] == [True, False, False, True, False]
    roi, scene = det.calls[0]
    assert len(roi) > 100
    assert np.all(np.linalg.norm(roi - GOAL, axis=1) < 0.10)
    assert np.all(np.abs(np.linalg.norm(roi - GOAL, axis=1) - RADIUS) < 1e-6)  # on the sphere
    assert len(scene) == 0
    # one frame: support 1 < min_support 2 -> reachability rows at p_goal, score 0.1
    assert outs[0].reachability[0] and outs[0].n_valid[0] == 0
    np.testing.assert_allclose(outs[0].state[0, :, :3], np.tile(GOAL, (128, 1)), atol=1e-6)
    np.testing.assert_allclose(outs[0].state[0, :, 9], 0.1, rtol=1e-6)
    assert np.isinf(outs[0].dgg[0])
    # second detection: the line is valid (3 grasps, support 2)
    assert not outs[3].reachability[0] and outs[3].n_valid[0] == 3
    assert outs[3].score_sum[0] == pytest.approx(2 * (0.5 + 0.6 + 0.7))
    assert outs[3].mean_score_sum[0] == pytest.approx(0.5 + 0.6 + 0.7)
    assert np.isfinite(outs[3].dgg[0])
    # the state rows are the three fused grasps (the gripper is at the world origin)
    assert len({tuple(np.round(r[:3], 5)) for r in outs[3].state[0]}) == 3
    # between detections the draw is kept
    np.testing.assert_array_equal(outs[3].state, outs[4].state)
    assert set(outs[0].seconds) == {"backproject", "detect", "fuse", "encode"}
    assert pipe.time_per_step()["detect"] >= 0


def test_without_fusion_uses_the_latest_predictions():
    pipe = GraspabilityPipeline(LineDetector(), n_envs=2,
                                config=PipelineConfig(detect_every=2, use_fusion=False))
    pipe.reset([0, 1], [GOAL, GOAL])
    cam = look_at(GOAL + [0.3, 0.0, 0.2], GOAL)
    outs = run(pipe, 3, cam)
    assert outs[0].n_valid.tolist() == [3, 3]
    assert outs[0].score_sum[0] == pytest.approx(1.8)
    assert outs[2].score_sum[0] == pytest.approx(1.8)  # replaced, not accumulated


def test_no_detection_without_roi_points_and_bad_input():
    det = LineDetector()
    pipe = GraspabilityPipeline(det, n_envs=1, config=PipelineConfig(fusion=FusionConfig()))
    with pytest.raises(ValueError, match="reset"):
        pipe.step(np.zeros((1, 64, 64)), K, np.eye(4)[None], np.eye(4)[None])
    pipe.reset([0], [GOAL])
    away = look_at(GOAL + [0.0, -0.3, 0.2], GOAL + [0.0, -1.0, 0.2])  # looking away
    out = run(pipe, 1, away)[0]
    assert not out.detected[0] and out.n_roi_points[0] == 0 and det.calls == []
    with pytest.raises(ValueError, match="depth"):
        pipe.step(np.zeros((2, 64, 64)), K, np.eye(4)[None], np.eye(4)[None])
    with pytest.raises(ValueError, match="camera_poses"):
        pipe.step(np.zeros((1, 64, 64)), K, np.eye(3)[None], np.eye(4)[None])


BOX_HALF = np.array([0.025, 0.03, 0.04])


def box_depth(cam_pose, size, center=GOAL, half=BOX_HALF):
    """(z-depth image, intrinsics) of a world-axis-aligned box (no other surface) seen by an
    OpenCV camera with a square ``size`` x ``size`` image over 60 degrees (slab test)."""
    Ks = intrinsics_from_fov(size, size, fovy_deg=60.0)
    rays = pixel_rays(size, size, Ks) @ cam_pose[:3, :3].T  # world directions, camera z = 1
    origin = cam_pose[:3, 3] - center
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - origin) / rays, (half - origin) / rays
    near = np.nanmax(np.minimum(t1, t2), axis=-1)
    far = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.where((near <= far) & (near > 0), near, 0.0), Ks


def test_pipeline_with_the_built_in_detector_and_an_adapter():
    """The same pipeline drives the built-in detector and a learned-detector adapter: fused
    grasps end up on a box (independent truth: its analytic surface). 128 x 128 images, 2.7 mm
    between points at 0.3 m: at 64 x 64 (5.4 mm) the built-in detector finds grasps in only
    some views of this box, and in none of a 4 cm sphere's on some CPUs."""
    from gamma.geometry.conventions import quat_to_graspnet_rotation
    from gamma.perception.adapters import GraspNetArrayDetector
    from gamma.perception.detector import AntipodalDetector

    cams = [look_at(GOAL + 0.3 * np.array([np.cos(a), np.sin(a), 0.6]), GOAL)
            for a in np.linspace(-0.4, 0.4, 4)]

    def fake_gsnet(points_cam):
        # one grasp per call at the cloud's centroid, approach along the camera's z
        # (GraspNet rows in the camera frame: score, width, height, depth, R, t, object id)
        R = quat_to_graspnet_rotation(np.array([[np.sqrt(0.5), 0, -np.sqrt(0.5), 0]]))[0]
        row = np.concatenate([[0.8, 0.06, 0.02, 0.02], R.ravel(), points_cam.mean(0), [-1]])
        return row[None]

    for det in (AntipodalDetector(), GraspNetArrayDetector(fake_gsnet)):
        pipe = GraspabilityPipeline(det, n_envs=1, config=PipelineConfig(detect_every=1))
        pipe.reset([0], [GOAL])
        for cam in cams:
            depth, Ks = box_depth(cam, 128)
            out = pipe.step(depth[None], Ks, cam[None], np.eye(4)[None])
            assert out.n_roi_points[0] > 500 and out.n_predictions[0] > 0
        fused = pipe.maps.grasps(0, valid_only=False)
        assert len(fused) > 0 and out.detected[0]
        # grasp points lie on the box or within the finger depth of it
        assert np.all(np.abs(fused.positions - GOAL) <= BOX_HALF + 0.03)
        if isinstance(det, GraspNetArrayDetector):
            # the adapter's camera-frame approach (+z of each camera) comes out in the world
            # frame: it points from the cameras towards the box
            assert np.all(fused.approach @ (GOAL - cams[0][:3, 3]) > 0)


def _pipeline_state(pipe):
    maps = pipe.maps
    return (maps.counts.tolist(), maps.frames.tolist(), pipe._steps.tolist(), pipe.total_steps,
            pipe.goals.tolist(), maps.grasps(0, valid_only=False).positions.tolist())


def test_a_rejected_step_changes_nothing_and_a_retry_fuses_once():
    """A NaN gripper pose on a detector step used to raise only after the frame was fused
    (support 3 -> 4), and the retry fused the same frame again."""
    det = LineDetector()
    pipe = GraspabilityPipeline(det, n_envs=1, config=PipelineConfig(detect_every=1))
    pipe.reset([0], [GOAL])
    cam = look_at(GOAL + [0.0, -0.3, 0.2], GOAL)
    depth = sphere_depth(cam)[None]
    pipe.step(depth, K, cam[None], np.eye(4)[None])
    before, calls = _pipeline_state(pipe), len(det.calls)
    nan_pose = np.eye(4)
    nan_pose[0, 3] = np.nan
    scaled = np.diag([2.0, 2.0, 2.0, 1.0])
    bad_cam = cam.copy()
    bad_cam[:3, 0] *= -1  # a reflection
    for args, match in (((depth, K, cam[None], nan_pose[None]), "gripper_poses: must be finite"),
                        ((depth, K, cam[None], scaled[None]), "gripper_poses: .*orthonormal"),
                        ((depth, K, bad_cam[None], np.eye(4)[None]), "camera_poses: .*reflection"),
                        ((depth, np.zeros((3, 3)), cam[None], np.eye(4)[None]), "intrinsics"),
                        ((depth, K, cam[None], np.eye(4)[None], scaled[None]), "base_poses")):
        with pytest.raises(ValueError, match=match):
            pipe.step(*args)
        assert _pipeline_state(pipe) == before and len(det.calls) == calls
    pipe.step(depth, K, cam[None], np.eye(4)[None])   # the retry fuses the frame once
    assert pipe.maps.grasps(0).support.tolist() == [2, 2, 2]


def test_state_frame_base_needs_base_poses_before_anything_runs():
    from gamma.encoding.graspability_state import GraspStateConfig

    det = LineDetector()
    pipe = GraspabilityPipeline(det, config=PipelineConfig(state=GraspStateConfig(frame="base")))
    pipe.reset([0], [GOAL])
    cam = look_at(GOAL + [0.0, -0.3, 0.2], GOAL)
    with pytest.raises(ValueError, match="base_poses: required"):
        pipe.step(sphere_depth(cam)[None], K, cam[None], np.eye(4)[None])
    assert det.calls == [] and pipe.maps.frames.tolist() == [0]


class NoneDetector:
    def detect(self, points, camera_pose, *, scene_points=None):
        return None


def test_a_detector_returning_none_is_named_and_nothing_is_fused():
    """Used to fail deep inside with 'NoneType has no len()'."""
    pipe = GraspabilityPipeline([LineDetector(), NoneDetector()], n_envs=2,
                                config=PipelineConfig(detect_every=1))
    pipe.reset([0, 1], [GOAL, GOAL])
    cam = look_at(GOAL + [0.0, -0.3, 0.2], GOAL)
    before = _pipeline_state(pipe)
    with pytest.raises(TypeError, match=r"detector: detectors\[1\] \(NoneDetector\)\.detect "
                                        r"returned NoneType"):
        pipe.step(sphere_depth(cam)[None].repeat(2, 0), K, cam[None].repeat(2, 0),
                  np.eye(4)[None].repeat(2, 0))
    assert _pipeline_state(pipe) == before
    with pytest.raises(TypeError, match="detector: entry 0"):
        GraspabilityPipeline(object())


@pytest.mark.parametrize("args, error, match", [
    (([0.7], [GOAL]), TypeError, "env_ids: expected integer"),
    (([0, 0], [GOAL, GOAL]), ValueError, "env_ids: repeated"),
    (([3], [GOAL]), ValueError, "env_ids: indices must be in"),
    (([0, 1], [GOAL]), ValueError, r"goals: expected shape \(2, 3\)"),
    (([0], [[np.nan, 0, 0]]), ValueError, "goals: must be finite"),
    (([0], [GOAL], [-1]), ValueError, "seeds"),
    (([0], [GOAL], [0.5]), ValueError, "seeds"),
])
def test_reset_refuses_bad_input_and_changes_nothing(args, error, match):
    pipe = GraspabilityPipeline(LineDetector(), n_envs=2)
    pipe.reset([0, 1], [GOAL, GOAL + 0.1])
    before = _pipeline_state(pipe)
    with pytest.raises(error, match=match):
        pipe.reset(*args)
    assert _pipeline_state(pipe) == before


def test_detects_next_names_the_detection_steps():
    pipe = GraspabilityPipeline(LineDetector(), n_envs=2, config=PipelineConfig(detect_every=3))
    pipe.reset([0, 1], [GOAL, GOAL])
    cam = look_at(GOAL + [0.0, -0.3, 0.2], GOAL)
    due = []
    for t in range(5):
        due.append(pipe.detects_next().tolist())
        out = run(pipe, 1, cam)[0]
        assert out.detected.tolist() == due[-1]
        if t == 1:
            pipe.reset([1], [GOAL])  # a new episode detects at its first step
    assert due == [[True, True], [False, False], [False, True], [True, False], [False, False]]


def test_stepping_a_subset_equals_stepping_those_environments_alone():
    """env_ids steps only the named environments, in their order, as separate pipelines
    would; the others keep their maps and step counters."""
    cams = [look_at(GOAL + off, GOAL) for off in ([0.0, -0.3, 0.2], [0.3, 0.0, 0.2],
                                                   [-0.2, 0.2, 0.25])]
    cfg = PipelineConfig(detect_every=2)
    batched = GraspabilityPipeline(LineDetector(), n_envs=3, config=cfg, seed=5)
    batched.reset([0, 1, 2], [GOAL] * 3, seeds=[11, 12, 13])
    alone = [GraspabilityPipeline(LineDetector(), n_envs=1, config=cfg, seed=5 + e)
             for e in range(3)]
    for e, p in enumerate(alone):
        p.reset([0], [GOAL], seeds=[11 + e])
    schedule = [[0, 1, 2], [2, 0], [1], [0, 1, 2], [2, 1]]
    for ids in schedule:
        out = batched.step(np.stack([sphere_depth(cams[e]) for e in ids]), K,
                           np.stack([cams[e] for e in ids]), np.eye(4)[None].repeat(len(ids), 0),
                           env_ids=ids)
        for k, e in enumerate(ids):
            ref = alone[e].step(sphere_depth(cams[e])[None], K, cams[e][None], np.eye(4)[None])
            np.testing.assert_array_equal(out.state[k], ref.state[0])
            for name in ("reachability", "n_valid", "score_sum", "dgg", "detected",
                         "n_roi_points", "n_predictions"):
                np.testing.assert_array_equal(getattr(out, name)[k], getattr(ref, name)[0])
    # steps per environment: 0 -> 3, 1 -> 4, 2 -> 4; the next detection follows each one's own
    np.testing.assert_array_equal(batched.detects_next(), [False, True, True])
    assert batched.maps.summary().n_valid.tolist() == [
        int(p.maps.summary().n_valid[0]) for p in alone]
    assert batched.maps.summary().n_valid.max() == 3  # something was fused
    with pytest.raises(ValueError, match="env_ids"):
        batched.step(np.zeros((2, 64, 64)), K, np.eye(4)[None].repeat(2, 0),
                     np.eye(4)[None].repeat(2, 0), env_ids=[1, 1])
    with pytest.raises(ValueError, match="depth"):
        batched.step(np.zeros((3, 64, 64)), K, np.eye(4)[None].repeat(2, 0),
                     np.eye(4)[None].repeat(2, 0), env_ids=[0, 2])


class ViewsRecorder(LineDetector):
    """A LineDetector that takes several views: records the camera positions of each call."""

    def __init__(self):
        super().__init__()
        self.view_calls = []

    def detect_views(self, views):
        self.view_calls.append([v.camera_pose[:3, 3].tolist() for v in views])
        return self.detect(views[-1].points, views[-1].camera_pose,
                           scene_points=views[-1].scene_points)


def test_the_detector_sees_the_last_detect_views_views_newest_last():
    det = ViewsRecorder()
    pipe = GraspabilityPipeline(det, n_envs=1, config=PipelineConfig(detect_every=2,
                                                                     detect_views=3))
    pipe.reset([0], [GOAL])
    cams = [look_at(GOAL + [0.05 * k, -0.3, 0.2], GOAL) for k in range(10)]
    for cam in cams:
        pipe.step(sphere_depth(cam)[None], K, cam[None], np.eye(4)[None])
    eyes = [c[:3, 3].tolist() for c in cams]
    # detection steps 0, 2, 4, 6, 8: at most the three latest of them, the current last
    assert det.view_calls == [[eyes[0]], [eyes[0], eyes[2]], [eyes[0], eyes[2], eyes[4]],
                              [eyes[2], eyes[4], eyes[6]], [eyes[4], eyes[6], eyes[8]]]
    pipe.reset([0], [GOAL])                   # a new episode starts with its own views
    pipe.step(sphere_depth(cams[9])[None], K, cams[9][None], np.eye(4)[None])
    assert det.view_calls[-1] == [eyes[9]]
    # one view (the default): detect() as before
    plain = ViewsRecorder()
    pipe = GraspabilityPipeline(plain, n_envs=1, config=PipelineConfig(detect_every=1))
    pipe.reset([0], [GOAL])
    run(pipe, 2, cams[0])
    assert plain.view_calls == [] and len(plain.calls) == 2


def test_a_rejected_step_keeps_no_view():
    pipe = GraspabilityPipeline([ViewsRecorder(), NoneDetector()], n_envs=2,
                                config=PipelineConfig(detect_every=1, detect_views=4))
    pipe.reset([0, 1], [GOAL, GOAL])
    cam = look_at(GOAL + [0.0, -0.3, 0.2], GOAL)
    with pytest.raises(TypeError, match="returned NoneType"):
        pipe.step(sphere_depth(cam)[None].repeat(2, 0), K, cam[None].repeat(2, 0),
                  np.eye(4)[None].repeat(2, 0))
    assert [len(v) for v in pipe._views] == [0, 0]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_detect_views_must_be_a_positive_integer(bad):
    with pytest.raises(ValueError, match=r"PipelineConfig\.detect_views"):
        PipelineConfig(detect_views=bad)
