"""Reports of a grid: outcome rates per interval of trials, a summary over seeds, Fig. 8 and Fig. 9 plots.

A grid output folder ``DIR`` (written by the runner) holds one folder per run, ``DIR/runs/<run_id>/``,
with ``config.yaml``, ``trials.csv`` and, once the run has finished, ``DONE``. Only finished runs are
read (:func:`~.intervals.load_runs`). :func:`write_report` writes, each file atomically:

================================  ============================================================
``intervals.csv``                 :func:`~.intervals.interval_table`: one row per run per interval
                                  of trials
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
seed, are the samples of every statistic below (computed by :mod:`.stats`).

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
    - *Bands in the plots* (:data:`~.figures.BAND_LABEL`): the t-based 95% confidence interval of the
      mean over seeds, ``mean +- t(0.975, n - 1) * sd / sqrt(n)`` (clipped to [0, 1] for rates); none
      with one seed.
"""

from __future__ import annotations

import io
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from scipy import stats

from sb3_pcdqn.experiments.folders.files import write_atomic
from sb3_pcdqn.experiments.folders.run_folder import DONE
from sb3_pcdqn.experiments.reports import scaling
from sb3_pcdqn.experiments.reports.ceiling import REFERENCES, References, reference_layouts, reference_shares
from sb3_pcdqn.experiments.reports.figures import BAND_LABEL, FONT, agg_figure, save_figure, style_axes
from sb3_pcdqn.experiments.reports.intervals import (
    SUMMARY_COLUMNS,
    by_cell,
    cell_axes,
    csv_text,
    interval_table,
    load_runs,
    plain,
    read_intervals,
)
from sb3_pcdqn.experiments.reports.stats import CI_LEVEL, iqm, iqm_bootstrap_ci, median_trials

__all__ = [
    "has_finished_runs",
    "summary_table",
    "summary_markdown",
    "plot_outcomes",
    "plot_accumulated_reward",
    "write_report",
]

SUCCESS_TARGET = 0.9
BOOTSTRAP_SEED = 20_240_617
"""The seed of the generator behind each cell's bootstrap CI of the IQM (:func:`summary_table`)."""

SUCCESS_HEADER = "final success, IQM [95% bootstrap CI]"
"""The summary.md header of the final success column: the IQM over seeds, its percentile-bootstrap CI."""

_TOLERANCE = 1e-9  # success >= 0.9 survives a round trip through the CSV


# --- 1. Summary over seeds -------------------------------------------------------------------------------


def summary_table(intervals: pd.DataFrame, references: References | None = None) -> pd.DataFrame:
    """One row per cell of an interval table (as :func:`~.intervals.interval_table` makes it, or read from its CSV).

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
    ``final_success_vs_planner``   the cell's last-interval success as a share of the planner's on the
                                   same layouts (empty without a planner cell that matches)
    ``final_success_vs_scripted``  ... of the scripted policy's, on the same layouts and observation
                                   (empty without a scripted cell that matches)
    =============================  ================================================================

    A seed's last interval is its own last complete one. Cells keep their order of first appearance.

    ``references`` maps each reference learner (planner, scripted) to its variants and every variant's
    matching key (:func:`~.ceiling.reference_layouts`); the reference cell that matches a cell has the same
    values on every other axis and a variant with the same key, and the seeds in common are the layouts
    compared: the share is the cell's mean final success over those seeds divided by the reference's (the
    same trials of the same worlds, since a trial's layout depends on the seed, the world and the trial's
    number only).
    """
    axes = cell_axes(intervals)
    rows = []
    finals: list[dict[int, float]] = []
    for cell, frame in by_cell(intervals, axes):
        ordered = frame.sort_values(["seed", "run_id", "interval"], kind="stable")
        last = ordered.groupby("run_id", sort=False).tail(1)
        reached = ordered[ordered["success"] >= SUCCESS_TARGET - _TOLERANCE].groupby("run_id")["trial_end"].min()
        reach = last["run_id"].map(reached).to_numpy(dtype=float)
        final_success = last["success"].to_numpy(dtype=float)
        low, high = iqm_bootstrap_ci(final_success, seed=BOOTSTRAP_SEED)
        rows.append({
            **cell,
            "seeds": len(last),
            "trials_to_90": median_trials(np.where(np.isnan(reach), np.inf, reach)),
            "seeds_at_90": int(np.count_nonzero(~np.isnan(reach))),
            "final_success_iqm": iqm(final_success),
            "final_success_iqm_ci_low": low,
            "final_success_iqm_ci_high": high,
            "final_hit_mine": float(last["hit_mine"].mean()),
            "final_collision": float(last["collision"].mean()),
            "final_timeout": float(last["timeout"].mean()),
            "final_team_return": float(last["mean_team_return"].mean()),
            **{column: math.nan for column in REFERENCES.values()},
        })
        finals.append(dict(zip(last["seed"].astype(int).tolist(), final_success.tolist())))
    if references and "variant" in axes:
        reference_shares(rows, finals, axes, references)
    return pd.DataFrame(rows, columns=[*axes, *SUMMARY_COLUMNS])


