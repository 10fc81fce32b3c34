"""The evaluation harness on a couple of short episodes (B1Z1, the fastest robot)."""

import math

import pytest

from gamma.eval.runner import METHODS, EvalConfig, evaluate, run_episode
from gamma.eval.tables import format_table


@pytest.fixture(scope="module")
def records():
    import gamma.eval.methods  # noqa: F401

    return [run_episode(EvalConfig(method=m, robot="b1z1", kind="noncluttered"), 0)
            for m in ("spa-fused", "spa-reach")]


def test_records_are_consistent(records):
    for r in records:
        assert r["steps"] == len(r["trace_n_valid"]) == len(r["trace_dgg"])
        assert 1 <= r["steps"] <= 300
        assert r["clutter"] == "non-cluttered" and r["robot"] == "b1z1"
        # D_gg is defined exactly when some grasp is valid
        for n, d in zip(r["trace_n_valid"], r["trace_dgg"]):
            assert (d is None) == (n == 0)
            assert d is None or (math.isfinite(d) and d >= 0)
        assert set(r["pipeline_seconds_per_step"]) == {"backproject", "detect", "fuse", "encode"}
    assert "spa-fused" in format_table(records)


def test_evaluate_rejects_unknown_methods():
    with pytest.raises(ValueError, match="method"):
        evaluate(EvalConfig(method="nope", n_episodes=1), progress=False)
    assert {"scripted", "spa-fused", "spa-frame", "spa-reach"} <= set(METHODS)
