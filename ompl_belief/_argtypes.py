"""argparse value types shared by the command-line modules (clear messages, no side effects)."""

from __future__ import annotations

import argparse
import math
from typing import Tuple

__all__ = ["positive_int", "nonneg_int", "positive_float", "grid_shape"]


def _parse(kind, text: str, what: str):
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None


def positive_int(text: str) -> int:
    value = _parse(int, text, "a positive integer")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def nonneg_int(text: str) -> int:
    value = _parse(int, text, "an integer >= 0")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def positive_float(text: str) -> float:
    value = _parse(float, text, "a positive number")
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def grid_shape(text: str) -> Tuple[int, int]:
    """``"64"`` or ``"64x48"`` -> ``(N1, N2)`` with every side >= 2."""
    try:
        parts = [int(p) for p in text.lower().replace("x", ",").split(",")]
    except ValueError:
        parts = []
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or min(parts) < 2:
        raise argparse.ArgumentTypeError(f"shape must be N or N1xN2 with N >= 2, got {text!r}")
    return (parts[0], parts[1])
