"""Episode seeds: training draws and the fixed, versioned evaluation sets.

Training episodes use seeds in ``[0, TRAIN_SEED_LIMIT)``; the evaluation sets use seeds from
``EVAL_SEED_BASE``, which lie above that range, so no evaluation episode is ever a training
episode. Each robot has two evaluation sets of EVAL_SET_SIZE episodes, ``"noncluttered"`` and
``"cluttered"``, in two versions:

- ``"v1"``: every episode is *solvable* (gamma.sim.tasks.solvable: the target
  has a support-clear annotated grasp that the robot reaches by IK, with its pre-grasp, from a
  collision-free base pose), drawn with the robot's receptacle heights
  (``RobotSpec.support_heights``). Episode i is the first solvable draw of seed
  ``EVAL_SEED_BASE[kind] + i``. Which draw that is, and each episode's digest, are package
  data (``sets/v1.json``, written by ``gamma sets build``): loading an episode regenerates
  that draw without rerunning the test and checks its digest (gamma.sim.scenes.types:
  every number rounded to 0.1 micrometre first, so that the last-bit differences of BLAS
  kernels between CPUs do not count), so a numpy / scipy / trimesh
  version that draws other numbers fails loudly (EpisodeDigestError) instead of silently
  giving other episodes. Training episodes are drawn the same way (first solvable draw of
  the seed).
- ``"v2"`` (the default, ``DEFAULT_VERSION``): as v1, except that the objects of the
  training pools' scenes and those of the evaluation sets' scenes are disjoint library
  instances (``V2_INSTANCES``: instances 0-15 of each kind train, 16-23 evaluate), so that a
  v2 evaluation is on unseen objects. The training split's scenes are v1's, so v2 reads
  v1's training pools unless its own file has one (``gamma sets build --version v2
  --train`` extends them). Its evaluation sets are in ``sets/v2.json`` (``gamma sets build
  --version v2``).
- ``"v0"``: the first draw of each seed with the default SceneConfig, solvable or not (kept
  to reproduce earlier results; about a fifth of its targets have no feasible grasp). Its
  digests are pinned in V0_SET_DIGESTS / V0_PREFIX_DIGESTS.

Every result names its set: ``eval_set_name`` gives e.g. ``fetch/cluttered@v1[0:200]@1a2b3c4d``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from functools import cache
from importlib import resources
from itertools import islice
from pathlib import Path

from gamma.sim.robots import get_robot
from gamma.sim.scenes.generator import SceneConfig, episode_draws, generate_episode
from gamma.sim.scenes.types import DIGEST_QUANTUM, Episode, episode_digest

#: Training seeds lie in [0, TRAIN_SEED_LIMIT).
TRAIN_SEED_LIMIT = 1_000_000_000
#: First seed of each evaluation set kind.
EVAL_SEED_BASE = {"noncluttered": 2_000_000_000, "cluttered": 2_100_000_000}
#: Episodes per evaluation set (1,000 non-cluttered + 1,000 cluttered per robot, as the paper).
EVAL_SET_SIZE = 1000
#: Episodes covered by the v0 prefix digests the tests check.
PREFIX_SIZE = 40
EVAL_KINDS = tuple(EVAL_SEED_BASE)
SET_VERSIONS = ("v0", "v1", "v2")
#: v2: the library instances (first index, count) of each kind that the training pools'
#: scenes and the evaluation sets' scenes draw their objects from: disjoint, so that every
#: v2 evaluation is on objects no training scene holds.
V2_INSTANCES = {"train": (SceneConfig().object_first, SceneConfig().object_pool),  # v1's
                "eval": (16, 8)}
#: The version evaluations use unless told otherwise: v2, whose evaluation scenes hold only
#: object instances no training scene holds (v1 stays loadable, so its figures reproduce).
DEFAULT_VERSION = "v2"
#: Hex digits of each episode's SHA-256 kept in the set files.
DIGEST_CHARS = 16

#: v0: (robot, kind) -> SHA-256 of the full set (see eval_set_digest), measured with numpy 2.4,
#: scipy 1.17, trimesh 5.2 (the same with four of OpenBLAS's CPU kernels).
V0_SET_DIGESTS: dict[tuple[str, str], str] = {
    ("fetch", "noncluttered"): "9cc313475051a31a1f3d0f64338b33e4eec4e5ec0c07c4fb0fdcd2b400802c5a",
    ("fetch", "cluttered"): "5deb3f7141e5869df58d82e8edf94efc53587b0fce0a56f63a1c5e9daef26a15",
    ("b1z1", "noncluttered"): "eb95e504bc90fef4cedccff0d726bd98a8f02dea4b843ff22ecebbe2c3097e3f",
    ("b1z1", "cluttered"): "338e283838c0bd0b71cafc57b2d7b939fdb14d160637c5f4c0390ae3e9f514db",
}
#: v0: (robot, kind) -> SHA-256 of its first PREFIX_SIZE episodes.
V0_PREFIX_DIGESTS: dict[tuple[str, str], str] = {
    ("fetch", "noncluttered"): "1dbf7e9f2f61afd51df033ae593a564651faa9a27fccb9652fb1a528173fc72e",
    ("fetch", "cluttered"): "3d43331742e6f94c9994e44bf438fa21ae74a0df175b7b813c087391f4026253",
    ("b1z1", "noncluttered"): "31f84baa9470f8af3f932ea5770a2b1e00055ac645cf948943a4e544d86264da",
    ("b1z1", "cluttered"): "fa0250e38dc49fbcd5d7f742b71cd12674daecbcc6de144c87a0bd7ad69b53aa",
}


class EpisodeDigestError(RuntimeError):
    """A regenerated episode differs from the one its set file pins."""


def _check(robot: str, kind: str, version: str) -> None:
    get_robot(robot)
    if kind not in EVAL_SEED_BASE:
        raise ValueError(f"kind: expected one of {EVAL_KINDS}, got {kind!r}")
    if version not in SET_VERSIONS:
        raise ValueError(f"version: expected one of {SET_VERSIONS}, got {version!r}")


def scene_config(robot: str, config: SceneConfig | None = None, version: str = "v1",
                 split: str = "train") -> SceneConfig:
    """The scene settings of a version's sets for a robot: ``config`` (default SceneConfig)
    with receptacle heights within the robot's ``support_heights``; for v2, the objects of
    the ``split``'s instances (``V2_INSTANCES``: "train" or "eval")."""
    cfg = config or SceneConfig()
    if version == "v2":
        if split not in SPLITS:
            raise ValueError(f"split: expected one of {SPLITS}, got {split!r}")
        first, count = V2_INSTANCES[split]
        cfg = replace(cfg, object_first=first, object_pool=count)
    lo, hi = get_robot(robot).support_heights
    a, b = max(cfg.receptacle_height[0], lo), min(cfg.receptacle_height[1], hi)
    if a > b:
        raise ValueError(f"config.receptacle_height {cfg.receptacle_height} does not overlap "
                         f"robot {robot!r}'s support_heights {(lo, hi)}")
    return replace(cfg, receptacle_height=(a, b))


