"""Videos of an episode: grasps projected into the third-person view, and the
``render-episode`` command for learned and baseline methods in each format."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from gamma.cli import main
from gamma.geometry.camera import (
    depth_to_world_points,
    intrinsics_from_fov,
    look_at,
    world_to_pixels,
)
from gamma.grasps import GraspSet
from gamma.plotting import draw_grasps_on_image


def test_projection_inverts_back_projection():
    rng = np.random.default_rng(0)
    K = intrinsics_from_fov(32, 24, 50.0)
    pose = look_at([1.0, -0.5, 1.2], [0.1, 0.2, 0.3])
    depth = rng.uniform(0.5, 3.0, (24, 32))
    depth[3, 4] = 0.0  # no return: no point
    points, valid = depth_to_world_points(depth, K, pose)
    uv, z = world_to_pixels(points, K, pose)
    v, u = np.nonzero(valid)
    np.testing.assert_allclose(uv, np.stack([u + 0.5, v + 0.5], 1), atol=1e-9)
    np.testing.assert_allclose(z, depth[valid], rtol=1e-12)


def test_points_behind_the_camera_have_no_pixel():
    K = intrinsics_from_fov(10, 10, 60.0)
    pose = look_at([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    uv, z = world_to_pixels(np.array([[2.0, 0.0, 0.0], [-2.0, 0.0, 0.0]]), K, pose)
    np.testing.assert_allclose(uv[0], [5.0, 5.0])  # on the optical axis: the image centre
    assert np.isnan(uv[1]).all() and z[1] < 0
    with pytest.raises(ValueError, match="points"):
        world_to_pixels(np.zeros((3, 2)), K, pose)


def test_grasps_are_drawn_where_the_camera_sees_them():
    K = intrinsics_from_fov(128, 128, 60.0)
    pose = look_at([0.0, -0.3, 0.0], [0.0, 0.0, 0.0])  # looking along +y at the x-z plane
    blank = np.zeros((128, 128, 3), np.uint8)
    # a top-down grasp at the origin, closing along world x: its outline lies in the x-z plane
    approach, closing = np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])
    R = np.stack([approach, closing, np.cross(approach, closing)], axis=1)
    one = GraspSet.from_matrices(R[None], np.zeros((1, 3)), np.ones(1), widths=np.array([0.06]))
    drawn = draw_grasps_on_image(blank, one, K, pose, width=1)
    rows, cols = np.nonzero(drawn.any(2))
    assert not blank.any()  # a new image, the input left as it was
    # the palm 6 cm wide at 0.3 m: 6 / 30 * 110.9 px = 22 px; the fingers reach 2 cm below
    # the grasp point, the palm and stem 2 and 5 cm above it (image y points down)
    f = K[0, 0]
    assert cols.max() - cols.min() == pytest.approx(0.06 / 0.3 * f, abs=2)
    assert rows.min() == pytest.approx(64 - 0.05 / 0.3 * f, abs=2)
    assert rows.max() == pytest.approx(64 + 0.02 / 0.3 * f, abs=2)
    behind = draw_grasps_on_image(blank, one, K, look_at([0, 0.3, 0], [0, 0.6, 0]))
    assert not behind.any()
    assert (draw_grasps_on_image(blank, GraspSet.empty(), K, pose) == blank).all()
    with pytest.raises(ValueError, match="image"):
        draw_grasps_on_image(blank[..., 0], one, K, pose)


@pytest.mark.parametrize("method, suffix", [("gamma", ".gif"), ("spa-fused", ".mp4")])
def test_render_episode_writes_a_video_of_any_method(method, suffix, tmp_path, capsys):
    if suffix == ".mp4":
        pytest.importorskip("imageio_ffmpeg", reason="pip install 'gamma-mm[video]'")
    out = tmp_path / f"episode{suffix}"
    assert main(["render-episode", "--method", method, "--index", "201", "--max-steps", "3",
                 "--fps", "5", "--out", str(out)]) == 0
    assert f"{method} fetch/noncluttered@v2[201]: 3 steps" in capsys.readouterr().out
    if suffix == ".gif":
        gif = Image.open(out)
        assert gif.n_frames == 4 and gif.size == (4 * 240, 32 + 240)
    else:
        import imageio.v3 as iio

        frames = iio.imread(out)
        assert frames.shape == (4, 32 + 240, 4 * 240, 3)


def test_render_episode_reaches_the_v1_sets(tmp_path, capsys):
    out = tmp_path / "strip.png"
    assert main(["render-episode", "--set-version", "v1", "--index", "202", "--max-steps", "1",
                 "--frames", "1", "--out", str(out)]) == 0
    assert "scripted fetch/noncluttered@v1[202]: 1 steps" in capsys.readouterr().out
    assert out.exists()
