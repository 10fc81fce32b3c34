"""Detection on several views of one target: the z-buffer tests per view and across views,
the cameras that orient a merged cloud's normals, the built-in detector's ``detect_views``
(one view is ``detect``, a repeated view changes nothing, a view from behind shows the hidden
walls) and the union given to detectors without it."""

import numpy as np
import pytest
import torch
import trimesh

from gamma.geometry.camera import look_at, roi_mask
from gamma.grasps import GraspSet
from gamma.perception import render
from gamma.perception.collision import MultiViewOcclusion, OcclusionGrid
from gamma.perception.detector import AntipodalDetector, observing_cameras
from gamma.perception.protocol import View, detect_views
from gamma.perception.quality import MeshTruth

D = torch.float64


def _wall(z=0.5, half=0.1, step=0.005):
    """(N, 3) points of a square wall in the plane z, facing a camera at the origin."""
    g = np.arange(-half, half + 1e-9, step)
    a, b = np.meshgrid(g, g)
    return torch.as_tensor(np.c_[a.ravel(), b.ravel(), np.full(a.size, z)], dtype=D)


def _pose(eye, target):
    return torch.as_tensor(look_at(eye, target), dtype=D)


def test_observed_and_occluded_on_a_wall():
    # camera at the origin looking along +z: the optical frame is the world frame
    grid = OcclusionGrid(_wall(), torch.eye(4, dtype=D), 0.01)
    q = torch.tensor([[0, 0, 0.5], [0, 0, 0.7], [0, 0, 0.3], [0.5, 0, 1.0]], dtype=D)
    assert grid.observed(q, 0.005).tolist() == [True, False, False, False]
    assert grid.occluded(q, 0.005).tolist() == [False, True, False, False]


def test_space_is_hidden_only_where_every_view_hides_it():
    wall = _wall()
    front = OcclusionGrid(wall, torch.eye(4, dtype=D), 0.01)
    # a second camera beside the first sees the same wall: behind it stays hidden
    shifted = torch.eye(4, dtype=D)
    shifted[0, 3] = 0.05
    beside = OcclusionGrid(wall, shifted, 0.01)
    # a camera from the side, whose image holds none of the wall: it saw past that space
    side = OcclusionGrid(torch.zeros((0, 3), dtype=D), _pose([1.0, 0, 0.7], [0, 0, 0.7]), 0.01)
    behind = torch.tensor([[0, 0, 0.7], [0.02, 0.01, 0.6]], dtype=D)
    assert MultiViewOcclusion([front]).occluded(behind, 0.005).all()
    assert MultiViewOcclusion([front, beside]).occluded(behind, 0.005).all()
    assert not MultiViewOcclusion([front, side]).occluded(behind, 0.005).any()
    with pytest.raises(ValueError, match="at least one"):
        MultiViewOcclusion([])


def test_observing_cameras_face_each_point_from_its_side():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    centre = np.zeros(3)
    eyes = np.array([[0.4, 0.0, 0.0], [-0.4, 0.0, 0.0]])
    poses = [look_at(e, centre) for e in eyes]
    clouds = [render.render_points(sphere, p, width=120, height=90, plane_z=None)
              for p in poses]
    grids = [OcclusionGrid(torch.as_tensor(c, dtype=D), torch.as_tensor(p, dtype=D), 0.004)
             for c, p in zip(clouds, poses)]
    pts = torch.as_tensor(np.concatenate(clouds), dtype=D)
    cams = observing_cameras(pts, grids, torch.as_tensor(eyes, dtype=D), 0.002)
    # each point was seen from its own hemisphere's camera: outward normal . ray > 0
    facing = ((pts - torch.as_tensor(centre)) * (cams - pts)).sum(1)
    assert (facing > 0).all()
    # a point no view holds gets the last camera
    far = torch.tensor([[0.0, 0.3, 0.0]], dtype=D)
    assert torch.equal(observing_cameras(far, grids, torch.as_tensor(eyes, dtype=D), 0.002),
                       torch.as_tensor(eyes[-1:], dtype=D))


