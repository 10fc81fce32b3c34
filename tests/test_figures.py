"""Fig. 6 averaging and the figure writers."""

import numpy as np
import pytest

from gamma.eval.figures import mean_traces, plot_fig5, plot_fig6
from gamma.grasps import GraspSet


def test_mean_traces_over_running_episodes():
    recs = [{"t": [1, 2, 3]}, {"t": [3, None, 5, 7]}, {"t": []}]
    steps, mean, count = mean_traces(recs, "t")
    np.testing.assert_array_equal(steps, [0, 1, 2, 3])
    np.testing.assert_allclose(mean, [2.0, 2.0, 4.0, 7.0])
    np.testing.assert_array_equal(count, [2, 1, 2, 1])


def test_figures_are_written(tmp_path):
    recs = [{"method": m, "trace_n_valid": [0, 1, 3], "trace_dgg": [None, 0.2, 0.1]}
            for m in ("a", "b")]
    p6 = plot_fig6(recs, tmp_path / "f6.png")
    g = GraspSet(np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3)), [0.5, 1.5])
    p5 = plot_fig5(np.random.default_rng(0).normal(scale=0.03, size=(100, 3)), g,
                   np.zeros(3), tmp_path / "f5.png")
    for p in (p5, p6):
        assert p.read_bytes()[:4] == b"\x89PNG" and p.stat().st_size > 5000


def test_fig5_projects_the_best_grasps_onto_two_planes(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gamma.plotting import draw_grasps
    from gamma.plotting.grasps import PALM_OFFSET, STEM

    # identity grasp at (0.1, 0.2, 0.3): the stem runs along -x, at y = 0.2 and z = 0.3
    g = GraspSet([[1.0, 0, 0, 0]], [[0.1, 0.2, 0.3]], [1.0])
    fig, ax = plt.subplots()
    side = draw_grasps(ax, g, plane=(0, 2))
    stem = side.get_segments()[3]
    np.testing.assert_allclose(stem, [[0.1 - PALM_OFFSET, 0.3], [0.1 - PALM_OFFSET - STEM, 0.3]])
    with pytest.raises(ValueError, match="plane"):
        draw_grasps(ax, g, plane=(0, 3))
    plt.close(fig)
    # 30 grasps, the 20 best drawn in each of the two panels
    rng = np.random.default_rng(1)
    many = GraspSet(np.tile([1.0, 0, 0, 0], (30, 1)), rng.normal(scale=0.02, size=(30, 3)),
                    np.arange(30.0))
    p = plot_fig5(np.zeros((0, 3)), many, np.zeros(3), tmp_path / "f5.png", top=20)
    assert p.read_bytes()[:4] == b"\x89PNG"


def test_a_resumed_evaluation_draws_fig5_from_its_saved_snapshot(tmp_path):
    from gamma.eval.command import load_snapshot, save_snapshot

    g = GraspSet(np.tile([1.0, 0, 0, 0], (2, 1)), np.ones((2, 3)), [0.5, 1.5], widths=[0.05, 0.06])
    key = ("gamma", "fetch", "cluttered", 3)
    path = save_snapshot(tmp_path / "snap.npz", key, np.eye(3), g, np.array([1.0, 2.0, 3.0]))
    points, back, goal = load_snapshot(path, key)
    np.testing.assert_array_equal(points, np.eye(3))
    np.testing.assert_array_equal(goal, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(back.widths, g.widths)
    np.testing.assert_array_equal(back.scores, g.scores)
    assert load_snapshot(path, ("gamma", "fetch", "cluttered", 4)) is None  # another episode
    assert load_snapshot(tmp_path / "none.npz", key) is None
