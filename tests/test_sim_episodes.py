"""Evaluation sets: reproducible bit for bit, pinned by digest, seeds disjoint from training."""

import copy
import json
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from gamma.sim import episodes
from gamma.sim.episodes import (
    EVAL_KINDS,
    EVAL_SEED_BASE,
    EVAL_SET_SIZE,
    PREFIX_SIZE,
    TRAIN_SEED_LIMIT,
    V0_PREFIX_DIGESTS,
    V0_SET_DIGESTS,
    EpisodeDigestError,
    eval_episode,
    eval_set_digest,
    eval_set_name,
    scene_config,
    set_entry,
    training_episode,
)
from gamma.sim.robots import get_robot
from gamma.sim.scenes.types import episode_digest


@pytest.mark.parametrize("robot", ["fetch", "b1z1"])
@pytest.mark.parametrize("kind", EVAL_KINDS)
def test_v0_prefix_checksum(robot, kind):
    """Regenerating the first PREFIX_SIZE v0 episodes reproduces the pinned digest."""
    assert eval_set_digest(robot, kind, PREFIX_SIZE, "v0") == V0_PREFIX_DIGESTS[(robot, kind)]


def test_sets_verify_checks_v0_against_its_pinned_digests(capsys, monkeypatch):
    """The whole-set v0 check (all 4 x 1,000 episodes, ``gamma sets verify --version v0``)
    runs the same code path as its 40-episode prefix, checked here."""
    from gamma.cli import main

    assert main(["sets", "verify", "--version", "v0", "-n", str(PREFIX_SIZE), "--robots",
                 "b1z1", "--sets", "noncluttered"]) == 0
    assert "digest matches" in capsys.readouterr().out
    monkeypatch.setitem(V0_PREFIX_DIGESTS, ("b1z1", "noncluttered"), "0" * 16)
    assert main(["sets", "verify", "--version", "v0", "-n", str(PREFIX_SIZE), "--robots",
                 "b1z1", "--sets", "noncluttered"]) == 1
    assert "DIFFERS" in capsys.readouterr().out
    assert main(["sets", "verify", "--version", "v0", "-n", "7"]) == 2
    assert main(["sets", "build", "--version", "v0"]) == 2
    assert set(V0_SET_DIGESTS) == set(V0_PREFIX_DIGESTS)


@pytest.mark.parametrize("robot", ["fetch", "b1z1"])
@pytest.mark.parametrize("kind", EVAL_KINDS)
def test_v1_episodes_regenerate_to_their_pinned_digests(robot, kind):
    entry = set_entry(robot, kind)
    n = len(entry["draws"])
    assert n == len(entry["digests"]) >= (EVAL_SET_SIZE if robot == "fetch" else 200)
    for i in (0, 1, 2, n - 1):  # the last pinned episode too
        ep = eval_episode(robot, kind, i)  # raises EpisodeDigestError on a mismatch
        assert ep.seed == EVAL_SEED_BASE[kind] + i and ep.cluttered == (kind == "cluttered")
        assert episode_digest(ep).startswith(entry["digests"][i])
        lo, hi = get_robot(robot).support_heights
        assert all(lo <= r.height <= hi for r in ep.receptacles)


def test_a_changed_episode_fails_loudly(monkeypatch):
    data = copy.deepcopy(episodes._load_set_file("v1"))
    entry = data["sets"]["b1z1/cluttered"]
    entry["digests"][1] = "0" * episodes.DIGEST_CHARS
    monkeypatch.setattr(episodes, "_load_set_file", lambda version: data)
    eval_episode("b1z1", "cluttered", 0, version="v1")  # untouched episodes still load
    with pytest.raises(EpisodeDigestError, match=r"b1z1/cluttered@v1\[1\].*numpy"):
        eval_episode("b1z1", "cluttered", 1, version="v1")
    # a set file that pins another draw of the seed gives another episode: caught the same way
    entry["digests"][1] = set_entry("b1z1", "cluttered", "v1")["digests"][1]
    entry["draws"][1] += 1
    with pytest.raises(EpisodeDigestError):
        eval_episode("b1z1", "cluttered", 1, version="v1")
    with pytest.raises(IndexError, match="holds"):
        eval_episode("b1z1", "cluttered", len(entry["draws"]), version="v1")