def summary_markdown(summary: pd.DataFrame) -> str:
    """The summary table (:func:`summary_table`) as a Markdown table, for a README or a paper's notes.

    One row per cell, the cell axes that differ between cells first (all of them for one cell), then
    seeds, trials to 90% (median over seeds; "not reached" when that median is empty) with the number
    of seeds that got there, the IQM of the final success with its 95% percentile-bootstrap CI
    (header :data:`SUCCESS_HEADER`), and the mean final hit-mine, collision and timeout rates, as
    percentages with one decimal; with a planner (scripted) cell in the grid, the final success as a share of
    the planner's (the scripted policy's) on the same layouts.
    """
    axes = list(summary.columns[: list(summary.columns).index("seeds")])
    varying = [a for a in axes if summary[a].nunique(dropna=False) > 1] or axes
    shown = [(column, f"of the {learner if learner == 'planner' else 'scripted policy'}'s success")
             for learner, column in REFERENCES.items()
             if column in summary and bool(summary[column].notna().any())]
    header = [*varying, "seeds", "trials to 90% (seeds there)", SUCCESS_HEADER, "hit mine", "collision", "timeout"]
    header += [title for _, title in shown]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]

    def pct(value: float) -> str:
        return f"{100 * value:.1f}%"

    for row in summary.to_dict("records"):
        reach = row["trials_to_90"]
        cells = [str(plain(row[a])) for a in varying] + [
            str(int(row["seeds"])),
            ("not reached" if reach is None or math.isnan(reach) else f"{reach:g}") + f" ({int(row['seeds_at_90'])})",
            f"{pct(row['final_success_iqm'])} [{100 * row['final_success_iqm_ci_low']:.1f}, "
            f"{100 * row['final_success_iqm_ci_high']:.1f}]",
            pct(row["final_hit_mine"]), pct(row["final_collision"]), pct(row["final_timeout"]),
        ]
        for column, _ in shown:
            share = row[column]
            cells.append("-" if share is None or math.isnan(share) else pct(share))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# --- 2. Plots --------------------------------------------------------------------------------------------

_OUTCOME_STYLE = (  # (rate column, legend label, colour, line style): styles tell the lines apart in grey too
    ("success", "success", "tab:green", "-"),
    ("hit_mine", "hit mine", "tab:red", "--"),
    ("timeout", "timeout", "tab:orange", "-."),
    ("collision", "collision", "tab:blue", ":"),
)


def plot_outcomes(intervals: pd.DataFrame, path: str | Path) -> Path:
    """Fig. 8 of the paper: a panel per cell, the four outcome rates vs trials, saved to ``path`` as PNG.

    x is the trials completed at an interval's end, y the rate in [0, 1]; each line is the mean over
    seeds with its t-based 95% CI band (module rules). The file is written atomically
    (:func:`~.figures.save_figure`); returns ``path`` as a Path.
    """
    cells, shown = _cells_to_plot(intervals)
    ncols = min(3, len(cells))
    nrows = math.ceil(len(cells) / ncols)
    fig = agg_figure(figsize=(3.5 * ncols, 2.6 * nrows + 0.4))
    grid = fig.subplots(nrows, ncols, squeeze=False)
    panels: list[Axes] = list(grid.flat)
    for ax, (cell, frame) in zip(panels, cells):
        for rate, label, colour, style in _OUTCOME_STYLE:
            x, mean, low, high = _seed_band(frame, rate)
            ax.plot(x, mean, color=colour, linestyle=style, linewidth=1.4, label=label)
            ax.fill_between(x, np.clip(low, 0, 1), np.clip(high, 0, 1), color=colour, alpha=0.2, linewidth=0)
        ax.set_title(textwrap.fill(_cell_label(cell, frame, shown), 44), fontsize=FONT + 1)  # 3 panels a row
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlim(0, frame["trial_end"].max())
        style_axes(ax)
    for i, ax in enumerate(panels):
        row, col = divmod(i, ncols)
        if i >= len(cells):
            ax.set_visible(False)
            continue
        if col == 0:
            ax.set_ylabel("rate", fontsize=FONT + 1)
        if row == nrows - 1 or i + ncols >= len(cells):  # no visible panel below it
            ax.set_xlabel("trials", fontsize=FONT + 1)
    handles, labels = panels[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=FONT + 1, frameon=False)
    return save_figure(fig, path)


