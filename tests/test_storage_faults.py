"""Storage faults: a PostgreSQL server stopped in the middle of a shared grid or a tune study (``--jobs`` 1
and 2) is one ``StorageError`` line and exit 1; a shared-grid worker waits for runs other workers hold
and takes a dead worker's once its heartbeat goes stale, and one that stops with runs missing names them
and exits 5; a tune study that reaches its budget writes its outputs and exits 0 though a worker died.

The lost-server cases run a PostgreSQL server of their own (``initdb`` in a temporary folder, as the
``postgres`` user when run as root, on a free port) and stop it, so that the server every other test
shares is never touched.
"""

from __future__ import annotations

import glob
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import optuna
import pytest
import yaml
from cli_helpers import CLI, run_cli, tiny_tune

from sb3_pcdqn.experiments.running import grid as grid_module
from sb3_pcdqn.experiments.running.grid import run_grid
from sb3_pcdqn.experiments.schema.grid_file import parse_grid

GRID = {"name": "faults", "env": {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20},
        "algo": {"learning_starts": 200, "buffer_size": 5000, "batch_size": 32},
        "train": {"trials": 60, "interval": 20, "n_worlds": 2}, "grid": {"seed": [0, 1, 2]}}
LOST = re.compile(r"sb3-pcdqn (grid|tune): error: storage postgresql://postgres@127\.0\.0\.1:\d+/postgres: failed "
                  r"\(OperationalError: [^\n]+\)")


# ---------------------------------------------------------------------------- a private PostgreSQL server
def _postgres_bin() -> Path | None:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=lambda p: int(Path(p).parts[-3]))
    initdb = found[-1] if found else shutil.which("initdb")
    return Path(initdb).parent if initdb else None


class Server:
    """A PostgreSQL server in a temporary folder: :meth:`start`, :meth:`stop` (fast shutdown), :attr:`url`."""

    def __init__(self, bin_dir: Path) -> None:
        self.bin = bin_dir
        self.root = os.geteuid() == 0  # PostgreSQL refuses to run as root: then as the postgres user
        self.dir = Path(tempfile.mkdtemp(prefix="sb3pcdqn-pg-"))
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.url = f"postgresql://postgres@127.0.0.1:{self.port}/postgres"
        if self.root:
            shutil.chown(self.dir, "postgres", "postgres")
        self._as_owner([str(self.bin / "initdb"), "-D", str(self.dir / "data"), "-A", "trust", "-U", "postgres",
                        "--no-sync"])

    def _as_owner(self, command: list[str]) -> None:
        if self.root:
            command = ["runuser", "-u", "postgres", "--", *command]
        subprocess.run(command, check=True, capture_output=True, timeout=120)

    def start(self) -> None:
        options = f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1 -c fsync=off"
        self._as_owner([str(self.bin / "pg_ctl"), "-D", str(self.dir / "data"), "-o", options, "-l",
                        str(self.dir / "log"), "-w", "start"])

    def stop(self) -> None:
        self._as_owner([str(self.bin / "pg_ctl"), "-D", str(self.dir / "data"), "-m", "fast", "-w", "stop"])

    def remove(self) -> None:
        subprocess.run(["runuser", "-u", "postgres", "--", str(self.bin / "pg_ctl"), "-D", str(self.dir / "data"),
                        "-m", "immediate", "stop"] if self.root else
                       [str(self.bin / "pg_ctl"), "-D", str(self.dir / "data"), "-m", "immediate", "stop"],
                       capture_output=True, timeout=60)
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    bin_dir = _postgres_bin()
    if bin_dir is None:
        if os.environ.get("CI") or os.environ.get("SB3_PCDQN_TEST_POSTGRES"):
            pytest.fail("PostgreSQL's initdb is not installed: CI must provide PostgreSQL (see .ci/run)")
        pytest.skip("PostgreSQL is not installed (no initdb)")
    server = Server(bin_dir)
    try:
        yield server
    finally:
        server.remove()


