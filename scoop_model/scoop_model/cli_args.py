"""argparse value types with ranges and checks of user-given values, shared by the project.

A value outside its range is refused by argparse itself: one sentence naming the flag, the
value and the valid range, exit code 2, before the program does anything. No rclpy here.

    ap.add_argument("--budget", type=int_in(0, 65535))
    ap.add_argument("--threshold", type=float_in(0.0, None, low_open=True))
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def _bounds(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{'(' if low_open or low is None else '['}{lo}, {hi}{')' if high_open or high is None else ']'}"


def _inside(v: float, low: float | None, high: float | None, low_open: bool, high_open: bool) -> bool:
    if low is not None and (v < low or (low_open and v == low)):
        return False
    return high is None or not (v > high or (high_open and v == high))


def int_in(low: int | None, high: int | None) -> Callable[[str], int]:
    """A whole number in [low, high] (None: unbounded on that side)."""

    def parse(text: str) -> int:
        try:
            v = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a whole number; give one in {_bounds(low, high, False, False)}"
            ) from None
        if not _inside(v, low, high, False, False):
            raise argparse.ArgumentTypeError(f"{v} is outside {_bounds(low, high, False, False)}")
        return v

    parse.__name__ = "whole number"
    return parse


def float_in(
    low: float | None, high: float | None, *, low_open: bool = False, high_open: bool = False
) -> Callable[[str], float]:
    """A finite number in the range (NaN and infinities are refused); ``*_open`` excludes the bound."""

    def parse(text: str) -> float:
        rng = _bounds(low, high, low_open, high_open)
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number; give one in {rng}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text} is not a finite number; give one in {rng}")
        if not _inside(v, low, high, low_open, high_open):
            raise argparse.ArgumentTypeError(f"{v:g} is outside {rng}")
        return v

    parse.__name__ = "number"
    return parse


def finite_or_none(value: object) -> object:
    """``value`` with every non-finite float (NaN, inf) inside dicts and lists replaced by None.

    For JSON outputs: ``json.dumps(finite_or_none(x), allow_nan=False)`` never writes NaN.
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_none(v) for v in value]
    return value


def non_finite_parameter(overrides: dict[str, object]) -> str:
    """For a parameter callback: "" if every float (scalar or in a list) is finite, else why not."""
    for name, value in overrides.items():
        values = list(value) if isinstance(value, list | tuple) or hasattr(value, "tolist") else [value]
        if any(isinstance(v, float) and not math.isfinite(v) for v in values):
            return f"{name} must be finite, got {value}"
    return ""
