"""Reports of a grid: outcome rates per interval of trials, a summary over seeds, Fig. 8 and Fig. 9 plots.

A grid output folder ``DIR`` (written by the runner) holds one folder per run, ``DIR/runs/<run_id>/``,
with ``config.yaml``, ``trials.csv`` and, once the run has finished, ``DONE``. Only finished runs are
read. :func:`write_report` writes, each file atomically:

================================  ============================================================
``intervals.csv``                 :func:`interval_table`: one row per run per interval of trials
``summary.csv``                   :func:`summary_table`: one row per cell, statistics over seeds
``fig8_outcomes.png``             :func:`plot_outcomes`: outcome rates vs trials, a panel per cell
``fig9_accumulated_reward.png``   :func:`plot_accumulated_reward`: accumulated return, cells overlaid
``summary.md``                    :func:`summary_markdown`: the summary as a Markdown table
``scaling.csv``, ``scaling.png``  only with an ``env.n_agents`` axis: success and throughput vs agents
                                  (:mod:`.scaling`)
================================  ============================================================

The files after ``intervals.csv`` are computed from its CSV text as written, read back. So
``write_report(DIR, from_intervals=True)`` rebuilds summary.csv, summary.md and the two figures, with
the same bytes, in a folder that keeps ``intervals.csv`` but not the run folders (``reports/paper/``);
the scaling files need each run's ``run.json`` and are not rebuilt.

A *cell* is one point of the grid without its seed (e.g. ``{variant: pcdqn}``); its runs, one per
seed, are the samples of every statistic below.

Rules behind the numbers
    - *Trials to 90%* of a seed: ``trial_end`` of its first interval with success >= 0.9; a seed that
      never gets there counts as +infinity. The cell's value is the ordinary median over seeds (the
      mean of the two middle values for an even count); if that median is infinite -- it falls on,
      or halfway to, a seed that never reached 90% -- it is left empty (NaN).
    - *IQM* (interquartile mean) of the seeds' final success: ``scipy.stats.trim_mean(x, 0.25)``,
      which drops ``floor(0.25 * n)`` values from each end and averages the rest: the middle two of
      4 seeds, the middle 6 of 10; with fewer than 4 seeds it is the plain mean.
    - *95% bootstrap CI* of that IQM: percentile bootstrap, 10,000 resamples of the seeds with
      replacement, from a numpy Generator with the fixed seed :data:`BOOTSTRAP_SEED` (one fresh
      generator per cell), so a report of the same runs is byte-identical.
    - *Bands in the plots* (:data:`BAND_LABEL`): the t-based 95% confidence interval of the mean over
      seeds, ``mean +- t(0.975, n - 1) * sd / sqrt(n)`` (clipped to [0, 1] for rates); none with one
      seed.
"""

from __future__ import annotations

import io
import math
import os
import tempfile
import textwrap
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy import stats

from sb3_pcdqn.experiments.runner import DONE, TRIAL_COLUMNS, named_error

__all__ = [
    "Run",
    "load_runs",
    "has_finished_runs",
    "interval_table",
    "summary_table",
    "summary_markdown",
    "plot_outcomes",
    "plot_accumulated_reward",
    "read_intervals",
    "write_report",
]

"""The header of a run's ``trials.csv``; one row per trial, trials numbered 0, 1, 2, ... in order."""

RATES = {"success": "arrived", "hit_mine": "hit_mine", "timeout": "timeout", "collision": "collision"}
"""Rate column of the interval table -> the trials.csv count it is made of."""

INTERVAL_COLUMNS = ("interval", "trial_start", "trial_end", *RATES, "mean_team_return", "accumulated_return")
"""Columns of the interval table after ``run_id``, the cell axes and ``seed``."""

SUMMARY_COLUMNS = ("seeds", "trials_to_90", "seeds_at_90", "final_success_iqm", "final_success_iqm_ci_low",
                   "final_success_iqm_ci_high", "final_hit_mine", "final_collision", "final_timeout",
                   "final_team_return")
"""Columns of the summary table after the cell axes."""

SUCCESS_TARGET = 0.9
IQM_PROPORTION = 0.25
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 20_240_617
CI_LEVEL = 0.95
FLOAT_FORMAT = "%.10g"  # CSV floats: deterministic, exact for the rates of any practical interval

