"""``gamma demo``: the README's first command.

For now it runs the fusion demo on the embedded synthetic stream; it becomes the end-to-end
evaluation once the simulator and the pipeline land.
"""

from __future__ import annotations

import argparse

from gamma.fusion import demo as fusion_demo


def add_arguments(parser: argparse.ArgumentParser) -> None:
    fusion_demo.add_arguments(parser)


def run(args: argparse.Namespace) -> int:
    return fusion_demo.run(args)
