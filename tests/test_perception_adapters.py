"""Adapters for learned detectors, each with a small fake model."""

import numpy as np
import pytest

from gamma.geometry import look_at
from gamma.geometry.transforms import invert_pose, transform_points
from gamma.grasps import GraspSet
from gamma.perception import GraspDetector
from gamma.perception.adapters import (
    CONTACT_GRASPNET_POSES,
    GRASPNET_POSES,
    GraspNetArrayDetector,
    PoseConvention,
    PoseScoreDetector,
    ReplayDetector,
)

POSE = look_at([0.4, -0.2, 0.5], [0.0, 0.0, 0.05])
CLOUD = np.random.default_rng(0).uniform(-0.04, 0.04, size=(200, 3)) + [0, 0, 0.05]


def fake_graspnet(points):
    """One grasp at the cloud's centroid, camera-aligned; the score is 0.7."""
    assert points.dtype == np.float32 and points.shape[1] == 3
    row = np.zeros(17)
    row[:4] = [0.7, 0.05, 0.02, 0.03]
    row[4:13] = np.eye(3).ravel()
    row[13:16] = points.mean(0)
    row[16] = 3
    return row[None]


def test_graspnet_adapter_world_frame():
    seen = {}

    def model(points):
        seen["points"] = points
        return fake_graspnet(points)

    det = GraspNetArrayDetector(model)
    assert isinstance(det, GraspDetector)
    g = det.detect(CLOUD, POSE)
    # The model got camera-frame points ...
    np.testing.assert_allclose(seen["points"], transform_points(invert_pose(POSE), CLOUD),
                               atol=1e-6)
    # ... and its camera-aligned grasp at the centroid comes back in the world frame.
    np.testing.assert_allclose(g.positions[0], CLOUD.mean(0), atol=1e-6)
    np.testing.assert_allclose(g.rotations[0], POSE[:3, :3], atol=1e-6)
    assert g.scores[0] == pytest.approx(0.7)
    assert g.widths[0] == pytest.approx(0.05) and g.object_ids[0] == 3


def test_adapters_skip_tiny_clouds_and_drop_nonfinite():
    calls = []
    det = GraspNetArrayDetector(lambda p: calls.append(p) or fake_graspnet(p))
    assert len(det.detect(CLOUD[:5], POSE)) == 0 and not calls
    bad = CLOUD.copy()
    bad[::2] = np.nan
    det.detect(bad, POSE)
    assert len(calls[0]) == 100 and det.n_nonfinite == 100
    with pytest.raises(ValueError, match="camera_pose"):
        det.detect(CLOUD, np.eye(4)[:3])


def test_pose_score_contact_graspnet_convention():
    # Contact-GraspNet style: z = approach, x = closing, origin 0.1034 m behind the grasp.
    a, b = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    pose = np.eye(4)
    pose[:3, :3] = np.stack([b, np.cross(a, b), a], axis=1)
    pose[:3, 3] = [0.01, 0.02, 0.3]

    det = PoseScoreDetector(lambda p: (pose[None], np.array([0.9]), np.array([0.04])),
                            CONTACT_GRASPNET_POSES)
    g = det.detect(CLOUD, POSE)
    R = POSE[:3, :3]
    np.testing.assert_allclose(g.approach[0], R @ a, atol=1e-9)
    np.testing.assert_allclose(g.closing[0], R @ b, atol=1e-9)
    expected = transform_points(POSE, (pose[:3, 3] + 0.1034 * a)[None])[0]
    np.testing.assert_allclose(g.positions[0], expected, atol=1e-9)
    assert g.widths[0] == pytest.approx(0.04)


def test_pose_score_graspnet_convention_matches_array_adapter():
    row = fake_graspnet(CLOUD.astype(np.float32))
    pose = np.eye(4)
    pose[:3, 3] = row[0, 13:16]
    g1 = PoseScoreDetector(lambda p: (pose[None], row[:, 0]), GRASPNET_POSES).detect(CLOUD, POSE)
    g2 = GraspNetArrayDetector(lambda p: row).detect(CLOUD, POSE)
    np.testing.assert_allclose(g1.positions, g2.positions, atol=1e-9)
    np.testing.assert_allclose(g1.rotations, g2.rotations, atol=1e-9)


def test_pose_convention_validation():
    with pytest.raises(ValueError, match="approach_axis"):
        PoseConvention(1, 1, 0.0)


