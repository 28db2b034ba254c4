"""Compare cells of one or several grid reports against a reference cell: ``sb3-pcdqn compare``.

A cell is named ``DIR:VARIANT``: the grid output folder ``DIR`` (its ``intervals.csv``, written by
``grid`` or ``report``) and a value of its ``variant`` axis; ``DIR`` alone names a folder's only
cell. The first cell named is the reference. Per cell, over its seeds:

==================================  ================================================================
``seeds``                           runs of the cell
``final_success_mean``              mean of the seeds' last-interval success
``final_success_mean_ci_low/high``  its t-based 95% CI, ``mean +- t(0.975, n-1) * sd / sqrt(n)``,
                                    clipped to [0, 1]
``diff_mean``                       ``final_success_mean`` minus the reference's (0 for the
                                    reference)
``diff_mean_ci_low/high``           95% percentile-bootstrap CI of that difference of means: 10,000
                                    resamples of each cell's seeds with replacement, a fixed seed
                                    (:data:`BOOTSTRAP_SEED`)
``p_value``                         two-sided Mann-Whitney U test of the two cells' final successes
                                    (empty for the reference)
``late_success``                    mean over seeds of the mean success over the last half of the
                                    intervals
``late_std``                        mean over seeds of the standard deviation (ddof 1) of the
                                    success over the last half of the intervals: how much a seed
                                    still swings once trained
``peak_success``                    the highest point of the mean-over-seeds success curve ...
``peak_trial``                      ... and the trials done at it (the first, on a tie)
``final_return``                    mean over seeds of the accumulated team return at the last
                                    interval
==================================  ================================================================

``--metric`` (``collision``, ``hit_mine`` or ``timeout``; default ``success``) compares that outcome's
rate instead: every column above is then computed from it and named after it (``final_collision_mean``,
``late_collision``, ``peak_collision``, ...; ``final_return`` stays), and the headers say which rate
it is. The peak of a failure rate is still its highest point.

The final success here is the *mean* over seeds with its t CI; a report's ``summary.csv``
(:mod:`.report`) gives the IQM over seeds with its bootstrap CI (``final_success_iqm``). With fewer
than 4 seeds the IQM is the mean, but the two intervals still differ.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_pcdqn.envs.records import RATE_COLUMNS
from sb3_pcdqn.experiments.reports.intervals import cell_axes
from sb3_pcdqn.experiments.reports.stats import bootstrap_diff_ci, mann_whitney_p, t_interval

COMPARE_COLUMNS = ("cell", "seeds", "final_success_mean", "final_success_mean_ci_low", "final_success_mean_ci_high",
                   "diff_mean", "diff_mean_ci_low", "diff_mean_ci_high", "p_value", "late_success", "late_std",
                   "peak_success", "peak_trial", "final_return")
HEADERS = ("cell", "seeds", "final success, mean [95% t CI]", "diff of means vs first [95% bootstrap CI]", "p (MWU)",
           "late success", "late std", "peak (trials)", "final return")
"""The header of :func:`markdown`'s table (for ``metric="success"``; another metric's name replaces "success")."""
METRICS = RATE_COLUMNS
"""The outcome rates of an ``intervals.csv`` that :func:`compare` can compare."""
BOOTSTRAP_SEED = 20_240_618
"""The seed of the generator behind the bootstrap CI of each difference of means (:func:`compare`)."""


def load_cell(name: str) -> pd.DataFrame:
    """The interval rows of the cell ``DIR[:VARIANT]``; ``ValueError`` naming what is missing."""
    folder, sep, variant = name.rpartition(":") if ":" in name else (name, "", "")
    path = Path(folder) / "intervals.csv"
    if not path.is_file():
        raise ValueError(f"{name}: no {path} (run `sb3-pcdqn report {folder}` first)")
    frame = pd.read_csv(path)
    if sep:
        if "variant" not in frame.columns:
            raise ValueError(f"{name}: {path} has no variant axis; name the folder alone")
        frame = frame[frame["variant"].astype(str) == variant]
        if frame.empty:
            raise ValueError(f"{name}: no variant {variant!r} in {path}")
    axes = [a for a in cell_axes(frame) if a != "variant" or not sep]
    cells = frame.groupby(axes, dropna=False).ngroups if axes else 1
    if cells != 1:
        raise ValueError(f"{name}: names {cells} cells of {path} (axes {', '.join(axes)}); name one variant")
    return frame


def compare(cells: Sequence[tuple[str, pd.DataFrame]], metric: str = "success") -> pd.DataFrame:
    """The comparison table (module doc) of ``(name, interval rows)`` pairs on the rate ``metric`` (one of
    :data:`METRICS`); the first pair is the reference. Columns: :func:`columns` of ``metric``."""
    if not cells:
        raise ValueError("name at least one cell")
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {', '.join(METRICS)}, got {metric!r}")
    finals = [_finals(frame, metric) for _, frame in cells]
    rows = []
    for (name, frame), final in zip(cells, finals):
        reference = finals[0]
        low, high = t_interval(final)
        diff_low, diff_high = bootstrap_diff_ci(final, reference, seed=BOOTSTRAP_SEED)
        late = _late(frame, metric)
        curve = frame.groupby("trial_end")[metric].mean().sort_index()
        peak = int(np.argmax(curve.to_numpy()))
        rows.append({
            "cell": name,
            "seeds": len(final),
            "final_success_mean": float(final.mean()),
            "final_success_mean_ci_low": low,
            "final_success_mean_ci_high": high,
            "diff_mean": float(final.mean() - reference.mean()),
            "diff_mean_ci_low": diff_low,
            "diff_mean_ci_high": diff_high,
            "p_value": math.nan if final is reference else mann_whitney_p(final, reference),
            "late_success": float(late["mean"].mean()),
            "late_std": float(late["std"].mean()),
            "peak_success": float(curve.iloc[peak]),
            "peak_trial": int(curve.index[peak]),
            "final_return": float(frame.sort_values("interval").groupby("run_id")["accumulated_return"].last().mean()),
        })
    table = pd.DataFrame(rows, columns=COMPARE_COLUMNS)
    return table.rename(columns=dict(zip(COMPARE_COLUMNS, columns(metric))))


def columns(metric: str = "success") -> tuple[str, ...]:
    """The column names of :func:`compare`'s table on ``metric``: :data:`COMPARE_COLUMNS` with its name."""
    return tuple(name.replace("success", metric) for name in COMPARE_COLUMNS)