def _fresh(server: Server) -> str:
    """The server running, with an empty maintenance database: its URL."""
    import sqlalchemy as sa

    server.start()
    engine = sa.create_engine(server.url, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(sa.text("DROP SCHEMA public CASCADE; CREATE SCHEMA public"))
    engine.dispose()
    return server.url


def _heartbeats(url: str) -> int:
    """The trials with a heartbeat recorded (Optuna's ``trial_heartbeats`` table), 0 before it exists."""
    import sqlalchemy as sa

    engine = sa.create_engine(url)
    try:
        with engine.connect() as conn:
            return int(conn.execute(sa.text("SELECT count(*) FROM trial_heartbeats")).scalar() or 0)
    except sa.exc.SQLAlchemyError:
        return 0
    finally:
        engine.dispose()


def _running_trials(url: str) -> int:
    import sqlalchemy as sa

    engine = sa.create_engine(url)
    try:
        with engine.connect() as conn:
            return int(conn.execute(sa.text("SELECT count(*) FROM trials WHERE state = 'RUNNING'")).scalar() or 0)
    except sa.exc.SQLAlchemyError:  # the tables are not there yet
        return 0
    finally:
        engine.dispose()


@pytest.mark.parametrize("verb, jobs", [("grid", 1), ("grid", 2), ("tune", 1), ("tune", 2)])
def test_a_server_stopped_mid_run_is_one_storage_error_line(tmp_path, server, verb, jobs) -> None:
    url = _fresh(server)
    if verb == "grid":
        path = tmp_path / "g.yaml"
        path.write_text(yaml.safe_dump({**GRID, "train": {**GRID["train"], "trials": 200}}))
        args = ["grid", path, "--out", tmp_path / "out", "--storage", url, "--jobs", jobs, "--no-progress"]
    else:
        path = tmp_path / "t.yaml"
        path.write_text(yaml.safe_dump({**tiny_tune("lost"), "train": {"trials": 200, "interval": 20, "n_worlds": 2}}))
        args = ["tune", path, "--out", tmp_path / "out", "--trials", 20, "--storage", url, "--jobs", jobs,
                "--no-progress"]
    proc = subprocess.Popen([*CLI, *map(str, args)], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 120
        while _running_trials(url) < 1 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        time.sleep(1.0)  # well inside the trial's training
        server.stop()
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert LOST.fullmatch(stderr.strip()), stderr


# ---------------------------------------------------------------------------- a shared grid's workers
def _grid_file(tmp_path: Path) -> Path:
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(GRID))
    return path


def test_a_worker_waits_for_a_dead_worker_s_run_and_takes_it(tmp_path, monkeypatch) -> None:
    """Worker A (a process) is SIGKILLed while it trains a run; worker B, here, takes the other runs, waits for
    A's heartbeat to go stale (B checks with a 1 s heartbeat, so after 3 s), then trains A's run and reports."""
    url = f"sqlite:///{tmp_path / 'shared.db'}"
    out = tmp_path / "out"
    a = subprocess.Popen([*CLI, "grid", str(_grid_file(tmp_path)), "--out", str(out), "--storage", url,
                          "--no-progress"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob("runs/*/config.yaml")) and a.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert a.poll() is None, a.communicate()
        held = next(out.glob("runs/*/config.yaml")).parent.name
    finally:
        a.send_signal(signal.SIGKILL)
        a.wait()
    monkeypatch.setattr(grid_module, "SHARED_HEARTBEAT_S", 1)
    result = run_grid(parse_grid(GRID), out, progress=False, storage=url)
    assert sorted(result.done) == sorted(r.run_id for r in parse_grid(GRID).runs())  # A's run too, after A died
    assert result.missing == [] and result.failed == {}, result
    assert (out / "summary.csv").is_file()
    study = optuna.load_study(study_name="grid-faults", storage=url)
    retried = [t for t in study.trials if "failed_trial" in t.system_attrs]
    assert [t.user_attrs["run_id"] for t in retried] == [held]


def test_a_run_whose_worker_died_before_its_first_heartbeat_is_queued_again(tmp_path, monkeypatch) -> None:
    """A queued run's trial left RUNNING with no heartbeat and no run named (its worker killed between taking it
    and starting it) is never failed as stale: the waiting worker fails it after three heartbeats, queues its
    run again and trains it (it used to wait for it forever)."""
    from sb3_pcdqn.experiments.running.storage import storage_for

    url = f"sqlite:///{tmp_path / 'shared.db'}"
    runs = parse_grid(GRID).runs()
    study = grid_module._shared_study(storage_for(url), "grid-faults", [r.run_id for r in runs])
    with pytest.warns(UserWarning, match="Heartbeat of storage"):  # ask() outside optimize(): as a worker killed
        orphan = study.ask()  # ... between taking the first queued run and starting its heartbeat
    monkeypatch.setattr(grid_module, "SHARED_HEARTBEAT_S", 0.2)
    time.sleep(1.0)

    def hung(*_: Any) -> None:
        raise AssertionError("the worker waited for the orphan for 120 s")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(120)
    try:
        result = run_grid(parse_grid(GRID), tmp_path / "out", progress=False, storage=url)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert sorted(result.done) == sorted(r.run_id for r in runs) and result.missing == [], result
    states = {t.number: t.state for t in optuna.load_study(study_name="grid-faults", storage=url).trials}
    assert states[orphan.number] == optuna.trial.TrialState.FAIL


def test_a_worker_waits_for_a_run_another_worker_trains_and_the_last_to_finish_reports(tmp_path, monkeypatch) -> None:
    """Worker A (a process) takes the long run; worker B (here) does the short one, then waits for A (it used to
    stop at once, with no report and no word of the run A held) and writes the report once A is done."""
    url = f"sqlite:///{tmp_path / 'shared.db'}"
    out = tmp_path / "out"
    grid = {**GRID, "grid": {"train.trials": [400, 60]}}
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(grid))
    a = subprocess.Popen([*CLI, "grid", str(path), "--out", str(out), "--storage", url, "--no-progress"],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob("runs/*/config.yaml")) and a.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [p.parent.name for p in out.glob("runs/*/config.yaml")] == ["pcdqn__trials=400__seed=0"], a.poll()
        waited: list[float] = []
        sleep = time.sleep
        monkeypatch.setattr(grid_module.time, "sleep", lambda s: waited.append(s) or sleep(s))
        result = run_grid(parse_grid(grid), out, progress=False, storage=url)
        stdout, stderr = a.communicate(timeout=300)
    finally:
        if a.poll() is None:
            a.kill()
    assert a.returncode == 0 and stdout.startswith(f"{out}: 1 runs done"), stderr
    assert result.done == ["pcdqn__trials=60__seed=0"] and result.missing == [] and waited, (result, waited)
    assert (out / "summary.csv").is_file() and set(result.report) >= {"summary"}


def test_a_worker_that_stops_with_runs_missing_names_them_and_exits_5(tmp_path, monkeypatch) -> None:
    """Worker A (here) fails one run and does the others; worker B (a process) then finds nothing to take
    and nothing held: it names the run, writes no report and exits 5."""
    url = f"sqlite:///{tmp_path / 'shared.db'}"
    out = tmp_path / "out"
    runs = parse_grid(GRID).runs()
    run_one = grid_module.run_one

    def fail_the_first(run: Any, *args: Any, **kwargs: Any) -> Any:
        if run.run_id == runs[0].run_id:
            raise RuntimeError("this run fails here")
        return run_one(run, *args, **kwargs)

    monkeypatch.setattr(grid_module, "run_one", fail_the_first)
    result = run_grid(parse_grid(GRID), out, progress=False, storage=url)
    assert list(result.failed) == [runs[0].run_id] and result.missing == [] and len(result.done) == 2
    assert not (out / "summary.csv").exists()
    proc = run_cli(["grid", _grid_file(tmp_path), "--out", out, "--storage", url, "--no-progress"], tmp_path)
    assert proc.returncode == 5, proc.stderr
    assert proc.stderr.strip() == (f"sb3-pcdqn grid: 1 runs of the shared grid are unfinished ({runs[0].run_id}): "
                                   "they failed in another worker or were retried too often; no report was written")
    assert proc.stdout.startswith(f"{out}: 0 runs done, 0 already finished, 0 failed")
    assert not (out / "summary.csv").exists()


def _workers_of(pid: int) -> list[int]:
    """The multiprocessing workers among the children of process ``pid`` (not its resource tracker)."""
    children = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    workers = []
    for child in children:
        try:
            command = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if "spawn_main" in command and "resource_tracker" not in command:
            workers.append(int(child))
    return workers


def test_tune_that_reaches_its_budget_exits_0_though_a_worker_died(tmp_path) -> None:
    """Two tune workers; one is SIGKILLed in its first trial. The other finishes the budget (it retries the dead
    worker's trial once its heartbeat, 1 s, goes stale): the outputs are written, a note names the death."""
    path = tmp_path / "t.yaml"
    tune = tiny_tune("dies")
    path.write_text(yaml.safe_dump({**tune, "tune": {**tune["tune"], "heartbeat_s": 1, "pruner": "none"}}))
    out = tmp_path / "out"
    command = [*CLI, "tune", str(path), "--out", str(out), "--trials", "3", "--jobs", "2", "--no-progress"]
    proc = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while _heartbeats(f"sqlite:///{out / 'study.db'}") < 2 and proc.poll() is None \
                and time.monotonic() < deadline:  # both workers' trials beating: the killed one's goes stale
            time.sleep(0.1)
        workers = _workers_of(proc.pid)
        assert len(workers) == 2 and proc.poll() is None, (workers, proc.poll())
        os.kill(workers[0], signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert re.fullmatch(r"sb3-pcdqn tune: note: a tune worker process ended abnormally \(exit codes (-9, 0|0, -9)\); "
                        r"the study reached its 3 trials without it", stderr.strip()), stderr
    assert stdout.startswith(f"{out}: 3 COMPLETE trials")
    assert (out / "trials.csv").is_file() and (out / "best.yaml").is_file()


def test_a_waiting_tune_worker_stops_when_the_trials_it_waits_for_show_no_progress(tmp_path, monkeypatch) -> None:
    """A trial left RUNNING by a worker killed before its first heartbeat is never failed as stale: a worker
    that waits for it gives up once nothing moves for RUNNING_PATIENCE_S, instead of waiting forever."""
    from sb3_pcdqn.experiments.tuning import tune as tune_module

    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}", study_name="s")
    study.ask()  # RUNNING, with no heartbeat and no worker
    monkeypatch.setattr(tune_module, "RUNNING_PATIENCE_S", 1.0)
    monkeypatch.setattr(tune_module, "RUNNING_POLL_S", 0.1)
    t0 = time.monotonic()
    assert tune_module._wait_for_running(study, budget=2) is False
    assert time.monotonic() - t0 < 30
    other = optuna.create_study(storage=f"sqlite:///{tmp_path / 't.db'}", study_name="t")
    trial = other.ask()
    other.tell(trial, 0.5)  # nothing RUNNING: nothing to wait for
    assert tune_module._wait_for_running(other, budget=2) is True
