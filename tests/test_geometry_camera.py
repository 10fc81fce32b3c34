"""gamma.geometry.camera and .transforms: intrinsics, back-projection, camera poses, RoI (Eq. (1)).

Independent truth: projection with K (the pinhole model written out here), analytic planes,
scipy's Rotation for poses, and a depth image rendered by MuJoCo itself (run in a subprocess so
that its OpenGL backend can be chosen; skipped where no headless OpenGL is available).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gamma.geometry import camera as cam
from gamma.geometry import transforms as tf

DTYPES = [np.float32, np.float64]
ATOL = {np.float32: 1e-5, np.float64: 1e-12}


def _random_pose(seed: int, dtype=np.float64) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = rng.uniform(-2, 2, size=3)
    return T.astype(dtype)


# -- transforms -------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES)
def test_make_pose_from_matrix_or_quaternion(dtype):
    r = Rotation.random(5, random_state=0)
    t = np.random.default_rng(0).normal(size=(5, 3)).astype(dtype)
    T = tf.make_pose(r.as_matrix().astype(dtype), t)
    assert T.shape == (5, 4, 4) and T.dtype == dtype
    np.testing.assert_allclose(T[:, :3, :3], r.as_matrix(), atol=ATOL[dtype])
    np.testing.assert_array_equal(T[:, :3, 3], t)
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0, 0, 0, 1], (5, 4)))
    quat_wxyz = np.roll(r.as_quat(), 1, axis=-1).astype(dtype)  # scipy (x,y,z,w) -> (w,x,y,z)
    np.testing.assert_allclose(tf.make_pose(quaternion=quat_wxyz, translation=t), T,
                               atol=ATOL[dtype])
    # Defaults: identity rotation, zero translation, in the dtype of the argument given.
    assert tf.make_pose(translation=t[0]).dtype == dtype
    assert tf.make_pose(r.as_matrix()[0].astype(dtype)).dtype == dtype
    np.testing.assert_array_equal(tf.make_pose(), np.eye(4))


def test_make_pose_errors():
    with pytest.raises(ValueError, match="rotation or quaternion"):
        tf.make_pose(np.eye(3), quaternion=[1.0, 0, 0, 0])
    with pytest.raises(ValueError, match="translation"):
        tf.make_pose(np.eye(3), [1.0, 2.0])
    with pytest.raises(ValueError, match="rotation"):
        tf.make_pose(np.eye(4))


@pytest.mark.parametrize("dtype", DTYPES)
def test_transform_points_matches_scipy(dtype):
    T = _random_pose(1, dtype)
    p = np.random.default_rng(1).normal(size=(40, 3)).astype(dtype)
    out = tf.transform_points(T, p)
    assert out.shape == (40, 3) and out.dtype == dtype
    expected = Rotation.from_matrix(T[:3, :3].astype(np.float64)).apply(p) + T[:3, 3]
    np.testing.assert_allclose(out, expected, atol=ATOL[dtype] * 10)


@pytest.mark.parametrize("dtype", DTYPES)
def test_invert_pose_and_composition(dtype):
    A, B = _random_pose(2, dtype), _random_pose(3, dtype)
    inv = tf.invert_pose(A)
    assert inv.dtype == dtype
    np.testing.assert_allclose(inv @ A, np.eye(4), atol=ATOL[dtype] * 10)
    np.testing.assert_allclose(inv, np.linalg.inv(A.astype(np.float64)), atol=ATOL[dtype] * 10)
    p = np.random.default_rng(2).normal(size=(10, 3)).astype(dtype)
    np.testing.assert_allclose(tf.transform_points(B, tf.transform_points(A, p)),
                               tf.transform_points(B @ A, p), atol=ATOL[dtype] * 10)
    np.testing.assert_allclose(tf.transform_points(inv, tf.transform_points(A, p)), p,
                               atol=ATOL[dtype] * 10)
    stacked = tf.invert_pose(np.stack([A, B]))  # batched inverse
    np.testing.assert_allclose(stacked[1] @ B, np.eye(4), atol=ATOL[dtype] * 10)


def test_pose_to_quat_pos_round_trip():
    T = np.stack([_random_pose(s) for s in range(4)])
    q, p = tf.pose_to_quat_pos(T)
    assert q.shape == (4, 4) and p.shape == (4, 3) and np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(tf.make_pose(quaternion=q, translation=p), T, atol=1e-12)
    p[0] = 99.0  # a copy, not a view of the input
    assert T[0, 0, 3] != 99.0


@pytest.mark.parametrize("bad, match", [
    (np.eye(3), "expected shape"),
    (np.full((4, 4), np.nan), "finite"),
    (np.diag([2.0, 1, 1, 1]), "orthonormal"),
    (np.diag([1.0, 1, -1, 1]), "reflection"),
    (np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0.5, 0, 0, 1]]), "last row"),
])
def test_check_pose_rejects_bad_transforms(bad, match):
    with pytest.raises(ValueError, match=f"camera_pose: .*{match}"):
        tf.check_pose(bad, "camera_pose")
    with pytest.raises(ValueError, match="pose"):
        tf.transform_points(bad, np.zeros((1, 3)))


@pytest.mark.parametrize("bad, match", [
    (np.zeros((3, 3)), "orthonormal"),
    (2 * np.eye(3), "orthonormal"),
    (np.diag([1.0, 1, -1]), "reflection"),
    (np.diag([1.0, 1.0011, 1]), "orthonormal"),  # a 0.11 % stretch is not a rotation
    (np.full((3, 3), np.inf), "finite"),
])
def test_check_rotation_refuses_matrices_that_are_not_rotations(bad, match):
    with pytest.raises(ValueError, match=f"rotations: .*{match}"):
        tf.check_rotation(np.stack([np.eye(3), bad]), "rotations")


def test_check_rotation_accepts_rotations_to_float32_rounding():
    R = Rotation.random(50, random_state=0).as_matrix()
    np.testing.assert_array_equal(tf.check_rotation(R), R)
    assert tf.check_rotation(R.astype(np.float32)).dtype == np.float32


def test_transform_points_rejects_stacked_poses():
    with pytest.raises(ValueError, match=r"pose: expected shape \(4, 4\)"):
        tf.transform_points(np.stack([np.eye(4)] * 4), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="points"):
        tf.transform_points(np.eye(4), np.zeros((5, 4)))


# -- intrinsics -------------------------------------------------------------------------------


def test_intrinsics_analytic_square_case():
    # fovy = 90 deg: tan(45 deg) = 1, so f is half the height.
    K = cam.intrinsics_from_fov(640, 480, fovy_deg=90.0)
    np.testing.assert_allclose(K, [[240, 0, 320], [0, 240, 240], [0, 0, 1]], atol=1e-12)


@pytest.mark.parametrize("width, height", [(320, 240), (240, 320), (128, 128), (1280, 720)])
@pytest.mark.parametrize("fov", [30.0, 65.0, 120.0])
def test_intrinsics_square_pixels_and_fov_relation(width, height, fov):
    Ky = cam.intrinsics_from_fov(width, height, fovy_deg=fov)
    Kx = cam.intrinsics_from_fov(width, height, fovx_deg=fov)
    for K in (Ky, Kx):
        assert K.shape == (3, 3)
        assert K[0, 0] == K[1, 1]  # square pixels
        assert (K[0, 2], K[1, 2]) == (width / 2, height / 2)
    # The field of view given is reproduced along its own axis ...
    assert math.degrees(2 * math.atan(height / 2 / Ky[1, 1])) == pytest.approx(fov, rel=1e-12)
    assert math.degrees(2 * math.atan(width / 2 / Kx[0, 0])) == pytest.approx(fov, rel=1e-12)
    # ... and the other follows from the aspect ratio: tan(fovx/2) = (W/H) tan(fovy/2).
    fovx = 2 * math.atan(width / 2 / Ky[0, 0])
    assert math.tan(fovx / 2) == pytest.approx(width / height * math.tan(math.radians(fov) / 2),
                                               rel=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    ({"width": 0, "height": 10, "fovy_deg": 45.0}, "width"),
    ({"width": 10, "height": -1, "fovy_deg": 45.0}, "height"),
    ({"width": 10, "height": 10}, "exactly one"),
    ({"width": 10, "height": 10, "fovy_deg": 45.0, "fovx_deg": 45.0}, "exactly one"),
    ({"width": 10, "height": 10, "fovy_deg": 180.0}, "field of view"),
    ({"width": 10, "height": 10, "fovx_deg": 0.0}, "field of view"),
    ({"width": 10, "height": 10, "fovy_deg": float("nan")}, "field of view"),
])
def test_intrinsics_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cam.intrinsics_from_fov(**kwargs)


# -- back-projection --------------------------------------------------------------------------


def _project(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Pinhole projection written out: (N, 3) camera points -> (N, 2) pixel coordinates."""
    uvw = X @ K.T
    return uvw[:, :2] / uvw[:, 2:]


