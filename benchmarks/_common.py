"""Helpers every benchmark shares: timing, the human-readable table, the JSON line, machine info, and
the declaration of its place in ``python -m benchmarks all``'s report (:class:`Declaration`).

Output convention: a benchmark prints its table (and any notes) to stdout, and the last line of
stdout is exactly one JSON object, written by :func:`emit_json`.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import re
import statistics
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np


def add_timing_arguments(parser: argparse.ArgumentParser, seconds: float = 3.0, repeats: int = 3) -> None:
    """Add ``--seconds`` (wall time per repeat) and ``--repeats`` (median taken over them) to ``parser``."""
    parser.add_argument("--seconds", type=float, default=seconds, help=f"wall time per repeat (default {seconds})")
    parser.add_argument("--repeats", type=int, default=repeats, help=f"repeats, median taken (default {repeats})")


def measure(fn: Callable[[], float], seconds: float, repeats: int, warmup: float | None = None) -> float:
    """Median rate of ``fn`` in units per second.

    Each call of ``fn`` does some work and returns how many units it did (e.g. agent-steps). ``fn`` is
    first called for ``warmup`` seconds untimed (default: a quarter of ``seconds``, at most 1 s), then
    for ``seconds`` of wall time ``repeats`` times; the median of (units done) / (time taken) is returned.

    :param fn: one unit of work; returns the units it did.
    :param seconds: wall time of one repeat (each repeat calls ``fn`` at least once).
    :param repeats: how many repeats the median is taken over.
    :param warmup: untimed seconds before the first repeat.
    """
    if seconds <= 0 or repeats < 1:
        raise ValueError(f"need seconds > 0 and repeats >= 1, got seconds={seconds}, repeats={repeats}")
    _rate(fn, min(seconds / 4, 1.0) if warmup is None else warmup)
    return statistics.median(_rate(fn, seconds) for _ in range(repeats))


def measure_alternating(
    fns: Mapping[str, Callable[[], float]], seconds: float, repeats: int, warmup: float | None = None
) -> dict[str, float]:
    """Median rate (units per second) of each of ``fns``, measured alternately (A B A B ...).

    Like :func:`measure`, but for a comparison in one process: every ``fn`` is warmed up untimed (for
    ``warmup`` seconds, default a quarter of ``seconds``, at most 1 s), then each round times every
    ``fn`` once, in order, for ``seconds``; ``repeats`` rounds, the median per ``fn`` is returned. A
    drift of the machine's speed then hits all of them alike instead of whichever ran last.
    """
    if seconds <= 0 or repeats < 1:
        raise ValueError(f"need seconds > 0 and repeats >= 1, got seconds={seconds}, repeats={repeats}")
    for fn in fns.values():
        _rate(fn, min(seconds / 4, 1.0) if warmup is None else warmup)
    return alternate({name: functools.partial(_rate, fn, seconds) for name, fn in fns.items()}, repeats)


def alternate(runs: Mapping[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """Call every run once per round, in order (A B A B ...), for ``repeats`` rounds; median of each one's results.

    Each run is a whole measurement that returns its own figure (e.g. steps per second of a training
    run); nothing is warmed up here.
    """
    if repeats < 1:
        raise ValueError(f"need repeats >= 1, got {repeats}")
    results: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            results[name].append(run())
    return {name: statistics.median(values) for name, values in results.items()}


def distribution_versions(*names: str) -> dict[str, str]:
    """Installed version of each distribution (``importlib.metadata.version``)."""
    from importlib.metadata import version

    return {name: version(name) for name in names}


def _rate(fn: Callable[[], float], seconds: float) -> float:
    """Units per second of ``fn`` called back to back for at least ``seconds`` (and at least once)."""
    units = 0.0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        units += fn()
        now = time.perf_counter()
        if now >= deadline:
            return units / (now - start)


def print_table(rows: Sequence[Mapping[str, Any]]) -> None:
    """Print ``rows`` (dicts sharing the first row's keys) as an aligned table; None prints as ``-``."""
    if not rows:
        return
    headers = list(rows[0])
    cells = [[_cell(row.get(h)) for h in headers] for row in rows]
    numeric = [all(isinstance(row.get(h), (int, float)) or row.get(h) is None for row in rows) for h in headers]
    widths = [max(len(h), *(len(line[j]) for line in cells)) for j, h in enumerate(headers)]

    def line(values: Sequence[str]) -> str:
        return "  ".join(v.rjust(w) if r else v.ljust(w) for v, w, r in zip(values, widths, numeric)).rstrip()

    print(line(headers))
    print(line(["-" * w for w in widths]))
    for values in cells:
        print(line(values))


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    """``rows`` as a Markdown table (columns: ``columns`` or the first row's keys), cells as in :func:`print_table`.

    Numeric columns are right-aligned; a missing value or None is ``-``.
    """
    if not rows:
        return ""
    headers = list(rows[0]) if columns is None else list(columns)
    numeric = [all(isinstance(row.get(h), (int, float)) or row.get(h) is None for row in rows) for h in headers]
    lines = [
        "| " + " | ".join(headers) + " |",
        "|" + "|".join("---:" if r else "---" for r in numeric) + "|",
    ]
    lines += ["| " + " | ".join(_cell(row.get(h)).replace("|", "\\|") for h in headers) + " |" for row in rows]
    return "\n".join(lines)


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, int):
        return f"{value:,}"
    if isinstance(value, float):
        return f"{value:,.0f}" if abs(value) >= 100 else f"{value:.3g}"
    return str(value)


