"""The run folder's format: its files, their order, when a folder is finished, and ``trials.csv``'s layout.

A run folder (``OUT/runs/<run id>/``, or ``train --out``) holds, in the order they are written:

``config.yaml``  the resolved run config (``RunConfig.to_dict``)
``trials.csv``   one row per trial: trial, world, steps, arrived, hit_mine, collision, timeout,
                 team_return (nothing that varies between identical runs: same seed, same bytes)
``model.zip``    the SB3 zip, with the run config appended as its member ``sb3_pcdqn.yaml``
``run.json``     wall time, timesteps, the last interval's outcome rates, device, versions, host
``DONE``         the completion marker, written last

A folder without any one of these files is unfinished (:func:`is_finished`). The trainer
(:mod:`.runner`) writes through this module (:func:`trials_csv`) and the readers (reports, evaluation)
read through it (:func:`done_folders`, :func:`read_run`: a folder's ``config.yaml`` and ``trials.csv``,
checked, as a :class:`Run`); it imports no ML library, so that reading a folder does not load one.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import yaml

from sb3_pcdqn.experiments.folders.files import is_temporary

if TYPE_CHECKING:
    from sb3_pcdqn.envs.records import TrialRecord

DONE = "DONE"
CONFIG_FILE = "config.yaml"
"""The run config, written first (``RunConfig.to_dict``)."""
TRIAL_COLUMNS = ("trial", "world", "steps", "arrived", "hit_mine", "collision", "timeout", "team_return")
CONFIG_MEMBER = "sb3_pcdqn.yaml"
"""The model zip's member that holds the run config."""
GRID_FILE = "grid.yaml"
"""A grid folder's resolved grid file (``GridConfig.to_dict``), beside its ``runs/``."""
RUN_INFO = "run.json"
"""The run's record: wall time, timesteps, the last interval's rates, device, versions, host."""
RUN_FILES = (CONFIG_FILE, "trials.csv", "model.zip", RUN_INFO, DONE)  # in the order they are written


def is_finished(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds every file of a finished run (``DONE`` alone is not enough: a folder that lost
    a file for any reason is unfinished, and the next run starts it again)."""
    run_dir = Path(run_dir)
    return all((run_dir / name).is_file() for name in RUN_FILES)


def trials_csv(records: Sequence[TrialRecord]) -> str:
    """The ``trials.csv`` text for trial records (fixed float format: same records, same bytes)."""
    lines = [",".join(TRIAL_COLUMNS)]
    for r in records:
        lines.append(f"{r.index},{r.world},{r.steps},{r.arrived},{r.hit_mine},{r.collision},{r.timeout},"
                     f"{r.team_return:.6f}")
    return "\n".join(lines) + "\n"


def check_run_folder(run_dir: Path) -> None:
    """Refuse to empty a folder that is not a run folder (a mistyped ``--out`` must not delete anything).

    A run folder is one with a ``config.yaml`` (written first by every run), or one that holds nothing but
    a run's other files (:data:`RUN_FILES`, whichever of them are there) and temporary files, or an empty one.
    """
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir} exists and is not a folder; pass a new or empty run folder")
    if (run_dir / CONFIG_FILE).is_file():
        return
    for path in run_dir.iterdir():
        if not (is_temporary(path) or (path.name in RUN_FILES and path.is_file())):
            raise ValueError(f"{run_dir} is not a run folder (it holds {path.name!r} and no config.yaml); pass a "
                             "new or empty run folder")


# ---------------------------------------------------------------------------- reading finished runs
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


def done_folders(out_dir: str | Path) -> list[Path]:
    """The run folders under ``out_dir/runs`` that hold a ``DONE`` marker, sorted by name."""
    runs_dir = Path(out_dir) / "runs"
    return sorted(p for p in runs_dir.iterdir() if (p / DONE).is_file()) if runs_dir.is_dir() else []


def read_run(folder: Path) -> Run:
    """The run of a finished folder: its ``config.yaml`` and ``trials.csv``, checked; a ``ValueError``
    naming the folder for a malformed config or trials table."""
    config = yaml.safe_load((folder / CONFIG_FILE).read_text())
    try:
        cell = dict(config["cell"] or {})
        seed, interval = int(config["seed"]), int(config["train"]["interval"])
        n_agents = int(config["env"]["n_agents"])
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"{folder}: config.yaml lacks or mistypes {error}") from None
    for axis, value in cell.items():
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


def run_timing(run_dir: Path) -> tuple[float, float, float]:
    """(wall_time_s, timesteps, slots = n_worlds * n_agents) of a finished run."""
    try:
        info = json.loads((run_dir / RUN_INFO).read_text())
        config = yaml.safe_load((run_dir / CONFIG_FILE).read_text())
        wall, timesteps = float(info["wall_time_s"]), float(info["timesteps"])
        slots = float(config["train"]["n_worlds"]) * float(config["env"]["n_agents"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{run_dir}: run.json/config.yaml lacks the timing of the run ({error})") from None
    if not (wall > 0 and timesteps > 0 and slots > 0):
        raise ValueError(f"{run_dir}: run.json has wall_time_s {wall} and timesteps {timesteps}; both must be > 0")
    return wall, timesteps, slots


def read_grid_file(out_dir: str | Path) -> dict[str, Any]:
    """A grid folder's ``grid.yaml`` as a mapping, or ``{}`` when it is missing or not a YAML mapping (the
    reports then go without what it tells: axis order, the reference variants)."""
    path = Path(out_dir) / GRID_FILE
    if not path.is_file():
        return {}
    try:
        grid = yaml.safe_load(path.read_text())
    except yaml.YAMLError:
        return {}
    return grid if isinstance(grid, dict) else {}