def test_replay_roundtrip(tmp_path):
    rng = np.random.default_rng(1)
    arrays, poses = [], []
    for i in range(3):
        g = GraspSet.from_matrices(np.tile(np.eye(3), (i + 1, 1, 1)),
                                   rng.uniform(size=(i + 1, 3)), rng.uniform(size=i + 1))
        arrays.append(g.to_graspnet_array())
        poses.append(look_at([0.5, 0.1 * i, 0.4], [0, 0, 0]))
    ReplayDetector.write(tmp_path, arrays, poses)
    det = ReplayDetector(tmp_path, pose_tol=1e-9)
    assert len(det) == 3
    for i in range(3):
        g = det.detect(None, poses[i])
        expected = GraspSet.from_graspnet_array(arrays[i]).transform(poses[i])
        np.testing.assert_allclose(g.positions, expected.positions, atol=1e-12)
    assert len(det.detect()) == 0                     # past the end, no loop
    looping = ReplayDetector(tmp_path, loop=True)
    for _ in range(4):
        out = looping.detect()
    assert len(out) == 1                              # wrapped to frame 0
    with pytest.raises(ValueError, match="camera_pose"):
        ReplayDetector(tmp_path, pose_tol=1e-6).detect(None, np.eye(4))


def test_replay_bad_folder(tmp_path):
    with pytest.raises(ValueError, match="folder"):
        ReplayDetector(tmp_path)
    np.save(tmp_path / "camera_poses.npy", np.tile(np.eye(4), (2, 1, 1)))
    with pytest.raises(ValueError, match="frame"):
        ReplayDetector(tmp_path)


@pytest.mark.parametrize("R, match", [
    (np.zeros((3, 3)), "orthonormal"),
    (2 * np.eye(3), "orthonormal"),
    (np.diag([1.0, 1.0, -1.0]), "reflection"),
])
def test_graspnet_adapter_refuses_rows_that_are_not_rotations(R, match):
    """Zero, 2I and reflection 'rotations' from the model used to become the identity."""
    def model(points):
        row = fake_graspnet(points)
        row[0, 4:13] = R.ravel()
        return row

    with pytest.raises(ValueError, match=f"array .*{match}"):
        GraspNetArrayDetector(model).detect(CLOUD, POSE)


def test_adapters_refuse_non_rigid_camera_poses():
    scaled, reflected = POSE.copy(), POSE.copy()
    scaled[:3, :3] *= 2.0
    reflected[:3, 0] *= -1.0
    for det in (GraspNetArrayDetector(fake_graspnet),
                PoseScoreDetector(lambda p: (np.eye(4)[None], np.array([0.5])))):
        for bad, match in ((scaled, "orthonormal"), (reflected, "reflection")):
            with pytest.raises(ValueError, match=f"camera_pose: .*{match}"):
                det.detect(CLOUD, bad)


@pytest.mark.parametrize("kwargs, match", [
    (dict(top_k=-1), "top_k"), (dict(top_k=0), "top_k"), (dict(top_k=1.5), "top_k"),
    (dict(top_k=True), "top_k"), (dict(min_points=-1), "min_points"),
    (dict(min_points=2.5), "min_points"),
])
def test_adapters_refuse_bad_counts(kwargs, match):
    """top_k=-1 used to slice off the last grasp silently."""
    for cls in (GraspNetArrayDetector, PoseScoreDetector):
        with pytest.raises(ValueError, match=match):
            cls(fake_graspnet, **kwargs)


def test_top_k_keeps_the_best():
    def two(points):
        rows = np.concatenate([fake_graspnet(points)] * 2)
        rows[1, 0] = 0.9
        return rows

    g = GraspNetArrayDetector(two, top_k=1).detect(CLOUD, POSE)
    assert g.scores.tolist() == [0.9]
    assert len(GraspNetArrayDetector(two, top_k=None).detect(CLOUD, POSE)) == 2


def test_replay_refuses_a_bad_pose_without_advancing(tmp_path):
    arr = GraspSet.from_matrices(np.eye(3)[None], np.zeros((1, 3)), [0.5]).to_graspnet_array()
    ReplayDetector.write(tmp_path, [arr, arr], [np.eye(4), np.eye(4)])
    det = ReplayDetector(tmp_path)
    with pytest.raises(ValueError, match="camera_pose"):
        det.detect(None, 2 * np.eye(4))
    assert det.cursor == 0
    det.detect(None, np.eye(4))
    assert det.cursor == 1
