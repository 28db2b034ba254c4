"""One run (a grid cell x a seed) from a resolved :class:`RunConfig` to a finished run folder.

The folder's files, their order and when a folder counts as finished are the format of
:mod:`.run_folder`; this module trains a run and writes them through it. Every file is written to a
temporary name and renamed into place, so a killed run leaves no truncated file, and an unfinished
folder is one a rerun starts again. A run that fails or is interrupted (an error, Ctrl-C, SIGTERM; not
a SIGKILL) removes its folder, so nothing half-written stays behind.

The learner is the run's entry of the learner registry (:mod:`.learners`).
"""

from __future__ import annotations

import io
import json
import platform
import socket
import time
import zipfile
from datetime import datetime, timezone
from importlib.metadata import version
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

from sb3_pcdqn.dqn.trials import LearnProgress, TrialRecorder
from sb3_pcdqn.envs.records import TrialRecord, outcome_rates
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv
from sb3_pcdqn.errors import DivergenceError
from sb3_pcdqn.experiments.folders.files import is_output_error, write_atomic
from sb3_pcdqn.experiments.folders.run_folder import CONFIG_FILE, CONFIG_MEMBER, DONE, check_run_folder, trials_csv
from sb3_pcdqn.experiments.schema.config import RunConfig
from sb3_pcdqn.experiments.schema.learners import LEARNERS, Learner

MAX_PACK_SEEDS = 16
"""Most seeds one pack trains together (:func:`run_pack`); more seeds of one cell make more packs. Past ten
seeds a pack gains little speed, and each seed holds its own replay buffer in the pack's process."""


def build_model(run: RunConfig, env: MinefieldVecEnv, device: str = "auto",
                tensorboard_log: str | None = None) -> BaseAlgorithm:
    """The run's learner on ``env``, seeded with the run's seed, on ``device``, logging to ``tensorboard_log``."""
    return LEARNERS[run.learner].build(run.algo, env, run.seed, device=device, tensorboard_log=tensorboard_log)


def save_model(model: BaseAlgorithm, run: RunConfig, path: Path) -> None:
    """``model.save`` with the run config appended as ``sb3_pcdqn.yaml``, renamed into place."""
    buffer = io.BytesIO()
    model.save(buffer)
    with zipfile.ZipFile(buffer, "a") as archive:
        archive.writestr(CONFIG_MEMBER, yaml.safe_dump(run.to_dict(), sort_keys=False))
    write_atomic(path, buffer.getvalue())


def last_interval(records: list[TrialRecord], interval: int) -> dict[str, Any]:
    """The outcome rates of the last ``interval`` trials of ``records`` (all of them if fewer), with their
    first and last trial numbers: ``{"first": i, "last": j, "rates": {outcome: share of agents}}``."""
    tail = records[-interval:]
    return {"first": tail[0].index, "last": tail[-1].index, "rates": outcome_rates(tail)}


def run_one(run: RunConfig, run_dir: Path, progress: bool = False, device: str = "auto",
            tensorboard_log: str | None = None) -> dict[str, Any]:
    """Train one run into ``run_dir`` (recreated) and return its ``run.json`` record.

    :param progress: show the training progress (:class:`~sb3_pcdqn.dqn.trials.LearnProgress`) on stderr.
    :param device: the torch device of the learner (``"auto"``: CUDA if there is one).
    :param tensorboard_log: a folder for SB3's tensorboard logs (the run logs to ``<folder>/<run id>_1``).
    """
    import shutil

    import torch

    run_dir = Path(run_dir)
    if run_dir.exists():
        check_run_folder(run_dir)
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    torch.set_num_threads(1)
    try:
        return _train_into(run, run_dir, progress, device, tensorboard_log)
    except BaseException:  # a failed or interrupted run leaves no folder behind (a killed one leaves it without DONE)
        shutil.rmtree(run_dir, ignore_errors=True)
        raise


def _train_into(run: RunConfig, run_dir: Path, progress: bool, device: str,
                tensorboard_log: str | None) -> dict[str, Any]:
    write_atomic(run_dir / CONFIG_FILE, yaml.safe_dump(run.to_dict(), sort_keys=False))
    started = datetime.now(timezone.utc)
    t0 = time.perf_counter()
    env = MinefieldVecEnv(run.env, n_worlds=run.train.n_worlds, seed=run.seed)
    model = build_model(run, env, device=device, tensorboard_log=tensorboard_log)
    recorder = TrialRecorder()
    callbacks: list[BaseCallback] = [recorder, LearnProgress(f"train {run.run_id}")] if progress else [recorder]
    try:
        model.learn(total_trials=run.train.trials, callback=callbacks, tb_log_name=run.run_id)  # type: ignore[call-arg]
    except DivergenceError as err:
        raise DivergenceError(f"run {run.run_id}: {err}") from None
    return _write_outputs(run, run_dir, model, recorder.records, started, t0)