_SOLVABILITY_SIMS: dict = {}


def _solvability_sim(robot: str):
    from gamma.sim.tasks.pick import PickSim

    if robot not in _SOLVABILITY_SIMS:
        _SOLVABILITY_SIMS[robot] = PickSim(get_robot(robot))
    return _SOLVABILITY_SIMS[robot]


def first_solvable_draw(robot: str, seed: int, cluttered: bool,
                        config: SceneConfig | None = None, max_draws: int = 200):
    """The first solvable episode one seed's generator draws.

    Args:
        robot: robot name.
        seed: generator seed.
        cluttered: episode kind.
        config: scene settings (default: ``scene_config(robot)``).
        max_draws: valid draws tested before RuntimeError.

    Returns:
        (draw index, Episode, list of the rejected draws' reasons
        (gamma.sim.tasks.solvable.REASONS)).
    """
    from gamma.sim.tasks.solvable import check_solvable

    cfg = config or scene_config(robot)
    sim = _solvability_sim(robot)
    rejected = []
    draws = episode_draws(seed, robot, get_robot(robot).base_radius, cluttered, cfg)
    for k, ep in enumerate(islice(draws, max_draws)):
        sim.reset(ep)
        result = check_solvable(sim)
        if result.solvable:
            return k, ep, rejected
        rejected.append(result.reason)
    raise RuntimeError(f"seed {seed}: no solvable episode in {max_draws} draws for {robot}")


