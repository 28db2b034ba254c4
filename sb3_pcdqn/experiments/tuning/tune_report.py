"""A tuning study's outputs in its folder, written by :func:`write_outputs` when the workers are done.

- ``trials.csv``: every trial's number, state, params, value and duration;
- ``best.yaml``: the best trial's values as a fragment that ``grid`` and ``train`` take with
  ``--override`` or ``include:``;
- ``optimization_history.png`` and ``param_importances.png`` (the latter from two COMPLETE trials on).

:func:`dashboard_hint` says how to browse the study in ``optuna-dashboard``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import optuna
import yaml

from sb3_pcdqn.experiments.folders.files import write_atomic
from sb3_pcdqn.experiments.running.storage import hide_password


def write_outputs(study: optuna.Study, out: Path, url: str) -> dict[str, Any]:
    """trials.csv, best.yaml and the two PNGs; returns their paths and the best value."""
    import pandas as pd

    rows = []
    for t in study.get_trials(deepcopy=False):
        row: dict[str, Any] = {"number": t.number, "state": t.state.name}
        row.update({f"params_{k}": v for k, v in t.params.items()})
        row["value"] = t.value
        row["duration_s"] = t.duration.total_seconds() if t.duration else None
        rows.append(row)
    frame = pd.DataFrame(rows)
    paths: dict[str, Any] = {"trials": out / "trials.csv"}
    write_atomic(paths["trials"], frame.to_csv(index=False, float_format="%.10g", lineterminator="\n"))
    complete = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
    result: dict[str, Any] = {"paths": paths, "complete": len(complete), "dashboard": dashboard_hint(url)}
    if complete:
        best = study.best_trial
        fragment: dict[str, dict[str, Any]] = {"env": {}, "algo": {}}
        for name, value in best.params.items():
            section, _, key = name.partition(".")
            fragment[section][key] = value
        text = (f"# best trial {best.number} of study {study.study_name!r}: mean success {best.value:.4f}\n"
                f"# (use with: sb3-pcdqn grid FILE --override best.yaml, or include: best.yaml)\n")
        paths["best"] = out / "best.yaml"
        write_atomic(paths["best"], text + yaml.safe_dump({k: v for k, v in fragment.items() if v}, sort_keys=True))
        result["best_value"], result["best_params"] = best.value, dict(best.params)
        paths.update(_plots(study, out))
    return result


def dashboard_hint(url: str) -> str:
    """How to browse the study in ``optuna-dashboard`` (and how to install it, where it is not installed)."""
    import importlib.util

    command = f"optuna-dashboard {hide_password(url)}"
    if importlib.util.find_spec("optuna_dashboard") is None:
        command += ' (install it with: pip install "sb3-pcdqn[dashboard]")'
    return command


def _plots(study: optuna.Study, out: Path) -> dict[str, Path]:
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    from optuna.visualization import matplotlib as ovm

    paths = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # optuna marks its matplotlib plots experimental
        ax = ovm.plot_optimization_history(study)
        ax.set_xlabel("trial")
        ax.set_ylabel("mean success (last trials of training)")
        paths["history"] = _save_plot(ax.figure, out / "optimization_history.png")
        complete = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
        if len(complete) >= 2 and len(study.best_trial.params) >= 1:
            try:
                ax = ovm.plot_param_importances(study)
                paths["importances"] = _save_plot(ax.figure, out / "param_importances.png")
            except (RuntimeError, ValueError, ZeroDivisionError) as err:  # e.g. every value equal
                print(f"parameter importances not plotted: {err}", file=sys.stderr)
    return paths


def _save_plot(figure: Any, path: Path) -> Path:
    """One of optuna's pyplot figures at 6.4 x 4 inches, written as PNG (:func:`~.figures.save_figure`), then closed."""
    import matplotlib.pyplot as plt

    from sb3_pcdqn.experiments.reports.figures import save_figure

    figure.set_size_inches(6.4, 4.0)
    figure.tight_layout()
    try:
        return save_figure(figure, path)
    finally:
        plt.close(figure)