def plot_accumulated_reward(intervals: pd.DataFrame, path: str | Path) -> Path:
    """Fig. 9 of the paper: accumulated team return vs trials, a line per cell, saved to ``path`` as PNG.

    Each line is the mean over the cell's seeds of ``accumulated_return`` at the interval ends, with
    its t-based 95% CI band (module rules). The file is written atomically (:func:`~.figures.save_figure`);
    returns ``path`` as a Path.
    """
    cells, shown = _cells_to_plot(intervals)
    fig = agg_figure(figsize=(5.0 + (2.2 if len(cells) > 3 else 0.0), 3.4))
    ax = fig.subplots()
    colours = [f"C{i % 10}" for i in range(len(cells))]
    for colour, (cell, frame) in zip(colours, cells):
        x, mean, low, high = _seed_band(frame, "accumulated_return")
        ax.plot(x, mean, color=colour, linewidth=1.4, label=_cell_label(cell, frame, shown))
        ax.fill_between(x, low, high, color=colour, alpha=0.2, linewidth=0)
    ax.axhline(0, color="0.5", linewidth=0.6)
    ax.set_xlim(0, intervals["trial_end"].max())
    ax.set_xlabel("trials", fontsize=FONT + 1)
    ax.set_ylabel("accumulated team return", fontsize=FONT + 1)
    ax.set_title(f"accumulated reward ({BAND_LABEL})", fontsize=FONT + 1)
    style_axes(ax)
    if len(cells) > 3:  # beside the axes: many lines would hide behind a legend inside them
        fig.legend(*ax.get_legend_handles_labels(), loc="outside right center", fontsize=FONT, frameon=False)
    else:
        ax.legend(fontsize=FONT, frameon=False)
    return save_figure(fig, path)


def _cells_to_plot(intervals: pd.DataFrame) -> tuple[list[tuple[dict[str, Any], pd.DataFrame]], list[str]]:
    """The cells with their rows, and the axes their labels show: those that differ between cells (all if one)."""
    axes = cell_axes(intervals)
    cells = list(by_cell(intervals, axes))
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


# --- 3. The report ---------------------------------------------------------------------------------------


def write_report(out_dir: str | Path, dest: str | Path | None = None, *,
                 from_intervals: bool = False) -> dict[str, Path]:
    """Write the report of the grid folder ``out_dir`` into ``dest`` (default ``out_dir``); returns the paths.

    Keys: ``intervals`` (intervals.csv), ``summary`` (summary.csv), ``summary_md`` (summary.md),
    ``fig8`` (fig8_outcomes.png), ``fig9`` (fig9_accumulated_reward.png), and for a grid with an
    ``env.n_agents`` axis ``scaling`` (scaling.csv) and ``scaling_plot`` (scaling.png), see
    :mod:`.scaling`. Each file is written to a temporary file in its folder and moved into place
    (:func:`~sb3_pcdqn.experiments.folders.files.write_atomic`), so a reader never sees half a file. CSV
    floats use :data:`~.intervals.FLOAT_FORMAT` and empty fields for NaN (:func:`~.intervals.csv_text`);
    two reports of the same runs give the same bytes.

    With ``from_intervals`` the report is rebuilt from ``out_dir/intervals.csv`` alone
    (:func:`~.intervals.read_intervals`),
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
        text = csv_text(table)
        intervals = pd.read_csv(io.StringIO(text))  # as read back from the file: see the module doc
    summary = summary_table(intervals, reference_layouts(out_dir))

    folder = Path(dest) if dest is not None else out_dir
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"intervals": folder / "intervals.csv"} if text is not None else {}
    paths.update(summary=folder / "summary.csv", summary_md=folder / "summary.md",
                 fig8=folder / "fig8_outcomes.png", fig9=folder / "fig9_accumulated_reward.png")
    if text is not None:
        write_atomic(paths["intervals"], text)
    write_atomic(paths["summary"], csv_text(summary))
    write_atomic(paths["summary_md"], summary_markdown(summary))
    plot_outcomes(intervals, paths["fig8"])
    plot_accumulated_reward(intervals, paths["fig9"])
    if not from_intervals and scaling.has_scaling_axis(intervals):
        scaled = scaling.scaling_table(out_dir, intervals)
        paths["scaling"], paths["scaling_plot"] = folder / "scaling.csv", folder / "scaling.png"
        write_atomic(paths["scaling"], csv_text(scaled))
        scaling.plot_scaling(scaled, paths["scaling_plot"])
    return paths


def has_finished_runs(out_dir: str | Path) -> bool:
    """Whether the grid folder ``out_dir`` has a finished run (a ``runs/<run_id>/DONE`` marker), without reading any."""
    runs_dir = Path(out_dir) / "runs"
    return runs_dir.is_dir() and any((p / DONE).is_file() for p in runs_dir.iterdir())