def training_episode(robot: str, seed: int, cluttered: bool, config: SceneConfig | None = None,
                     version: str = DEFAULT_VERSION) -> Episode:
    """A training episode; ``seed`` must lie in [0, TRAIN_SEED_LIMIT).

    ``version="v1"`` or ``"v2"`` (the default; the same training episodes) gives the seed's
    first solvable draw with the robot's scene settings (``scene_config``; ``config``
    replaces the default SceneConfig under it). Seeds below ``training_pool_size`` (with the
    default config) read which draw that is from the set file, as evaluation episodes do;
    other seeds run the solvability test (0.01 s to a minute: B1Z1 in clutter rejects most
    draws).
    ``"v0"`` gives the first draw of ``config``."""
    if not 0 <= seed < TRAIN_SEED_LIMIT:
        raise ValueError(f"seed: training seeds lie in [0, {TRAIN_SEED_LIMIT}), got {seed}")
    if version == "v0":
        return generate_episode(seed, robot, get_robot(robot).base_radius, cluttered, config)
    if version not in SET_VERSIONS:
        raise ValueError(f"version: expected one of {SET_VERSIONS}, got {version!r}")
    kind = "cluttered" if cluttered else "noncluttered"
    if config is None and seed < training_pool_size(robot, kind, version):
        return _pinned_episode(robot, kind, "train", seed, version)
    return first_solvable_draw(robot, seed, cluttered,
                               scene_config(robot, config, version, "train"))[1]


def training_seed_limit(robot: str, cluttered: bool, pool: int | None = None) -> int:
    """Training seeds the environments draw from, [0, limit): the first ``pool`` seeds of the
    pinned training pool, or (None) all of it when the set file has one (a reset then loads
    a pinned draw), else all training seeds (a reset then runs the solvability test, up to a
    minute for B1Z1 in clutter, where most draws are rejected).

    Raises:
        ValueError: ``pool`` below 1 or above the pinned pool (or TRAIN_SEED_LIMIT without
            one).
    """
    kind = "cluttered" if cluttered else "noncluttered"
    limit = training_pool_size(robot, kind) or TRAIN_SEED_LIMIT
    if pool is None:
        return limit
    if not 1 <= pool <= limit:
        raise ValueError(f"pool: the {robot}/{kind} training pool holds {limit} seeds, asked "
                         f"for the first {pool}")
    return int(pool)


def training_pool_size(robot: str, kind: str, version: str = DEFAULT_VERSION,
                       pinned: bool = False) -> int:
    """Training seeds [0, size) whose solvable draw the set files pin (0 without a pool):
    the package's with the user's extension (``user_set_file``), or with ``pinned`` the
    package's alone."""
    _check(robot, kind, version)
    key = _set_key(robot, kind, "train")
    entry = (_read_set_file(set_file(version), version)["sets"].get(key) if pinned
             else _entry(version, key))
    return 0 if entry is None else len(entry["draws"])


# -- set files ------------------------------------------------------------------------------


#: Seed of episode i of each split: evaluation sets above the training range, training pools
#: from 0.
SPLITS = ("eval", "train")


def _seed(kind: str, split: str, i: int) -> int:
    return EVAL_SEED_BASE[kind] + i if split == "eval" else i


def _set_key(robot: str, kind: str, split: str = "eval") -> str:
    return f"{robot}/{kind}" if split == "eval" else f"{robot}/{kind}/train"


