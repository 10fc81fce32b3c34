"""``gamma eval --ray``: Ray tasks give the same records as the local runner."""

import pytest

from gamma.eval.runner import EvalConfig, evaluate

TIMING = ("seconds", "pipeline_seconds_per_step")


def _episode(rec):
    return {k: v for k, v in rec.items() if k not in TIMING}


@pytest.mark.slow
def test_ray_runner_gives_the_local_records():
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'gamma-mm[cluster]'")
    from gamma.eval import cluster

    cfg = EvalConfig(method="servo", robot="b1z1", kind="cluttered", start=3, n_episodes=4,
                     workers=1)
    local = evaluate(cfg, progress=False)
    streamed = []
    try:
        assert cluster.connect(num_cpus=2)["CPU"] == 2
        remote = evaluate(cfg, progress=False, on_record=streamed.append, ray=True)
    finally:
        cluster.shutdown()
    assert [_episode(r) for r in remote] == [_episode(r) for r in local]
    assert sorted(r["episode"] for r in streamed) == [3, 4, 5, 6]  # each handed on as it ended


def test_ray_flag_without_ray_names_the_extra(tmp_path, capsys, monkeypatch):
    import importlib.util

    from gamma.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "ray" else real(name, *a))
    out = tmp_path / "run"
    assert main(["eval", "--ray", "local", "--out", str(out), "--no-progress"]) == 2
    assert "gamma-mm[cluster]" in capsys.readouterr().err
    assert not out.exists()
