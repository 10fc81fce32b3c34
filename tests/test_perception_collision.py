"""Model-free collision check and the occlusion z-buffer against hand-placed points."""

import numpy as np
import torch

from gamma.grasps import GripperModel
from gamma.perception.collision import (
    OcclusionGrid,
    collision_free,
    collision_mask,
    to_gripper_frame,
)
from gamma.perception.render import look_at


def _free(points, width=0.04, depth=0.02, corridor=0.05):
    g = GripperModel()
    pts = torch.as_tensor(np.atleast_2d(points), dtype=torch.float64)
    # Grasp at the origin rotated so that approach = world -z (top-down), closing = world x.
    R = torch.tensor([[[0.0, 1, 0], [0, 0, 1], [-1, 0, 0]]], dtype=torch.float64)
    return bool(collision_free(pts, torch.zeros(1, 3, dtype=torch.float64), R,
                               torch.tensor([width], dtype=torch.float64),
                               torch.tensor([depth], dtype=torch.float64), g, corridor)[0])


def test_points_in_each_part():
    g = GripperModel()
    # World (x, y, z) = (closing, height, -approach) for this grasp.
    assert _free([0.0, 0.0, -0.01])                          # between the fingers
    assert not _free([0.025, 0.0, -0.01])                    # inside the +y finger
    assert not _free([-0.025, 0.0, -0.01])                   # inside the -y finger
    assert _free([0.025, g.finger_height, -0.01])            # beside the finger (height)
    assert _free([0.025, 0.0, -0.03])                        # past the finger tip
    palm_x = -(0.02 - g.finger_depth - g.palm_depth / 2)     # approach coordinate of palm
    assert not _free([0.0, 0.0, palm_x])                     # in the palm
    assert not _free([0.0, 0.0, palm_x + 0.04])              # in the approach corridor
    assert _free([0.0, 0.0, palm_x + 0.04], corridor=0.0)    # ... unless not checked
    assert _free([0.0, 0.0, palm_x + 0.2])                   # beyond the corridor


def test_matches_gripper_boxes():
    g = GripperModel()
    lower, upper = g.boxes(0.05, 0.03)
    rng = np.random.default_rng(0)
    local = rng.uniform(lower.min(0) - 0.01, upper.max(0) + 0.01, size=(4000, 3))
    in_box = np.zeros(len(local), dtype=bool)
    for lo, hi in zip(lower, upper):
        in_box |= np.all((local > lo) & (local < hi), axis=1)
    pts = torch.as_tensor(local, dtype=torch.float64)
    eye = torch.eye(3, dtype=torch.float64)[None]
    got = np.array([bool(collision_free(p[None], torch.zeros(1, 3, dtype=torch.float64), eye,
                                        torch.tensor([0.05], dtype=torch.float64),
                                        torch.tensor([0.03], dtype=torch.float64), g, 0.0)[0])
                    for p in pts[:600]])
    np.testing.assert_array_equal(got, ~in_box[:600])


def test_fast_path_matches_explicit_parts():
    g = GripperModel()
    rng = np.random.default_rng(1)
    pts = torch.as_tensor(rng.uniform(-0.1, 0.1, size=(60, 3)))
    q = torch.as_tensor(rng.normal(size=(40, 4)))
    q = q / q.norm(dim=1, keepdim=True)
    w, x, y, z = q.unbind(1)
    R = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                     2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                     2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
                    1).reshape(-1, 3, 3)
    pos = torch.as_tensor(rng.uniform(-0.05, 0.05, size=(40, 3)))
    widths = torch.as_tensor(rng.uniform(0.01, 0.08, size=40))
    depths = torch.as_tensor(rng.uniform(0.0, 0.04, size=40))
    fast = collision_free(pts, pos, R, widths, depths, g, 0.05)
    explicit = ~collision_mask(to_gripper_frame(pts, pos, R), widths, depths, g, 0.05).any(1)
    assert torch.equal(fast, explicit)
    assert 0 < int(fast.sum()) < 40      # both outcomes occur


def test_occlusion_grid():
    pose = look_at([0, 0, 0.5], [0, 0, 0], up=(0, 1, 0))
    g = np.linspace(-0.05, 0.05, 60)
    a, b = np.meshgrid(g, g)
    wall = np.c_[a.ravel(), b.ravel(), np.full(a.size, 0.1)]     # a plane 0.4 m from camera
    grid = OcclusionGrid(torch.as_tensor(wall), torch.as_tensor(pose), 0.004)
    q = torch.tensor([[0.0, 0.0, 0.05], [0.0, 0.0, 0.2], [0.0, 0.0, 0.095], [0.3, 0.0, 0.0]])
    np.testing.assert_array_equal(grid.occluded(q.double(), 0.01).numpy(),
                                  [True, False, False, False])