def emit_json(result: Mapping[str, Any]) -> None:
    """Print ``result`` as one JSON object on one line (the last line of a benchmark's stdout)."""
    sys.stdout.flush()
    print(json.dumps(result, default=_jsonable), flush=True)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def machine_info() -> dict[str, Any]:
    """Where the numbers came from: interpreter, numpy, platform and CPU count."""
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "threads": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
    }


# ------------------------------------------------------------------------------------ declarations
Result = dict[str, Any]  # a benchmark's JSON, as ``run`` returns it


def _applies(result: Result) -> str | None:
    return None


def _no_explanation(result: Result) -> str:
    return ""


@dataclass(frozen=True)
class Target:
    """A headline figure of a benchmark and its target: ``key`` of the benchmark's JSON against ``bound``.

    :param figure: what the figure is, for the report's headline table.
    :param key: the figure's key in the benchmark's JSON.
    :param op: ``">="`` (the figure must reach ``bound``) or ``"<="`` (it must not exceed it).
    :param fmt: ``str.format`` pattern of the figure and of the bound.
    :param applies: why the target does not apply to a result (e.g. measured at another size), or None.
    :param explain: for a missed target, a sentence or two on the figures behind it ("" for none).
    :param load_note: whether the note on a miss adds the load average when the run began.
    """

    figure: str
    key: str
    op: Literal[">=", "<="]
    bound: float
    fmt: str
    applies: Callable[[Result], str | None] = _applies
    explain: Callable[[Result], str] = _no_explanation
    load_note: bool = True

    def value(self, result: Result) -> str:
        """The figure of ``result``, formatted; with more decimals where the format would round a missed
        figure onto its bound (3.995 is "3.995x", not "4.00x", against "at least 4.00x")."""
        shown = self.fmt.format(result[self.key])
        fmt = self.fmt
        while shown == self.fmt.format(self.bound) and not self.met(result):
            match = re.search(r"\.(\d+)f", fmt)
            if match is None or int(match.group(1)) >= 6:
                break
            fmt = fmt[: match.start()] + f".{int(match.group(1)) + 1}f" + fmt[match.end() :]
            shown = fmt.format(result[self.key])
        return shown

    def target(self) -> str:
        """The target in words: ``at least BOUND`` or ``at most BOUND``."""
        return f"{'at least' if self.op == '>=' else 'at most'} {self.fmt.format(self.bound)}"

    def met(self, result: Result) -> bool:
        """Whether the figure of ``result`` meets the target."""
        value = float(result[self.key])
        return value >= self.bound if self.op == ">=" else value <= self.bound


#: renders a benchmark's report section: (its result, every finished benchmark's result by name) -> lines
SectionRenderer = Callable[[Result, Mapping[str, Result]], list[str]]


def _no_headline(result: Result) -> str | None:
    return None


@dataclass(frozen=True)
class Declaration:
    """What ``python -m benchmarks all`` needs to know of a benchmark: a module's ``DECLARATION``.

    :param order: where it runs and appears in the report: benchmarks run in increasing ``order``
        (equal ones in the order of ``BENCHMARKS``).
    :param quick_args: its options under ``all --quick``: tiny timings and budgets, seconds in all.
    :param title: the heading of its report section.
    :param section: renders the section's Markdown lines from its result (and, for a section that
        draws on another benchmark, every finished benchmark's result by name).
    :param targets: its headline figures with a target, rows of the report's headline table in order.
    :param headline: a line under the headline table for a figure without a target, or None.
    """

    order: int
    quick_args: tuple[str, ...]
    title: str
    section: SectionRenderer
    targets: tuple[Target, ...] = ()
    headline: Callable[[Result], str | None] = _no_headline