def test_eval_seeds_are_disjoint_from_training():
    for base in EVAL_SEED_BASE.values():
        assert base >= TRAIN_SEED_LIMIT
    ranges = sorted((b, b + EVAL_SET_SIZE) for b in EVAL_SEED_BASE.values())
    assert ranges[0][1] <= ranges[1][0]
    with pytest.raises(ValueError, match="seed"):
        training_episode("b1z1", EVAL_SEED_BASE["cluttered"], True)
    with pytest.raises(ValueError, match="i"):
        eval_episode("b1z1", "cluttered", EVAL_SET_SIZE)
    with pytest.raises(ValueError, match="kind"):
        eval_episode("b1z1", "messy", 0)
    with pytest.raises(ValueError, match="version"):
        eval_episode("b1z1", "cluttered", 0, version="v7")


def test_eval_set_name_names_version_slice_and_digest():
    name = eval_set_name("b1z1", "noncluttered", 3)
    assert name.startswith("b1z1/noncluttered@v2[0:3]@")  # v2: the default version
    assert name.endswith(eval_set_digest("b1z1", "noncluttered", 3)[:8])
    assert eval_set_name("b1z1", "noncluttered", 3, "v0").startswith("b1z1/noncluttered@v0[0:3]@")
    # a different slice of the same set has another digest
    assert eval_set_digest("b1z1", "noncluttered", 4, start=1) != eval_set_digest(
        "b1z1", "noncluttered", 3)


def test_scene_config_keeps_receptacles_within_reach():
    assert scene_config("b1z1").receptacle_height == get_robot("b1z1").support_heights
    assert scene_config("fetch").receptacle_height == (0.4, 1.1)
    from gamma.sim.scenes.generator import SceneConfig

    with pytest.raises(ValueError, match="support_heights"):
        scene_config("b1z1", SceneConfig(receptacle_height=(0.9, 1.1)))


def _shift_hull_vertices(ep, dx: float):
    """The episode with every mesh part's vertices moved by ``dx`` along x, m."""
    from dataclasses import replace

    objects = tuple(
        replace(o, parts=tuple(replace(p, vertices=p.vertices + [dx, 0.0, 0.0])
                               if p.vertices is not None else p for p in o.parts))
        for o in ep.objects)
    assert any(p.vertices is not None for o in objects for p in o.parts)
    return replace(ep, objects=objects)


def test_the_digest_ignores_last_bit_noise_and_sees_a_micrometre():
    """What BLAS kernels of other CPUs change (~1e-17 m) leaves the digest as it is; a
    micrometre anywhere changes it."""
    ep = eval_episode("fetch", "cluttered", 23)  # holds convex-hull objects
    d = episode_digest(ep)
    assert episode_digest(_shift_hull_vertices(ep, 3e-17)) == d
    assert episode_digest(_shift_hull_vertices(ep, 1e-6)) != d
    from dataclasses import replace

    assert episode_digest(replace(ep, start=ep.start + [0.0, 1e-6, 0.0])) != d
    with pytest.raises(ValueError, match="non-finite"):
        episode_digest(replace(ep, start=ep.start + [np.nan, 0.0, 0.0]))


_KERNEL_SCRIPT = """
import hashlib, json, sys
import numpy as np
from gamma.sim.episodes import eval_episode
from gamma.sim.scenes.types import episode_digest
out = []
for i in (23, 33, 82):
    ep = eval_episode("fetch", "cluttered", i)  # raises EpisodeDigestError on a mismatch
    raw = hashlib.sha256(b"".join(np.ascontiguousarray(p.vertices).tobytes()
                                  for o in ep.objects for p in o.parts
                                  if p.vertices is not None)).hexdigest()
    out.append((episode_digest(ep), raw))
print(json.dumps(out))
"""


