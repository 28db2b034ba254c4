"""The interval table of a grid: outcome rates per interval of trials, one row per run per interval.

A grid output folder ``DIR`` (written by the runner) holds one folder per run, ``DIR/runs/<run_id>/``,
with ``config.yaml``, ``trials.csv`` and, once the run has finished, ``DONE``. :func:`load_runs` reads
the finished runs, :func:`interval_table` cuts each into intervals of trials, and :func:`csv_text` is
the CSV text a report writes as ``intervals.csv`` (and every other report table);
:func:`read_intervals` reads such a file back, checked. Every table a report makes (:mod:`.report`,
:mod:`.scaling`, :mod:`.compare`) is computed from this one, as read back from its CSV text.

A *cell* is one point of the grid without its seed (e.g. ``{variant: pcdqn}``): the columns of the
interval table between ``run_id`` and ``seed`` (:func:`cell_axes`); :func:`by_cell` groups the rows
by cell, and its runs, one per seed, are the samples of every statistic over seeds (:mod:`.stats`).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_pcdqn.experiments.folders.run_folder import Run, done_folders, read_grid_file, read_run

__all__ = [
    "RATES",
    "INTERVAL_COLUMNS",
    "SUMMARY_COLUMNS",
    "FLOAT_FORMAT",
    "Run",
    "load_runs",
    "interval_table",
    "read_intervals",
    "csv_text",
    "cell_axes",
    "by_cell",
    "plain",
]

RATES = {"success": "arrived", "hit_mine": "hit_mine", "timeout": "timeout", "collision": "collision"}
"""Rate column of the interval table -> the trials.csv count it is made of."""

INTERVAL_COLUMNS = ("interval", "trial_start", "trial_end", *RATES, "mean_team_return", "accumulated_return")
"""Columns of the interval table after ``run_id``, the cell axes and ``seed``."""

SUMMARY_COLUMNS = ("seeds", "trials_to_90", "seeds_at_90", "final_success_iqm", "final_success_iqm_ci_low",
                   "final_success_iqm_ci_high", "final_hit_mine", "final_collision", "final_timeout",
                   "final_team_return", "final_success_vs_planner", "final_success_vs_scripted")
"""Columns of the summary table (:func:`~sb3_pcdqn.experiments.reports.report.summary_table`) after the cell axes.