def set_file(version: str) -> Path:
    """Path of a version's pinned set file (package data)."""
    return Path(str(resources.files("gamma.sim") / "sets" / f"{version}.json"))


def user_set_file(version: str) -> Path:
    """Where ``gamma sets build`` writes a version's sets: ``<folder>/<version>.json``, the
    folder ``$GAMMA_SETS`` or else ``<cache_root>/sets`` (gamma.outputs.cache_root:
    ``$GAMMA_CACHE`` or ``~/.cache/gamma``), never the installed package. Its entries extend
    the pinned ones (``_load_set_file``)."""
    import os

    from gamma.outputs import cache_root

    folder = os.environ.get("GAMMA_SETS")
    return (Path(folder) if folder else cache_root() / "sets") / f"{version}.json"


def _extends(entry: dict, pinned: dict) -> bool:
    """``entry`` holds the pinned entry's episodes first (same seeds, draws and digests)."""
    n = len(pinned["draws"])
    return (entry.get("seed_base") == pinned.get("seed_base")
            and entry["draws"][:n] == pinned["draws"] and entry["digests"][:n] == pinned["digests"])


def _read_set_file(path: Path, version: str) -> dict:
    """A set file's contents (an empty one where it does not exist), its version and digest
    grid checked."""
    if not path.exists():
        return {"version": version, "digest_quantum": DIGEST_QUANTUM, "sets": {}}
    with open(path) as f:
        data = json.load(f)
    if data.get("version") != version:
        raise ValueError(f"{path}: holds version {data.get('version')!r}, expected {version!r}")
    if data.get("digest_quantum") != DIGEST_QUANTUM:
        raise EpisodeDigestError(
            f"{path}: its digests round to {data.get('digest_quantum')!r}, episode_digest to "
            f"{DIGEST_QUANTUM}; rebuild or re-pin the file")
    return data


@cache
def _load_set_file(version: str) -> dict:
    """The pinned set file, its entries extended or completed by the user's
    (``user_set_file``: sets built or extended here with ``gamma sets build``); a user entry
    whose first episodes differ from the pinned ones is kept out and named in ``conflicts``
    (``_entry`` refuses that set, the others stay usable)."""
    data = _read_set_file(set_file(version), version)
    data["conflicts"] = {}
    user = user_set_file(version)
    if user.exists():
        for key, entry in _read_set_file(user, version)["sets"].items():
            pinned = data["sets"].get(key)
            if pinned is not None and not _extends(entry, pinned):
                data["conflicts"][key] = (
                    f"{user}: {key} does not begin with the pinned set's episodes; remove the "
                    f"entry (or the file) and build it again")
            elif pinned is None or len(entry["draws"]) > len(pinned["draws"]):
                data["sets"][key] = entry
    return data


def _entry(version: str, key: str) -> dict | None:
    """A set's entry (``_load_set_file``), None when no file holds it.

    Raises:
        EpisodeDigestError: the user's entry of that set disagrees with the pinned one.
    """
    data = _load_set_file(version)
    if key in data["conflicts"]:
        raise EpisodeDigestError(data["conflicts"][key])
    entry = data["sets"].get(key)
    if entry is None and version == "v2" and key.endswith("/train"):
        # v2's training scenes are v1's (the same instances and settings): its pools too
        return _entry("v1", key)
    return entry


def set_entry(robot: str, kind: str, version: str = DEFAULT_VERSION) -> dict:
    """The set file's entry of (robot, kind): ``draws`` (which draw of each seed is the
    episode), ``digests`` (first DIGEST_CHARS hex digits of each episode's SHA-256),
    ``rejected`` (rejected draws by reason) and ``built_with`` (package versions)."""
    _check(robot, kind, version)
    entry = _entry(version, _set_key(robot, kind))
    if entry is None:
        raise FileNotFoundError(f"{set_file(version)}: no {version} set {robot}/{kind}; build it "
                                f"with `gamma sets build --robots {robot} --sets {kind} "
                                f"--version {version}`")
    return entry


