"""Policy checkpoints load as weights only: a file that would run code when unpickled is
refused before it runs, and what is not a checkpoint is named in one line."""

from __future__ import annotations

import pytest
import torch

from gamma.rl.agent import default_checkpoint, load_policy, read_policy_file


class _RunsCode:
    """Unpickling this calls ``touch(path)``: what a hostile checkpoint would do."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        from pathlib import Path

        return (Path.touch, (Path(self.path),))


def test_a_checkpoint_that_would_run_code_is_refused_unrun(tmp_path):
    marker = tmp_path / "ran"
    hostile = tmp_path / "policy.pt"
    blob = torch.load(default_checkpoint("gamma", "fetch"), weights_only=True)
    torch.save({**blob, "extra": _RunsCode(marker)}, hostile)
    with pytest.raises(ValueError, match="is not a policy checkpoint"):
        read_policy_file(hostile)
    with pytest.raises(ValueError, match="is not a policy checkpoint"):
        load_policy(hostile)
    assert not marker.exists()
    torch.load(hostile, weights_only=False)  # the unsafe way runs it: the test can see that
    assert marker.exists()


@pytest.mark.parametrize("content, says", [
    (b"just text\n", "not a torch.save archive"),
    (b"", "not a torch.save archive"),
])
def test_a_file_that_is_no_checkpoint_is_named(tmp_path, content, says):
    path = tmp_path / "x.pt"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=says):
        read_policy_file(path)


def test_a_torch_file_without_a_policy_is_named(tmp_path):
    path = tmp_path / "weights.pt"
    torch.save({"weight": torch.zeros(2)}, path)
    with pytest.raises(ValueError, match="no model and config"):
        read_policy_file(path)
    with pytest.raises(FileNotFoundError):
        read_policy_file(tmp_path / "missing.pt")


@pytest.mark.parametrize("method", ["gamma", "gamma-nofusion", "reachmm", "hb"])
@pytest.mark.parametrize("robot", ["fetch", "b1z1"])
def test_every_shipped_policy_loads_as_weights(method, robot):
    model, scaler, config = load_policy(default_checkpoint(method, robot))
    assert config["train"]["method"] == method and config["train"]["robot"] == robot
    assert scaler is not None and sum(p.numel() for p in model.parameters()) > 1000
    assert not (default_checkpoint(method, robot).parent / "checkpoint.pt").exists()