SUCCESS_HEADER = "final success, IQM [95% bootstrap CI]"
"""The summary.md header of the final success column: the IQM over seeds, its percentile-bootstrap CI."""
BAND_LABEL = "mean over seeds, 95% t CI"
"""What a line and its band in the plots are (module rules)."""

_RESERVED = {"run_id", "seed", *INTERVAL_COLUMNS, *SUMMARY_COLUMNS}
_TOLERANCE = 1e-9  # success >= 0.9 survives a round trip through the CSV


# --- 1. Runs ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """One finished run of a grid.

    Attributes:
        run_id: the run's folder name under ``DIR/runs``.
        cell: grid axis -> value, seed excluded, in the order of the run's config (e.g. ``{"variant": "pcdqn"}``).
        seed: the run's seed.
        interval: trials per reporting interval (``train.interval`` of the config).
        n_agents: agents per trial (``env.n_agents``); a trial's four outcome counts sum to it.
        trials: ``trials.csv``, columns :data:`TRIAL_COLUMNS`, one row per trial in order.
    """

    run_id: str
    cell: dict[str, Any]
    seed: int
    interval: int
    n_agents: int
    trials: pd.DataFrame


def load_runs(out_dir: str | Path) -> list[Run]:
    """The finished runs (those with a ``DONE`` marker) of the grid folder ``out_dir``.

    Sorted by the cell's values, axis by axis in the cell's key order, then by seed. A value listed in
    the folder's ``grid.yaml`` sorts by its place there (so tables and plots follow the grid file);
    other values sort by value, after those. Every run must have the same cell axes; a malformed
    config or trials.csv raises ``ValueError`` naming the run.
    """
    runs_dir = Path(out_dir) / "runs"
    folders = sorted(p for p in runs_dir.iterdir() if (p / DONE).is_file()) if runs_dir.is_dir() else []
    runs = [_load_run(folder) for folder in folders]
    axes = _common_axes(runs)
    listed = _grid_order(Path(out_dir))

    def position(axis: str, value: Any) -> tuple[int, tuple[int, Any]]:
        values = listed.get(axis, [])
        return (values.index(value), (0, 0)) if value in values else (len(values), _sort_key(value))

    return sorted(runs, key=lambda run: (tuple(position(a, run.cell[a]) for a in axes), run.seed, run.run_id))


def _grid_order(out_dir: Path) -> dict[str, list[Any]]:
    """Axis values in the order the folder's ``grid.yaml`` lists them (empty without one)."""
    path = out_dir / "grid.yaml"
    if not path.is_file():
        return {}
    try:
        grid = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError:
        return {}
    axes = {str(k): list(v) for k, v in (grid.get("grid") or {}).items() if isinstance(v, list)}
    if "variant" not in axes and isinstance(grid.get("variants"), dict):
        axes["variant"] = list(grid["variants"])
    return axes


def _load_run(folder: Path) -> Run:
    config = yaml.safe_load((folder / "config.yaml").read_text())
    try:
        cell = dict(config["cell"] or {})
        seed, interval = int(config["seed"]), int(config["train"]["interval"])
        n_agents = int(config["env"]["n_agents"])
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"{folder}: config.yaml lacks or mistypes {error}") from None
    for axis, value in cell.items():
        if axis in _RESERVED:
            raise ValueError(f"{folder}: cell axis {axis!r} clashes with a report column")
        if value is not None and not isinstance(value, (str, int, float, bool)):
            raise ValueError(f"{folder}: cell axis {axis!r} has a non-scalar value {value!r}")
    if interval < 1 or n_agents < 1:
        raise ValueError(f"{folder}: train.interval and env.n_agents must be >= 1, got {interval}, {n_agents}")

    trials = pd.read_csv(folder / "trials.csv")
    if tuple(trials.columns) != TRIAL_COLUMNS:
        raise ValueError(f"{folder}: trials.csv header is {list(trials.columns)}, expected {list(TRIAL_COLUMNS)}")
    if not np.array_equal(trials["trial"].to_numpy(), np.arange(len(trials))):
        raise ValueError(f"{folder}: trials.csv rows are not trials 0, 1, 2, ... in order")
    agents = trials[["arrived", "hit_mine", "collision", "timeout"]].sum(axis=1).to_numpy()
    if not np.all(agents == n_agents):
        raise ValueError(f"{folder}: a trial's outcome counts do not sum to env.n_agents = {n_agents}")
    return Run(run_id=folder.name, cell=cell, seed=seed, interval=interval, n_agents=n_agents, trials=trials)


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