def _runs_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            return platform.machine() == "x86_64" and " avx2" in f.read()
    except OSError:
        return False


@pytest.mark.skipif(not _runs_avx2(), reason="needs an x86-64 CPU with AVX2 (Linux) to run "
                                              "OpenBLAS's Haswell kernels")
def test_pinned_episodes_regenerate_under_other_blas_kernels():
    """Two OpenBLAS kernels (Prescott's SSE3, Haswell's AVX2) give other bits in the hull
    vertices of these episodes, and the same pinned digests."""
    runs = []
    for core in ("Prescott", "Haswell"):
        env = dict(os.environ, OPENBLAS_CORETYPE=core)
        out = subprocess.run([sys.executable, "-c", _KERNEL_SCRIPT], env=env, check=True,
                             capture_output=True, text=True).stdout
        runs.append(json.loads(out.strip().splitlines()[-1]))
    (a, b) = runs
    assert [d for d, _ in a] == [d for d, _ in b]
    assert any(ra != rb for (_, ra), (_, rb) in zip(a, b))  # the kernels do differ


def test_a_set_file_with_another_digest_grid_is_refused_for_loading_and_extending(tmp_path):
    path = tmp_path / "v1.json"
    path.write_text(json.dumps({"version": "v1", "digest_quantum": 1e-9, "sets": {}}))
    with pytest.raises(EpisodeDigestError, match="round to 1e-09"):
        episodes._read_set_file(path, "v1")
    with pytest.raises(EpisodeDigestError, match="round to 1e-09"):
        episodes.build_set("fetch", "noncluttered", 1, path=path, progress=False)
    assert json.loads(path.read_text())["sets"] == {}  # nothing appended


def test_sets_build_writes_the_user_file_extending_the_pinned_set(tmp_path, monkeypatch):
    # a build never touches the package; its entry begins with the pinned episodes and
    # loading takes it; an entry that disagrees with the pinned one is refused
    monkeypatch.setenv("GAMMA_CACHE", str(tmp_path))
    monkeypatch.delenv("GAMMA_SETS", raising=False)  # the cache's sets/ folder
    assert episodes.user_set_file("v1") == tmp_path / "sets" / "v1.json"
    package = episodes.set_file("v1").read_bytes()
    pinned = json.loads(package)["sets"]["b1z1/noncluttered"]
    n = len(pinned["draws"])
    monkeypatch.setattr(episodes, "_build_one", lambda job: (0, "f" * 16, ["unreachable"]))
    episodes._load_set_file.cache_clear()
    try:
        assert episodes.available_size("b1z1", "noncluttered", "v1") == n  # no user file yet
        entry = episodes.build_set("b1z1", "noncluttered", n + 3, "v1", progress=False)
        assert episodes.set_file("v1").read_bytes() == package
        user = json.loads(episodes.user_set_file("v1").read_text())["sets"]
        assert list(user) == ["b1z1/noncluttered"]
        assert entry["draws"][:n] == pinned["draws"] and len(entry["draws"]) == n + 3
        assert entry["rejected"]["unreachable"] == pinned["rejected"].get("unreachable", 0) + 3
        assert episodes.available_size("b1z1", "noncluttered", "v1") == n + 3
        assert episodes.available_size("b1z1", "cluttered", "v1") == len(
            json.loads(package)["sets"]["b1z1/cluttered"]["draws"])
        user["b1z1/noncluttered"]["digests"][0] = "0" * 16  # no longer the pinned episode 0
        episodes.user_set_file("v1").write_text(json.dumps(
            {"version": "v1", "digest_quantum": episodes.DIGEST_QUANTUM, "sets": user}))
        episodes._load_set_file.cache_clear()
        with pytest.raises(episodes.EpisodeDigestError, match="pinned set's episodes"):
            episodes.available_size("b1z1", "noncluttered", "v1")
        assert episodes.available_size("fetch", "noncluttered", "v1") == 1000  # others stay usable
    finally:
        episodes._load_set_file.cache_clear()


