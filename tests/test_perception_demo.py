"""Smoke test of ``gamma grasps-demo``."""

from gamma.cli import main


def test_grasps_demo_writes_png(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["grasps-demo", "--shape", "box", "--out", str(out), "--top", "5"]) == 0
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:4] == b"\x89PNG"
    text = capsys.readouterr().out
    assert "single view" in text and "full cloud" in text