Defined here because no cell axis may take one of these names (nor an interval column's): the
summary puts the cell axes beside them."""

FLOAT_FORMAT = "%.10g"  # CSV floats: deterministic, exact for the rates of any practical interval

_RESERVED = {"run_id", "seed", *INTERVAL_COLUMNS, *SUMMARY_COLUMNS}


# --- 1. Runs ---------------------------------------------------------------------------------------------


def load_runs(out_dir: str | Path) -> list[Run]:
    """The finished runs (those with a ``DONE`` marker) of the grid folder ``out_dir``.

    Sorted by the cell's values, axis by axis in the cell's key order, then by seed. A value listed in
    the folder's ``grid.yaml`` sorts by its place there (so tables and plots follow the grid file);
    other values sort by value, after those. Every run must have the same cell axes; a malformed
    config or trials.csv raises ``ValueError`` naming the run.
    """
    runs = [_load_run(folder) for folder in done_folders(out_dir)]
    axes = _common_axes(runs)
    listed = _grid_order(Path(out_dir))

    def position(axis: str, value: Any) -> tuple[int, tuple[int, Any]]:
        values = listed.get(axis, [])
        return (values.index(value), (0, 0)) if value in values else (len(values), _sort_key(value))

    return sorted(runs, key=lambda run: (tuple(position(a, run.cell[a]) for a in axes), run.seed, run.run_id))


def _grid_order(out_dir: Path) -> dict[str, list[Any]]:
    """Axis values in the order the folder's ``grid.yaml`` lists them (empty without one)."""
    grid = read_grid_file(out_dir)
    axes = {str(k): list(v) for k, v in (grid.get("grid") or {}).items() if isinstance(v, list)}
    if "variant" not in axes and isinstance(grid.get("variants"), dict):
        axes["variant"] = list(grid["variants"])
    return axes


def _load_run(folder: Path) -> Run:
    run = read_run(folder)
    for axis in run.cell:
        if axis in _RESERVED:
            raise ValueError(f"{folder}: cell axis {axis!r} clashes with a report column")
    return run


def _common_axes(runs: Sequence[Run]) -> list[str]:
    """The cell axes shared by every run, in the first run's order."""
    if not runs:
        return []
    axes = list(runs[0].cell)
    for run in runs:
        if set(run.cell) != set(axes):
            raise ValueError(f"run {run.run_id} has cell axes {sorted(run.cell)}, run {runs[0].run_id} {sorted(axes)}")
    return axes


def _sort_key(value: Any) -> tuple[int, Any]:
    """Orders None, then numbers by value, then strings, so that mixed axis values still sort."""
    if value is None:
        return (0, 0)
    if isinstance(value, (bool, int, float)):
        return (1, float(value))
    return (2, str(value))


# --- 2. Intervals ----------------------------------------------------------------------------------------


def interval_table(runs: Sequence[Run]) -> pd.DataFrame:
    """One row per run per complete interval of ``run.interval`` consecutive trials.

    Columns: ``run_id``, one column per cell axis (named as in the cell), ``seed``, then

    ======================  ========================================================================
    ``interval``            0-based index of the interval
    ``trial_start``         index of its first trial, ``interval * size``
    ``trial_end``           trials completed at its end, ``(interval + 1) * size``
    ``success``             agents arrived / (size * n_agents), over the interval's trials
    ``hit_mine``            agents that hit a mine / (size * n_agents)
    ``timeout``             agents timed out / (size * n_agents)
    ``collision``           agents collided / (size * n_agents)
    ``mean_team_return``    mean of the trials' ``team_return``
    ``accumulated_return``  sum of ``team_return`` from trial 0 to trial ``trial_end - 1``
    ======================  ========================================================================

    A last, partial interval is dropped. Rows follow the order of ``runs``, then the interval.
    """
    axes = _common_axes(runs)
    columns = ["run_id", *axes, "seed", *INTERVAL_COLUMNS]
    frames = [frame for frame in (_run_intervals(run, axes) for run in runs) if len(frame)]
    if not frames:
        return pd.DataFrame(columns=columns)
    return pd.concat(frames, ignore_index=True)[columns]


def _run_intervals(run: Run, axes: Sequence[str]) -> pd.DataFrame:
    size = run.interval
    n = len(run.trials) // size
    index = np.arange(n)
    trial_end = (index + 1) * size

    def by_interval(column: str) -> np.ndarray:  # shape (n, size): the interval's trials in a row
        return run.trials[column].to_numpy(dtype=float)[: n * size].reshape(n, size)

    data: dict[str, Any] = {"run_id": [run.run_id] * n, **{a: [run.cell[a]] * n for a in axes}, "seed": [run.seed] * n}
    data.update(interval=index, trial_start=index * size, trial_end=trial_end)
    for rate, count in RATES.items():
        data[rate] = by_interval(count).sum(axis=1) / (size * run.n_agents)
    data["mean_team_return"] = by_interval("team_return").mean(axis=1)
    data["accumulated_return"] = np.cumsum(run.trials["team_return"].to_numpy(dtype=float))[trial_end - 1]
    return pd.DataFrame(data)


def read_intervals(path: str | Path) -> pd.DataFrame:
    """The interval table in the CSV file ``path``, as a report writes it (:func:`csv_text`), checked.

    The header must be ``run_id``, the cell axes, ``seed``, then :data:`INTERVAL_COLUMNS`; ``seed`` and
    those columns must be numbers in every row, and each ``run_id`` one cell and seed. Raises a one-line
    ``ValueError`` naming ``path`` when the file is missing, unreadable, empty or malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file (a report rebuilt from intervals needs it)")
    try:
        frame = pd.read_csv(path)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as error:
        reason = " ".join(str(error).split()) or type(error).__name__
        raise ValueError(f"{path}: not a readable CSV file ({reason})") from None
    columns = [str(c) for c in frame.columns]
    expected = f"run_id, the cell axes, seed, {', '.join(INTERVAL_COLUMNS)}"
    if columns[:1] != ["run_id"] or "seed" not in columns or \
            tuple(columns[columns.index("seed") + 1 :]) != INTERVAL_COLUMNS:
        raise ValueError(f"{path}: header is {', '.join(columns)}; expected {expected}")
    axes = cell_axes(frame)
    clash = sorted(set(axes) & _RESERVED)
    if clash:
        raise ValueError(f"{path}: cell axes {', '.join(clash)} clash with report columns")
    if frame.empty:
        raise ValueError(f"{path}: no intervals, only a header")
    for column in ("run_id", "seed", *INTERVAL_COLUMNS):
        values = frame[column]
        if values.isna().any() or (column != "run_id" and not pd.api.types.is_numeric_dtype(values)):
            raise ValueError(f"{path}: column {column} has empty or non-numeric values")
    if (frame.groupby("run_id")[[*axes, "seed"]].nunique(dropna=False).to_numpy() > 1).any():
        raise ValueError(f"{path}: a run_id has rows of more than one cell or seed")
    return frame


def csv_text(frame: pd.DataFrame) -> str:
    """``frame`` as the CSV text of a report table: no index, floats as :data:`FLOAT_FORMAT`, NaN as an empty
    field, lines ending in a bare newline; the same table gives the same text."""
    return frame.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n")


# --- 3. Cells --------------------------------------------------------------------------------------------


def cell_axes(intervals: pd.DataFrame) -> list[str]:
    """The cell axes of an interval table (or one that starts like it): the columns between ``run_id`` and ``seed``."""
    columns = list(intervals.columns)
    return columns[columns.index("run_id") + 1 : columns.index("seed")]


def by_cell(frame: pd.DataFrame, axes: Sequence[str]) -> Iterator[tuple[dict[str, Any], pd.DataFrame]]:
    """(cell, its rows) per cell, in order of first appearance; a grid without axes is one cell."""
    if not axes:
        if len(frame):
            yield {}, frame
        return
    for key, group in frame.groupby(list(axes), sort=False, dropna=False):
        values = key if isinstance(key, tuple) else (key,)
        yield {axis: plain(value) for axis, value in zip(axes, values)}, group


def plain(value: Any) -> Any:
    """``value`` as a Python scalar (a numpy scalar's ``item()``), for cell dicts and labels."""
    return value.item() if isinstance(value, np.generic) else value
