"""Bad command lines: one line on stderr naming the problem, exit status 2, nothing created.

A property test draws command lines for every subcommand from its own options (read from its
``--help``) and values that are wrong in typical ways (negative, zero, huge, not a number, a
file where a folder goes, a folder under a file, an unknown device or name); for each, ``gamma``
either accepts it (the command's ``run`` is replaced by a stub, so nothing runs) or exits 2
with one line, and never raises or leaves a file behind. The cases a user reported are pinned
beside it.
"""

from __future__ import annotations

import contextlib
import io
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gamma import cli


def _flags(command: str) -> list[str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        cli.parse(command, ["--help"])
    return sorted(set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*|-n)(?![\w-])", out.getvalue()))
                  - {"--help"})


def _values(tmp) -> list[str]:
    return ["-1", "0", "1", "3", "5000", "100000000", "1.5", "abc", "", "nope", "cuda",
            "cuda:99", "x.txt", "x.png", "x.gif", str(tmp / "a-file.txt"),
            str(tmp / "a-file.txt" / "below"), str(tmp / "missing" / "run"), "0:0", "5:2",
            "3:4", f"gamma={tmp / 'a-file.txt'}", "fetch", "b1z1", "cluttered", "scripted",
            "gamma", "v0", "build", "show", "verify"]