def _write_outputs(run: RunConfig, run_dir: Path, model: BaseAlgorithm, recorded: list[TrialRecord],
                   started: datetime, t0: float) -> dict[str, Any]:
    """A trained run's ``trials.csv``, ``model.zip``, ``run.json`` and ``DONE``, in that order."""
    records = recorded[: run.train.trials]
    write_atomic(run_dir / "trials.csv", trials_csv(records))
    save_model(model, run, run_dir / "model.zip")
    info = {
        "run_id": run.run_id,
        "trials": len(records),
        "timesteps": int(model.num_timesteps),
        "wall_time_s": round(time.perf_counter() - t0, 3),
        "last_interval": last_interval(records, run.train.interval),
        "device": str(model.device),
        "started": started.isoformat(timespec="seconds"),
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "host": socket.gethostname(),
        "python": platform.python_version(),
        "versions": {d: version(d) for d in ("sb3-pcdqn", "stable-baselines3", "sb3-contrib", "torch", "numpy")},
    }
    write_atomic(run_dir / "run.json", json.dumps(info, indent=2) + "\n")
    write_atomic(run_dir / DONE, json.dumps({"trials": len(records)}) + "\n")
    return info


# ------------------------------------------------------------------------------ packed seeds
def pack_key(run: RunConfig) -> Any:
    """Runs with the same key train together in one process (:func:`run_pack`); None: this run trains alone.
    The learner's entry decides (:meth:`~.learners.Method.pack_key`)."""
    return LEARNERS[run.learner].pack_key(run.to_dict())


def pack_units(runs: list[RunConfig]) -> list[list[RunConfig]]:
    """``runs`` in units of work: runs of one :func:`pack_key` together, in packs of at most
    :data:`MAX_PACK_SEEDS` (in the runs' order), every run whose learner does not pack alone; units appear
    in the order of their first run."""
    groups: dict[Any, list[RunConfig]] = {}
    units: list[list[RunConfig]] = []
    for run in runs:
        key = pack_key(run)
        if key is None:
            units.append([run])
            continue
        if key not in groups or len(groups[key]) == MAX_PACK_SEEDS:
            groups[key] = []
            units.append(groups[key])
        groups[key].append(run)
    return units


def build_pack(runs: list[RunConfig], device: str = "auto", tensorboard_log: str | None = None) -> Any:
    """The learner's pack (:attr:`~.learners.Learner.pack`: :class:`~sb3_pcdqn.dqn.packed.PackedPCDQN` for
    pcdqn) of ``runs`` (one config, at most :data:`MAX_PACK_SEEDS` seeds): each run's model as
    :func:`build_model` builds it, on one env of the runs' seed groups."""
    learner = LEARNERS[runs[0].learner]
    if not isinstance(learner, Learner) or learner.pack is None:
        raise ValueError(f"learner {runs[0].learner!r} does not pack: its runs train one by one (run_one)")
    pack_class = learner.pack_class()
    if len(runs) > MAX_PACK_SEEDS:
        raise ValueError(f"a pack trains at most {MAX_PACK_SEEDS} seeds, got {len(runs)}: split them (see pack_units)")

    first = runs[0]
    models = [build_model(run, MinefieldVecEnv(run.env, n_worlds=run.train.n_worlds, seed=run.seed),
                          device=device, tensorboard_log=tensorboard_log) for run in runs]
    env = MinefieldVecEnv(first.env, n_worlds=first.train.n_worlds * len(runs), seed=[r.seed for r in runs])
    return pack_class(models, env)


def run_pack(runs: list[RunConfig], run_dirs: list[Path], device: str = "auto",
             tensorboard_log: str | None = None) -> dict[str, dict[str, Any] | Exception]:
    """Train ``runs`` (one config, several seeds) together in this process, each into its folder.

    Every seed trains bit for bit as :func:`run_one` trains it (:class:`~sb3_pcdqn.dqn.packed.PackedPCDQN`)
    and its folder gets the same files the moment it finishes, so a kill loses only unfinished seeds.
    Returns each run's ``run.json`` record, or the error that stopped it (its folder then removed, as
    :func:`run_one` removes a failed run's); an error that stops the whole pack is every unfinished
    run's, unless the output folder cannot take files (:func:`~.files.is_output_error`), which raises.
    """
    import shutil

    import torch

    torch.set_num_threads(1)
    for run_dir in run_dirs:
        if run_dir.exists():
            check_run_folder(run_dir)
            shutil.rmtree(run_dir)
        run_dir.mkdir(parents=True)
    results: dict[str, dict[str, Any] | Exception] = {}
    try:
        for run, run_dir in zip(runs, run_dirs):
            write_atomic(run_dir / CONFIG_FILE, yaml.safe_dump(run.to_dict(), sort_keys=False))
        started = datetime.now(timezone.utc)
        t0 = time.perf_counter()
        pack = build_pack(runs, device=device, tensorboard_log=tensorboard_log)

        def finished(position: int, seed: Any) -> None:
            run, run_dir = runs[position], run_dirs[position]
            if seed.error is not None:
                shutil.rmtree(run_dir, ignore_errors=True)
                results[run.run_id] = DivergenceError(f"run {run.run_id}: {seed.error}")
            else:
                results[run.run_id] = _write_outputs(run, run_dir, seed.model, seed.records, started, t0)

        pack.learn(runs[0].train.trials, on_finish=finished, tb_log_names=[run.run_id for run in runs])
    except BaseException as err:  # the pack failed or was interrupted: its unfinished runs leave no folder behind
        for run, run_dir in zip(runs, run_dirs):
            if run.run_id not in results:
                shutil.rmtree(run_dir, ignore_errors=True)
                results[run.run_id] = err  # type: ignore[assignment]
        if is_output_error(err) or not isinstance(err, Exception):
            raise
    return results