def test_describe_counts_the_instances_the_episodes_hold():
    from gamma.sim import sets_command

    n = 4
    want_pool = {(o.kind, o.instance) for c in (False, True) for i in range(n)
                 for o in training_episode("fetch", i, c).objects}
    want_targets = {(eval_episode("fetch", "cluttered", i).target_object.kind,
                     eval_episode("fetch", "cluttered", i).target_object.instance)
                    for i in range(n)}
    got_pool = (sets_command.instances("fetch", "noncluttered", "train", n=n)
                | sets_command.instances("fetch", "cluttered", "train", n=n))
    assert got_pool == want_pool
    assert sets_command.instances("fetch", "cluttered", "eval", n=n,
                                  targets_only=True) == want_targets
    table = sets_command.describe(["fetch"], ["cluttered"], n=n)
    overlap = len(want_targets & want_pool)
    assert (f"| fetch | cluttered | {len(want_targets)} | {len(want_pool)} | {overlap} of "
            f"{len(want_targets)} |") in table


def test_v2_scenes_draw_disjoint_instances_for_training_and_evaluation(tmp_path,
                                                                       monkeypatch):
    from gamma.sim.episodes import V2_INSTANCES
    from gamma.sim.scenes.generator import generate_episode

    radius = get_robot("fetch").base_radius
    seen = {"train": set(), "eval": set()}
    for split in ("train", "eval"):
        first, count = V2_INSTANCES[split]
        cfg = scene_config("fetch", version="v2", split=split)
        assert (cfg.object_first, cfg.object_pool) == (first, count)
        for seed in range(6):
            ep = generate_episode(seed, "fetch", radius, True, cfg)
            got = {o.instance for o in ep.objects}
            assert got <= set(range(first, first + count)), (split, got)
            seen[split] |= {(o.kind, o.instance) for o in ep.objects}
    assert not seen["train"] & seen["eval"] and seen["train"] and seen["eval"]
    with pytest.raises(ValueError, match="split"):
        scene_config("fetch", version="v2", split="test")
    # no v2 set pinned (an empty package file) and none built in an empty cache: the
    # message says how to build it
    _without_v2_sets(tmp_path, monkeypatch)
    try:
        with pytest.raises(FileNotFoundError, match="--version v2"):
            episodes.set_entry("fetch", "noncluttered", "v2")
        # v2's training pools are v1's: the same pinned scenes
        assert episodes.training_pool_size("fetch", "noncluttered", "v2") == \
            episodes.training_pool_size("fetch", "noncluttered", "v1") > 0
        assert episode_digest(training_episode("fetch", 7, False, version="v2")) == \
            episode_digest(training_episode("fetch", 7, False, version="v1"))
    finally:
        monkeypatch.undo()
        episodes._load_set_file.cache_clear()


@pytest.mark.slow
def test_a_built_v2_episode_loads_back_with_its_unseen_instances(tmp_path, monkeypatch):
    from gamma.sim.episodes import V2_INSTANCES, build_set

    _without_v2_sets(tmp_path, monkeypatch)
    try:
        # a set built into the empty cache (nothing pinned to extend), then loaded through it
        entry = build_set("fetch", "noncluttered", 1, "v2", progress=False)
        ep = eval_episode("fetch", "noncluttered", 0, "v2")
        assert episode_digest(ep)[:len(entry["digests"][0])] == entry["digests"][0]
        first, count = V2_INSTANCES["eval"]
        assert all(first <= o.instance < first + count for o in ep.objects)
    finally:
        monkeypatch.undo()
        episodes._load_set_file.cache_clear()


def _without_v2_sets(tmp_path, monkeypatch):
    """Neither the package nor the user's cache holds a v2 set (v1's stay as they are)."""
    pinned = episodes.set_file
    monkeypatch.setattr(episodes, "set_file", lambda version: tmp_path / "none.json"
                        if version == "v2" else pinned(version))
    monkeypatch.setenv("GAMMA_CACHE", str(tmp_path))
    monkeypatch.setenv("GAMMA_SETS", str(tmp_path / "sets"))
    episodes._load_set_file.cache_clear()


