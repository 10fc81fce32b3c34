"""Episode seeds: training draws and the fixed, checksummed evaluation sets.

Training episodes use seeds in ``[0, TRAIN_SEED_LIMIT)``; the evaluation sets use seeds from
``EVAL_SEED_BASE``, which lie above that range, so no evaluation episode is ever a training
episode. Each robot has two evaluation sets of EVAL_SET_SIZE episodes, ``"noncluttered"`` and
``"cluttered"``; they are regenerated on demand (about 3 s for a non-cluttered set, 15 s for a
cluttered one, on this project's machine) and their SHA-256 digests are pinned in
EVAL_SET_DIGESTS (whole sets, checked by a ``slow`` test) and EVAL_SET_PREFIX_DIGESTS (first
PREFIX_SIZE episodes), so every result can name the set it was measured on
(``eval_set_name``).
"""

from __future__ import annotations

import hashlib

from gamma.sim.robots import get_robot
from gamma.sim.scenes.generator import SceneConfig, generate_episode
from gamma.sim.scenes.types import Episode, episode_digest

#: Training seeds lie in [0, TRAIN_SEED_LIMIT).
TRAIN_SEED_LIMIT = 1_000_000_000
#: First seed of each evaluation set kind.
EVAL_SEED_BASE = {"noncluttered": 2_000_000_000, "cluttered": 2_100_000_000}
#: Episodes per evaluation set (issue: 1,000 non-cluttered + 1,000 cluttered per robot).
EVAL_SET_SIZE = 1000
#: Episodes covered by the prefix digests the tests check.
PREFIX_SIZE = 40
EVAL_KINDS = tuple(EVAL_SEED_BASE)

#: (robot, kind) -> SHA-256 of the full evaluation set (see eval_set_digest), measured with
#: numpy 2.4, scipy 1.17, trimesh 5.2 (a different numpy may draw other numbers).
EVAL_SET_DIGESTS: dict[tuple[str, str], str] = {
    ("fetch", "noncluttered"): "12be30cfcb6f1ea94a6abc8114217ff02857bae57b32c56ecba968d607b750b8",
    ("fetch", "cluttered"): "29f878d4c83d80e12eb16bee04ce8e06022757d0e7f4d892ae2fdd703b2a270d",
    ("b1z1", "noncluttered"): "256e1af5bc7ca0ad6ec7c98470a3875bf0d19840eb011c7bcf0cceb6836d2b98",
    ("b1z1", "cluttered"): "a10f27af52b2c5bc89158904218b49736dead335033d1becaaf564946fe855a6",
}
#: (robot, kind) -> SHA-256 of its first PREFIX_SIZE episodes.
EVAL_SET_PREFIX_DIGESTS: dict[tuple[str, str], str] = {
    ("fetch", "noncluttered"): "c96ae82db498a4e78ebb9abf054b59b322e83b77cd56864135d58b81cc3daa76",
    ("fetch", "cluttered"): "75493e27ef977b1de921c9cc9f6c93c4a62935d562256efbc920a77478737069",
    ("b1z1", "noncluttered"): "c310e1805fa04f818d9b04f58f991d71c655c09a1b79f99f099819425cf19bd3",
    ("b1z1", "cluttered"): "00636886c19ff8b552ea3a798b30eb541c9e0062a8db7d73cbd40e6cd39390a3",
}


def _check(robot: str, kind: str) -> None:
    get_robot(robot)
    if kind not in EVAL_SEED_BASE:
        raise ValueError(f"kind: expected one of {EVAL_KINDS}, got {kind!r}")


def training_episode(robot: str, seed: int, cluttered: bool,
                     config: SceneConfig | None = None) -> Episode:
    """A training episode; ``seed`` must lie in [0, TRAIN_SEED_LIMIT)."""
    if not 0 <= seed < TRAIN_SEED_LIMIT:
        raise ValueError(f"seed: training seeds lie in [0, {TRAIN_SEED_LIMIT}), got {seed}")
    return generate_episode(seed, robot, get_robot(robot).base_radius, cluttered, config)


def eval_episode(robot: str, kind: str, i: int) -> Episode:
    """Episode ``i`` (0-based) of the evaluation set ``(robot, kind)`` (default SceneConfig)."""
    _check(robot, kind)
    if not 0 <= i < EVAL_SET_SIZE:
        raise ValueError(f"i: expected 0 <= i < {EVAL_SET_SIZE}, got {i}")
    return generate_episode(EVAL_SEED_BASE[kind] + i, robot, get_robot(robot).base_radius,
                            kind == "cluttered")


def eval_set(robot: str, kind: str, n: int = EVAL_SET_SIZE):
    """Iterate over the first ``n`` episodes of an evaluation set."""
    for i in range(n):
        yield eval_episode(robot, kind, i)


def eval_set_digest(robot: str, kind: str, n: int = EVAL_SET_SIZE) -> str:
    """SHA-256 over the digests of the first ``n`` episodes of an evaluation set."""
    h = hashlib.sha256()
    for ep in eval_set(robot, kind, n):
        h.update(episode_digest(ep).encode())
    return h.hexdigest()


def eval_set_name(robot: str, kind: str, n: int = EVAL_SET_SIZE) -> str:
    """A name for reports, e.g. ``fetch/cluttered[0:1000]@1a2b3c4d``."""
    return f"{robot}/{kind}[0:{n}]@{eval_set_digest(robot, kind, n)[:8]}"
