"""Table I layout and its confidence intervals."""

import math

import numpy as np
import pytest
from scipy import stats

from gamma.eval.tables import (
    format_failures,
    format_lift_by_offset,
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


@pytest.mark.parametrize("only_a,only_b", [(0, 0), (1, 0), (8, 3), (3, 8), (2, 2), (0, 12),
                                           (30, 12)])
def test_mcnemar_exact_is_a_two_sided_binomial_test(only_a, only_b):
    from gamma.eval.tables import mcnemar_exact

    # the definition: twice the smaller tail of Binomial(n, 1/2) at the discordant split
    # (the distribution is symmetric), capped at 1
    n, k = only_a + only_b, min(only_a, only_b)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    expected = min(1.0, 2.0 * tail)
    assert mcnemar_exact(only_a, only_b) == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="only_a"):
        mcnemar_exact(-1, 2)


def test_paired_comparison_counts_discordant_episodes():
    from gamma.eval.tables import paired_comparison

    def rec(method, ep, ok, robot="fetch"):
        return {"method": method, "robot": robot, "clutter": "cluttered", "episode": ep,
                "grasp_success": ok}

    a = [True, True, False, True, False]
    b = [True, False, False, False, True]
    records = [rec("A", i, x) for i, x in enumerate(a)] + [rec("B", i, x) for i, x in
                                                             enumerate(b)]
    records.append(rec("A", 9, True))  # no partner episode: not paired
    records.append(rec("C", 0, True))  # another method: ignored
    lines = paired_comparison(records, "A", "B").splitlines()
    assert lines[2] == "| fetch cluttered | 5 | 2 | 1 | 1.000 |"
    assert len(lines) == 3
    # a setting only one of them ran has no pairs and no p-value
    records.append(rec("A", 0, True, robot="b1z1"))
    lines = paired_comparison(records, "A", "B").splitlines()
    assert lines[3] == "| b1z1 cluttered | 0 | 0 | 0 | - |"


def test_p_values_keep_three_decimals():
    from gamma.eval.tables import format_p, mcnemar_exact

    assert format_p(mcnemar_exact(43, 18)) == "0.002"  # 2 * P(X <= 18), X ~ B(61, 1/2)
    assert format_p(mcnemar_exact(30, 0)) == "< 0.001"


def test_failures_table_counts_each_failed_episode_once():
    def rec(method, ok, cause, lift=None):
        return {"method": method, "robot": "fetch", "clutter": "cluttered", "grasp_success": ok,
                "lift_success": lift, "failure_cause": cause}

    records = [rec("a", True, None), rec("a", False, "time"), rec("a", False, "time"),
               rec("a", False, "no-plan"), rec("a", True, "lift-failed", lift=False),
               rec("b", True, None)]
    lines = format_failures(records).splitlines()
    assert lines[0] == "| method | fetch cluttered |"
    assert lines[2] == "| a | 4 / 5: time 2, no-plan 1, lift-failed 1 |"
    assert lines[3] == "| b | 0 / 1 |"


def test_lift_by_offset_bins_the_grasped_episodes_by_their_matched_distance():
    def rec(method, grasped, lift, distance, angle=3.0, clutter="cluttered"):
        return {"method": method, "robot": "b1z1", "clutter": clutter,
                "grasp_success": grasped, "lift_success": lift,
                "grasp_match_distance": distance if grasped else None,
                "grasp_match_angle_deg": angle if grasped else None}

    records = [rec("a", True, True, 0.005, 2.0), rec("a", True, True, 0.019, 4.0),
               rec("a", True, False, 0.02, 6.0), rec("a", True, False, 0.07, 8.0),
               rec("a", True, True, 0.049), rec("a", False, False, None),
               rec("b", True, False, 0.099, 9.0),
               rec("b", False, False, None, clutter="non-cluttered")]
    lines = format_lift_by_offset(records).splitlines()
    assert lines[0].startswith("| method | setting | lifted / grasped | < 2 cm | 2-5 cm | "
                               ">= 5 cm |")
    # a: 0.005 and 0.019 lifted (< 2 cm); 0.02 did not and 0.049 did (2-5 cm: the lower edge
    # belongs to the bin); 0.07 did not; medians lifted (0.5, 1.9, 4.9 cm; 2, 4, 3 deg) / not
    assert lines[2] == ("| a | b1z1 cluttered | 3 / 5 | 2 / 2 | 1 / 2 | 0 / 1 | "
                        "1.9, 3.0 / 4.5, 7.0 |")
    assert lines[3] == "| b | b1z1 cluttered | 0 / 1 | 0 / 0 | 0 / 0 | 0 / 1 | - / 9.9, 9.0 |"
    assert len(lines) == 4  # b's non-cluttered episode was not grasped: no row
    kinematic = [{**r, "lift_success": None} for r in records]
    assert format_lift_by_offset(kinematic) is None
    older = [{k: v for k, v in r.items() if not k.startswith("grasp_match")} for r in records]
    assert format_lift_by_offset(older) is None


def test_table_reports_collisions_per_episode_beside_the_rates():
    recs = [{"method": "m", "robot": "fetch", "clutter": "cluttered", "gaze_success": True,
             "grasp_success": i < 2, "lift_success": None, "collisions": c,
             "max_contact_force": f}
            for i, (c, f) in enumerate([(0, None), (3, None), (6, None)])]
    lines = format_table(recs).splitlines()
    assert lines[0] == ("| method | fetch cluttered GazeSR | fetch cluttered GraspSR | "
                        "fetch cluttered collisions/ep |")
    assert lines[2].endswith("| 3.0 |")
    for r, f in zip(recs, (12.0, 40.0, 90.0)):  # physics mode: each episode's largest force
        r["max_contact_force"] = f
    assert format_table(recs).splitlines()[2].endswith("| 3.0 (max force median 40 N) |")
    # records without collisions (older runs) get no column
    assert "collisions" not in format_table([{k: v for k, v in r.items() if k != "collisions"}
                                             for r in recs])
