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
def test_every_command_has_help(name):
    result = subprocess.run([sys.executable, "-m", "gamma.cli", name, "--help"],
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


def test_eval_writes_table_records_and_figures(tmp_path, capsys):
    out = tmp_path / "eval"
    assert cli.main(["eval", "--methods", "spa-fused", "scripted", "--robots", "b1z1",
                     "--sets", "cluttered", "-n", "1", "--workers", "1", "--no-progress",
                     "--out", str(out)]) == 0
    text = (out / "table.md").read_text()
    assert "| spa-fused |" in text and "| scripted |" in text and "b1z1/cluttered@v1[0:1]@" in text
    assert len((out / "records.jsonl").read_text().splitlines()) == 2
    for name in ("fig6_graspability.png", "fig5_fused_grasps.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
