"""The learned prior for unseen contact walls: its inputs (analytic frame, the mirror that puts
the unseen side at +b), the weights file round trip, the detector with it (a prior that
rejects everything is the hand-made detector exactly; one that admits everything keeps only
candidates with an unseen wall, scores scaled), training determinism, and the shipped
weights against the true meshes of views they were not trained on."""

import numpy as np
import pytest
import torch

from gamma.geometry.camera import roi_mask
from gamma.grasps.gripper import GripperModel
from gamma.perception import render, shapes
from gamma.perception.detector import AntipodalConfig, AntipodalDetector, WallPriorConfig
from gamma.perception.detector.wall_prior import (
    N_FEATURES,
    PATCH_CHANNELS,
    PATCH_SCALE,
    SHIPPED_WEIGHTS,
    WallPrior,
    WallPriorNet,
    prior_inputs,
)
from gamma.perception.detector.wall_prior_training import (
    PATCH_POINTS,
    TRAIN_SEEDS,
    collect,
    predict,
    save,
    train,
)

D = torch.float64
GRIP = GripperModel()


def _inputs(points, normals, hidden, plus_unseen, rotation=None, k=4):
    pts = torch.as_tensor(points, dtype=D)
    rot = torch.eye(3, dtype=D)[None] if rotation is None else torch.as_tensor(rotation)[None]
    return prior_inputs(pts, torch.as_tensor(normals, dtype=D), torch.ones(len(pts), dtype=bool),
                        torch.zeros((1, 3), dtype=D), rot, torch.tensor([0.04], dtype=D),
                        torch.tensor([0.02], dtype=D), torch.tensor([0.25], dtype=D),
                        torch.tensor([hidden]), torch.tensor([plus_unseen]),
                        torch.tensor([0.0, 0.0, 0.5], dtype=D), k, GRIP)


def test_inputs_in_the_grasp_frame():
    pts = np.array([[0.01, 0.02, 0.0], [0.0, -0.03, 0.005], [0.2, 0.0, 0.0]])
    nrm = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    patch, feats = _inputs(pts, nrm, hidden=1, plus_unseen=True, k=2)
    assert patch.shape == (1, 2, PATCH_CHANNELS) and feats.shape == (1, N_FEATURES)
    # the two nearest points, nearest first, coordinates over PATCH_SCALE
    np.testing.assert_allclose(patch[0, :, :3], pts[[0, 1]] / PATCH_SCALE, atol=1e-12)
    np.testing.assert_allclose(patch[0, :, 3:6], nrm[[0, 1]], atol=1e-12)
    np.testing.assert_allclose(patch[0, :, 6], 1.0)
    # the ray from the camera at z = 0.5 to the grasp point at the origin: -z
    np.testing.assert_allclose(feats[0], [0, 0, -1, 0.04 / GRIP.max_width,
                                          0.02 / GRIP.finger_depth, 0.25, 1, 1], atol=1e-12)


def test_inputs_follow_a_rotation_of_the_grasp():
    # approach along world y, closing along world -x, height along z
    rot = torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=D)
    pts = np.array([[0.01, 0.02, 0.003]])
    patch, _ = _inputs(pts, np.array([[1.0, 0, 0]]), hidden=2, plus_unseen=True,
                       rotation=rot, k=1)
    np.testing.assert_allclose(patch[0, 0, :3], (pts @ rot.numpy())[0] / PATCH_SCALE,
                               atol=1e-12)
    np.testing.assert_allclose(patch[0, 0, 3:6], [0, -1, 0], atol=1e-12)


def test_the_unseen_side_is_mirrored_to_plus_closing():
    pts = np.array([[0.01, 0.02, 0.0], [0.0, -0.03, 0.005]])
    nrm = np.array([[0.0, 1.0, 0.0], [0.3, -0.9, 0.1]])
    mirrored = pts * [1, -1, 1]
    a = _inputs(pts, nrm, hidden=1, plus_unseen=True)
    b = _inputs(mirrored, nrm * [1, -1, 1], hidden=1, plus_unseen=False)
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=1e-12)
    # both unseen: no mirror
    c = _inputs(mirrored, nrm * [1, -1, 1], hidden=2, plus_unseen=False)
    assert not np.allclose(a[0], c[0])


def test_weights_round_trip_and_bad_files(tmp_path):
    torch.manual_seed(0)
    net = WallPriorNet()
    save(net, tmp_path / "p.pt", {"patch_points": 16})
    prior = WallPrior(tmp_path / "p.pt")
    patch, feats = torch.randn(5, 16, PATCH_CHANNELS), torch.randn(5, N_FEATURES)
    with torch.no_grad():
        expected = torch.sigmoid(net(patch, feats))
    torch.testing.assert_close(prior(patch, feats), expected)
    assert prior.points == 16
    with pytest.raises(ValueError, match="no wall-prior weights"):
        WallPrior(tmp_path / "missing.pt")
    torch.save({"weights": 1}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="not a wall-prior file"):
        WallPrior(tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="patch_points"):
        save(net, tmp_path / "q.pt", {})