def _views(mesh, azimuths, elevation=30.0, size=(240, 180)):
    centre = np.array([0, 0, mesh.bounds[1, 2] / 2])
    out = []
    for az in azimuths:
        pose = render.orbit_poses(centre, 0.45, elevation, az)[0]
        pts = render.render_points(mesh, pose, width=size[0], height=size[1])
        inside = roi_mask(pts, centre, 0.10)
        out.append(View(pts[inside], pose, pts[~inside]))
    return out


def _same(a: GraspSet, b: GraspSet, atol=0.0):
    assert len(a) == len(b) > 0
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=atol)
    np.testing.assert_allclose(a.quaternions, b.quaternions, rtol=0, atol=atol)
    np.testing.assert_allclose(a.scores, b.scores, rtol=0, atol=atol)


@pytest.fixture(scope="module")
def box():
    return trimesh.creation.box([0.05, 0.035, 0.08]).apply_translation([0, 0, 0.04])


def test_one_view_is_detect_and_a_repeated_view_changes_nothing(box):
    det = AntipodalDetector()
    (v,) = _views(box, [30.0])
    single = det.detect(v.points, v.camera_pose, scene_points=v.scene_points)
    _same(det.detect_views([v]), single)
    _same(detect_views(det, [v]), single)
    # the same image twice: the same downsampled cloud (up to float32 rounding of the voxel
    # means), normals and z-buffers
    _same(det.detect_views([v, v]), single, atol=1e-6)
    assert det.last_info.n_input == 2 * len(v.points)


def test_a_view_from_behind_shows_the_hidden_walls(box):
    det = AntipodalDetector()
    front, back = _views(box, [30.0, 210.0])
    det.detect_views([front])
    hidden_one = det.last_info.hidden.copy()
    both = det.detect_views([back, front])
    hidden_two = det.last_info.hidden
    # grasps on walls only the view from behind saw are now seen on both sides
    assert hidden_two.mean() < hidden_one.mean()
    assert (hidden_two == 0).sum() > (hidden_one == 0).sum()
    # and every grasp of the pair holds on the true box (independent check)
    assert MeshTruth(box).check(both).good.all()


def test_views_are_checked_by_name():
    det = AntipodalDetector()
    good = View(np.zeros((50, 3)), np.eye(4))
    with pytest.raises(ValueError, match=r"views\[1\]\.points"):
        det.detect_views([good, View(np.zeros((5, 2)), np.eye(4))])
    with pytest.raises(ValueError, match=r"views\[0\]\.camera_pose"):
        det.detect_views([View(np.zeros((50, 3)), np.diag([2.0, 2, 2, 1])), good])
    with pytest.raises(ValueError, match="at least one view"):
        det.detect_views([])
    with pytest.raises(ValueError, match="at least one view"):
        detect_views(det, [])


class _Recorder:
    """A plain GraspDetector recording its inputs."""

    def detect(self, points, camera_pose, *, scene_points=None):
        self.call = (np.asarray(points), np.asarray(camera_pose), scene_points)
        return GraspSet.empty()


def test_a_detector_without_detect_views_sees_the_union_from_the_last_camera():
    rng = np.random.default_rng(0)
    views = [View(rng.normal(size=(n, 3)), look_at([k, 1.0, 1.0], [0, 0, 0]),
                  None if k == 1 else rng.normal(size=(m, 3)))
             for k, (n, m) in enumerate([(4, 2), (3, 5), (2, 1)])]
    rec = _Recorder()
    detect_views(rec, views)
    points, pose, scene = rec.call
    np.testing.assert_array_equal(points, np.concatenate([v.points for v in views]))
    np.testing.assert_array_equal(pose, views[-1].camera_pose)
    np.testing.assert_array_equal(scene, np.concatenate([views[0].scene_points,
                                                         views[2].scene_points]))
    detect_views(rec, views[1:2])          # one view: passed as it is
    assert rec.call[0] is views[1].points and rec.call[2] is None
