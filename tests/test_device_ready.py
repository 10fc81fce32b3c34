"""Device readiness, checked statically: a CPU run cannot catch a tensor on a GPU that is turned
into a numpy array without ``.cpu()`` first (``Tensor.numpy()`` raises there, and nowhere here).

Every ``.numpy()`` call in the package must be made on ``<expr>.cpu()``: a no-op on the CPU,
a copy to host memory on a GPU.
"""

from __future__ import annotations

import ast
from pathlib import Path

import gamma

PACKAGE = Path(gamma.__file__).parent


def numpy_without_cpu(source: str) -> list[int]:
    """Line numbers of ``x.numpy()`` calls in ``source`` whose ``x`` is not ``y.cpu()``."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == "numpy" and not node.args and not node.keywords):
            continue
        receiver = node.func.value
        on_host = (isinstance(receiver, ast.Call) and isinstance(receiver.func, ast.Attribute)
                   and receiver.func.attr == "cpu")
        if not on_host:
            lines.append(node.lineno)
    return lines


def test_the_check_finds_numpy_without_cpu_and_passes_numpy_after_cpu():
    bad = "a = t.numpy()\nb = (x | y).numpy()\nc = f(t).detach().numpy()\n"
    assert numpy_without_cpu(bad) == [1, 2, 3]
    good = "a = t.cpu().numpy()\nb = (x | y).cpu().numpy()\nc = t.detach().cpu().numpy()\n"
    assert numpy_without_cpu(good) == []
    # np.asarray(...) and a module called numpy are not tensor conversions
    assert numpy_without_cpu("import numpy\nz = numpy.zeros(3)\n") == []


def test_every_numpy_call_in_the_package_goes_through_cpu():
    found = {}
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 50  # the package, not an empty folder
    for path in files:
        lines = numpy_without_cpu(path.read_text())
        if lines:
            found[str(path.relative_to(PACKAGE.parent))] = lines
    assert found == {}, f".numpy() without .cpu() (fails on a GPU): {found}"
