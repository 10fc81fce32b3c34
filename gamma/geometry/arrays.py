"""Validation of array arguments, with errors that name the argument.

Every public function of gamma that takes arrays turns them into float64 copies here, so that
strings, complex numbers, bools, objects and ragged sequences are refused with the same
messages everywhere instead of being coerced (``np.asarray(["1"], float)`` would parse them).
"""

from __future__ import annotations

import numpy as np


def as_array(x, name: str, want: str = "a rectangular array") -> np.ndarray:
    """``np.asarray(x)``; a ragged or mixed nested sequence raises ValueError naming ``name``
    (``want`` says what was expected)."""
    try:
        return np.asarray(x)
    except (ValueError, TypeError):
        raise ValueError(f"{name}: expected {want}, got a ragged or mixed sequence") from None


def _shape_text(shape) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + \
        ("," if len(shape) == 1 else "") + ")"


def check_shape(a: np.ndarray, shape, name: str) -> None:
    """Raise ValueError naming ``name`` unless ``a.shape`` matches ``shape`` (a tuple; None
    matches any size)."""
    if a.ndim != len(shape) or any(s is not None and n != s for n, s in zip(a.shape, shape)):
        raise ValueError(f"{name}: expected shape {_shape_text(shape)}, got {a.shape}")


def real_array(x, name: str, shape=None, *, finite: bool = False) -> np.ndarray:
    """A new float64 array of the real numbers ``x``.

    Args:
        x: array-like of floats or integers.
        name: the argument's name, for the errors.
        shape: expected shape, a tuple with None for any size (e.g. ``(None, 3)``); None:
            any shape.
        finite: refuse NaN and infinite values.

    Raises:
        ValueError: a ragged sequence, another shape, or (``finite``) a non-finite value;
        TypeError: strings, dates, complex numbers, bools or objects.
    """
    a = as_array(x, name, "a rectangular array" if shape is None
                 else f"shape {_shape_text(shape)}")
    if a.dtype.kind not in "fiu":
        raise TypeError(f"{name}: expected real numbers (float or int), got dtype {a.dtype}")
    a = np.array(a, dtype=np.float64)
    if shape is not None:
        check_shape(a, shape, name)
    if finite and not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: must be finite")
    return a


__all__ = ["as_array", "check_shape", "real_array"]
