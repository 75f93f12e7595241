"""The commands' numeric arguments: ``argparse`` types with documented bounds (a bad value is a usage error).

Each type refuses a value outside its range with argparse's usage error (exit status 2), naming
the value and the range, before any work: far beyond what a study needs, the bounds keep a
command from overflowing (``--duration 1e308``), allocating without end (``--episodes 1e23``)
or failing deep inside NumPy (``--seed -1``).

=====================  =========================================================================
:data:`MAX_DURATION`   3600 s: an episode or a ride (the paper's runs are 60-90 s)
:data:`MAX_COUNT`      100,000: episodes, seeds, runs or cases of one command
:data:`MAX_SEED`       2**32 - 1: a seed (NumPy's legacy seeding, SB3 and Optuna take 32 bits)
:data:`MAX_IMPULSE`    1000 N s: a seat-post pulse (the measured ones carry 16-24 N s)
=====================  =========================================================================
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["MAX_DURATION", "MAX_COUNT", "MAX_SEED", "MAX_IMPULSE", "count", "seed", "real"]

MAX_DURATION = 3600.0
MAX_COUNT = 100_000
MAX_SEED = 2**32 - 1
MAX_IMPULSE = 1000.0


def _integer(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        pass
    try:  # "1e3" or "20.0": a whole number written as a float
        x = float(text)
    except ValueError:
        return None
    return int(x) if math.isfinite(x) and x == int(x) else None


def count(low: int = 1, high: int = MAX_COUNT) -> Callable[[str], int]:
    """A whole number in ``[low, high]`` (default a positive count of at most :data:`MAX_COUNT`)."""

    def parse(text: str) -> int:
        n = _integer(text)
        if n is None or not low <= n <= high:
            if low == 1:  # the wording of a count
                bound = f" (at most {high})" if n is not None and n > high else ""
                raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}{bound}")
            raise argparse.ArgumentTypeError(f"expected an integer in [{low}, {high}], got {text!r}")
        return n

    parse.__name__ = "integer"  # argparse names the type in its messages
    return parse


def seed(text: str) -> int:
    """A seed: a whole number in ``[0, MAX_SEED]``."""
    n = _integer(text)
    if n is None or not 0 <= n <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected a seed, an integer in [0, {MAX_SEED}], got {text!r}")
    return n


def real(
    low: float, high: float, unit: str = "", low_open: bool = True, high_open: bool = False
) -> Callable[[str], float]:
    """A finite number in ``(low, high]`` (the ends open or closed as asked), with its unit."""
    lo, hi = "(" if low_open else "[", ")" if high_open else "]"
    shown = f"{lo}{low:g}, {high:g}{hi}{' ' + unit if unit else ''}"

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in {shown}, got {text!r}") from None
        above = x > low if low_open else x >= low
        below = x < high if high_open else x <= high
        if not (math.isfinite(x) and above and below):
            raise argparse.ArgumentTypeError(f"expected a number in {shown}, got {text!r}")
        return x

    parse.__name__ = "number"
    return parse


#: Common types.
duration = real(0.0, MAX_DURATION, "s")
