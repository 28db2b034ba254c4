"""Run a grid: every cell x seed as its own run folder, in parallel processes, resumable.

``OUT/grid.yaml`` is the resolved grid, ``OUT/runs/<run_id>/`` the runs (see :mod:`.run_folder`), and the
report (:mod:`.report`) is written at the end. A rerun skips finished runs (those with ``DONE``) and
starts unfinished ones again from scratch; a killed grid loses only the runs it had in flight.

The unfinished seeds of a cell whose learner packs (``pcdqn`` and its variants) train together in one
process (:func:`.runner.run_pack`), at most :data:`.runner.MAX_PACK_SEEDS` (16) to a pack: one unit of
work for ``--jobs``, and the same files and bytes as
training them one by one; each seed's folder is finished the moment that seed is. ``pack=False``
(``--no-pack``) trains every run alone.

One grid process at a time may work on a folder (an exclusive lock on ``OUT/.lock``, released by
the system when the process dies), and on Linux worker processes die with their parent, so a
rerun never races a stray worker of a killed grid.

Several machines share a grid through an Optuna RDB storage (``storage``, e.g. PostgreSQL) and a
shared output folder: the first worker creates the study ``grid-<name>`` and queues one WAITING trial
per run; every worker then takes queued trials, which the storage hands out one at a time, so each
run goes to exactly one worker. A killed worker's run goes stale by heartbeat and is queued again.
A worker that finds the queue empty while other workers hold runs waits for them (or for their
heartbeats to go stale, and then takes their runs); the worker that sees the last run finish writes
the report. A worker that stops with runs unfinished (failed in another worker, or retried too
often) lists them in :attr:`GridResult.missing` and writes no report; the command line names them
and exits with status 5. The folder lock is then held only while grid files and the report are
written. A storage that fails on the way (a server lost) is one
:class:`~sb3_pcdqn.errors.StorageError` line (:func:`~.storage.storage_faults`).
"""

from __future__ import annotations

import json
import multiprocessing
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib.metadata import version
from pathlib import Path
from typing import Any

import yaml

from sb3_pcdqn.errors import ConfigError, SurplusTrial
from sb3_pcdqn.experiments.folders.files import is_output_error, remove_temporaries, write_atomic
from sb3_pcdqn.experiments.folders.run_folder import CONFIG_FILE, is_finished
from sb3_pcdqn.experiments.folders.workers import brief_lock, folder_lock
from sb3_pcdqn.experiments.running.runner import pack_units, run_one, run_pack
from sb3_pcdqn.experiments.schema.config import GridConfig, RunConfig
from sb3_pcdqn.lifeline import spawning_workers
from sb3_pcdqn.progress import Progress


@dataclass
class GridResult:
    """What a grid call did: runs skipped as finished, runs done now, runs that failed (id -> error), and for
    a shared grid's worker the runs it stopped without (failed in another worker, or out of retries)."""

    skipped: list[str] = field(default_factory=list)
    done: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    report: dict[str, Any] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class _Training:
    """How every run of a grid trains: the torch device, a tensorboard folder (see :func:`.runner.run_one`),
    and whether the seeds of a cell train together (:func:`.runner.run_pack`)."""

    device: str = "auto"
    tensorboard_log: str | None = None
    pack: bool = True

    def run(self, run: RunConfig, run_dir: Path) -> dict[str, Any]:
        return run_one(run, run_dir, device=self.device, tensorboard_log=self.tensorboard_log)

    def run_unit(self, runs: list[RunConfig], out: Path) -> dict[str, dict[str, Any] | str]:
        """Train one unit of :func:`_units`: each run's ``run.json`` record, or its error as one line.

        An error that says the output folder cannot take files is raised instead.
        """
        dirs = [out / "runs" / run.run_id for run in runs]
        if len(runs) == 1:
            try:
                return {runs[0].run_id: self.run(runs[0], dirs[0])}
            except Exception as err:  # a failed run is reported; the grid goes on
                if is_output_error(err):
                    raise
                return {runs[0].run_id: f"{type(err).__name__}: {err}"}
        results = run_pack(runs, dirs, device=self.device, tensorboard_log=self.tensorboard_log)
        return {k: v if isinstance(v, dict) else f"{type(v).__name__}: {v}" for k, v in results.items()}


def _run_unit_in_worker(run_dicts: list[dict[str, Any]], out: str, training: _Training) -> dict[str, Any]:
    return training.run_unit([RunConfig.from_dict(d) for d in run_dicts], Path(out))