# --- 3. Summary over seeds -------------------------------------------------------------------------------


def summary_table(intervals: pd.DataFrame) -> pd.DataFrame:
    """One row per cell of an interval table (as :func:`interval_table` makes it, or read from its CSV).

    The cell axes are the columns between ``run_id`` and ``seed``. Columns: the cell axes, then

    =============================  ================================================================
    ``seeds``                      number of runs of the cell
    ``trials_to_90``               median over seeds of the trials to reach 90% success (module rules)
    ``seeds_at_90``                seeds that reached 90% success in some interval
    ``final_success_iqm``          IQM over seeds of the last interval's success
    ``final_success_iqm_ci_low``   95% percentile-bootstrap CI of that IQM, lower bound
    ``final_success_iqm_ci_high``  ... upper bound
    ``final_hit_mine``             mean over seeds of the last interval's hit_mine
    ``final_collision``            mean over seeds of the last interval's collision
    ``final_timeout``              mean over seeds of the last interval's timeout
    ``final_team_return``          mean over seeds of the last interval's mean_team_return
    =============================  ================================================================

    A seed's last interval is its own last complete one. Cells keep their order of first appearance.
    """
    axes = _cell_axes(intervals)
    rows = []
    for cell, frame in _by_cell(intervals, axes):
        ordered = frame.sort_values(["seed", "run_id", "interval"], kind="stable")
        last = ordered.groupby("run_id", sort=False).tail(1)
        reached = ordered[ordered["success"] >= SUCCESS_TARGET - _TOLERANCE].groupby("run_id")["trial_end"].min()
        reach = last["run_id"].map(reached).to_numpy(dtype=float)
        final_success = last["success"].to_numpy(dtype=float)
        low, high = _bootstrap_ci(final_success)
        rows.append({
            **cell,
            "seeds": len(last),
            "trials_to_90": _median_trials(np.where(np.isnan(reach), np.inf, reach)),
            "seeds_at_90": int(np.count_nonzero(~np.isnan(reach))),
            "final_success_iqm": float(stats.trim_mean(final_success, IQM_PROPORTION)),
            "final_success_iqm_ci_low": low,
            "final_success_iqm_ci_high": high,
            "final_hit_mine": float(last["hit_mine"].mean()),
            "final_collision": float(last["collision"].mean()),
            "final_timeout": float(last["timeout"].mean()),
            "final_team_return": float(last["mean_team_return"].mean()),
        })
    return pd.DataFrame(rows, columns=[*axes, *SUMMARY_COLUMNS])


def _cell_axes(intervals: pd.DataFrame) -> list[str]:
    columns = list(intervals.columns)
    return columns[columns.index("run_id") + 1 : columns.index("seed")]


def _by_cell(frame: pd.DataFrame, axes: Sequence[str]) -> Iterator[tuple[dict[str, Any], pd.DataFrame]]:
    """(cell, its rows) per cell, in order of first appearance; a grid without axes is one cell."""
    if not axes:
        if len(frame):
            yield {}, frame
        return
    for key, group in frame.groupby(list(axes), sort=False, dropna=False):
        values = key if isinstance(key, tuple) else (key,)
        yield {axis: _plain(value) for axis, value in zip(axes, values)}, group


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value


def _median_trials(reach: np.ndarray) -> float:
    """Median of the seeds' trials to 90% (+inf = never); NaN when the median is not finite."""
    median = float(np.median(reach))
    return median if math.isfinite(median) else math.nan


def _t_half_width(values: np.ndarray) -> float:
    """Half-width of the t-based 95% CI of the mean of ``values``: ``t(0.975, n-1) * sd / sqrt(n)``; 0 for n < 2."""
    n = len(values)
    if n < 2:
        return 0.0
    return float(stats.t.ppf(1 - (1 - CI_LEVEL) / 2, n - 1) * values.std(ddof=1) / math.sqrt(n))


