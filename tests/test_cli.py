"""Smoke tests: every registered ``gamma`` subcommand parses, and the quick ones run."""

import subprocess
import sys

import pytest

from gamma import cli


def test_help_lists_every_command(capsys):
    assert cli.main([]) == 2
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in out


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_command_has_help(name, capsys):
    with pytest.raises(SystemExit) as done:
        cli.main([name, "--help"])
    assert done.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: gamma {name}")


def test_the_module_runs_as_the_gamma_command():
    result = subprocess.run([sys.executable, "-m", "gamma.cli", "sets", "--help"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "usage" in result.stdout


def test_fusion_demo_writes_its_figure(tmp_path, capsys):
    assert cli.main(["fusion-demo", "--out", str(tmp_path), "--seeds", "2"]) == 0
    out = capsys.readouterr().out
    assert "precision" in out and "default" in out and "paper" in out
    png = tmp_path / "fusion_demo.png"
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_eval_writes_table_records_and_figures(tmp_path, capsys):
    out = tmp_path / "eval"
    assert cli.main(["eval", "--methods", "servo", "--robots", "b1z1", "--sets", "cluttered",
                     "-n", "2", "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    text = (out / "table.md").read_text()
    assert "| servo |" in text and "b1z1/cluttered@v2[0:2]@" in text
    assert len((out / "records.jsonl").read_text().splitlines()) == 2
    for name in ("fig6_graspability.png", "fig5_fused_grasps.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"


def test_demo_reports_the_shipped_policies_training(tmp_path, capsys):
    assert cli.main(["demo", "--skip-eval", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for method in ("gamma", "gamma-nofusion", "reachmm", "hb"):
        assert f"{method}: 600,064 env steps" in out  # the shipped runs, read from their logs
    for name in ("fusion_demo.png", "training_curves.png", "training_methods.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
