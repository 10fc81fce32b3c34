"""The ``gamma`` command. Each subcommand lives in the module of the part it shows.

A subcommand module defines a dataclass of its options, a docstring under every field (tyro
turns the fields into the command line and the docstrings into its help), optionally
``check(args) -> str | None`` (the first problem with the command line as one line, found
without side effects: nothing is written before it passes) and ``run(args) -> int``; it is
imported only when its command runs, so ``gamma --help`` stays fast.

A bad command line ends with one line on stderr naming the problem (``gamma CMD: ...``) and
exit status 2, before anything is created.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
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
    "select": ("gamma.eval.select", "SelectArgs",
               "choose a training run's policy on validation episodes"),
    "sets": ("gamma.sim.sets_command", "SetsArgs",
             "build, verify or describe the versioned evaluation sets"),
}


class UsageError(Exception):
    """A command line that cannot run; its message is one line naming the problem."""


def one_line(boxed: str) -> str:
    """The message of one of tyro's boxed errors, joined onto one line: the box's first
    section without its title ("Error parsing --steps: invalid literal ...")."""
    words = []
    for raw in boxed.splitlines():
        if raw.lstrip().startswith("\u256d"):  # the box's top edge, with its title
            continue
        text = raw.strip().strip("\u2502\u2570\u256f").strip()
        if not text or set(text) <= {"\u2500", " "}:  # a blank or a rule ends the message
            if words:
                break
            continue
        words.append(text)
    return " ".join(words)


def parse(command: str, argv: list[str]):
    """(module, options) of ``command`` parsed from ``argv`` by tyro.

    Raises:
        UsageError: a malformed command line (tyro's message on one line) or a value the
            options' dataclass refuses (its ValueError, which names the field).
        SystemExit: 0 after printing ``--help``.
    """
    import tyro

    module_name, class_name, help_text = COMMANDS[command]
    module = importlib.import_module(module_name)
    errors = io.StringIO()
    try:
        with contextlib.redirect_stderr(errors):
            options = tyro.cli(getattr(module, class_name), args=argv, prog=f"gamma {command}",
                               description=help_text, config=(tyro.conf.FlagCreatePairsOff,))
    except SystemExit as done:
        if done.code in (0, None):
            raise
        raise UsageError(one_line(errors.getvalue()) or "malformed command line") from None
    except ValueError as err:  # a value the options' dataclass refuses, named by its field
        raise UsageError(str(err)) from None
    sys.stderr.write(errors.getvalue())  # warnings of a command line that parsed
    return module, options


def check(command: str, argv: list[str]):
    """(module, options) of a command line that can run: parsed, then the command's
    ``check`` (if any); raises UsageError otherwise. Creates nothing."""
    module, options = parse(command, argv)
    try:
        problem = module.check(options) if hasattr(module, "check") else None
        if problem is None and hasattr(module, "check_given"):
            # options whose default is also a value one may give (tyro cannot tell them
            # apart): the command checks those given on the command line
            problem = module.check_given(options, given_options(argv))
    except (OSError, ValueError, RuntimeError) as err:  # an unreadable set file, checkpoint..
        lines = str(err).strip().splitlines()
        raise UsageError(f"{type(err).__name__}: {lines[0] if lines else ''}") from None
    if problem is not None:
        raise UsageError(problem)
    return module, options


def given_options(argv: list[str]) -> set[str]:
    """The long options named on a command line (``--name`` of ``--name value`` and
    ``--name=value``)."""
    return {tok.split("=", 1)[0] for tok in argv if tok.startswith("--") and len(tok) > 2}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        raise UsageError(message)


def main(argv: list[str] | None = None) -> int:
    """Run ``gamma COMMAND ...``; returns the exit status (2: a bad command line, told in one
    line on stderr)."""
    from gamma import __version__

    parser = _Parser(prog="gamma", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"gamma {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (*_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    try:
        args, rest = parser.parse_known_args(argv)
    except UsageError as err:
        print(f"gamma: {err}", file=sys.stderr)
        return 2
    if args.command is None:
        parser.print_help()
        return 2
    try:
        module, options = check(args.command, rest)
    except UsageError as err:
        print(f"gamma {args.command}: {err}", file=sys.stderr)
        return 2
    return int(module.run(options) or 0)


if __name__ == "__main__":
    sys.exit(main())