def _finals(frame: pd.DataFrame, metric: str) -> np.ndarray:
    return frame.sort_values("interval").groupby("run_id")[metric].last().to_numpy(dtype=float)


def _late(frame: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Per run: mean and std (ddof 1) of the rate ``metric`` over the last half of its intervals."""
    def one(run: pd.DataFrame) -> pd.Series:
        rates = run.sort_values("interval")[metric].to_numpy(dtype=float)
        half = rates[len(rates) // 2 :]
        return pd.Series({"mean": half.mean(), "std": half.std(ddof=1) if len(half) > 1 else 0.0})

    return pd.DataFrame([one(run) for _, run in frame.groupby("run_id")])


def markdown(table: pd.DataFrame, metric: str = "success") -> str:
    """The comparison as a Markdown table (rates in percent, one decimal), header :data:`HEADERS` with
    ``metric``'s name for "success" (``table`` is :func:`compare`'s on that metric).

    Its final rate is the mean over seeds with its t CI, its difference the difference of means
    with its bootstrap CI (module doc).
    """
    header = [h.replace("success", metric.replace("_", " ")) for h in HEADERS]
    table = table.rename(columns=dict(zip(columns(metric), COMPARE_COLUMNS)))
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]

    def pct(value: float) -> str:
        return f"{100 * value:.1f}"

    for row in table.to_dict("records"):
        p: Any = row["p_value"]
        cells = [
            str(row["cell"]), str(row["seeds"]),
            f"{pct(row['final_success_mean'])} [{pct(row['final_success_mean_ci_low'])}, "
            f"{pct(row['final_success_mean_ci_high'])}]",
            f"{100 * row['diff_mean']:+.1f} [{100 * row['diff_mean_ci_low']:+.1f}, "
            f"{100 * row['diff_mean_ci_high']:+.1f}]",
            "" if math.isnan(p) else f"{p:.3g}",
            pct(row["late_success"]), pct(row["late_std"]),
            f"{pct(row['peak_success'])} ({row['peak_trial']})", f"{row['final_return']:.1f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