def _units(todo: list[RunConfig], pack: bool) -> list[list[RunConfig]]:
    """The runs to do, as units of work: the unfinished seeds of a cell together (``pack`` and a learner that
    packs), at most :data:`.runner.MAX_PACK_SEEDS` to a unit (:func:`.runner.pack_units`), every other run
    alone; larger units first, else in grid order."""
    units = pack_units(todo) if pack else [[run] for run in todo]
    return sorted(units, key=len, reverse=True)


def run_grid(grid: GridConfig, out_dir: str | Path, jobs: int = 1, progress: bool = True,
             command: list[str] | None = None, report: bool = True, storage: str | None = None,
             study_name: str | None = None, device: str = "auto",
             tensorboard_log: str | None = None, pack: bool = True) -> GridResult:
    """Run every unfinished run of ``grid`` into ``out_dir`` with ``jobs`` processes, then report.

    With ``storage`` (an SQLAlchemy URL) this process is one worker of a grid shared through it.
    ``progress`` shows the runs done (:class:`~sb3_pcdqn.progress.Progress`) with the last finished
    run's final success; ``device`` and ``tensorboard_log`` go to every run (:func:`.runner.run_one`).
    With ``pack`` (the default) the unfinished seeds of a cell whose learner packs train together in one
    process (:func:`.runner.run_pack`), with the same results as one by one; a shared grid (``storage``)
    runs them one by one.
    """
    if jobs < 1:
        raise ConfigError(f"must be a positive integer, got {jobs}", key="--jobs")
    out = Path(out_dir)
    training = _Training(device, tensorboard_log, pack)
    if storage:
        return _run_shared(grid, out, storage, study_name or f"grid-{grid.name}", progress, command, report,
                           training)
    runs = grid.runs()
    result = GridResult()
    with folder_lock(out):
        remove_temporaries(out)
        _check_finished_runs(runs, out)
        todo: list[RunConfig] = []
        for run in runs:
            if is_finished(out / "runs" / run.run_id):
                result.skipped.append(run.run_id)
            else:
                todo.append(run)
        _write_grid_files(grid, out, command)
        _warn_of_other_runs(out, {run.run_id for run in runs})
        t0 = time.perf_counter()
        _execute(todo, out, jobs, progress, result, len(runs), training)
        _write_grid_log(out, command, len(runs), result, time.perf_counter() - t0)
        if report:
            from sb3_pcdqn.experiments.reports.report import write_report

            result.report = write_report(out)
    return result


def _run_shared(grid: GridConfig, out: Path, storage: str, name: str, progress: bool,
                command: list[str] | None, report: bool, training: _Training) -> GridResult:
    import optuna

    from sb3_pcdqn.experiments.running.storage import storage_faults, storage_for

    optuna.logging.set_verbosity(optuna.logging.ERROR)  # a surplus trial is an expected FAIL, not news
    runs = grid.runs()
    ids = [r.run_id for r in runs]
    rdb = storage_for(storage, SHARED_HEARTBEAT_S)
    with storage_faults(storage):  # a server lost on the way is one StorageError line
        study = _shared_study(rdb, name, ids)
        with brief_lock(out):
            remove_temporaries(out)
            _check_finished_runs(runs, out)
            _write_grid_files(grid, out, command)
        result = GridResult()
        bar = Progress(len(runs), "run", desc=f"grid {grid.name} (this worker)", enabled=progress)
        t0 = time.perf_counter()
        objective = _shared_objective(runs, out, training, result, bar)
        while True:
            _take_queued_runs(study, objective, result, bar)
            if all(is_finished(out / "runs" / i) for i in ids) or not _held_elsewhere(study):
                break
            time.sleep(SHARED_POLL_S)  # runs held by other workers: wait for them, or for their heartbeats to go stale
        bar.close()
        result.missing = [i for i in ids if not is_finished(out / "runs" / i) and i not in result.failed]
        with brief_lock(out):
            _write_grid_log(out, command, len(runs), result, time.perf_counter() - t0)
            if report and not result.missing and not result.failed:
                from sb3_pcdqn.experiments.reports.report import write_report

                result.report = write_report(out)
    return result


SHARED_POLL_S = 2.0
"""Seconds between a shared-grid worker's looks at runs that other workers hold."""
SHARED_HEARTBEAT_S = 10
"""Seconds between a shared-grid worker's heartbeats; a run's trial goes stale after three missed ones."""


