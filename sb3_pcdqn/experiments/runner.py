"""One run (a grid cell x a seed) from a resolved :class:`RunConfig` to a finished run folder.

A run folder holds, in the order they are written:

``config.yaml``  the resolved run config (``RunConfig.to_dict``)
``trials.csv``   one row per trial: trial, world, steps, arrived, hit_mine, collision, timeout,
                 team_return (nothing that varies between identical runs: same seed, same bytes)
``model.zip``    the SB3 zip, with the run config appended as its member ``sb3_pcdqn.yaml``
``run.json``     wall time, timesteps, the last interval's outcome rates, device, versions, host
``DONE``         the completion marker, written last

Every file is written to a temporary name and renamed into place, so a killed run leaves no
truncated file, and a folder without ``DONE`` is an unfinished run that a rerun starts again. A run
that fails (an error, not a kill) removes its folder, so nothing half-written stays behind.

Learners: ``pcdqn`` (:class:`~sb3_pcdqn.PCDQN`), and the external baselines ``sb3_dqn`` (SB3's
``DQN``) and ``qrdqn`` (sb3-contrib's ``QRDQN``), both with trial budgets
(:mod:`sb3_pcdqn.dqn.trials`). The baselines get PCDQN's default for every hyperparameter they
share with it (so that a comparison changes the algorithm only) and the same ``net_arch``.
"""

from __future__ import annotations

import inspect
import io
import json
import os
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

from sb3_pcdqn.dqn.pcdqn import PCDQN
from sb3_pcdqn.dqn.trials import DivergenceError, LearnProgress, TrialDQN, TrialQRDQN
from sb3_pcdqn.envs.vec_env import MinefieldVecEnv, make_minefield_vec_env
from sb3_pcdqn.evaluation import outcome_rates
from sb3_pcdqn.experiments.config import RunConfig

DONE = "DONE"
TRIAL_COLUMNS = ("trial", "world", "steps", "arrived", "hit_mine", "collision", "timeout", "team_return")
CONFIG_MEMBER = "sb3_pcdqn.yaml"


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        tmp.unlink(missing_ok=True)  # a failed write leaves nothing half-written behind
        raise named_error(err, path) from None


def named_error(err: BaseException, path: Path) -> BaseException:
    """``err``, or for an OS error that names no file (a failed write), the same error naming ``path``."""
    if isinstance(err, OSError) and err.filename is None and err.errno is not None:
        return type(err)(err.errno, err.strerror, str(path))
    return err


def is_finished(run_dir: Path) -> bool:
    return (Path(run_dir) / DONE).is_file()


