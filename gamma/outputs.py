"""Where gamma writes outside a command's ``--out``, and checks of the paths a command writes
to, made before anything is written.

``cache_root()`` is the user folder for what gamma computes once and keeps (grasp
annotations, sets built with ``gamma sets build``); never the installed package. Every
``gamma`` subcommand that writes files checks its output path with ``folder_problem`` /
``file_problem`` first, so that a command line naming an unusable path ends with one line
(exit 2) and leaves nothing behind (gamma.cli).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path


def cache_root() -> Path:
    """``$GAMMA_CACHE``, or ``~/.cache/gamma`` when it is not set."""
    root = os.environ.get("GAMMA_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "gamma"


def _blocked_by_file(path: Path) -> Path | None:
    """The nearest existing ancestor of ``path`` when it is not a folder (the path cannot be
    created under a file), else None."""
    for parent in path.absolute().parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def _unwritable(path: Path) -> Path | None:
    """The folder that would hold ``path`` (itself if it is an existing folder, else its
    nearest existing ancestor) when this process may not write there, else None."""
    here = path.absolute()
    for folder in (here, *here.parents):
        if folder.is_dir():
            return None if os.access(folder, os.W_OK | os.X_OK) else folder
    return None


def folder_problem(path: Path, option: str = "--out") -> str | None:
    """Why ``path`` cannot be (or become) an output folder, as one line; None when it can.

    Args:
        path: the folder a command writes into (it may not exist yet).
        option: the command-line option that named it, for the message.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        return f"{option}: {path} is a file, not a folder"
    blocker = _blocked_by_file(path)
    if blocker is not None:
        return f"{option}: {path} lies under {blocker}, which is a file"
    locked = _unwritable(path)
    if locked is not None:
        return f"{option}: {locked} is not writable"
    return None


def file_problem(path: Path, suffixes: Iterable[str], option: str = "--out") -> str | None:
    """Why ``path`` cannot be an output file with one of ``suffixes`` (".png", ...), as one
    line; None when it can (an existing file is overwritten)."""
    path = Path(path)
    suffixes = tuple(suffixes)
    if path.suffix.lower() not in suffixes:
        return f"{option}: expected a {' or '.join(suffixes)} path, got {path}"
    if path.is_dir():
        return f"{option}: {path} is a folder, not a file"
    blocker = _blocked_by_file(path)
    if blocker is not None:
        return f"{option}: {path} lies under {blocker}, which is a file"
    if path.exists() and not os.access(path, os.W_OK):
        return f"{option}: {path} is not writable"
    locked = _unwritable(path.parent)
    if locked is not None:
        return f"{option}: {locked} is not writable"
    return None


__all__ = ["cache_root", "file_problem", "folder_problem"]
