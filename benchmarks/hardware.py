"""What every benchmark prints first: the machine and the versions it measured."""

from __future__ import annotations

import importlib
import os
import platform


def describe(*packages: str) -> str:
    """CPU model, logical cores, Python, and the versions of ``packages`` (import names)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if "model name" in line)
    except (OSError, StopIteration):
        pass
    versions = ", ".join(f"{p} {importlib.import_module(p).__version__}" for p in packages)
    return (f"{cpu}; {os.cpu_count()} logical cores; Python {platform.python_version()}"
            + (f", {versions}" if versions else ""))
