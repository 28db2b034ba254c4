"""Value checks of config keys: each a :class:`Check` that returns the value it accepts and says what it allows.

``check.apply(key, value)`` returns the value (a float field's string read as a float, a list copied) or
raises a :class:`~sb3_pcdqn.errors.SettingError` naming ``key``; ``check.text`` says what is allowed, for
the message ("an integer in 1..1000"), and ``check.integer`` whether it takes integers only. Grid files,
tuning searches and saved models' configs share them (through :data:`~.learners.ALGO_SCHEMA` and
:data:`~.config.TRAIN_SCHEMA`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sb3_pcdqn.errors import SettingError, short_repr

# upper bounds of sizes the learners allocate when they are built (larger values are typos)
MAX_LAYERS, MAX_WIDTH = 64, 4096  # net_arch, dueling_net_arch


@dataclass(frozen=True)
class Check:
    """A value check: ``accept(value)`` returns the value or None (refused), ``text`` what it allows."""

    accept: Callable[[Any], Any]
    text: str
    integer: bool = False

    def apply(self, key: str, value: Any, section: str | None = None) -> Any:
        """``value`` as accepted, or a ``SettingError`` for ``key`` ("KEY must be TEXT, got VALUE")."""
        accepted = self.accept(value)
        if accepted is None:
            raise SettingError(f"{key} must be {self.text}, got {short_repr(value)}", keys=(key,), section=section)
        return accepted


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

    def accept(v: Any) -> Any:
        return v if is_int(v) and (low <= v <= high or v in also) else None
    return Check(accept, text, integer=True)


def real(low: float, high: float, open_low: bool = False) -> Check:
    lo = "(" if open_low else "["
    hi = "inf)" if high == math.inf else f"{high:g}]"
    text = f"a number in {lo}{low:g}, {hi}"

    def accept(v: Any) -> Any:
        x = as_float(v)
        ok = x is not None and math.isfinite(x) and (x > low if open_low else x >= low) and x <= high
        return x if ok else None
    return Check(accept, text)


LINEAR_PREFIX = "lin_"


def rate() -> Check:
    """A learning rate: a number in (0, inf), or rl-zoo3's ``lin_<number>``, linear from that number at
    the start of the run to 0 at its end (:func:`learning_rate_of` makes the schedule)."""
    number = real(0.0, math.inf, open_low=True).accept

    def accept(v: Any) -> Any:
        if isinstance(v, str) and v.strip().startswith(LINEAR_PREFIX):
            return v.strip() if number(v.strip()[len(LINEAR_PREFIX):]) is not None else None
        return number(v)
    text = f"a number in (0, inf), or '{LINEAR_PREFIX}<number>' (linear from the number to 0 over the run)"
    return Check(accept, text)


def learning_rate_of(value: float | str) -> Any:
    """What the algorithm takes for an accepted :func:`rate`: the number, or SB3's ``LinearSchedule`` from
    the number (progress remaining 1) to 0 (progress remaining 0), which is rl-zoo3's ``lin_`` schedule."""
    if isinstance(value, str):
        from stable_baselines3.common.utils import LinearSchedule

        return LinearSchedule(float(value[len(LINEAR_PREFIX):]), 0.0, 1.0)
    return value


def boolean() -> Check:
    return Check(lambda v: v if isinstance(v, bool) else None, "true or false")


def layers() -> Check:
    def accept(v: Any) -> Any:
        if isinstance(v, list) and len(v) <= MAX_LAYERS and all(is_int(u) and 1 <= u <= MAX_WIDTH for u in v):
            return list(v)
        return None
    return Check(accept, f"a list of at most {MAX_LAYERS} layer widths, each in 1..{MAX_WIDTH}")