def available_size(robot: str, kind: str, version: str = DEFAULT_VERSION) -> int:
    """Episodes of a set that can be loaded (v1: those in its set file)."""
    if version == "v0":
        _check(robot, kind, version)
        return EVAL_SET_SIZE
    return len(set_entry(robot, kind, version)["draws"])


def _versions_note() -> str:
    import numpy
    import scipy
    import trimesh

    return f"numpy {numpy.__version__}, scipy {scipy.__version__}, trimesh {trimesh.__version__}"


def eval_episode(robot: str, kind: str, i: int, version: str = DEFAULT_VERSION) -> Episode:
    """Episode ``i`` (0-based) of the evaluation set ``(robot, kind)`` of ``version``.

    Raises:
        EpisodeDigestError: the regenerated v1 episode is not the one the set file pins (a
            dependency draws other numbers).
        IndexError: ``i`` beyond the episodes the set file holds.
    """
    _check(robot, kind, version)
    if not 0 <= i < EVAL_SET_SIZE:
        raise ValueError(f"i: expected 0 <= i < {EVAL_SET_SIZE}, got {i}")
    if version == "v0":
        return generate_episode(EVAL_SEED_BASE[kind] + i, robot, get_robot(robot).base_radius,
                                kind == "cluttered")
    return _pinned_episode(robot, kind, "eval", i, version)


def _pinned_episode(robot: str, kind: str, split: str, i: int, version: str) -> Episode:
    """Episode i of a set file entry: the pinned draw of its seed, digest checked."""
    entry = _entry(version, _set_key(robot, kind, split))
    if entry is None:
        how = " --train" if split == "train" else ""
        raise FileNotFoundError(f"{set_file(version)}: no {version} {split} set {robot}/{kind}; "
                                f"build it with `gamma sets build --robots {robot} --sets "
                                f"{kind} --version {version}{how}`")
    if i >= len(entry["draws"]):
        raise IndexError(f"i: the {version} set {robot}/{kind} holds {len(entry['draws'])} "
                         f"episodes, asked for episode {i}")
    k = entry["draws"][i]
    draws = episode_draws(_seed(kind, split, i), robot, get_robot(robot).base_radius,
                          kind == "cluttered", scene_config(robot, version=version, split=split))
    ep = next(islice(draws, k, None))
    got = episode_digest(ep)[:DIGEST_CHARS]
    if got != entry["digests"][i]:
        name = _set_key(robot, kind, split)
        raise EpisodeDigestError(
            f"episode {name}@{version}[{i}] regenerated with digest {got}, the set file "
            f"pins {entry['digests'][i]}: this environment ({_versions_note()}) draws other "
            f"numbers than the one that built the set ({entry.get('built_with', '?')}); "
            "install those versions or rebuild the set under a new version name")
    return ep


def eval_set(robot: str, kind: str, n: int = EVAL_SET_SIZE, version: str = DEFAULT_VERSION,
             start: int = 0):
    """Iterate over episodes ``start .. n-1`` of an evaluation set."""
    for i in range(start, n):
        yield eval_episode(robot, kind, i, version)


def eval_set_digest(robot: str, kind: str, n: int = EVAL_SET_SIZE,
                    version: str = DEFAULT_VERSION, start: int = 0) -> str:
    """SHA-256 over the digests of episodes ``start .. n-1`` of an evaluation set (v1: the
    pinned digests of the set file, so naming a set does not regenerate it; v0: regenerated)."""
    h = hashlib.sha256()
    if version == "v0":
        for ep in eval_set(robot, kind, n, version, start):
            h.update(episode_digest(ep).encode())
        return h.hexdigest()
    digests = set_entry(robot, kind, version)["digests"]
    if n > len(digests):
        raise IndexError(f"n: the {version} set {robot}/{kind} holds {len(digests)} episodes")
    for d in digests[start:n]:
        h.update(d.encode())
    return h.hexdigest()