def test_the_suites_annotation_list_names_library_instances():
    import json
    from pathlib import Path

    from gamma.sim.scenes.objects import OBJECT_KINDS
    from gamma.sim.tasks.grasps import annotate_pool, pool_instances

    listed = json.loads((Path(__file__).parent / "data" / "suite_instances.json")
                        .read_text())["instances"]
    assert listed and len({tuple(x) for x in listed}) == len(listed)
    everything = set(pool_instances()) | set(pool_instances(8, 16))
    assert {tuple(x) for x in listed} <= everything
    assert pool_instances(2, 16)[:2] == [(OBJECT_KINDS[0], 16), (OBJECT_KINDS[0], 17)]
    with pytest.raises(ValueError, match="instances"):
        annotate_pool(instances=[("teapot", 1)])


def test_cached_instances_are_those_whose_annotation_is_on_disk(tmp_path, monkeypatch):
    import json
    from pathlib import Path

    from gamma.sim.tasks.grasps import cached_instances

    # the session start annotated the suite's instances (tests/conftest.py)
    listed = [tuple(x) for x in json.loads((Path(__file__).parent / "data" /
                                            "suite_instances.json").read_text())["instances"]]
    assert cached_instances(listed[:3]) == listed[:3]
    monkeypatch.setenv("GAMMA_CACHE", str(tmp_path))   # an empty cache holds none
    assert cached_instances([("box", 0), ("mug", 3)]) == []


def test_v2_training_pools_extend_v1_s_and_their_last_seeds_are_first_solvable_draws():
    """The v2 pools hold >= 10,000 seeds per robot and kind, their first seeds v1's pool
    exactly; the last seed's pinned draw is what the solvability test finds
    again (each draw before it rejected), and it loads with its digest checked."""
    from gamma.sim.episodes import first_solvable_draw, training_pool_size

    grown = [(r, k) for r in ("fetch", "b1z1") for k in ("noncluttered", "cluttered")]
    for robot, kind in grown:
        v1 = json.loads(episodes.set_file("v1").read_text())["sets"][f"{robot}/{kind}/train"]
        v2 = json.loads(episodes.set_file("v2").read_text())["sets"][f"{robot}/{kind}/train"]
        n = len(v1["draws"])
        assert len(v2["draws"]) == len(v2["digests"]) == training_pool_size(robot, kind) \
            >= 10_000
        assert v2["draws"][:n] == v1["draws"] and v2["digests"][:n] == v1["digests"]
    for robot, cluttered in (("fetch", True), ("b1z1", False)):
        kind = "cluttered" if cluttered else "noncluttered"
        pinned = json.loads(episodes.set_file("v2").read_text())["sets"][f"{robot}/{kind}/train"]
        seed = len(pinned["draws"]) - 1
        k, ep, rejected = first_solvable_draw(robot, seed, cluttered,
                                              scene_config(robot, version="v2", split="train"))
        assert k == pinned["draws"][seed] and len(rejected) == k
        assert episode_digest(training_episode(robot, seed, cluttered)) == episode_digest(ep)


def test_user_set_files_live_in_gamma_sets_else_the_cache(tmp_path, monkeypatch):
    """$GAMMA_SETS names the folder of the user's set files (the suite points it at an empty
    folder, so no set built on this machine enters a test); without it, the cache's sets/."""
    monkeypatch.setenv("GAMMA_SETS", str(tmp_path / "mine"))
    assert episodes.user_set_file("v2") == tmp_path / "mine" / "v2.json"
    monkeypatch.delenv("GAMMA_SETS")
    monkeypatch.setenv("GAMMA_CACHE", str(tmp_path / "cache"))
    assert episodes.user_set_file("v2") == tmp_path / "cache" / "sets" / "v2.json"
