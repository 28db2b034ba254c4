"""How a grid's results and training cost grow with the number of agents: ``scaling.csv``, ``scaling.png``.

:func:`~sb3_pcdqn.experiments.reports.report.write_report` adds these two files when the grid has an
``env.n_agents`` axis with more than one value (``grids/scale.yaml``). A *line* is one combination of
the other cell axes (e.g. ``variant=field32, env.pheromone=True``); its points are its cells, one per
number of agents.

Columns of ``scaling.csv`` after the cell axes (statistics over the cell's seeds):

====================================  ==========================================================
``seeds``                             runs of the cell
``final_success_mean``                mean of the seeds' last-interval success (not the IQM of
                                      ``summary.csv``'s ``final_success_iqm``)
``final_success_mean_ci_half_width``  half-width of the t-based 95% CI of that mean,
                                      ``t(0.975, n-1) * sd / sqrt(n)`` (0 for 1 seed)
``wall_time_s``                       mean training wall time of a run (``run.json``), learning
                                      included
``agent_steps_per_s``                 mean of ``timesteps / wall_time_s``: agent slots stepped per
                                      second of training
``steps_per_s``                       ``agent_steps_per_s / (n_worlds * n_agents)``: VecEnv steps
                                      (one gradient step each with the default ``train_freq=1``)
                                      per second
``us_per_agent_step``                 ``1e6 / agent_steps_per_s``
====================================  ==========================================================

Wall times come from the machine that ran the grid, with as many runs at once as ``--jobs``: compare
them within one report, not across machines.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_pcdqn.experiments.folders.run_folder import run_timing
from sb3_pcdqn.experiments.reports.figures import BAND_LABEL, agg_figure, save_figure, style_axes
from sb3_pcdqn.experiments.reports.intervals import cell_axes, plain
from sb3_pcdqn.experiments.reports.stats import t_half_width

AXIS = "env.n_agents"
SCALING_COLUMNS = ("seeds", "final_success_mean", "final_success_mean_ci_half_width", "wall_time_s",
                   "agent_steps_per_s", "steps_per_s", "us_per_agent_step")


def has_scaling_axis(intervals: pd.DataFrame) -> bool:
    """Whether the interval table has an ``env.n_agents`` cell axis with more than one value."""
    return AXIS in cell_axes(intervals) and intervals[AXIS].nunique() > 1


def scaling_table(out_dir: str | Path, intervals: pd.DataFrame) -> pd.DataFrame:
    """One row per cell of ``intervals`` (the grid folder ``out_dir``'s interval table); see the module doc.

    Raises ``ValueError`` naming the run when a run's ``run.json`` is missing or lacks its timing.
    """
    runs_dir = Path(out_dir) / "runs"
    axes = cell_axes(intervals)
    last = intervals.groupby("run_id", sort=False).tail(1)
    rows = []
    for key, frame in last.groupby(axes, sort=False, dropna=False):
        values = key if isinstance(key, tuple) else (key,)
        cell = {axis: plain(value) for axis, value in zip(axes, values)}
        success = frame["success"].to_numpy(dtype=float)
        timing = np.array([run_timing(runs_dir / run_id) for run_id in frame["run_id"]])  # (seeds, 3)
        wall, agent_steps = timing[:, 0], timing[:, 1] / timing[:, 0]
        slots = timing[:, 2]
        mean_rate = float(agent_steps.mean())
        rows.append({
            **cell,
            "seeds": len(frame),
            "final_success_mean": float(success.mean()),
            "final_success_mean_ci_half_width": t_half_width(success),
            "wall_time_s": float(wall.mean()),
            "agent_steps_per_s": mean_rate,
            "steps_per_s": float((agent_steps / slots).mean()),
            "us_per_agent_step": 1e6 / mean_rate,
        })
    return pd.DataFrame(rows, columns=[*axes, *SCALING_COLUMNS])


def plot_scaling(table: pd.DataFrame, path: str | Path) -> Path:
    """Two panels against the number of agents (log2 x axis): final success, the mean over seeds with
    its t-based 95% CI as error bars, and training throughput in agent-steps/s (log y axis); a line
    per combination of the other axes. Saved atomically to ``path`` as PNG (:func:`~.figures.save_figure`);
    returns ``path`` as a Path."""
    others = [c for c in table.columns[: list(table.columns).index("seeds")] if c != AXIS]
    varying = [a for a in others if table[a].nunique(dropna=False) > 1] or others
    fig = agg_figure(figsize=(8.4, 3.6))
    left, right = fig.subplots(1, 2)
    groups: Sequence[tuple[Any, pd.DataFrame]] = list(table.groupby(others, sort=False, dropna=False)) if others \
        else [((), table)]
    styles = ["-", "--", "-.", ":"]
    for i, (key, frame) in enumerate(groups):
        values = key if isinstance(key, tuple) else (key,)
        cell = dict(zip(others, values))
        label = ", ".join(f"{a}={cell[a]}" for a in varying) or "all runs"
        frame = frame.sort_values(AXIS)
        x = frame[AXIS].to_numpy(dtype=float)
        colour, style = f"C{i % 10}", styles[(i // 10) % len(styles)]
        if "env.pheromone" in cell and len(groups) > 1:
            style = "-" if cell["env.pheromone"] else "--"
        left.errorbar(x, frame["final_success_mean"], yerr=frame["final_success_mean_ci_half_width"], color=colour,
                      linestyle=style, marker="o", markersize=3, linewidth=1.2, capsize=2, label=label)
        right.plot(x, frame["agent_steps_per_s"], color=colour, linestyle=style, marker="o", markersize=3,
                   linewidth=1.2, label=label)
    for ax in (left, right):
        ax.set_xscale("log", base=2)
        ax.set_xticks(sorted(table[AXIS].unique()), [str(v) for v in sorted(table[AXIS].unique())])
        ax.set_xlabel("agents", fontsize=9)
        style_axes(ax)
    left.set_ylim(-0.02, 1.02)
    left.set_ylabel(f"final success ({BAND_LABEL})", fontsize=9)
    right.set_yscale("log")
    right.set_ylabel("training agent-steps / s", fontsize=9)
    handles, labels = left.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=7, frameon=False)
    return save_figure(fig, path)
