"""Success-rate tables laid out as the paper's Table I, from per-episode records.

A record is a dict (one JSON line per episode) with at least ``method``, ``robot``,
``clutter`` (``"non-cluttered"`` / ``"cluttered"``) and boolean ``gaze_success``,
``grasp_success`` and optionally ``lift_success`` (None where not measured).
"""

from __future__ import annotations

import json
import math
import statistics
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

from scipy import stats

METRICS = (("gaze_success", "GazeSR"), ("grasp_success", "GraspSR"), ("lift_success", "LiftSR"))
CLUTTER_ORDER = ("non-cluttered", "cluttered")
#: Edges of the bins of ``format_lift_by_offset``: distance from the gripper at the call to
#: the grasp GraspSR matched, m (the test admits up to 0.10).
OFFSET_EDGES = (0.02, 0.05)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a success rate (well behaved at 0 and n successes), from
    ``scipy.stats.binomtest(...).proportion_ci(method="wilson")``.

    Args:
        successes: number of successes.
        n: number of trials (> 0).
        confidence: confidence level (0.95 for the tables' 95%).

    Returns:
        (low, high) in [0, 1].
    """
    if n <= 0:
        raise ValueError(f"n: must be positive, got {n}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes: must be in [0, {n}], got {successes}")
    ci = stats.binomtest(successes, n).proportion_ci(confidence, method="wilson")
    low = 0.0 if successes == 0 else max(0.0, float(ci.low))  # exact ends, no rounding
    high = 1.0 if successes == n else min(1.0, float(ci.high))
    return low, high


@dataclass(frozen=True)
class Rate:
    """A success rate with its 95% interval; percentages in the table."""

    successes: int
    n: int

    @property
    def value(self) -> float:
        return self.successes / self.n

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.n)

    def __str__(self) -> str:
        lo, hi = self.interval
        return f"{100 * self.value:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def success_rates(records: Iterable[dict]) -> dict[tuple[str, str, str, str], Rate]:
    """Rates keyed by (method, robot, clutter, metric column name), over the records that
    measured that metric."""
    counts: dict[tuple[str, str, str, str], list[int]] = {}
    for r in records:
        for key, name in METRICS:
            v = r.get(key)
            if v is None:
                continue
            c = counts.setdefault((r["method"], r["robot"], r["clutter"], name), [0, 0])
            c[0] += bool(v)
            c[1] += 1
    return {k: Rate(s, n) for k, (s, n) in counts.items()}


def format_table(records: Iterable[dict], methods: list[str] | None = None) -> str:
    """Markdown table: methods in rows; per robot and clutter setting, GazeSR, GraspSR and
    (where measured) LiftSR in percent with 95% Wilson intervals, and the episode count."""
    records = list(records)
    rates = success_rates(records)
    methods = methods or list(dict.fromkeys(r["method"] for r in records))
    robots = list(dict.fromkeys(r["robot"] for r in records))
    clutters = [c for c in CLUTTER_ORDER if any(r["clutter"] == c for r in records)]
    clutters += sorted({r["clutter"] for r in records} - set(clutters))
    columns = []
    for robot in robots:
        for clutter in clutters:
            for _, name in METRICS:
                if any(k[1:] == (robot, clutter, name) for k in rates):
                    columns.append((robot, clutter, name))
            if any(r.get("collisions") is not None for r in records
                   if (r["robot"], r["clutter"]) == (robot, clutter)):
                columns.append((robot, clutter, COLLISIONS))
    header = "| method | " + " | ".join(f"{r} {c} {m}" for r, c, m in columns) + " |"
    lines = [header, "|" + "---|" * (len(columns) + 1)]
    for method in methods:
        cells = [_collisions(records, method, *col[:2]) if col[2] == COLLISIONS
                 else str(rates[(method, *col)]) if (method, *col) in rates else "-"
                 for col in columns]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    n = {}
    for r in records:
        n[(r["robot"], r["clutter"])] = n.get((r["robot"], r["clutter"]), 0) + 1
    per_setting = ", ".join(f"{r} {c}: {k}" for (r, c), k in n.items())
    lines.append("")
    note = (f"; {COLLISIONS}: blocked or colliding steps per episode, mean" if any(
        c[2] == COLLISIONS for c in columns) else "")
    lines.append(f"Success rates in %, [95% Wilson interval]{note}; episode records: "
                 f"{per_setting}.")
    return "\n".join(lines)


#: Table I's column of collisions per episode.
COLLISIONS = "collisions/ep"


def _collisions(records: list[dict], method: str, robot: str, clutter: str) -> str:
    """Mean collisions per episode of a method in a setting, and in physics mode the median
    of the episodes' largest robot-scene contact force; "-" without records."""
    rows = [r for r in records if (r["method"], r["robot"], r["clutter"]) == (method, robot,
                                                                               clutter)
            and r.get("collisions") is not None]
    if not rows:
        return "-"
    text = f"{statistics.fmean(r['collisions'] for r in rows):.1f}"
    forces = [r["max_contact_force"] for r in rows if r.get("max_contact_force") is not None]
    if forces:
        part = "" if len(forces) == len(rows) else f", {len(forces)} of {len(rows)} episodes"
        text += f" (max force median {statistics.median(forces):.0f} N{part})"
    return text


def format_failures(records: Iterable[dict], methods: list[str] | None = None) -> str:
    """Markdown table: per method and setting (robot, clutter), the failed episodes by
    ``failure_cause``, most frequent first, e.g. ``12 / 200: grasp-missed 7, time 5``."""
    records = list(records)
    methods = methods or list(dict.fromkeys(r["method"] for r in records))
    settings = list(dict.fromkeys((r["robot"], r["clutter"]) for r in records))
    lines = ["| method | " + " | ".join(f"{r} {c}" for r, c in settings) + " |",
             "|" + "---|" * (len(settings) + 1)]
    for method in methods:
        cells = []
        for robot, clutter in settings:
            rows = [r for r in records if (r["method"], r["robot"], r["clutter"])
                    == (method, robot, clutter)]
            if not rows:
                cells.append("-")
                continue
            causes = Counter(r.get("failure_cause") or "unrecorded" for r in rows
                             if not r["grasp_success"] or r.get("lift_success") is False)
            text = ", ".join(f"{k} {v}" for k, v in causes.most_common())
            cells.append(f"{sum(causes.values())} / {len(rows)}" + (f": {text}" if text else ""))
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_lift_by_offset(records: Iterable[dict], methods: list[str] | None = None,
                          edges: tuple[float, ...] = OFFSET_EDGES) -> str | None:
    """Markdown table: of the episodes that passed GraspSR in physics mode, how many lifted,
    per method and setting and by the distance from the gripper at the call to the grasp the
    test matched (``grasp_match_distance``), e.g. ``< 2 cm: 30 / 41``; each row also gives
    the median distance and angle of the grasps that lifted and of those that did not.
    None when no record has both ``lift_success`` and ``grasp_match_distance`` (kinematic
    runs, records made before the field existed)."""
    rows = [r for r in records if r["grasp_success"] and r.get("lift_success") is not None
            and r.get("grasp_match_distance") is not None]
    if not rows:
        return None
    methods = methods or list(dict.fromkeys(r["method"] for r in rows))
    cm = [f"{100 * e:g}" for e in edges]
    bins = [f"< {cm[0]} cm", *(f"{a}-{b} cm" for a, b in pairwise(cm)), f">= {cm[-1]} cm"]
    lines = ["| method | setting | lifted / grasped | " + " | ".join(bins)
             + " | median distance, cm, and angle, deg: lifted / not |",
             "|" + "---|" * (len(bins) + 4)]

    def medians(xs):
        if not xs:
            return "-"
        return (f"{100 * statistics.median(r['grasp_match_distance'] for r in xs):.1f}, "
                f"{statistics.median(r['grasp_match_angle_deg'] for r in xs):.1f}")

    for method in methods:
        for robot, clutter in dict.fromkeys((r["robot"], r["clutter"]) for r in rows):
            sel = [r for r in rows if (r["method"], r["robot"], r["clutter"])
                   == (method, robot, clutter)]
            if not sel:
                continue
            cells = []
            for k in range(len(bins)):
                lo = edges[k - 1] if k else -math.inf
                hi = edges[k] if k < len(edges) else math.inf
                b = [r for r in sel if lo <= r["grasp_match_distance"] < hi]
                cells.append(f"{sum(r['lift_success'] for r in b)} / {len(b)}")
            up = [r for r in sel if r["lift_success"]]
            spread = f"{medians(up)} / {medians([r for r in sel if not r['lift_success']])}"
            lines.append(f"| {method} | {robot} {clutter} | {len(up)} / {len(sel)} | "
                         + " | ".join(cells) + f" | {spread} |")
    return "\n".join(lines)


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value for paired successes: under "the two methods succeed
    equally often", the discordant episodes split as a fair coin.

    Args:
        only_a: episodes where only method A succeeded.
        only_b: episodes where only method B succeeded.

    Returns:
        p in [0, 1] (1.0 with no discordant episode).
    """
    if only_a < 0 or only_b < 0:
        raise ValueError(f"only_a, only_b: must be >= 0, got {only_a}, {only_b}")
    if only_a + only_b == 0:
        return 1.0
    return float(stats.binomtest(only_a, only_a + only_b, 0.5).pvalue)


def format_p(p: float) -> str:
    """A p-value to three decimals, ``< 0.001`` below that."""
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def paired_comparison(records: Iterable[dict], a: str, b: str,
                      metric: str = "grasp_success") -> str:
    """Markdown table comparing methods ``a`` and ``b`` on the same episodes, per robot and
    clutter setting: episodes where only one of them succeeded, and the exact McNemar p-value
    (paired: it uses that both ran the very same episodes, which the Wilson intervals of the
    main table do not)."""
    pairs: dict[tuple[str, str], dict[int, dict[str, bool]]] = {}
    for r in records:
        if r["method"] in (a, b) and r.get(metric) is not None:
            ep = pairs.setdefault((r["robot"], r["clutter"]), {}).setdefault(r["episode"], {})
            ep[r["method"]] = bool(r[metric])
    lines = [f"| setting | paired episodes | only {a} | only {b} | McNemar p |",
             "|---|---|---|---|---|"]
    for (robot, clutter), eps in pairs.items():
        both = [e for e in eps.values() if a in e and b in e]
        only_a = sum(e[a] and not e[b] for e in both)
        only_b = sum(e[b] and not e[a] for e in both)
        p = format_p(mcnemar_exact(only_a, only_b)) if both else "-"  # nothing to pair
        lines.append(f"| {robot} {clutter} | {len(both)} | {only_a} | {only_b} | {p} |")
    return "\n".join(lines)


def write_records(path, records: Iterable[dict]) -> Path:
    """Write records as JSON lines."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as fh:
        for r in records:
            fh.write(json.dumps(r, sort_keys=True) + "\n")
    return path


def read_records(path) -> list[dict]:
    """Read JSON-lines records."""
    with Path(path).open() as fh:
        return [json.loads(line) for line in fh if line.strip()]
