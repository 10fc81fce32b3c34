"""Fig. 6 averaging and the figure writers."""

import numpy as np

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
