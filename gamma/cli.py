"""The ``gamma`` command. Each subcommand lives in the module of the part it shows.

A subcommand module defines a dataclass of its options, a docstring under every field (tyro
turns the fields into the command line and the docstrings into its help), and
``run(args) -> int``; it is imported only when its command runs, so ``gamma --help`` stays
fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# The heavy commands run one process per core (evaluation episodes, environment workers): an
# OpenBLAS thread pool in each oversubscribes the cores. Beside a training run on 2 cores a
# (2e5, 3) x (3, 3) product (a perception image's back-projection) took 81 ms with OpenBLAS's
# 2 threads and 6.5 ms with 1; the products are bitwise the same. Set before numpy loads; an
# explicit setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: command name -> (module, options dataclass in it, one-line help)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "demo": ("gamma.demo", "DemoArgs",
             "the main job on the embedded default (the README's first command)"),
    "fusion-demo": ("gamma.fusion.demo", "FusionDemoArgs",
                    "fuse a synthetic multi-view grasp stream, draw it"),
    "eval": ("gamma.eval.command", "EvalRequest",
             "evaluate methods on the fixed episode sets, Table I"),
    "grasps-demo": ("gamma.perception.demo", "GraspsDemoArgs",
                    "detect grasps on a rendered shape, draw them"),
    "render-episode": ("gamma.eval.render_episode", "RenderEpisodeArgs",
                       "run one pick episode, write an image strip"),
    "train": ("gamma.rl.command", "TrainRequest",
              "train a learned method (gamma, gamma-nofusion, reachmm, hb)"),
    "sets": ("gamma.sim.sets_command", "SetsArgs",
             "build, verify or describe the versioned evaluation sets"),
}


def parse(command: str, argv: list[str]):
    """The options dataclass of ``command`` parsed from ``argv`` (tyro); exits with 2 and
    tyro's message on a malformed command line, raises ValueError for a value its dataclass
    refuses."""
    import tyro

    module_name, class_name, help_text = COMMANDS[command]
    module = importlib.import_module(module_name)
    return module, tyro.cli(getattr(module, class_name), args=argv, prog=f"gamma {command}",
                            description=help_text, config=(tyro.conf.FlagCreatePairsOff,))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gamma", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (*_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    args, rest = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        module, options = parse(args.command, rest)
    except ValueError as err:  # a value the options' dataclass refuses, named by its field
        print(f"gamma {args.command}: {err}")
        return 2
    return int(module.run(options) or 0)


if __name__ == "__main__":
    sys.exit(main())