@pytest.mark.parametrize("dtype", DTYPES)
def test_project_then_back_project_recovers_points(dtype):
    W, H = 40, 30
    K = cam.intrinsics_from_fov(W, H, fovy_deg=60.0)
    rng = np.random.default_rng(0)
    flat = rng.choice(W * H, size=50, replace=False)
    v, u = np.unravel_index(np.sort(flat), (H, W))
    z = rng.uniform(0.2, 5.0, size=50)
    # 3D points that project to the pixel centres (u + 0.5, v + 0.5), built with K^-1 (solve).
    X = z[:, None] * np.linalg.solve(K, np.stack([u + 0.5, v + 0.5, np.ones(50)])).T
    np.testing.assert_allclose(_project(K, X), np.stack([u + 0.5, v + 0.5], -1), atol=1e-9)
    depth = np.zeros((H, W), dtype=dtype)
    depth[v, u] = z
    points, valid = cam.depth_to_camera_points(depth, K)
    assert points.dtype == dtype and points.shape == (50, 3)
    assert valid.shape == (H, W) and valid.sum() == 50 and np.all(valid[v, u])
    # Row-major pixel order: the sorted flat indices are the order of the points.
    np.testing.assert_allclose(points, X, rtol=1e-6 if dtype == np.float32 else 1e-12)


