"""The run folder's format: its files, their order, when a folder is finished, and ``trials.csv``'s layout.

A run folder (``OUT/runs/<run id>/``, or ``train --out``) holds, in the order they are written:

``config.yaml``  the resolved run config (``RunConfig.to_dict``)
``trials.csv``   one row per trial: trial, world, steps, arrived, hit_mine, collision, timeout,
                 team_return (nothing that varies between identical runs: same seed, same bytes)
``model.zip``    the SB3 zip, with the run config appended as its member ``sb3_pcdqn.yaml``
``run.json``     wall time, timesteps, the last interval's outcome rates, device, versions, host
``DONE``         the completion marker, written last

A folder without any one of these files is unfinished (:func:`is_finished`). The trainer
(:mod:`.runner`) writes through this module and the readers (reports, evaluation) read through it;
it imports no ML library, so that reading a folder does not load one.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from sb3_pcdqn.experiments.files import is_temporary

if TYPE_CHECKING:
    from sb3_pcdqn.envs.records import TrialRecord

DONE = "DONE"
TRIAL_COLUMNS = ("trial", "world", "steps", "arrived", "hit_mine", "collision", "timeout", "team_return")
CONFIG_MEMBER = "sb3_pcdqn.yaml"
"""The model zip's member that holds the run config."""
RUN_FILES = ("config.yaml", "trials.csv", "model.zip", "run.json", DONE)  # in the order they are written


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
    if (run_dir / "config.yaml").is_file():
        return
    for path in run_dir.iterdir():
        if not (is_temporary(path) or (path.name in RUN_FILES and path.is_file())):
            raise ValueError(f"{run_dir} is not a run folder (it holds {path.name!r} and no config.yaml); pass a "
                             "new or empty run folder")
