"""``gamma eval`` keeps its records through a kill: streamed records, --resume, refusals."""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace

import pytest

from gamma.eval.runner import EvalConfig, config_digest, evaluate

#: Fields that measure the machine, not the episode.
TIMING = ("seconds", "pipeline_seconds_per_step")
ARGS = ["--robots", "b1z1", "--sets", "noncluttered", "--methods", "servo", "-n", "3",
        "--workers", "1", "--no-progress"]


def _gamma(*args):
    return [sys.executable, "-c", "import sys; from gamma.cli import main; sys.exit(main())",
            "eval", *args]


def _read(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _episode(rec):
    return {k: v for k, v in rec.items() if k not in TIMING}


@pytest.mark.slow
def test_kill_then_resume_gives_the_uninterrupted_records(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(_gamma(*ARGS, "--out", str(out)), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    path = out / "records.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if path.exists() and path.read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    first = _read(path)
    assert 1 <= len(first) < 3  # killed midway, the finished episodes kept
    done = subprocess.run(_gamma(*ARGS, "--out", str(out), "--resume"), capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"({len(first)} resumed)" in done.stdout
    assert f"3 episodes, {3 - len(first)} run in" in done.stdout  # the header counts both
    resumed = sorted(_read(path), key=lambda r: r["episode"])
    cfg = EvalConfig(method="servo", robot="b1z1", kind="noncluttered", n_episodes=3,
                     workers=1)
    reference = evaluate(cfg, progress=False)
    assert [_episode(r) for r in resumed] == [_episode(r) for r in reference]
    assert {r["config_digest"] for r in resumed} == {config_digest(cfg)}
    assert (out / "table.md").exists()


def test_resume_refuses_another_configurations_records(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    other = {"config_digest": "0" * 16, "episode": 0}
    (out / "records.jsonl").write_text(json.dumps(other) + "\n")
    done = subprocess.run(_gamma(*ARGS, "--out", str(out), "--resume"), capture_output=True,
                          text=True)
    assert done.returncode == 2
    assert "another configuration" in done.stderr and len(done.stderr.splitlines()) == 1
    assert json.loads((out / "records.jsonl").read_text()) == other  # left as it was


@pytest.mark.parametrize("bad, says", [
    (["--robots", "nope"], "--robots"), (["--methods", "nope"], "--methods"),
    (["--sets", "nope"], "--sets"), (["-n", "0"], "-n"), (["-n", "-1"], "-n"),
    (["-n", "100000"], "-n"), (["--workers", "-1"], "--workers"), (["--methods"], "--methods"),
])
def test_bad_arguments_give_one_line_and_no_output(tmp_path, capsys, bad, says):
    from gamma.cli import main

    out = tmp_path / "run"
    assert main(["eval", "--out", str(out), "--no-progress", *bad]) == 2
    message = capsys.readouterr().err.splitlines()
    assert len(message) == 1 and message[0].startswith(f"gamma eval: {says}")
    assert not out.exists()


@pytest.mark.parametrize("bad, says", [
    (["--depth-size", "0", "0"], "depth_size"), (["-n", "7:x"], "START:STOP"),
    (["--detector", "gsnet"], "--detector"),
])
def test_malformed_options_exit_2_naming_them(tmp_path, capsys, bad, says):
    from gamma.cli import main

    out = tmp_path / "run"
    assert main(["eval", "--out", str(out), "--no-progress", *bad]) == 2
    message = capsys.readouterr().err.splitlines()
    assert len(message) == 1 and message[0].startswith("gamma eval: ") and says in message[0]
    assert not out.exists()


def test_config_digest_ignores_scheduling_not_content():
    a = EvalConfig(method="spa-fused", n_episodes=3, workers=1)
    assert config_digest(a) == config_digest(EvalConfig(method="spa-fused", n_episodes=9,
                                                        workers=2))
    assert config_digest(a) != config_digest(EvalConfig(method="spa-frame", n_episodes=3))
    assert config_digest(a) != config_digest(EvalConfig(method="spa-fused", seed=1))


def test_episode_ranges_select_any_slice(tmp_path, capsys):
    from gamma.cli import main
    from gamma.eval.command import episode_range

    assert episode_range("7") == (0, 7) and episode_range("200:400") == (200, 400)
    out = tmp_path / "slice"
    assert main(["eval", "--robots", "b1z1", "--sets", "noncluttered", "--methods",
                 "servo", "-n", "5:7", "--workers", "1", "--no-progress", "--out",
                 str(out), "--angle-threshold", "0.5"]) == 0
    recs = sorted(_read(out / "records.jsonl"), key=lambda r: r["episode"])
    assert [r["episode"] for r in recs] == [5, 6]
    assert "b1z1/noncluttered@v2[5:7]@" in (out / "table.md").read_text()
    # the same episode as when it is run on its own
    from gamma.fusion import FusionConfig
    from gamma.pipeline import PipelineConfig

    cfg = EvalConfig(method="servo", robot="b1z1", kind="noncluttered", start=6,
                     n_episodes=1, workers=1,
                     pipeline=PipelineConfig(fusion=FusionConfig(angle_threshold=0.5)))
    assert _episode(evaluate(cfg, progress=False)[0]) == _episode(recs[1])
    # run.json names the block it ran, not EvalConfig's defaults
    meta = json.loads((out / "run.json").read_text())
    assert meta["blocks"] == [{"method": "servo", "robot": "b1z1", "kind": "noncluttered",
                               "start": 5, "n_episodes": 2, "checkpoint": None,
                               "config_digest": recs[0]["config_digest"]}]
    assert not {"method", "robot", "kind", "start", "n_episodes"} & set(meta["config"])
    assert meta["config"]["detector"] == "oracle" and meta["config"]["workers"] == 1
    # the pipeline's settings are the command line's, recorded, and name the digest
    assert meta["config"]["pipeline"]["fusion"]["angle_threshold"] == 0.5
    assert recs[0]["config_digest"] == config_digest(cfg)
    assert config_digest(cfg) != config_digest(replace(cfg, pipeline=PipelineConfig()))
    assert main(["eval", "--robots", "b1z1", "-n", "7:5", "--out", str(out / "bad")]) == 2


def test_a_folder_in_place_of_the_records_file_is_refused_before_any_work(tmp_path, capsys):
    from gamma.cli import main

    out = tmp_path / "run"
    (out / "records.jsonl").mkdir(parents=True)
    for extra in ([], ["--resume"]):
        assert main(["eval", *ARGS, "--out", str(out), *extra]) == 2
        assert "is a folder" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["records.jsonl"]


def test_an_inline_episode_gives_the_same_record_and_feeds_its_hook():
    calls = []
    cfg = EvalConfig(method="servo", robot="b1z1", kind="noncluttered", n_episodes=2,
                     workers=1)
    plain = evaluate(cfg, progress=False)
    hooked = evaluate(cfg, progress=False, inline={1: lambda *a: calls.append(a)})
    assert [_episode(r) for r in hooked] == [_episode(r) for r in plain]
    assert len(calls) == hooked[1]["steps"]  # one call per pipeline step of episode 1 only


def test_a_physics_run_pairs_lifts_and_bins_them_by_the_matched_grasp(tmp_path):
    from gamma.cli import main

    out = tmp_path / "physics"
    assert main(["eval", "--robots", "b1z1", "--sets", "noncluttered", "--methods", "gamma",
                 "scripted", "--mode", "physics", "-n", "1", "--workers", "1", "--no-progress",
                 "--out", str(out)]) == 0
    recs = _read(out / "records.jsonl")
    table = (out / "table.md").read_text()
    assert "LiftSR of gamma vs scripted on the same episodes" in table
    scripted = [r for r in recs if r["method"] == "scripted"]
    grasped = [r for r in scripted if r["grasp_success"]]
    lifted = sum(r["lift_success"] for r in grasped)
    assert grasped  # the privileged planner grasps this episode
    assert f"| scripted | b1z1 non-cluttered | {lifted} / {len(grasped)} |" in table