def test_pixel_rays_have_unit_z_and_centre_convention():
    K = cam.intrinsics_from_fov(4, 2, fovy_deg=90.0)  # f = 1, cx = 2, cy = 1
    rays = cam.pixel_rays(4, 2, K)
    assert rays.shape == (2, 4, 3)
    np.testing.assert_array_equal(rays[..., 2], 1.0)
    np.testing.assert_allclose(rays[0, :, 0], [-1.5, -0.5, 0.5, 1.5])  # (u + 0.5 - cx) / f
    np.testing.assert_allclose(rays[:, 0, 1], [-0.5, 0.5])  # y down: top row is negative


@pytest.mark.parametrize("dtype", DTYPES)
def test_fronto_parallel_plane_at_known_depth(dtype):
    W, H, d = 64, 48, 1.7
    K = cam.intrinsics_from_fov(W, H, fovy_deg=45.0)
    points, valid = cam.depth_to_camera_points(np.full((H, W), d, dtype=dtype), K)
    assert points.dtype == dtype and points.shape == (W * H, 3) and valid.all()
    np.testing.assert_allclose(points[:, 2], d, rtol=1e-7)
    # The half-height of the cloud at the outermost pixel centres follows the fovy.
    half_h = d * (H / 2 - 0.5) / K[1, 1]
    np.testing.assert_allclose([points[:, 1].min(), points[:, 1].max()], [-half_h, half_h],
                               rtol=1e-6)
    assert points[0, 0] < 0 and points[0, 1] < 0  # first pixel: top-left (x right, y down)


def test_tilted_plane_points_satisfy_the_plane_equation():
    W, H = 50, 40
    K = cam.intrinsics_from_fov(W, H, fovx_deg=70.0)
    n = np.array([0.2, -0.4, 1.0])
    n /= np.linalg.norm(n)
    c = 1.5  # plane n . X = c, in the camera frame
    uu, vv = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    rays = np.stack([uu, vv, np.ones((H, W))], -1)
    rays = rays @ np.linalg.inv(K).T  # unit-z rays of each pixel centre
    depth = c / (rays @ n)  # z-depth where each ray meets the plane
    points, _ = cam.depth_to_camera_points(depth, K)
    np.testing.assert_allclose(points @ n, c, rtol=1e-12)


def test_invalid_depth_pixels_are_dropped():
    K = cam.intrinsics_from_fov(3, 2, fovy_deg=60.0)
    depth = np.array([[1.0, 0.0, -2.0], [np.nan, np.inf, 3.0]])
    points, valid = cam.depth_to_camera_points(depth, K)
    np.testing.assert_array_equal(valid, [[True, False, False], [False, False, True]])
    np.testing.assert_array_equal(points[:, 2], [1.0, 3.0])
    points, valid = cam.depth_to_camera_points(np.zeros((2, 3)), K)
    assert points.shape == (0, 3) and not valid.any()