def eval_set_name(robot: str, kind: str, n: int = EVAL_SET_SIZE, version: str = DEFAULT_VERSION,
                  start: int = 0) -> str:
    """A name for reports, e.g. ``fetch/cluttered@v1[0:200]@1a2b3c4d``."""
    digest = eval_set_digest(robot, kind, n, version, start)[:8]
    return f"{robot}/{kind}@{version}[{start}:{n}]@{digest}"


def build_set(robot: str, kind: str, n: int, version: str = "v1", workers: int = 1,
              progress: bool = True, path: Path | None = None, split: str = "eval") -> dict:
    """Build (or extend) a v1 set file entry to ``n`` episodes, writing the file after every
    chunk (atomically), so an interrupted build resumes where it stopped. ``split="train"``
    builds a training pool (seeds 0 .. n-1) instead of an evaluation set.

    Returns:
        The entry (see ``set_entry``).
    """
    import os

    import numpy
    import scipy
    import trimesh
    from tqdm import tqdm

    _check(robot, kind, version)
    if version == "v0":
        raise ValueError("version: v0 sets are first draws; only v1 and v2 sets are built "
                         "from the solvability test")
    if split not in SPLITS:
        raise ValueError(f"split: expected one of {SPLITS}, got {split!r}")
    if not 1 <= n <= (EVAL_SET_SIZE if split == "eval" else TRAIN_SEED_LIMIT):
        raise ValueError(f"n: expected 1 <= n <= {EVAL_SET_SIZE}, got {n}")
    path = path or user_set_file(version)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = _read_set_file(path, version)
    key = _set_key(robot, kind, split)
    pinned = _read_set_file(set_file(version), version)["sets"].get(key)
    if pinned is None and version == "v2" and split == "train":  # v2's pools extend v1's
        pinned = _read_set_file(set_file("v1"), "v1")["sets"].get(key)
    if key not in data["sets"] and pinned is not None:  # extend the pinned episodes
        data["sets"][key] = json.loads(json.dumps(pinned))
    built_with = {"numpy": numpy.__version__, "scipy": scipy.__version__,
                  "trimesh": trimesh.__version__}
    entry = data["sets"].setdefault(_set_key(robot, kind, split), {
        "seed_base": _seed(kind, split, 0), "built_with": built_with, "draws": [], "digests": [],
        "rejected": {}})
    if entry["built_with"] != built_with:
        raise EpisodeDigestError(f"{path}: {robot}/{kind} was built with {entry['built_with']}, "
                                 f"this environment has {built_with}; extend it there")
    todo = list(range(len(entry["draws"]), n))
    bar = tqdm(total=n, initial=n - len(todo),
               desc=f"build {_set_key(robot, kind, split)}@{version}",
               unit="ep", disable=not progress)

    def save():
        data["sets"] = dict(sorted(data["sets"].items()))
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        os.replace(tmp, path)
        _load_set_file.cache_clear()

    chunk = 20
    jobs = [(robot, kind, _seed(kind, split, i), version, split) for i in todo]
    if workers <= 1:
        results = map(_build_one, jobs)
        pool = None
    else:
        import multiprocessing as mp

        pool = mp.get_context("spawn").Pool(workers)
        results = pool.imap(_build_one, jobs, chunksize=1)  # in order
    try:
        for count, (k, digest, rejected) in enumerate(results, start=1):
            entry["draws"].append(k)
            entry["digests"].append(digest)
            for reason in rejected:
                entry["rejected"][reason] = entry["rejected"].get(reason, 0) + 1
            bar.update()
            if count % chunk == 0:
                save()
    finally:
        save()
        bar.close()
        if pool is not None:
            pool.terminate()
    return entry


def _build_one(job):
    robot, kind, seed, version, split = job
    k, ep, rejected = first_solvable_draw(robot, seed, kind == "cluttered",
                                          scene_config(robot, version=version, split=split))
    return k, episode_digest(ep)[:DIGEST_CHARS], rejected
