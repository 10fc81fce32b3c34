"""Writing figures: one place for the folder, the resolution and closing the figure."""

from __future__ import annotations

from pathlib import Path

#: Resolution of every figure gamma writes, dots per inch.
DPI = 110


def save_figure(fig, path) -> Path:
    """Write matplotlib figure ``fig`` to ``path`` (parent folders created) at ``DPI``, close
    it, and return the path."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


__all__ = ["DPI", "save_figure"]