def _tree(root) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def _run(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as done:  # --help, printed by tyro
            code = done.code
    return code, err.getvalue()


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A working folder holding one text file; every command's run stubbed out."""
    import importlib

    monkeypatch.chdir(tmp_path)
    (tmp_path / "a-file.txt").write_text("not a checkpoint\n")
    for module_name, *_ in cli.COMMANDS.values():
        monkeypatch.setattr(importlib.import_module(module_name), "run", lambda args: 0)
    return tmp_path


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_no_command_line_raises_or_leaves_anything_behind(command, workdir):
    flags, values = _flags(command), _values(workdir)
    assert flags, f"no options found in gamma {command} --help"
    before = _tree(workdir)
    word = st.one_of(st.sampled_from(flags), st.sampled_from(values))
    option = st.tuples(st.sampled_from(flags), st.lists(st.sampled_from(values), max_size=2))
    argv = st.lists(st.one_of(option.map(lambda o: [o[0], *o[1]]), word.map(lambda w: [w])),
                    max_size=4).map(lambda parts: [w for part in parts for w in part])
    if command == "sets":  # its positional action first, as a user writes it
        argv = st.tuples(st.sampled_from(["build", "verify", "show", "nope"]), argv).map(
            lambda t: [t[0], *t[1]])

    @settings(max_examples=40, deadline=None, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(argv=argv)
    def one(argv):
        code, err = _run([command, *argv])
        assert code in (0, 2), (argv, code, err)
        if code == 2:
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith(f"gamma {command}: "), (argv, err)
            assert len(lines[0]) > len(f"gamma {command}: ") + 5, (argv, err)
        assert _tree(workdir) == before, argv

    one()


@pytest.mark.parametrize("argv, says", [
    (["eval", "--methods", "gamma", "--checkpoint", "gamma=a-file.txt", "-n", "1"],
     "is not a policy checkpoint"),
    (["eval", "--out", "a-file.txt", "-n", "1"], "is a file, not a folder"),
    (["eval", "--detect-every", "0", "-n", "1"], "PipelineConfig.detect_every"),
    (["eval", "--no-use-fusion", "-n", "1"], "drop --no-use-fusion"),
    (["eval", "--out", "a-file.txt/below", "-n", "1"], "which is a file"),
    (["eval", "--methods", "gamma", "--robots", "b1z1", "-n", "1", "--checkpoint",
      "gamma=SHIPPED_FETCH"], "is a policy of fetch, not of b1z1"),
    (["render-episode", "--index", "5000"], "--index: expected 0 <= index < 1000"),
    (["render-episode", "--out", "x.txt"], "--out: expected a .mp4 or .gif or .png path"),
    (["fusion-demo", "--frames", "0"], "--frames: expected >= 1"),
    (["train", "--resume", "--out", "missing/run"], "--resume: no missing/run/checkpoint.pt"),
    (["train", "--device", "cuda:99", "--out", "gpu-run"], "--device 'cuda:99'"),
    (["train", "--device", "foo", "--out", "gpu-run"], "is not a torch device"),
    (["train", "--steps", "abc"], "Error parsing --steps"),
    (["train", "--n-grasps", "64", "--out", "r"], "the state's K is the preset's n_grasps"),
    # 128 is also the option's default, and still not the K = 32 of the default preset
    (["train", "--n-grasps", "128", "--out", "r"], "(32 for cpu-dagger), got 128"),
    (["train", "--n-grasps=128", "--preset", "cpu", "--out", "r"], "(32 for cpu), got 128"),
    (["train", "--no-use-fusion", "--out", "r"], "drop --no-use-fusion"),
    (["train", "--bogus"], "Unrecognized options: --bogus"),
    (["sets", "show", "--version", "v0"], "only verify applies"),
    (["grasps-demo", "--seed", "-1"], "--seed: expected >= 0"),
    (["nope"], "gamma: argument COMMAND: invalid choice: 'nope'"),
])
def test_reported_bad_command_lines_get_one_line(argv, says, workdir):
    from gamma.rl.agent import default_checkpoint

    argv = [a.replace("SHIPPED_FETCH", str(default_checkpoint("gamma", "fetch")))
            for a in argv]
    before = _tree(workdir)
    code, err = _run(argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], err
    assert _tree(workdir) == before


def test_eval_without_cgn_pytorch_says_how_to_install_it(workdir, monkeypatch):
    from gamma.perception import cgn

    monkeypatch.setattr(cgn, "cgn_available", lambda: False)
    code, err = _run(["eval", "--detector", "cgn", "-n", "1"])
    assert code == 2 and err.count("\n") == 1 and cgn.INSTALL_COMMAND in err


def test_a_good_command_line_reaches_run(workdir):
    code, err = _run(["train", "--steps", "10", "--out", "fine"])
    assert (code, err) == (0, "")
    assert not (workdir / "fine").exists()  # the stubbed run wrote nothing, nor did the check


def test_version(capsys):
    from gamma import __version__

    with pytest.raises(SystemExit) as done:
        cli.main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == f"gamma {__version__}"


def test_tyro_boxes_become_one_line():
    boxed = ("\u256d\u2500 Value error \u2500\u2500\u256e\n"
             "\u2502 Error parsing --envs: no type matching {None}|INT could be \u2502\n"
             "\u2502 instantiated from ['1.5'].                          \u2502\n"
             "\u2502 \u2500\u2500\u2500\u2500\u2500\u2500 \u2502\n"
             "\u2502 For full helptext, see gamma train --help \u2502\n"
             "\u2570\u2500\u2500\u2500\u256f\n")
    assert cli.one_line(boxed) == ("Error parsing --envs: no type matching {None}|INT could be "
                                   "instantiated from ['1.5'].")


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_help_loads_no_heavy_library(command):
    # `gamma CMD --help` imports only the options (torch, trimesh and matplotlib load when
    # the command runs): a fresh interpreter, as a user's shell starts it
    import subprocess
    import sys

    probe = "\n".join([
        "import sys", "from gamma import cli", "try:", f"    cli.main([{command!r}, '--help'])",
        "except SystemExit:", "    pass",
        "print(sorted(m for m in ('torch', 'trimesh', 'matplotlib', 'skrl') if m in "
        "sys.modules), file=sys.stderr)"])
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines()[-1] == "[]"
    assert done.stdout.startswith(f"usage: gamma {command}")


def test_the_options_name_the_choices_of_their_modules():
    import typing

    from gamma.perception import demo as grasps_demo
    from gamma.perception import shapes
    from gamma.sim import episodes, sets_command

    assert grasps_demo.SHAPES == shapes.FAMILIES
    hints = typing.get_type_hints(sets_command.SetsArgs, include_extras=False)
    kinds = typing.get_args(typing.get_args(hints["sets"])[0])
    assert kinds == episodes.EVAL_KINDS
    assert sets_command.SetsArgs("show").sets == list(episodes.EVAL_KINDS)
    assert sets_command.SetsArgs("show").version == episodes.DEFAULT_VERSION


@pytest.mark.parametrize("preset", ["cpu", "cpu-paper", "cpu-paper-bernoulli", "cpu-dagger"])
def test_train_resume_takes_the_runs_preset_and_steps(preset, tmp_path):
    # a run started with any preset resumes with a bare `gamma train --resume --out RUN`
    import json

    from gamma.rl.command import TrainRequest, resolve
    from gamma.rl.presets import DEFAULT_PRESET, DEFAULT_STEPS, PRESETS
    from gamma.rl.train import _POLICY_FIELDS_ADDED, _PRESET_FIELDS_ADDED, _plain

    recorded = _plain(PRESETS[preset])
    recorded["num_envs"] = 8  # an override recorded in the preset's values
    for field, value in _PRESET_FIELDS_ADDED.items():  # a run from before they existed
        if recorded[field] == value:                   # lacks them, at these values
            recorded.pop(field)
    for field, value in _POLICY_FIELDS_ADDED.items():
        if recorded["policy"][field] == value:
            recorded["policy"].pop(field)
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"train": {"preset": recorded,
                                                           "steps": 1_234_567}}))
    got = resolve(TrainRequest(resume=True, out=str(run)))
    assert (got.preset, got.steps) == (preset, 1_234_567)
    got = resolve(TrainRequest(resume=True, out=str(run), steps=2_000_000))
    assert (got.preset, got.steps) == (preset, 2_000_000)
    fresh = resolve(TrainRequest(out=str(tmp_path / "new")))
    assert (fresh.preset, fresh.steps) == (DEFAULT_PRESET, DEFAULT_STEPS)


