"""Number types for command-line options: a value out of range (NaN and infinity included) is refused
by argparse with one line naming the option, and exit status 2."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _number(kind: type, low: float, high: float, low_open: bool, what: str) -> Callable[[str], float | int]:
    def parse(text: str) -> float | int:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        ok = math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    parse.__name__ = what  # argparse names the type in its messages
    return parse


def positive(high: float = math.inf) -> Callable[[str], float]:
    """A finite float > 0 (and <= ``high``)."""
    return _number(
        float, 0.0, high, True, "a finite number > 0" + (f" and <= {high:g}" if high < math.inf else "")
    )


def non_negative(high: float = math.inf) -> Callable[[str], float]:
    """A finite float >= 0 (and <= ``high``)."""
    return _number(
        float, 0.0, high, False, "a finite number >= 0" + (f" and <= {high:g}" if high < math.inf else "")
    )


def count(low: int = 0, high: int | float = math.inf) -> Callable[[str], int]:
    """An integer in [low, high]."""
    return _number(
        int, low, high, False, f"an integer >= {low}" + (f" and <= {high:g}" if high < math.inf else "")
    )


fraction = non_negative(1.0)