def test_back_projection_errors_name_the_argument():
    K = cam.intrinsics_from_fov(3, 2, fovy_deg=60.0)
    with pytest.raises(ValueError, match="depth"):
        cam.depth_to_camera_points(np.ones((2, 3, 1)), K)
    with pytest.raises(ValueError, match="K"):
        cam.depth_to_camera_points(np.ones((2, 3)), np.eye(4))
    with pytest.raises(ValueError, match="K"):
        cam.depth_to_camera_points(np.ones((2, 3)), np.diag([np.nan, 1.0, 1.0]))
    with pytest.raises(ValueError, match="K"):
        cam.depth_to_camera_points(np.ones((2, 3)), np.diag([-1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="camera_pose"):
        cam.depth_to_world_points(np.ones((2, 3)), K, np.diag([1.0, 1, -1, 1]))


@pytest.mark.parametrize("dtype", DTYPES)
def test_world_points_with_camera_pose(dtype):
    W, H = 32, 24
    K = cam.intrinsics_from_fov(W, H, fovy_deg=58.0)
    depth = np.random.default_rng(3).uniform(0.5, 3.0, size=(H, W)).astype(dtype)
    T = _random_pose(4, dtype)
    cam_points, _ = cam.depth_to_camera_points(depth, K)
    world, valid = cam.depth_to_world_points(depth, K, T)
    assert world.dtype == dtype and valid.all()
    expected = Rotation.from_matrix(T[:3, :3].astype(np.float64)).apply(cam_points) + T[:3, 3]
    np.testing.assert_allclose(world, expected, atol=1e-5 if dtype == np.float32 else 1e-12)
    # Distances to the camera centre are the ray lengths, whatever the pose.
    np.testing.assert_allclose(np.linalg.norm(world - T[:3, 3], axis=1),
                               np.linalg.norm(cam_points, axis=1), rtol=1e-5)


def test_opengl_to_opencv_mujoco_camera_looking_down():
    # A MuJoCo camera with identity orientation at height 2 looks along world -z, y up. Its
    # OpenCV frame must see the floor z = 0 at depth 2, with image right = world +x and
    # image top = world +y.
    assert np.linalg.det(cam.OPENGL_TO_OPENCV[:3, :3]) == pytest.approx(1.0)
    T_world_gl = tf.make_pose(translation=[0.0, 0.0, 2.0])
    T_world_cv = T_world_gl @ cam.OPENGL_TO_OPENCV
    np.testing.assert_array_equal(T_world_cv[:3, 2], [0, 0, -1])  # optical axis = GL -z
    K = cam.intrinsics_from_fov(8, 6, fovy_deg=60.0)
    world, _ = cam.depth_to_world_points(np.full((6, 8), 2.0), K, T_world_cv)
    grid = world.reshape(6, 8, 3)
    np.testing.assert_allclose(grid[..., 2], 0.0, atol=1e-12)
    assert np.all(np.diff(grid[..., 0], axis=1) > 0)  # columns go towards +x
    assert np.all(np.diff(grid[..., 1], axis=0) < 0)  # rows go down the image, towards -y


_RENDER_SCRIPT = textwrap.dedent("""
    import sys
    import mujoco
    import numpy as np
    xml = '''<mujoco><worldbody>
      <geom type="plane" size="20 20 .1"/>
      <geom type="box" pos="0.3 0.2 0.1" size="0.1 0.1 0.1"/>
      <camera name="c" pos="1.2 -0.9 1.1" xyaxes="0.6 0.8 0 -0.45 0.3 0.8" fovy="50"/>
    </worldbody></mujoco>'''
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    try:
        r = mujoco.Renderer(m, 48, 64)  # height, width: a non-square image
    except Exception as e:  # no OpenGL context on this machine: the caller skips
        print(repr(e), file=sys.stderr)
        sys.exit(3)
    r.enable_depth_rendering()
    r.update_scene(d, camera="c")
    np.savez(sys.argv[1], depth=r.render(), pos=d.cam_xpos[0],
             mat=d.cam_xmat[0].reshape(3, 3), fovy=m.cam_fovy[0])
""")


def _box_surface_distance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    q = np.abs(p - (lo + hi) / 2) - (hi - lo) / 2
    return np.abs(np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0))


def test_mujoco_rendered_depth_back_projects_onto_the_scene(tmp_path):
    # End-to-end oracle: MuJoCo renders z-depth from a tilted, rolled, non-square camera; with
    # intrinsics from its fovy and T_world_cv = T_world_gl @ OPENGL_TO_OPENCV every pixel must
    # land on the floor (z = 0) or on the box. A wrong fy (fx != fy), a missing axis flip or a
    # mirrored image each moves points by decimetres.
    out = tmp_path / "render.npz"
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    proc = subprocess.run([sys.executable, "-c", _RENDER_SCRIPT, str(out)], env=env,
                          capture_output=True, text=True, timeout=120)
    if proc.returncode == 3:
        pytest.skip(f"MuJoCo cannot create an OpenGL context here: {proc.stderr[-300:]}")
    assert proc.returncode == 0, proc.stderr
    data = np.load(out)
    K = cam.intrinsics_from_fov(64, 48, fovy_deg=float(data["fovy"]))
    T_world_cv = tf.make_pose(data["mat"], data["pos"]) @ cam.OPENGL_TO_OPENCV
    world, valid = cam.depth_to_world_points(data["depth"], K, T_world_cv)
    assert valid.all()
    lo, hi = np.array([0.2, 0.1, 0.0]), np.array([0.4, 0.3, 0.2])
    on_box = _box_surface_distance(world, lo, hi) < 1e-3
    assert on_box.sum() > 20  # the box is in view, so the check below is not floor-only
    err = np.where(on_box, 0.0, np.abs(world[:, 2]))
    assert err.max() < 1e-3, f"max distance to the scene {err.max():.4f} m"


# -- region of interest (Eq. (1)) -------------------------------------------------------------


def test_roi_radius_is_the_papers_tau():
    assert cam.ROI_RADIUS == 0.10


@pytest.mark.parametrize("dtype", DTYPES)
def test_roi_mask_is_strict_at_the_boundary(dtype):
    center = np.array([0.0, 0.0, 0.0], dtype=dtype)
    tau = cam.ROI_RADIUS
    eps = 1e-6 if dtype == np.float32 else 1e-12
    dirs = Rotation.random(6, random_state=5).apply([1.0, 0.0, 0.0])
    inside = dirs * tau * (1 - 10 * eps)
    outside = dirs * tau * (1 + 10 * eps)
    on_axis = np.array([[tau, 0, 0], [0, -tau, 0], [0, 0, tau]])  # exactly tau: excluded (<)
    points = np.vstack([inside, outside, on_axis, [[0.0, 0, 0]]]).astype(dtype)
    mask = cam.roi_mask(points, center)
    assert mask.dtype == bool and mask.shape == (len(points),)
    np.testing.assert_array_equal(mask, [True] * 6 + [False] * 6 + [False] * 3 + [True])


def test_roi_mask_offset_center_and_radius_against_brute_force():
    rng = np.random.default_rng(6)
    points = rng.uniform(-1, 1, size=(2000, 3))
    center = np.array([0.3, -0.2, 0.1])
    for radius in (0.05, cam.ROI_RADIUS, 0.5):
        expected = np.array([math.dist(p, center) < radius for p in points])
        np.testing.assert_array_equal(cam.roi_mask(points, center, radius), expected)
    roi = cam.extract_roi(points, center)
    np.testing.assert_array_equal(roi, points[np.linalg.norm(points - center, axis=1) < 0.1])
    assert 0 < len(roi) < len(points)


def test_roi_errors_name_the_argument():
    with pytest.raises(ValueError, match="points"):
        cam.roi_mask(np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match="center"):
        cam.roi_mask(np.zeros((3, 3)), np.zeros((1, 3)))
    for radius in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="radius"):
            cam.roi_mask(np.zeros((3, 3)), np.zeros(3), radius)


def test_look_at_points_the_optical_axis_at_the_target():
    from gamma.geometry import look_at

    eye, target = np.array([1.0, 2.0, 1.5]), np.array([0.2, -0.3, 0.4])
    T = look_at(eye, target)
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    z = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(T[:3, 2], z)
    assert T[2, 1] < 0  # image y (down) points away from world up
    with pytest.raises(ValueError, match="up"):
        look_at([0, 0, 1.0], [0, 0, 0.0])
