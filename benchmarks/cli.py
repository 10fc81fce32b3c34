"""How long ``gamma CMD --help`` takes, beside the interpreter's own start in the same run.

Each command line runs in a fresh interpreter (as a shell starts it), ``--repeats`` times; the
table gives the best and the median wall time, and the heavy libraries the help loaded. The
baselines, measured alike: ``python -c pass`` (the interpreter) and ``python -c "import
gamma"`` (the package's top). The target: every help under one second.

    python benchmarks/cli.py
    python benchmarks/cli.py --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

from hardware import describe, uptime

HEAVY = ("torch", "trimesh", "matplotlib", "skrl", "mujoco", "scipy", "numba")
PROBE = """import sys
from gamma import cli
try:
    cli.main({argv!r})
except SystemExit:
    pass
print(",".join(m for m in {heavy!r} if m in sys.modules), file=sys.stderr)
"""


def _time(code: str, repeats: int) -> tuple[float, float, str]:
    times, loaded = [], ""
    for _ in range(repeats):
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              check=True)
        times.append(time.perf_counter() - t0)
        loaded = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else ""
    return min(times), statistics.median(times), loaded


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from gamma import cli

    print(describe())
    print(uptime())
    print("\n| command | best s | median s | heavy libraries loaded |\n|---|---|---|---|")
    for name, code in (("python -c pass", "pass"), ("python -c 'import gamma'",
                                                      "import gamma")):
        best, med, _ = _time(code, args.repeats)
        print(f"| {name} (baseline) | {best:.2f} | {med:.2f} | |")
    for argv in (["--help"], ["--version"], *([c, "--help"] for c in cli.COMMANDS)):
        best, med, loaded = _time(PROBE.format(argv=argv, heavy=HEAVY), args.repeats)
        flag = "" if best < 1.0 else "  (over 1 s)"
        print(f"| gamma {' '.join(argv)} | {best:.2f}{flag} | {med:.2f} | {loaded or '-'} |")
    print(uptime())


if __name__ == "__main__":
    main()