def remove_temporaries(folder: Path) -> list[Path]:
    """Delete the temporary files a killed writer left in ``folder`` (not below it); returns them.

    They are the hidden ``.NAME.tmp-PID`` files of :func:`write_atomic` and ``.NAME.XXXX.tmp`` of the
    report's writer. Call it only while holding the folder's lock, when no writer can be working.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    stale = [p for p in folder.iterdir() if is_temporary(p) and p.is_file()]
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


def is_temporary(path: Path) -> bool:
    """A writer's temporary file: ``.NAME.tmp-PID`` (:func:`write_atomic`) or ``.NAME.XXXX.tmp`` (the report's)."""
    return path.name.startswith(".") and (".tmp-" in path.name or path.name.endswith(".tmp"))


class TrialRecorder(BaseCallback):
    """Collects the ``infos[i]["trial"]`` records of every step, in finishing order."""

    def __init__(self) -> None:
        super().__init__()
        self.records: list[dict[str, Any]] = []

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if info and "trial" in info:
                self.records.append(info["trial"])
        return True


def _pcdqn_defaults() -> dict[str, Any]:
    params = inspect.signature(PCDQN.__init__).parameters
    return {k: p.default for k, p in params.items() if p.default is not inspect.Parameter.empty}


def build_model(run: RunConfig, env: MinefieldVecEnv, device: str = "auto",
                tensorboard_log: str | None = None) -> BaseAlgorithm:
    """The run's learner on ``env``, seeded with the run's seed, on ``device``, logging to ``tensorboard_log``."""
    algo = dict(run.algo)
    algo.update(device=device, tensorboard_log=tensorboard_log)
    policy_kwargs: dict[str, Any] = {"net_arch": list(algo.pop("net_arch", [256]))}
    if run.learner == "pcdqn":
        if "dueling_net_arch" in algo:
            policy_kwargs["dueling_net_arch"] = list(algo.pop("dueling_net_arch"))
        return PCDQN("MlpPolicy", env, seed=run.seed, policy_kwargs=policy_kwargs, **algo)
    cls: type[BaseAlgorithm] = TrialDQN if run.learner == "sb3_dqn" else TrialQRDQN
    if run.learner == "qrdqn":
        policy_kwargs["n_quantiles"] = int(algo.pop("n_quantiles", 50))
    accepted = inspect.signature(cls.__init__).parameters
    shared = {k: v for k, v in _pcdqn_defaults().items() if k in accepted and k not in ("policy", "env", "seed",
              "policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs", "verbose", "device",
              "tensorboard_log", "_init_setup_model")}
    return cls("MlpPolicy", env, seed=run.seed, policy_kwargs=policy_kwargs, **{**shared, **algo})


def trials_csv(records: list[dict[str, Any]]) -> str:
    """The ``trials.csv`` text for trial records (fixed float format: same records, same bytes)."""
    lines = [",".join(TRIAL_COLUMNS)]
    for r in records:
        lines.append(f"{r['index']},{r['world']},{r['steps']},{r['arrived']},{r['hit_mine']},{r['collision']},"
                     f"{r['timeout']},{r['team_return']:.6f}")
    return "\n".join(lines) + "\n"


def save_model(model: BaseAlgorithm, run: RunConfig, path: Path) -> None:
    """``model.save`` with the run config appended as ``sb3_pcdqn.yaml``, renamed into place."""
    buffer = io.BytesIO()
    model.save(buffer)
    with zipfile.ZipFile(buffer, "a") as archive:
        archive.writestr(CONFIG_MEMBER, yaml.safe_dump(run.to_dict(), sort_keys=False))
    write_atomic(path, buffer.getvalue())


def last_interval(records: list[dict[str, Any]], interval: int) -> dict[str, Any]:
    """The outcome rates of the last ``interval`` trials of ``records`` (all of them if fewer), with their
    first and last trial numbers: ``{"first": i, "last": j, "rates": {outcome: share of agents}}``."""
    tail = records[-interval:]
    return {"first": tail[0]["index"], "last": tail[-1]["index"], "rates": outcome_rates(tail)}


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
        _check_run_folder(run_dir)
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    torch.set_num_threads(1)
    try:
        return _train_into(run, run_dir, progress, device, tensorboard_log)
    except Exception:  # a failed run leaves no folder behind (a killed one leaves it without DONE)
        shutil.rmtree(run_dir, ignore_errors=True)
        raise


def _check_run_folder(run_dir: Path) -> None:
    """Refuse to empty a folder that is not a run folder (a mistyped ``--out`` must not delete anything).

    A run folder is one with a ``config.yaml`` (written first by every run), or an empty one.
    """
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir} exists and is not a folder; pass a new or empty run folder")
    if (run_dir / "config.yaml").is_file():
        return
    for path in run_dir.iterdir():
        if not is_temporary(path):
            raise ValueError(f"{run_dir} is not a run folder (it holds {path.name!r} and no config.yaml); pass a "
                             "new or empty run folder")


def _train_into(run: RunConfig, run_dir: Path, progress: bool, device: str,
                tensorboard_log: str | None) -> dict[str, Any]:
    write_atomic(run_dir / "config.yaml", yaml.safe_dump(run.to_dict(), sort_keys=False))
    started = datetime.now(timezone.utc)
    t0 = time.perf_counter()
    env = make_minefield_vec_env(n_worlds=run.train.n_worlds, seed=run.seed, **run.env)
    model = build_model(run, env, device=device, tensorboard_log=tensorboard_log)
    recorder = TrialRecorder()
    callbacks: list[BaseCallback] = [recorder, LearnProgress(f"train {run.run_id}")] if progress else [recorder]
    try:
        model.learn(total_trials=run.train.trials, callback=callbacks, tb_log_name=run.run_id)  # type: ignore[call-arg]
    except DivergenceError as err:
        raise DivergenceError(f"run {run.run_id}: {err}") from None
    records = recorder.records[: run.train.trials]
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
