"""Optuna tuning through the installed ``sb3-pcdqn tune`` command (README, Command line;
:mod:`sb3_pcdqn.experiments.tuning.tune`).

Every test runs the CLI as a user would, in a subprocess whose working folder is a pytest tmp folder,
on a tiny tune file (8x8 field, 2 agents, 60 training trials: one Optuna trial takes a few seconds).

The PostgreSQL tests need a server: ``SB3_PCDQN_TEST_POSTGRES`` (a URL whose role may CREATE DATABASE;
``.ci/run`` starts one and exports it). Unset in CI is an error; unset locally, the tests try
``postgresql://sb3pcdqn:sb3pcdqn@127.0.0.1:5432/postgres`` and skip when nothing answers there.
Each test gets a fresh database ``tune_<uuid hex>``, dropped afterwards.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import math
import os
import re
import shutil
import signal
import subprocess
import time
import uuid
import warnings
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import optuna
import pytest
import yaml
from cli_helpers import run_cases, run_cli, start_cli

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DEFAULT_POSTGRES = "postgresql://sb3pcdqn:sb3pcdqn@127.0.0.1:5432/postgres"
# tune.py DEFAULT_SEARCH: the five pheromone / reward knobs and their documented ranges
DEFAULT_KNOBS = {"sigma": (0.0, 1.0), "lambda_": (0.0, 1.0), "beta": (0.0, 1.0), "evaporation": (0.001, 1.0),
                 "c": (0.05, 1.0)}

TINY: dict[str, Any] = {
    "name": "tinytune",
    "env": {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20},
    "algo": {"learning_starts": 200, "buffer_size": 5000, "batch_size": 32},
    "train": {"trials": 60, "interval": 20, "n_worlds": 2},
    "grid": {"seed": [0, 1]},
    "tune": {"objective_trials": 20, "startup_trials": 2, "heartbeat_s": 1},
}

State = optuna.trial.TrialState


# ---------------------------------------------------------------------------- helpers
def _tune_data(**changes: Any) -> dict[str, Any]:
    """TINY with top-level sections updated (a dict merges into the section, None removes it)."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in TINY.items()}
    for section, values in changes.items():
        if values is None:
            data.pop(section, None)
        elif isinstance(values, dict) and isinstance(data.get(section), dict):
            data[section] = {**data[section], **values}
        else:
            data[section] = values
    return data


def _write_tune(path: Path, **changes: Any) -> Path:
    path.write_text(yaml.safe_dump(_tune_data(**changes), sort_keys=False))
    return path


def _kill(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)


