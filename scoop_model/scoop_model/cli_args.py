"""argparse types with ranges: a bad value exits 2 with one sentence (argparse's error), never a traceback."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse ``type`` accepting whole numbers in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is outside [{lo}, {hi}]")
        return value

    parse.__name__ = f"whole number in [{lo}, {hi}]"
    return parse
