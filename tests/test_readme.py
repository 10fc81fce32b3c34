"""The README's front door: its length, its two quick-start commands, and its Python examples
(and the simulator page's), each run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).parent.parent / "README.md"
EXAMPLES = [README, README.parent / "docs" / "simulator.md"]


def _blocks(lang: str, path: Path = README) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", path.read_text(), flags=re.S)


def test_the_readme_is_read_in_five_minutes():
    text = README.read_text()
    assert len(text.splitlines()) <= 200
    quick = text[text.index("## Quick start"):]
    commands = [line.split("#")[0].strip() for line in _blocks("sh")[0].splitlines()]
    assert commands == ["make demo", "make test"]
    assert quick.index("make demo") < text.index("## Results") < text.index("## How it works")
    for target in re.findall(r"\]\((docs/[^)#]+)", text):  # every linked file exists
        assert (README.parent / target).exists(), target


@pytest.mark.parametrize("path, index", [(p, i) for p in EXAMPLES
                                          for i in range(len(_blocks("python", p)))],
                         ids=lambda x: getattr(x, "name", x))
def test_every_python_example_runs(path, index, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    exec(compile(_blocks("python", path)[index], f"{path.name} python block {index}", "exec"),
         {})
