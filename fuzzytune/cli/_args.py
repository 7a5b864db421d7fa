"""Argument types of the command line: numbers range-checked where they are parsed.

A count that reaches an allocation (``--starts``, ``--popsize``) or a fixed-width integer
(``--seed`` into a 64-bit generator) is bounded here, so ``--starts 10**12`` is one argparse
line (exit 2) instead of an out-of-memory kill, and ``--max-step-deg nan`` is refused.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["int_in", "positive_float", "SEED_MAX"]

#: Largest seed accepted (the generators take unsigned 64-bit seeds; signed keeps it portable).
SEED_MAX = 2**63 - 1


def int_in(low: int, high: int) -> Callable[[str], int]:
    """An argparse ``type`` accepting integers in ``[low, high]``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(
                f"expected an integer from {low} to {high}, got {text[:40]}"
            )
        return value

    parse.__name__ = "integer"
    return parse


def positive_float(text: str) -> float:
    """An argparse ``type`` accepting finite numbers > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text[:40]!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text[:40]}")
    return value


positive_float.__name__ = "number"
