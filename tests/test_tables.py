"""Table I layout and its confidence intervals."""

import numpy as np
import pytest
from scipy import stats

from gamma.eval.tables import (
    format_table,
    read_records,
    success_rates,
    wilson_interval,
    write_records,
)


def test_wilson_interval_against_its_definition():
    # The Wilson interval is the set of p whose score test does not reject: check the ends.
    for k, n in [(0, 10), (3, 10), (10, 10), (47, 100)]:
        lo, hi = wilson_interval(k, n)
        for p in (lo, hi):
            if 0 < p < 1:
                z = (k / n - p) / np.sqrt(p * (1 - p) / n)
                assert abs(z) == pytest.approx(stats.norm.ppf(0.975), rel=1e-5)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(11, 10)


def _records():
    out = []
    for i in range(10):
        out.append({"method": "GAMMA", "robot": "fetch", "clutter": "cluttered",
                    "gaze_success": i < 6, "grasp_success": i < 4, "lift_success": None})
        out.append({"method": "reach", "robot": "fetch", "clutter": "cluttered",
                    "gaze_success": i < 2, "grasp_success": False, "lift_success": None})
    return out


def test_rates_and_table(tmp_path):
    recs = _records()
    rates = success_rates(recs)
    assert rates[("GAMMA", "fetch", "cluttered", "GazeSR")].value == 0.6
    assert ("GAMMA", "fetch", "cluttered", "LiftSR") not in rates
    table = format_table(recs)
    assert "| GAMMA | 60.0 [" in table and "LiftSR" not in table
    assert "fetch cluttered: 20" in table
    path = write_records(tmp_path / "r.jsonl", recs)
    assert read_records(path) == recs