def test_a_bare_resume_takes_every_option_left_at_its_default_from_the_run(tmp_path):
    import json
    from dataclasses import asdict, replace

    from gamma.pipeline import PipelineConfig
    from gamma.rl.command import TrainRequest, resolve, train_config
    from gamma.rl.presets import PRESETS
    from gamma.rl.train import _plain

    base = PipelineConfig()
    pipeline = replace(base, detect_every=5,
                       fusion=replace(base.fusion, min_support=3, voxel_size=0.02))
    run = tmp_path / "run"
    run.mkdir()
    train = {"method": "reachmm", "robot": "b1z1", "cluttered": True, "seed": 7,
             "num_envs": 16, "num_workers": 1, "checkpoint_every": 5,
             "preset": _plain(PRESETS["cpu"]), "steps": 1_000_000, "training_pool": 40,
             "pipeline": json.loads(json.dumps(asdict(pipeline)))}
    (run / "config.json").write_text(json.dumps({"train": train}))
    got = resolve(TrainRequest(resume=True, out=str(run)))
    assert (got.method, got.robot, got.set, got.seed) == ("reachmm", "b1z1", "cluttered", 7)
    assert (got.envs, got.workers, got.checkpoint_every) == (16, 1, 5)
    assert got.pipeline == pipeline and train_config(got).pipeline == pipeline
    assert got.training_pool == 40 and train_config(got).training_pool == 40
    # an option given on the command line is kept (the resume then refuses the change)
    got = resolve(TrainRequest(resume=True, out=str(run), seed=3, workers=2))
    assert (got.seed, got.workers, got.method) == (3, 2, "reachmm")
    # without --resume nothing is read from the folder
    assert resolve(TrainRequest(out=str(run))).method == "gamma"


def test_pipeline_config_round_trips_through_its_dict():
    import json
    from dataclasses import asdict, replace

    from gamma.pipeline import PipelineConfig

    base = PipelineConfig()
    p = replace(base, roi_radius=0.08, detect_views=3,
                fusion=replace(base.fusion, angle_threshold=0.4, symmetric=False),
                state=replace(base.state, n_grasps=32))
    d = json.loads(json.dumps(asdict(p)))
    assert PipelineConfig.from_dict(d) == p
    d["a_field_from_elsewhere"] = 1
    del d["detect_every"]  # a field the record lacks takes its default
    assert PipelineConfig.from_dict(d) == replace(p, detect_every=base.detect_every)


def test_train_resume_reads_the_budget_its_checkpoint_holds(tmp_path):
    # a resume that extended the budget rewrote the checkpoint, not config.json
    import json

    import torch

    from gamma.rl.command import TrainRequest, check, resolve
    from gamma.rl.presets import PRESETS
    from gamma.rl.train import _plain

    run = tmp_path / "run"
    run.mkdir()
    train = {"preset": _plain(PRESETS["cpu"]), "steps": 1_000_000}
    (run / "config.json").write_text(json.dumps({"train": train}))
    torch.save({"config": {"train": {**train, "steps": 3_000_000}}}, run / "checkpoint.pt")
    got = resolve(TrainRequest(resume=True, out=str(run)))
    assert (got.preset, got.steps) == ("cpu", 3_000_000)
    assert "--steps must be >= 1, got 0" in check(TrainRequest(steps=0, out=str(tmp_path / "x")))


def test_n_grasps_given_is_checked_against_the_preset_even_at_its_default():
    from gamma.cli import given_options, parse
    from gamma.rl.command import check_given

    assert given_options(["--n-grasps=128", "--out", "r", "-n", "5", "--"]) == {"--n-grasps",
                                                                              "--out"}
    for argv, ok in [(["--n-grasps", "32"], True), (["--n-grasps", "128", "--preset", "paper"],
                     True), (["--n-grasps", "128"], False), ([], True)]:
        _, options = parse("train", argv)
        problem = check_given(options, given_options(argv))
        assert (problem is None) == ok, (argv, problem)
