"""The ``gamma`` command. Each subcommand lives in the module of the part it shows.

A subcommand module defines ``add_arguments(parser)`` and ``run(args) -> int``; it is
imported only when its command runs, so ``gamma --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: command name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("gamma.demo", "the main job on the embedded default (the README's first command)"),
    "fusion-demo": ("gamma.fusion.demo", "fuse a synthetic multi-view grasp stream, draw it"),
    "eval": ("gamma.eval.command", "evaluate methods on the fixed episode sets, Table I"),
    "grasps-demo": ("gamma.perception.demo", "detect grasps on a rendered shape, draw them"),
    "render-episode": ("gamma.eval.render_episode", "run one pick episode, write an image strip"),
    "train": ("gamma.rl.command", "train a learned method (gamma, gamma-nofusion, reachmm, hb)"),
    "sets": ("gamma.sim.sets_command", "build, verify or describe the versioned evaluation sets"),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gamma", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    args, rest = parser.parse_known_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    module = importlib.import_module(COMMANDS[args.command][0])
    cmd_parser = argparse.ArgumentParser(prog=f"gamma {args.command}",
                                         description=COMMANDS[args.command][1])
    module.add_arguments(cmd_parser)
    return int(module.run(cmd_parser.parse_args(rest)) or 0)


if __name__ == "__main__":
    sys.exit(main())