def _read_trials(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    text = path.read_text()
    return text.splitlines()[0].split(","), list(csv.DictReader(io.StringIO(text)))


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` -> its bytes (None for a folder)."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes()) for p in sorted(root.rglob("*"))}


def _storage(url: str) -> optuna.storages.RDBStorage:
    """A plain storage (no heartbeat) for reading a study from the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return optuna.storages.RDBStorage(url)


def _trials(storage: optuna.storages.RDBStorage, name: str) -> list[optuna.trial.FrozenTrial]:
    return optuna.load_study(study_name=name, storage=storage).get_trials(deepcopy=False)


_TRIAL_LINE = re.compile(r"tune \S+: trial \d+ (COMPLETE|PRUNED|FAIL)\b.*; \d+/\d+ complete$")


def _one_error_line(proc: subprocess.CompletedProcess[str], verb: str = "tune") -> str:
    """The CLI's single ``sb3-pcdqn VERB: error: ...`` line (and nothing else on stderr but the progress
    lines of finished trials)."""
    lines = [line for line in proc.stderr.splitlines() if line.strip() and not _TRIAL_LINE.fullmatch(line)]
    assert "Traceback" not in proc.stderr, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f"sb3-pcdqn {verb}: error: "), proc.stderr
    return lines[0]


# ---------------------------------------------------------------------------- PostgreSQL
def _postgres_base_url() -> str:
    url = os.environ.get("SB3_PCDQN_TEST_POSTGRES")
    if url:
        return url
    if os.environ.get("CI"):
        pytest.fail("SB3_PCDQN_TEST_POSTGRES is not set: CI must provide PostgreSQL (see .ci/run)")
    return DEFAULT_POSTGRES


@pytest.fixture
def postgres_server() -> str:
    """The server URL (its maintenance database); skipped locally when no server answers the default URL."""
    import sqlalchemy as sa

    url = _postgres_base_url()
    engine = sa.create_engine(url, isolation_level="AUTOCOMMIT")
    try:
        with engine.connect() as conn:
            conn.execute(sa.text("SELECT 1"))
    except sa.exc.OperationalError as err:
        if os.environ.get("SB3_PCDQN_TEST_POSTGRES") or os.environ.get("CI"):
            pytest.fail(f"PostgreSQL at SB3_PCDQN_TEST_POSTGRES does not answer: {err}".splitlines()[0])
        pytest.skip(f"no PostgreSQL at {DEFAULT_POSTGRES} (set SB3_PCDQN_TEST_POSTGRES)")
    finally:
        engine.dispose()
    return url


@pytest.fixture
def postgres_url(postgres_server: str) -> Iterator[str]:
    """A fresh database on the server for this test; dropped (connections and all) afterwards."""
    import sqlalchemy as sa

    name = f"tune_{uuid.uuid4().hex}"
    admin = sa.create_engine(postgres_server, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(sa.text(f'CREATE DATABASE "{name}"'))
        yield sa.engine.make_url(postgres_server).set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as conn:
            conn.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def _wait_until_blocked(url: str, procs: list[subprocess.Popen[str]], count: int, timeout: float) -> None:
    """Wait until ``count`` sessions on the database wait for a lock (or a worker ended, or ``timeout`` passed)."""
    import sqlalchemy as sa

    engine = sa.create_engine(url, isolation_level="AUTOCOMMIT")
    query = sa.text("SELECT count(*) FROM pg_stat_activity WHERE datname = current_database() "
                    "AND wait_event_type = 'Lock' AND pid <> pg_backend_pid()")
    deadline = time.monotonic() + timeout
    try:
        with engine.connect() as conn:
            while time.monotonic() < deadline and all(p.poll() is None for p in procs):
                if (conn.execute(query).scalar() or 0) >= count:
                    return
                time.sleep(0.1)
    finally:
        engine.dispose()


def test_two_postgres_workers_share_one_study_and_run_exactly_the_budget(tmp_path: Path, postgres_url: str) -> None:
    """Two ``tune`` processes on one PostgreSQL study run 4 COMPLETE trials together; surplus ones are FAIL.

    Both start together on an empty database, as workers on several machines do on a study's first
    run. So that their first steps on it (creating Optuna's schema) really overlap, and not only when
    the timing happens to, the test holds the first object of that schema (the ``studydirection``
    type) uncommitted until both workers wait for it (at most 30 s), then rolls it back.
    """
    import sqlalchemy as sa

    # one seed and no pruning (every trial trains fully, quickly); heartbeats slow enough that a busy CPU
    # cannot stale a live trial; the search named by the aliases sigma, lambda, beta, rho, c
    aliases = {"sigma": "sigma", "lambda": "lambda_", "beta": "beta", "rho": "evaporation", "c": "c"}
    search = {alias: dict(zip(("low", "high"), DEFAULT_KNOBS[knob])) for alias, knob in aliases.items()}
    tune = _write_tune(tmp_path / "tiny.yaml", grid={"seed": [0]}, search=search,
                       tune={"pruner": "none", "heartbeat_s": 5})
    args = ["tune", tune.name, "--trials", 4, "--storage", postgres_url, "--study", "s"]
    gate = sa.create_engine(postgres_url)
    procs: list[subprocess.Popen[str]] = []
    try:
        with gate.connect() as conn:
            held = conn.begin()
            conn.execute(sa.text("CREATE TYPE studydirection AS ENUM ('gate')"))
            procs = [start_cli([*args[:2], "--out", f"out{i}", *args[2:]], tmp_path, text=True) for i in (0, 1)]
            _wait_until_blocked(postgres_url, procs, count=2, timeout=30)
            held.rollback()
        results = [proc.communicate(timeout=240) for proc in procs]
    finally:
        gate.dispose()
        for proc in procs:
            _kill(proc)
    for i, (proc, (_, err)) in enumerate(zip(procs, results)):
        assert proc.returncode == 0, f"worker {i}: {err}"
    storage = _storage(postgres_url)
    try:
        trials = _trials(storage, "s")
    finally:
        storage.engine.dispose()
    states = [t.state for t in trials]
    assert states.count(State.COMPLETE) == 4, states
    for t in trials:
        if t.state != State.COMPLETE:
            # a surplus trial is FAIL with user attribute 'surplus', and it never trained or sampled
            assert t.state == State.FAIL and t.user_attrs.get("surplus"), (t.number, t.state, t.user_attrs)
            assert not t.intermediate_values and not t.params, (t.number, t.params, t.intermediate_values)
        else:
            assert t.value is not None and 0.0 <= t.value <= 1.0, t.value
            assert set(t.params) == {f"env.{k}" for k in DEFAULT_KNOBS}, t.params  # aliases name the env knobs
    for i in (0, 1):  # each worker writes the outputs in its own --out (the study as it saw it at its end)
        assert (tmp_path / f"out{i}" / "trials.csv").is_file() and (tmp_path / f"out{i}" / "best.yaml").is_file()
        assert not (tmp_path / f"out{i}" / "study.db").exists()  # the study lives in PostgreSQL


def test_killed_postgres_worker_trial_is_failed_by_heartbeat_and_retried(tmp_path: Path, postgres_url: str) -> None:
    """SIGKILL a worker mid-trial: the next worker marks the trial FAIL (heartbeat), reruns it, and completes."""
    tune = _write_tune(tmp_path / "slow.yaml", train={"trials": 120, "interval": 20, "n_worlds": 2},
                       grid={"seed": [0]}, tune={"pruner": "none", "heartbeat_s": 1})
    common = ["--trials", 2, "--storage", postgres_url, "--study", "s"]
    storage = _storage(postgres_url)  # creates the schema first, so that it is not raced with the worker
    first = start_cli(["tune", tune.name, "--out", "out1", *common], tmp_path, text=True)
    try:
        running = None
        deadline = time.monotonic() + 90
        while running is None:
            assert first.poll() is None, f"the first worker ended before a trial ran: {first.communicate()}"
            assert time.monotonic() < deadline, "no RUNNING trial with its parameters within 90 s"
            try:
                running = next((t for t in _trials(storage, "s")  # every knob suggested: the trial trains
                                if t.state == State.RUNNING and len(t.params) == len(DEFAULT_KNOBS)), None)
            except KeyError:  # the study is not created yet
                pass
            if running is None:
                time.sleep(0.2)
        os.kill(first.pid, signal.SIGKILL)
        first.communicate(timeout=60)
        assert first.returncode == -signal.SIGKILL
        killed = running.number
        assert {t.number: t.state for t in _trials(storage, "s")}[killed] == State.RUNNING  # nobody failed it yet

        second = run_cli(["tune", tune.name, "--out", "out2", *common], tmp_path)
        assert second.returncode == 0, second.stderr
        trials = {t.number: t for t in _trials(storage, "s")}
    finally:
        _kill(first)
        storage.engine.dispose()

    states = {n: t.state for n, t in trials.items()}
    assert trials[killed].state == State.FAIL, states
    assert not trials[killed].user_attrs.get("surplus")  # failed by its stale heartbeat, not as a surplus trial
    # RetryHeartbeatStaleTrialCallback (optuna 5.1): the retry is a new trial with system attributes
    # failed_trial = the original's number and retry_history = [the original's number], and the same params
    retries = [t for t in trials.values() if t.system_attrs.get("failed_trial") == killed]
    assert len(retries) == 1, {n: t.system_attrs for n, t in trials.items()}
    retry = retries[0]
    assert retry.number > killed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        assert optuna.storages.RetryHeartbeatStaleTrialCallback.retried_trial_number(retry) == killed
    assert retry.system_attrs.get("retry_history") == [killed]
    assert retry.params == running.params
    assert retry.state == State.COMPLETE, states  # the next worker ran it
    assert list(states.values()).count(State.COMPLETE) == 2, states
    assert not [n for n, s in states.items() if s in (State.RUNNING, State.WAITING)], states


def test_bad_storage_url_exits_2_with_one_line_and_writes_nothing(tmp_path: Path, postgres_server: str) -> None:
    """A PostgreSQL URL the server refuses, and a URL of no SQLAlchemy dialect: exit 2, one line, no --out."""
    import sqlalchemy as sa

    server = sa.engine.make_url(postgres_server)
    refused = server.set(username="nobody", password="wrong", database="nodb").render_as_string(hide_password=False)
    tune = _write_tune(tmp_path / "tiny.yaml")
    before = _snapshot(tmp_path)
    urls = {"refused": refused, "no_dialect": "notadialect://x"}
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {case: pool.submit(run_cli, ["tune", tune.name, "--out", f"out_{case}", "--trials", 2,
                                               "--storage", url], tmp_path) for case, url in urls.items()}
        results = {case: future.result() for case, future in futures.items()}
    for case, proc in results.items():
        assert proc.returncode == 2, (case, proc.returncode, proc.stderr)
        line = _one_error_line(proc)
        shown = urls[case].replace(":wrong@", ":***@")  # the password is masked in messages
        assert "storage" in line and shown in line and "wrong@" not in line, (case, line)
        assert proc.stdout == ""
    assert _snapshot(tmp_path) == before  # no --out folder, no study.db, nothing else


# ---------------------------------------------------------------------------- SQLite, end to end
def test_sqlite_tune_end_to_end_outputs_feed_train_and_include(tmp_path: Path) -> None:
    """Default storage: study.db, trials.csv, best.yaml and the PNGs; best.yaml drives train and include:."""
    from sb3_pcdqn.experiments.schema.grid_file import load_grid

    tune = _write_tune(tmp_path / "tiny.yaml", tune={"pruner": "none"})  # every trial trains fully: 3 trials
    out = tmp_path / "out"
    proc = run_cli(["tune", tune.name, "--out", "out", "--trials", 3], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (out / "study.db").is_file()
    assert f"optuna-dashboard sqlite:///{(out / 'study.db').resolve()}" in proc.stdout
    if importlib.util.find_spec("optuna_dashboard") is None:  # the hint says how to install it
        assert 'pip install "sb3-pcdqn[dashboard]"' in proc.stdout

    header, rows = _read_trials(out / "trials.csv")
    assert header[:2] == ["number", "state"] and header[-2:] == ["value", "duration_s"], header
    assert set(header[2:-2]) == {f"params_env.{k}" for k in DEFAULT_KNOBS}, header
    complete = [r for r in rows if r["state"] == "COMPLETE"]
    assert len(complete) == 3, rows
    for row in complete:
        assert 0.0 <= float(row["value"]) <= 1.0 and float(row["duration_s"]) > 0, row
        for knob, (low, high) in DEFAULT_KNOBS.items():
            assert low <= float(row[f"params_env.{knob}"]) <= high, (knob, row)

    # one progress line per finished trial: number, state, value, the best so far, the COMPLETE count
    lines = [line for line in proc.stderr.splitlines() if line.startswith("tune tinytune: trial ")]
    assert len(lines) == 3, proc.stderr
    best_so_far = -1.0
    for k, (line, row) in enumerate(zip(lines, sorted(complete, key=lambda r: int(r["number"])))):
        value = float(row["value"])
        best_so_far = max(best_so_far, value)
        assert line.startswith(f"tune tinytune: trial {row['number']} COMPLETE, value {value:.4f}; "
                               f"best {best_so_far:.4f} (trial "), line
        assert line.endswith(f"; {k + 1}/3 complete"), line
    assert "\r" not in proc.stderr

    best = yaml.safe_load((out / "best.yaml").read_text())
    assert set(best) == {"env"} and set(best["env"]) == set(DEFAULT_KNOBS), best
    top = max(float(r["value"]) for r in complete)
    best_rows = [r for r in complete if float(r["value"]) == top]  # ties: any of them may be the best
    assert any(all(math.isclose(best["env"][k], float(r[f"params_env.{k}"]), rel_tol=1e-8, abs_tol=1e-12)
                   for k in DEFAULT_KNOBS) for r in best_rows), (best, best_rows)
    for png in ("optimization_history.png", "param_importances.png"):
        assert (out / png).read_bytes()[:8] == PNG_SIGNATURE, png

    # best.yaml laid over a grid file with train --override ...
    grid = tmp_path / "grid.yaml"
    grid.write_text(yaml.safe_dump(_tune_data(tune=None, grid={"seed": [0]}), sort_keys=False))
    trained = run_cli(["train", grid.name, "--override", "out/best.yaml", "--trials", 20, "--out", "run",
                    "--no-progress"], tmp_path)
    assert trained.returncode == 0, trained.stderr
    env = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["env"]
    for knob, value in best["env"].items():
        assert math.isclose(env[knob], value, rel_tol=1e-12), (knob, env[knob], value)
    assert env["size"] == 8 and env["n_agents"] == 2  # the grid file's own knobs stay

    # ... and taken by a grid file with include: best.yaml (a file next to it)
    folder = tmp_path / "inc"
    folder.mkdir()
    shutil.copy(out / "best.yaml", folder / "best.yaml")
    (folder / "grid.yaml").write_text(yaml.safe_dump({"include": "best.yaml", **_tune_data(tune=None)},
                                                     sort_keys=False))
    env = load_grid(folder / "grid.yaml").runs()[0].env
    for knob, value in best["env"].items():
        assert math.isclose(getattr(env, knob), value, rel_tol=1e-12), (knob, getattr(env, knob), value)

    # the same command again: the study resumes, already holds its 3 COMPLETE trials, and runs none
    again = run_cli(["tune", tune.name, "--out", "out", "--trials", 3], tmp_path)
    assert again.returncode == 0, again.stderr
    assert "out: 3 COMPLETE trials" in again.stdout
    _, rows_again = _read_trials(out / "trials.csv")
    assert [r for r in rows_again if r["state"] == "COMPLETE"] == complete
    study = optuna.load_study(study_name="tinytune", storage=f"sqlite:///{out / 'study.db'}")
    assert len(study.get_trials(states=(State.COMPLETE,))) == 3
    # the objective: success over the last objective_trials (here = one interval) averaged over the 2 seeds;
    # the intervals are reported with steps counted across the seeds in order (3 per seed)
    for t in study.get_trials(states=(State.COMPLETE,)):
        assert sorted(t.intermediate_values) == list(range(6)), t.intermediate_values
        iv = t.intermediate_values
        assert t.value is not None and math.isclose(t.value, (iv[2] + iv[5]) / 2, abs_tol=1e-12), (t.value, iv)


# ---------------------------------------------------------------------------- pruning
def test_median_pruner_prunes_a_trial_that_cannot_succeed(tmp_path: Path) -> None:
    """max_steps 2 cannot reach the goal on an 8x8 field: once max_steps 40 has completed, such a trial is PRUNED.

    Random sampler, seed 0, choices [2, 40]: it draws 40, 2, 40, ... (deterministic), so trial 0
    completes with max_steps 40, trial 1 (max_steps 2, success 0) is pruned as soon as the warm-up
    (the first half of the first seed's intervals) is over, and trial 2 completes the budget.
    """
    trials, interval = 60, 10
    tune = _write_tune(tmp_path / "prune.yaml", train={"trials": trials, "interval": interval, "n_worlds": 2},
                       grid={"seed": [0]}, search={"env.max_steps": {"choices": [2, 40]}},
                       tune={"sampler": "random", "pruner": "median", "seed": 0, "startup_trials": 1,
                             "objective_trials": 20, "heartbeat_s": 1})
    proc = run_cli(["tune", tune.name, "--out", "out", "--trials", 2], tmp_path)
    assert proc.returncode == 0, proc.stderr
    _, rows = _read_trials(tmp_path / "out" / "trials.csv")
    pruned = [r for r in rows if r["state"] == "PRUNED"]
    assert pruned, rows
    assert [(r["state"], r["params_env.max_steps"]) for r in rows] == [
        ("COMPLETE", "40"), ("PRUNED", "2"), ("COMPLETE", "40")], rows
    study = optuna.load_study(study_name="tinytune", storage=f"sqlite:///{tmp_path / 'out' / 'study.db'}")
    n_intervals = trials // interval
    for t in study.get_trials(states=(State.PRUNED,)):
        steps = sorted(t.intermediate_values)
        # not pruned during the warm-up, and stopped before training to the end
        assert n_intervals // 2 <= steps[-1] < n_intervals - 1, steps
        assert steps == list(range(steps[-1] + 1)), steps  # one report per interval, in order
    complete = study.get_trials(states=(State.COMPLETE,))
    assert all(len(t.intermediate_values) == n_intervals for t in complete)
    # deterministic training: the same parameters and seeds give the same value
    assert complete[0].value is not None and complete[0].value > 0 and complete[0].value == complete[1].value


# ---------------------------------------------------------------------------- bad input
# id: (tune-file changes, extra CLI args, strings the error line must hold, argparse usage?)
BAD_TUNE: dict[str, tuple[dict[str, Any], list[Any], list[str], bool]] = {
    "unknown_env_knob": ({"search": {"env.nonsense": {"low": 0, "high": 1}}}, [],
                         ["bad.yaml:", "search.env.nonsense", "unknown env knob"], False),
    "unknown_algo_key": ({"search": {"algo.dueling_net": {"low": 0, "high": 1}}}, [],
                         ["bad.yaml:", "search.algo.dueling_net", "pcdqn"], False),
    "algo_key_not_for_learner": ({"variants": {"dqn": {"learner": "sb3_dqn"}},
                                  "grid": {"seed": [0], "variant": ["dqn"]},
                                  "search": {"algo.dueling": {"choices": [True, False]}}}, [],
                                 ["bad.yaml:", "search.algo.dueling", "sb3_dqn"], False),
    "inverted_range": ({"search": {"env.sigma": {"low": 0.8, "high": 0.2}}}, [],
                       ["bad.yaml:", "search.env.sigma", "0.8", "0.2"], False),
    "range_end_out_of_range": ({"search": {"env.sigma": {"low": 0.0, "high": 2.0}}}, [],
                               ["bad.yaml:", "search.env.sigma", "2.0"], False),
    "log_range_from_zero": ({"search": {"algo.learning_rate": {"low": 0, "high": 0.01, "log": True}}}, [],
                            ["bad.yaml:", "search.algo.learning_rate", "log"], False),
    "unknown_tune_key": ({"tune": {"trials": 5}}, [], ["bad.yaml:", "tune.trials", "unknown key"], False),
    "unknown_sampler": ({"tune": {"sampler": "cmaes"}}, [], ["bad.yaml:", "tune.sampler", "cmaes"], False),
    "objective_trials_over_train_trials": ({"tune": {"objective_trials": 61}}, [],
                                           ["bad.yaml:", "tune.objective_trials", "60"], False),
    "grid_axis_other_than_seed": ({"grid": {"seed": [0, 1], "env.n_mines": [2, 3]}}, [], ["bad.yaml:", "grid"], False),
    "zero_trials": ({}, ["--trials", 0], ["--trials", "'0'"], True),
    "bad_storage_url": ({}, ["--storage", "notadialect://x"], ["storage", "notadialect://x"], False),
}


def _bad_tune_run(case: str, root: Path) -> tuple[subprocess.CompletedProcess[str], dict, dict]:
    changes, extra, _, _ = BAD_TUNE[case]
    cwd = root / case
    cwd.mkdir()
    _write_tune(cwd / "bad.yaml", **changes)
    before = _snapshot(cwd)
    proc = run_cli(["tune", "bad.yaml", "--out", "out", *extra], cwd, timeout=120)
    return proc, before, _snapshot(cwd)


@pytest.fixture(scope="module")
def bad_tune_results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Every bad-input case, run up to four at a time (each one is a fresh process: ~2 s of imports)."""
    return run_cases(BAD_TUNE, _bad_tune_run, tmp_path_factory.mktemp("bad_tune"))


@pytest.mark.parametrize("case", list(BAD_TUNE))
def test_bad_tune_input_exits_2_with_one_line_and_writes_nothing(bad_tune_results: dict[str, Any],
                                                                 case: str) -> None:
    _, _, expected, usage = BAD_TUNE[case]
    proc, before, after = bad_tune_results[case]
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("sb3-pcdqn tune: error: ")]
    assert len(errors) == 1, proc.stderr
    if usage:  # argparse: its usage synopsis, then the one error line
        assert lines[0].startswith("usage: ") and lines[-1] == errors[0], proc.stderr
        assert all(line.startswith(" ") for line in lines[1:-1]), proc.stderr
    else:
        assert lines == errors, proc.stderr
    for text in expected:
        assert text in errors[0], (text, errors[0])
    assert after == before  # nothing written: no out/, no study.db
    assert "out" not in after


# ---------------------------------------------------------------------------- diverging trials
def test_a_diverging_trial_is_failed_and_never_the_best(tmp_path: Path) -> None:
    search = {"algo.learning_rate": {"choices": [1.0e30, 1.0e-3]}}
    tune = _write_tune(tmp_path / "div.yaml", grid={"seed": [0]}, search=search,
                       tune={"pruner": "none", "sampler": "random", "seed": 0})  # draws 1e-3, 1e30, 1e-3
    proc = run_cli(["tune", tune.name, "--out", "out", "--trials", 2], tmp_path)
    assert proc.returncode == 0, proc.stderr
    _, rows = _read_trials(tmp_path / "out" / "trials.csv")
    failed = [r for r in rows if r["state"] == "FAIL"]
    complete = [r for r in rows if r["state"] == "COMPLETE"]
    assert failed and all(float(r["params_algo.learning_rate"]) == 1.0e30 for r in failed), rows
    assert len(complete) == 2 and all(float(r["params_algo.learning_rate"]) == 1.0e-3 for r in complete), rows
    assert yaml.safe_load((tmp_path / "out" / "best.yaml").read_text()) == {"algo": {"learning_rate": 1.0e-3}}


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_study_whose_trials_all_diverge_stops_with_one_line(tmp_path: Path, jobs: int) -> None:
    """With two worker processes the first one's error is the parent's one line."""
    tune = _write_tune(tmp_path / "div.yaml", grid={"seed": [0]}, search={"algo.learning_rate": {"choices": [1.0e30]}},
                       tune={"pruner": "none"})
    proc = run_cli(["tune", tune.name, "--out", "out", "--trials", 1, "--jobs", jobs], tmp_path)
    assert proc.returncode == 2
    line = _one_error_line(proc)
    assert "10 trials of the study diverged" in line and "non-finite loss" in line and "search" in line, line
    progress = [line for line in proc.stderr.splitlines() if _TRIAL_LINE.fullmatch(line)]
    assert len(progress) >= 10 and all(" FAIL (diverged); no COMPLETE trial yet; 0/1 complete" in p
                                       for p in progress), proc.stderr


def test_sampler_seed_is_the_files_for_the_first_worker_of_a_new_study_only() -> None:
    from sb3_pcdqn.experiments.tuning.tune import sampler_seed
    from sb3_pcdqn.experiments.tuning.tune_config import load_tune

    tune = load_tune(Path(__file__).resolve().parents[1] / "sb3_pcdqn" / "grids" / "tune.yaml")
    assert sampler_seed(tune, 0, 0) == tune.seed
    others = {sampler_seed(tune, index, existing) for index, existing in ((1, 0), (2, 0), (0, 5), (1, 5))}
    assert tune.seed not in others and len(others) == 4


def test_two_workers_and_a_resumed_study_never_propose_the_same_point(tmp_path: Path) -> None:
    """One seed for every worker made each proposal twice (random sampler, TPE's startup trials)."""
    tune = _write_tune(tmp_path / "par.yaml", grid={"seed": [0]}, train={"trials": 40, "interval": 20},
                       tune={"pruner": "none", "sampler": "random", "objective_trials": 20})
    proc = run_cli(["tune", tune.name, "--out", "out", "--trials", 4, "--jobs", 2], tmp_path)
    assert proc.returncode == 0, proc.stderr
    resumed = run_cli(["tune", tune.name, "--out", "out", "--trials", 6], tmp_path)  # two more, one worker
    assert resumed.returncode == 0, resumed.stderr
    _, rows = _read_trials(tmp_path / "out" / "trials.csv")
    points = [tuple(v for k, v in r.items() if k.startswith("params_")) for r in rows if r["state"] == "COMPLETE"]
    assert len(points) == 6 and len(set(points)) == 6, points


def test_one_worker_on_a_new_study_proposes_the_same_points_every_time(tmp_path: Path) -> None:
    tune = _write_tune(tmp_path / "one.yaml", grid={"seed": [0]}, train={"trials": 40, "interval": 20},
                       tune={"pruner": "none", "sampler": "random", "objective_trials": 20})
    tables = []
    for out in ("a", "b"):
        proc = run_cli(["tune", tune.name, "--out", out, "--trials", 2], tmp_path)
        assert proc.returncode == 0, proc.stderr
        _, rows = _read_trials(tmp_path / out / "trials.csv")
        tables.append([{k: v for k, v in r.items() if k != "duration_s"} for r in rows])
    assert tables[0] == tables[1] and len(tables[0]) == 2