def _shared_study(rdb: Any, name: str, ids: list[str]) -> Any:
    """The shared grid's study: created with one queued trial per run, or loaded (once the runs are queued)."""
    import optuna

    try:
        study = optuna.create_study(study_name=name, storage=rdb, load_if_exists=False)
        for i in range(len(ids)):
            study.enqueue_trial({"run": i})
        study.set_user_attr("run_ids", ids)
    except optuna.exceptions.DuplicatedStudyError:
        study = optuna.load_study(study_name=name, storage=rdb)
        deadline = time.monotonic() + 120.0
        while "run_ids" not in study.user_attrs and time.monotonic() < deadline:
            time.sleep(0.5)  # the creating worker is still queueing the runs
    if study.user_attrs.get("run_ids") != ids:
        raise ConfigError(f"study {name!r} in the storage holds another grid; pass another --study", key="--study")
    return study


def _shared_objective(runs: list[RunConfig], out: Path, training: _Training, result: GridResult,
                      bar: Progress) -> Any:
    """The objective that trains the queued run a trial names; a surplus trial (the queue is empty) fails."""
    import optuna

    def objective(trial: optuna.Trial) -> float:
        frozen = next(t for t in trial.study.get_trials(deepcopy=False) if t.number == trial.number)
        if "fixed_params" not in frozen.system_attrs:  # not one of the queued runs: the queue is empty
            trial.set_user_attr("surplus", True)
            raise SurplusTrial("every run of the grid is taken")
        run = runs[trial.suggest_int("run", 0, len(runs) - 1)]
        trial.set_user_attr("run_id", run.run_id)
        if is_finished(out / "runs" / run.run_id):
            result.skipped.append(run.run_id)
        else:
            try:
                info = training.run(run, out / "runs" / run.run_id)
            except Exception as err:
                result.failed[run.run_id] = f"{type(err).__name__}: {err}"
                raise
            result.done.append(run.run_id)
            bar.update(bar.done, _run_status(info))
        return 0.0

    return objective


def _take_queued_runs(study: Any, objective: Any, result: GridResult, bar: Progress) -> None:
    """Run queued trials until a trial takes no run (the queue is empty); a database error is raised."""
    from sb3_pcdqn.experiments.running.storage import database_error

    lost: list[BaseException] = []

    def watched(trial: Any) -> float:
        try:
            return float(objective(trial))
        except Exception as err:
            if database_error(err) is not None:
                lost.append(err)  # Optuna records the trial FAIL and goes on: raised below instead
            raise

    while True:
        before = len(result.done) + len(result.skipped) + len(result.failed)
        study.optimize(watched, n_trials=1, catch=(Exception,), gc_after_trial=False)
        if lost:
            raise lost[0]
        if len(result.done) + len(result.skipped) + len(result.failed) == before:
            return  # the queue is empty (or the objective failed before taking a run)
        bar.update(len(result.done) + len(result.skipped) + len(result.failed))


def _held_elsewhere(study: Any) -> bool:
    """Whether another worker holds a run of the shared grid (a queued run's trial RUNNING), or one is queued.

    Trials whose heartbeat went stale are failed first, which queues their runs again (the storage's
    retry callback). So is a queued run's trial that has been RUNNING for three heartbeats without naming
    its run: its worker died before its first heartbeat, and no heartbeat check would ever fail it."""
    import warnings
    from datetime import datetime, timedelta

    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    late = datetime.now() - timedelta(seconds=3 * SHARED_HEARTBEAT_S)
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        started = trial.datetime_start
        if "fixed_params" in trial.system_attrs and "run_id" not in trial.user_attrs and started and started < late:
            try:  # an orphan of a worker killed at its start: failed, and its run queued again
                study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
            except (optuna.exceptions.UpdateFinishedTrialError, ValueError):
                continue  # it ended meanwhile
            study.enqueue_trial(trial.system_attrs["fixed_params"])
    states = (optuna.trial.TrialState.RUNNING, optuna.trial.TrialState.WAITING)
    return any("fixed_params" in t.system_attrs for t in study.get_trials(deepcopy=False, states=states))


def check_finished_run(run: RunConfig, run_dir: Path) -> None:
    """Raise :class:`ConfigError` when the finished run in ``run_dir`` was made with another config.

    A grid file edited after a grid ran must not silently reuse the old runs under the same ids.
    """
    path = run_dir / CONFIG_FILE
    try:
        saved = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ConfigError(f"cannot read {path}: {type(err).__name__}; delete {run_dir} to run it again",
                          key=run.run_id) from None
    wanted = yaml.safe_load(yaml.safe_dump(run.to_dict(), sort_keys=False))  # the same YAML round trip
    if saved != wanted:
        where = _first_difference(saved, wanted)
        raise ConfigError(f"the finished run in {run_dir} was made with another config ({where}); use another "
                          f"--out, or delete {run_dir} to run it again", key=run.run_id)


