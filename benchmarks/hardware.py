"""What every benchmark prints first: the machine and the versions it measured."""

from __future__ import annotations

import importlib
import os
import platform
import subprocess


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


def uptime() -> str:
    """The ``uptime`` line (load averages), or the load averages alone without the command."""
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "load average: " + ", ".join(f"{x:.2f}" for x in os.getloadavg())