def test_config_checks():
    with pytest.raises(ValueError, match="prior_threshold"):
        WallPriorConfig(prior_threshold=1.5)
    with pytest.raises(ValueError, match="prior_friction_max"):
        WallPriorConfig(prior_friction_max=-0.1)
    with pytest.raises(ValueError, match="wall_prior"):
        AntipodalConfig(wall_prior=None)


def _hull_view(seed=3):
    mesh = shapes.random_convex(seed)
    centre = np.array([0.0, 0.0, mesh.bounds[1, 2] / 2])
    pose = render.orbit_poses(centre, 0.45, 50, 30)[0]
    pts = render.render_points(mesh, pose, width=320, height=240)
    inside = roi_mask(pts, centre, 0.10)
    return mesh, pts[inside], pose, pts[~inside]


def _constant(p):
    return (lambda patch, feats: torch.full((patch.shape[0],), p, dtype=patch.dtype)), 32


@pytest.mark.parametrize("seed", [3, 11])
def test_a_prior_that_rejects_everything_is_the_hand_made_detector(seed):
    _, roi, pose, rest = _hull_view(seed)
    plain = AntipodalDetector().detect(roi, pose, scene_points=rest)
    det = AntipodalDetector(AntipodalConfig(wall_prior=WallPriorConfig(learned=True)),
                            wall_prior=_constant(0.0))
    g = det.detect(roi, pose, scene_points=rest)
    assert len(g) == len(plain)
    np.testing.assert_allclose(g.positions, plain.positions, atol=1e-6)
    np.testing.assert_allclose(g.scores, plain.scores, atol=1e-6)
    assert np.isnan(det.last_info.prior).all()
    assert AntipodalDetector().last_info.prior.size == 0


def test_a_prior_that_admits_everything_adds_only_unseen_wall_grasps():
    _, roi, pose, rest = _hull_view(3)
    plain = AntipodalDetector()
    base = plain.detect(roi, pose, scene_points=rest)
    det = AntipodalDetector(AntipodalConfig(wall_prior=WallPriorConfig(
        learned=True, prior_threshold=0.4)), wall_prior=_constant(0.5))
    g = det.detect(roi, pose, scene_points=rest)
    info = det.last_info
    on = ~np.isnan(info.prior)
    assert on.any() and len(g) >= len(base)
    np.testing.assert_allclose(info.prior[on], 0.5)
    assert (info.hidden[on] > 0).all()
    # the prior's grasps score half their hand-made score: at most 0.5 * 0.9
    assert (g.scores[on] <= 0.5 * 0.9 + 1e-6).all()
    # every grasp that passed the hand-made tests is still there
    for p in base.positions:
        assert np.min(np.linalg.norm(g.positions[~on] - p, axis=1)) < 1e-6
    patch, feats = info.prior_inputs
    assert patch.shape == (int(on.sum()), 32, PATCH_CHANNELS)
    assert feats.shape == (int(on.sum()), N_FEATURES)
    # an admitting prior under its threshold admits nothing
    det_hi = AntipodalDetector(AntipodalConfig(wall_prior=WallPriorConfig(
        learned=True, prior_threshold=0.6)), wall_prior=_constant(0.5))
    assert len(det_hi.detect(roi, pose, scene_points=rest)) == len(base)


def test_training_is_deterministic_and_collect_checks_families():
    data = collect([TRAIN_SEEDS[0]], families=("convex",), per_family=3)
    assert data["patch"].shape[1:] == (PATCH_POINTS, PATCH_CHANNELS)
    assert len(data["good"]) == len(data["features"]) == len(data["view"])
    assert (data["family"] == shapes.FAMILIES.index("convex")).all()
    a, b = train(data, epochs=2, seed=1), train(data, epochs=2, seed=1)
    np.testing.assert_array_equal(predict(a, data), predict(b, data))
    with pytest.raises(ValueError, match="families"):
        collect([1], families=("teapot",))
    with pytest.raises(ValueError, match="workers"):
        collect([1], workers=0)
    with pytest.raises(ValueError, match="epochs"):
        train(data, epochs=0)


def test_collect_gives_the_same_rows_with_two_workers():
    seeds = list(TRAIN_SEEDS[:2])
    one = collect(seeds, families=("convex",), per_family=2, patch_points=16)
    two = collect(seeds, families=("convex",), per_family=2, patch_points=16, workers=2)
    for key in one:
        np.testing.assert_array_equal(one[key], two[key])


def test_shipped_weights_rank_held_out_candidates():
    # views the weights were not trained on (the detector benchmark's seed 17)
    prior = WallPrior(SHIPPED_WEIGHTS)
    assert prior.points == PATCH_POINTS
    assert not {17, 23, 31, 37, 41, 43, 2024, 7, 99, 5, 11, 13} & set(prior.meta["seeds"])
    data = collect([17], families=("convex",), per_family=10)
    p, good = predict(prior.net, data), data["good"]
    assert 0 < good.sum() < len(good)
    # the area under the ROC curve, as the share of (good, bad) pairs ranked right
    auc = (p[good][:, None] > p[~good][None]).mean()
    assert auc > 0.75   # 0.90 measured