def _check_finished_runs(runs: list[RunConfig], out: Path) -> None:
    """:func:`check_finished_run` for every run of the grid that ``out`` holds finished."""
    for run in runs:
        if is_finished(out / "runs" / run.run_id):
            check_finished_run(run, out / "runs" / run.run_id)


def _warn_of_other_runs(out: Path, ids: set[str]) -> None:
    """Say on stderr when the folder holds finished runs this grid does not list (the report counts them)."""
    others = sorted(p.name for p in (out / "runs").iterdir() if p.name not in ids and is_finished(p))
    if others:
        print(f"note: {out / 'runs'} holds {len(others)} finished runs that this grid does not list (e.g. "
              f"{others[0]}); the report includes them: remove them or use another --out", file=sys.stderr)


def _first_difference(old: Any, new: Any, path: str = "") -> str:
    """``key.path: OLD on disk, NEW in the grid`` for the first place two YAML documents differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        for key in [*old, *(k for k in new if k not in old)]:
            if old.get(key, _MISSING) != new.get(key, _MISSING):
                return _first_difference(old.get(key, _MISSING), new.get(key, _MISSING), f"{path}.{key}".lstrip("."))
    shown = ["(absent)" if v is _MISSING else repr(v) for v in (old, new)]
    return f"{path or 'config'}: {shown[0]} on disk, {shown[1]} in the grid"


_MISSING = object()


def _write_grid_files(grid: GridConfig, out: Path, command: list[str] | None) -> None:
    (out / "runs").mkdir(parents=True, exist_ok=True)
    write_atomic(out / "grid.yaml", yaml.safe_dump(grid.to_dict(), sort_keys=False))


def _write_grid_log(out: Path, command: list[str] | None, n_runs: int, result: GridResult, wall: float) -> None:
    """Append this invocation to ``grid.json``: command line, version, wall time, what it did."""
    path = out / "grid.json"
    log = json.loads(path.read_text()) if path.is_file() else {"invocations": []}
    log["invocations"].append({
        "command": command, "sb3_pcdqn": version("sb3-pcdqn"),
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"), "wall_time_s": round(wall, 1),
        "runs": n_runs, "skipped": len(result.skipped), "done": len(result.done), "failed": sorted(result.failed),
    })
    write_atomic(path, json.dumps(log, indent=2) + "\n")


def _run_status(info: dict[str, Any]) -> str:
    """``last: RUN success S%`` for the progress line, from a finished run's ``run.json`` record."""
    return f"last: {info['run_id']} success {info['last_interval']['rates']['arrived']:.1%}"


def _execute(todo: list[RunConfig], out: Path, jobs: int, progress: bool, result: GridResult, total: int,
             training: _Training) -> None:
    bar = Progress(total, "run", desc=f"grid {out}", initial=total - len(todo), enabled=progress)
    finished = total - len(todo)

    def done(results: dict[str, dict[str, Any] | str]) -> None:
        nonlocal finished
        for run_id, info in results.items():
            finished += 1
            if isinstance(info, str):
                result.failed[run_id] = info
                bar.update(finished, None)
            else:
                result.done.append(run_id)
                bar.update(finished, _run_status(info))

    units = _units(todo, training.pack)
    try:
        if jobs == 1:
            for unit in units:
                done(training.run_unit(unit, out))
            return
        context = multiprocessing.get_context("spawn")
        with spawning_workers(), ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            futures = {pool.submit(_run_unit_in_worker, [run.to_dict() for run in unit], str(out), training): unit
                       for unit in units}
            for future in as_completed(futures):
                try:
                    results = future.result()
                except Exception as err:
                    if is_output_error(err):
                        pool.shutdown(wait=True, cancel_futures=True)  # runs in flight end (or fail) first
                        raise
                    results = {run.run_id: f"{type(err).__name__}: {err}" for run in futures[future]}
                done(results)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the stopped workers' runs leave no folder, as a run stopped here
        for run in todo:
            if (out / "runs" / run.run_id).is_dir() and not is_finished(out / "runs" / run.run_id):
                shutil.rmtree(out / "runs" / run.run_id, ignore_errors=True)
        raise
    finally:
        bar.close()