def _bootstrap_ci(values: np.ndarray) -> tuple[float, float]:
    """95% percentile-bootstrap CI of the IQM of ``values``, resampling them with replacement."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    resamples = values[rng.integers(0, len(values), size=(BOOTSTRAP_RESAMPLES, len(values)))]
    iqms = stats.trim_mean(resamples, IQM_PROPORTION, axis=1)
    tail = 100 * (1 - CI_LEVEL) / 2
    low, high = np.percentile(iqms, [tail, 100 - tail])
    return float(low), float(high)


def summary_markdown(summary: pd.DataFrame) -> str:
    """The summary table (:func:`summary_table`) as a Markdown table, for a README or a paper's notes.

    One row per cell, the cell axes that differ between cells first (all of them for one cell), then
    seeds, trials to 90% (median over seeds; "not reached" when that median is empty) with the number
    of seeds that got there, the IQM of the final success with its 95% percentile-bootstrap CI
    (header :data:`SUCCESS_HEADER`), and the mean final hit-mine, collision and timeout rates, as
    percentages with one decimal.
    """
    axes = list(summary.columns[: list(summary.columns).index("seeds")])
    varying = [a for a in axes if summary[a].nunique(dropna=False) > 1] or axes
    header = [*varying, "seeds", "trials to 90% (seeds there)", SUCCESS_HEADER, "hit mine", "collision", "timeout"]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]

    def pct(value: float) -> str:
        return f"{100 * value:.1f}%"

    for row in summary.to_dict("records"):
        reach = row["trials_to_90"]
        cells = [str(_plain(row[a])) for a in varying] + [
            str(int(row["seeds"])),
            ("not reached" if reach is None or math.isnan(reach) else f"{reach:g}") + f" ({int(row['seeds_at_90'])})",
            f"{pct(row['final_success_iqm'])} [{100 * row['final_success_iqm_ci_low']:.1f}, "
            f"{100 * row['final_success_iqm_ci_high']:.1f}]",
            pct(row["final_hit_mine"]), pct(row["final_collision"]), pct(row["final_timeout"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# --- 4. Plots --------------------------------------------------------------------------------------------

_OUTCOME_STYLE = (  # (rate column, legend label, colour, line style): styles tell the lines apart in grey too
    ("success", "success", "tab:green", "-"),
    ("hit_mine", "hit mine", "tab:red", "--"),
    ("timeout", "timeout", "tab:orange", "-."),
    ("collision", "collision", "tab:blue", ":"),
)
_FONT = 8


def plot_outcomes(intervals: pd.DataFrame, path: str | Path) -> Path:
    """Fig. 8 of the paper: a panel per cell, the four outcome rates vs trials, written to ``path`` as PNG.

    x is the trials completed at an interval's end, y the rate in [0, 1]; each line is the mean over
    seeds with its t-based 95% CI band (module rules).
    """
    cells, shown = _cells_to_plot(intervals)
    ncols = min(3, len(cells))
    nrows = math.ceil(len(cells) / ncols)
    fig = _figure(figsize=(3.5 * ncols, 2.6 * nrows + 0.4))
    grid = fig.subplots(nrows, ncols, squeeze=False)
    panels: list[Axes] = list(grid.flat)
    for ax, (cell, frame) in zip(panels, cells):
        for rate, label, colour, style in _OUTCOME_STYLE:
            x, mean, low, high = _seed_band(frame, rate)
            ax.plot(x, mean, color=colour, linestyle=style, linewidth=1.4, label=label)
            ax.fill_between(x, np.clip(low, 0, 1), np.clip(high, 0, 1), color=colour, alpha=0.2, linewidth=0)
        ax.set_title(textwrap.fill(_cell_label(cell, frame, shown), 44), fontsize=_FONT + 1)  # 3 panels a row
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlim(0, frame["trial_end"].max())
        _style_axes(ax)
    for i, ax in enumerate(panels):
        row, col = divmod(i, ncols)
        if i >= len(cells):
            ax.set_visible(False)
            continue
        if col == 0:
            ax.set_ylabel("rate", fontsize=_FONT + 1)
        if row == nrows - 1 or i + ncols >= len(cells):  # no visible panel below it
            ax.set_xlabel("trials", fontsize=_FONT + 1)
    handles, labels = panels[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=_FONT + 1, frameon=False)
    return _save(fig, path)


def plot_accumulated_reward(intervals: pd.DataFrame, path: str | Path) -> Path:
    """Fig. 9 of the paper: accumulated team return vs trials, a line per cell, written to ``path`` as PNG.

    Each line is the mean over the cell's seeds of ``accumulated_return`` at the interval ends, with
    its t-based 95% CI band (module rules).
    """
    cells, shown = _cells_to_plot(intervals)
    fig = _figure(figsize=(5.0 + (2.2 if len(cells) > 3 else 0.0), 3.4))
    ax = fig.subplots()
    colours = [f"C{i % 10}" for i in range(len(cells))]
    for colour, (cell, frame) in zip(colours, cells):
        x, mean, low, high = _seed_band(frame, "accumulated_return")
        ax.plot(x, mean, color=colour, linewidth=1.4, label=_cell_label(cell, frame, shown))
        ax.fill_between(x, low, high, color=colour, alpha=0.2, linewidth=0)
    ax.axhline(0, color="0.5", linewidth=0.6)
    ax.set_xlim(0, intervals["trial_end"].max())
    ax.set_xlabel("trials", fontsize=_FONT + 1)
    ax.set_ylabel("accumulated team return", fontsize=_FONT + 1)
    ax.set_title(f"accumulated reward ({BAND_LABEL})", fontsize=_FONT + 1)
    _style_axes(ax)
    if len(cells) > 3:  # beside the axes: many lines would hide behind a legend inside them
        fig.legend(*ax.get_legend_handles_labels(), loc="outside right center", fontsize=_FONT, frameon=False)
    else:
        ax.legend(fontsize=_FONT, frameon=False)
    return _save(fig, path)


def _cells_to_plot(intervals: pd.DataFrame) -> tuple[list[tuple[dict[str, Any], pd.DataFrame]], list[str]]:
    """The cells with their rows, and the axes their labels show: those that differ between cells (all if one)."""
    axes = _cell_axes(intervals)
    cells = list(_by_cell(intervals, axes))
    if not cells:
        raise ValueError("no intervals to plot")
    varying = [axis for axis in axes if len({repr(cell[axis]) for cell, _ in cells}) > 1]
    return cells, varying or axes


def _seed_band(frame: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(trial_end, mean, low, high) over seeds of ``column``; low = high = mean where one seed has the point."""
    by_x = frame.groupby("trial_end")[column].agg(["mean", "std", "count"]).sort_index()
    n = by_x["count"].to_numpy(dtype=float)
    mean = by_x["mean"].to_numpy(dtype=float)
    with np.errstate(invalid="ignore"):
        t = stats.t.ppf(1 - (1 - CI_LEVEL) / 2, np.maximum(n - 1, 1))
        half = np.where(n > 1, t * by_x["std"].to_numpy(dtype=float) / np.sqrt(n), 0.0)
    return by_x.index.to_numpy(dtype=float), mean, mean - half, mean + half


