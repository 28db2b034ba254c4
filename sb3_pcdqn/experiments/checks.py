"""Value checks of config keys: each a function that returns the value it accepts and the text of what it allows.

A check is ``(check, text)``: ``check(value)`` returns the value (a float field's string read as a
float, a list copied) or raises ``ValueError``; ``text`` says what is allowed, for the error message
("an integer in 1..1000"). Grid files, tuning searches and saved models' configs share them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

Check = tuple[Callable[[Any], Any], str]
"""A value check: the function, and the text of what it allows."""

# upper bounds of sizes the learners allocate when they are built (larger values are typos)
MAX_LAYERS, MAX_WIDTH = 64, 4096  # net_arch, dueling_net_arch


def is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def as_float(v: Any) -> float | None:
    if isinstance(v, bool):
        return None
    try:
        if isinstance(v, (int, float)):
            return float(v)
        if isinstance(v, str) and re.fullmatch(r"\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*", v):
            return float(v)
    except OverflowError:  # an int beyond every float
        return None
    return None


def integer(low: int, high: float = math.inf, also: tuple[int, ...] = ()) -> Check:
    text = f"an integer >= {low}" if high == math.inf else f"an integer in {low}..{int(high)}"
    if also:
        text += " or " + " or ".join(map(str, also))

    def check(v: Any) -> Any:
        if is_int(v) and (low <= v <= high or v in also):
            return v
        raise ValueError
    return check, text


def real(low: float, high: float, open_low: bool = False) -> Check:
    lo = "(" if open_low else "["
    hi = "inf)" if high == math.inf else f"{high:g}]"
    text = f"a number in {lo}{low:g}, {hi}"

    def check(v: Any) -> Any:
        x = as_float(v)
        if x is not None and math.isfinite(x) and (x > low if open_low else x >= low) and x <= high:
            return x
        raise ValueError
    return check, text


def boolean() -> Check:
    def check(v: Any) -> Any:
        if isinstance(v, bool):
            return v
        raise ValueError
    return check, "true or false"


def layers() -> Check:
    def check(v: Any) -> Any:
        if isinstance(v, list) and len(v) <= MAX_LAYERS and all(is_int(u) and 1 <= u <= MAX_WIDTH for u in v):
            return list(v)
        raise ValueError
    return check, f"a list of at most {MAX_LAYERS} layer widths, each in 1..{MAX_WIDTH}"