def _cell_label(cell: dict[str, Any], frame: pd.DataFrame, shown: Sequence[str]) -> str:
    """``axis=value, ... (n seeds)`` over the axes in ``shown``."""
    name = ", ".join(f"{axis}={cell[axis]:g}" if isinstance(cell[axis], float) else f"{axis}={cell[axis]}"
                     for axis in shown) or "all runs"
    seeds = frame["run_id"].nunique()
    return f"{name} ({seeds} seed{'s' if seeds != 1 else ''})"


def _figure(figsize: tuple[float, float]) -> Figure:
    """A figure on the Agg canvas, outside pyplot: no global state, no display needed."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _style_axes(ax: Axes) -> None:
    ax.tick_params(labelsize=_FONT)
    ax.grid(alpha=0.3, linewidth=0.5)


def _save(fig: Figure, path: str | Path) -> Path:
    fig.savefig(path, format="png", dpi=150)
    return Path(path)


# --- 5. The report ---------------------------------------------------------------------------------------


def write_report(out_dir: str | Path, dest: str | Path | None = None, *,
                 from_intervals: bool = False) -> dict[str, Path]:
    """Write the report of the grid folder ``out_dir`` into ``dest`` (default ``out_dir``); returns the paths.

    Keys: ``intervals`` (intervals.csv), ``summary`` (summary.csv), ``summary_md`` (summary.md),
    ``fig8`` (fig8_outcomes.png), ``fig9`` (fig9_accumulated_reward.png), and for a grid with an
    ``env.n_agents`` axis ``scaling`` (scaling.csv) and ``scaling_plot`` (scaling.png), see
    :mod:`.scaling`. Each file is written to
    a temporary file in its folder and moved into place, so a reader never sees half a file. CSV
    floats use :data:`FLOAT_FORMAT` and empty fields for NaN; two reports of the same runs give the same bytes.

    With ``from_intervals`` the report is rebuilt from ``out_dir/intervals.csv`` alone (:func:`read_intervals`),
    whatever run folders there are: it writes summary.csv, summary.md, fig8 and fig9, the same bytes as
    the report of the runs that wrote that intervals.csv, and leaves intervals.csv and any scaling
    files as they are (those need each run's ``run.json``).

    Raises ``ValueError`` when ``out_dir`` has no finished runs, or none with a complete interval; with
    ``from_intervals``, when its intervals.csv is missing or malformed.
    """
    out_dir = Path(out_dir)
    if from_intervals:
        text = None
        intervals = read_intervals(out_dir / "intervals.csv")
    else:
        runs = load_runs(out_dir)
        if not runs:
            raise ValueError(f"no finished runs in {out_dir}")
        table = interval_table(runs)
        if table.empty:
            raise ValueError(f"no complete interval of trials in the finished runs of {out_dir}")
        text = table.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
        intervals = pd.read_csv(io.StringIO(text))  # as read back from the file: see the module doc
    summary = summary_table(intervals)

    folder = Path(dest) if dest is not None else out_dir
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"intervals": folder / "intervals.csv"} if text is not None else {}
    paths.update(summary=folder / "summary.csv", summary_md=folder / "summary.md",
                 fig8=folder / "fig8_outcomes.png", fig9=folder / "fig9_accumulated_reward.png")
    if text is not None:
        _write_atomic(paths["intervals"], lambda tmp: tmp.write_text(text, encoding="utf-8"))
    _write_atomic(paths["summary"], lambda tmp: _write_csv(summary, tmp))
    _write_atomic(paths["summary_md"], lambda tmp: tmp.write_text(summary_markdown(summary)))
    _write_atomic(paths["fig8"], lambda tmp: plot_outcomes(intervals, tmp))
    _write_atomic(paths["fig9"], lambda tmp: plot_accumulated_reward(intervals, tmp))
    from sb3_pcdqn.experiments import scaling  # it draws with this module's helpers

    if not from_intervals and scaling.has_scaling_axis(intervals):
        scaled = scaling.scaling_table(out_dir, intervals)
        paths["scaling"], paths["scaling_plot"] = folder / "scaling.csv", folder / "scaling.png"
        _write_atomic(paths["scaling"], lambda tmp: _write_csv(scaled, tmp))
        _write_atomic(paths["scaling_plot"], lambda tmp: scaling.plot_scaling(scaled, tmp))
    return paths


def has_finished_runs(out_dir: str | Path) -> bool:
    """Whether the grid folder ``out_dir`` has a finished run (a ``runs/<run_id>/DONE`` marker), without reading any."""
    runs_dir = Path(out_dir) / "runs"
    return runs_dir.is_dir() and any((p / DONE).is_file() for p in runs_dir.iterdir())


def read_intervals(path: str | Path) -> pd.DataFrame:
    """The interval table in the CSV file ``path``, as :func:`write_report` writes it, checked.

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
    axes = _cell_axes(frame)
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


def _write_csv(frame: pd.DataFrame, path: Path) -> None:
    frame.to_csv(path, index=False, float_format=FLOAT_FORMAT, lineterminator="\n")


def _write_atomic(path: Path, write: Callable[[Path], object]) -> None:
    """Run ``write`` on a temporary file beside ``path``, then move it onto ``path`` (os.replace)."""
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        tmp.chmod(0o644)
        os.replace(tmp, path)
    except BaseException as err:
        tmp.unlink(missing_ok=True)
        raise named_error(err, path) from None
