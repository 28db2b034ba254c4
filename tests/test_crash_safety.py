"""Determinism, SIGKILL at random moments, and output folders that are full or read-only.

``grids/smoke.yaml`` is run once, uninterrupted, with ``--jobs 1``: its bytes are the reference. Then:

- the same grid again with ``--jobs 1`` and with ``--jobs 2`` gives the same bytes;
- ``train``, ``grid`` and ``tune`` are each SIGKILLed at least ten times, at random moments and when
  chosen files appear; after every kill each visible file is whole (a CSV ends with a complete row, a
  zip passes its CRC check, a PNG ends with its IEND chunk, YAML and JSON parse) and a completion marker
  stands only beside its results. The next invocation resumes (it is itself killed, ten times), and the
  last one, left to finish, gives the reference bytes and leaves no temporary file behind;
- a full disk (a small tmpfs, and a file-size limit) and a read-only folder (a read-only tmpfs, or
  else a folder without write permission) make every verb exit 2 with one line naming the path.
"""

from __future__ import annotations

import csv
import io
import json
import os
import random
import resource
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
import zipfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
import yaml
from cli_helpers import CLI, run_cli, tiny_tune

from sb3_pcdqn.experiments.folders.files import is_temporary

SMOKE_YAML = Path(__file__).resolve().parents[1] / "sb3_pcdqn" / "grids" / "smoke.yaml"
SLOW_WRITES = Path(__file__).resolve().parent / "slow_writes.py"
SMOKE_RUNS = {f"{v}__seed={s}" for v in ("pcdqn", "d3qn_per") for s in (0, 1)}
RUN_FILES = {"config.yaml", "trials.csv", "model.zip", "run.json", "DONE"}
REPORT_FILES = ("intervals.csv", "summary.csv", "summary.md")
KILLS = 10  # per verb, at least
TUNE = tiny_tune("killtune")
TUNE_TRIALS = 3


# ---------------------------------------------------------------------------- helpers
def _tree_bytes(folder: Path, names: Iterator[str] | list[str]) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in names}


def _grid_bytes(out: Path) -> dict[str, bytes]:
    """The files of a grid folder that must not vary between runs: every trials.csv and the report CSVs."""
    return _tree_bytes(out, [*(f"runs/{r}/trials.csv" for r in sorted(SMOKE_RUNS)), *REPORT_FILES])


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*") if is_temporary(p)]


def _check_whole(path: Path) -> None:
    """Fail unless ``path`` is a complete file of its kind."""
    data = path.read_bytes()
    kind = path.suffix
    if kind == ".csv":
        text = data.decode("utf-8")
        assert text.endswith("\n"), f"{path} ends inside a row"
        rows = list(csv.reader(io.StringIO(text)))
        assert rows and all(len(row) == len(rows[0]) for row in rows), f"{path} has a short row"
    elif kind == ".zip":
        with zipfile.ZipFile(path) as archive:
            assert archive.testzip() is None, f"{path} fails its CRC check"
            if path.name == "model.zip":
                assert {"policy.pth", "data", "sb3_pcdqn.yaml"} <= set(archive.namelist()), path
    elif kind == ".png":
        assert data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82"), f"{path} is cut"
    elif kind == ".yaml":
        assert data.endswith(b"\n") and yaml.safe_load(data) is not None, path
    elif kind in (".json", "") and path.name in ("run.json", "grid.json", "DONE"):
        json.loads(data)
    elif kind == ".md":
        assert data.endswith(b"\n"), path
    elif kind == ".db":
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
            assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",), path


def _check_folder(folder: Path) -> None:
    """Every visible file under ``folder`` is whole, and every ``DONE`` stands beside a complete run."""
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not path.name.startswith("."):
            _check_whole(path)
    for marker in folder.rglob("DONE"):
        run = marker.parent
        assert RUN_FILES <= {p.name for p in run.iterdir()}, f"{run} has DONE without its results"
        rows = (run / "trials.csv").read_text().count("\n") - 1
        assert json.loads(marker.read_text())["trials"] == rows == json.loads((run / "run.json").read_text())["trials"]


def _stamps(cwd: Path, pattern: str) -> dict[Path, tuple[int, int]]:
    """The files under ``cwd`` matching ``pattern``, with their inode and modification time."""
    stamps = {}
    try:
        for path in cwd.glob(pattern):
            stat = path.stat()
            stamps[path] = (stat.st_ino, stat.st_mtime_ns)
    except FileNotFoundError:  # a file or folder went in between (a rerun empties its run folder): look again
        return {}
    return stamps


def _running_trials(db: Path) -> int:
    """How many trials of the Optuna study in ``db`` are RUNNING (0 while it cannot be read)."""
    if not db.is_file():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.1) as con:
            return int(con.execute("SELECT count(*) FROM trials WHERE state = 'RUNNING'").fetchone()[0])
    except sqlite3.Error:
        return 0


def _kill_when(args: list[Any], cwd: Path, moment: tuple[str, Any], slow_writes: bool = False) -> bool:
    """Start the CLI and SIGKILL it at ``moment``; False when it finished first.

    ``("after", seconds)`` kills after a delay; ``("file", pattern)`` as soon as a file matching the
    glob ``pattern`` (under ``cwd``) is written, ``("file", pattern, seconds)`` that long after;
    ``("running", study_db, seconds)`` that long after a trial of the Optuna study is RUNNING. With
    ``slow_writes`` every rename of a temporary file into place is delayed (``slow_writes.py``), so
    that a kill can land in the middle of a write.
    """
    command = [sys.executable, str(SLOW_WRITES)] if slow_writes else CLI
    kind, value, *later = moment
    before = _stamps(cwd, value) if kind == "file" else {}  # files left by an earlier invocation do not count
    proc = subprocess.Popen(command + [str(a) for a in args], cwd=cwd, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + (value if kind == "after" else 120.0)
    try:
        while proc.poll() is None:
            if (kind == "file" and _stamps(cwd, value).items() - before.items()) or (
                    kind == "running" and _running_trials(cwd / value)):
                kind, deadline = "seen", time.monotonic() + (later[0] if later else 0.0)
            if time.monotonic() >= deadline:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(timeout=30)
                return True
            time.sleep(0.002)
        return False
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _kill_repeatedly(args: list[Any], cwd: Path, out: Path, seed: int, delays: tuple[float, float],
                     files: Sequence[str | tuple[str, str, float]] = (), writes: Sequence[str] = (),
                     kills: int = KILLS) -> tuple[int, int]:
    """Kill invocations (each resuming the last); check ``out`` after each; returns (kills, mid-write kills).

    The kills come, in turn: as soon as each of ``files`` (glob patterns under ``cwd``, or moments of
    :func:`_kill_when`) exists; while
    each of ``writes`` (a writer's temporary file, its rename delayed) exists, tried until a kill
    catches one (at most 3 tries); then at random delays in ``delays`` (seconds, seeded by ``seed``)
    until there were ``kills``. An invocation that finishes first is not counted; at most ``3 * kills``
    random delays are tried.
    """
    rng = random.Random(seed)
    done = mid_write = 0

    def kill(moment: tuple[str, Any], slow_writes: bool = False) -> bool:
        nonlocal done
        killed = _kill_when(args, cwd, moment, slow_writes)
        caught = killed and out.exists() and bool(_temporaries(out))
        if out.exists():
            _check_folder(out)
        done += killed
        return caught

    for pattern in files:
        kill(pattern if isinstance(pattern, tuple) else ("file", pattern))
    for pattern in writes:
        mid_write += any(kill(("file", pattern), slow_writes=True) for _ in range(3))
    for _ in range(3 * kills):
        if done >= kills:
            break
        kill(("after", rng.uniform(*delays)))
    return done, mid_write


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """``grids/smoke.yaml`` run once, uninterrupted, with ``--jobs 1``."""
    root = tmp_path_factory.mktemp("reference")
    done = run_cli(["grid", SMOKE_YAML, "--out", "ref", "--jobs", "1", "--no-progress"], root)
    assert done.returncode == 0, done.stderr
    return {"root": root, "out": root / "ref", "bytes": _grid_bytes(root / "ref")}


# ---------------------------------------------------------------------------- determinism
def test_smoke_grid_run_again_and_with_two_jobs_gives_the_same_bytes(reference: dict[str, Any]) -> None:
    root = reference["root"]
    for out, jobs in (("again", "1"), ("two_jobs", "2")):
        done = run_cli(["grid", SMOKE_YAML, "--out", out, "--jobs", jobs, "--no-progress"], root)
        assert done.returncode == 0, done.stderr
        assert {p.name for p in (root / out / "runs").iterdir()} == SMOKE_RUNS
        assert _grid_bytes(root / out) == reference["bytes"], out
    # the runs differ from each other (the test compares something that varies with the seed)
    trials = [reference["bytes"][f"runs/{r}/trials.csv"] for r in sorted(SMOKE_RUNS)]
    assert len(set(trials)) == len(trials)


def test_a_run_folder_missing_a_file_is_run_again(reference: dict[str, Any], tmp_path: Path) -> None:
    """A folder with ``DONE`` but without another run file (left by a crash, a hand or a racing process) is
    unfinished: the next grid trains it again, never a usage error, and gives the uninterrupted bytes."""
    from sb3_pcdqn.experiments.folders.run_folder import is_finished

    shutil.copytree(reference["out"], tmp_path / "out")
    run = tmp_path / "out" / "runs" / "pcdqn__seed=0"
    for name in ("config.yaml", "trials.csv"):
        (run / name).unlink()
    assert not is_finished(run) and (run / "DONE").is_file()
    done = run_cli(["grid", SMOKE_YAML, "--out", "out", "--jobs", "1", "--no-progress"], tmp_path)
    assert done.returncode == 0, done.stderr
    assert {p.name for p in run.iterdir()} == RUN_FILES
    assert _grid_bytes(tmp_path / "out") == reference["bytes"]


# ---------------------------------------------------------------------------- SIGKILL
def test_train_killed_at_random_moments_then_finished_gives_the_uninterrupted_bytes(
        reference: dict[str, Any], tmp_path: Path) -> None:
    args = ["train", SMOKE_YAML, "--out", "run", "--no-progress", "--force"]  # pcdqn, seed 0, 60 trials
    t0 = time.monotonic()
    first = run_cli([*args[:2], "--out", "first", "--no-progress"], tmp_path)  # how long one lasts, uninterrupted
    duration = time.monotonic() - t0
    assert first.returncode == 0, first.stderr
    files = ["run/config.yaml", "run/trials.csv", "run/model.zip", "run/run.json", "run/DONE"]
    writes = ["run/.model.zip.tmp-*", "run/.trials.csv.tmp-*"]
    kills, mid_write = _kill_repeatedly(args, tmp_path, tmp_path / "run", 1, (0.3 * duration, 0.9 * duration), files,
                                        writes)
    assert kills >= KILLS and mid_write >= 1  # at least one kill came while a file was being written
    done = run_cli(args, tmp_path)
    assert done.returncode == 0, done.stderr
    run = tmp_path / "run"
    assert {p.name for p in run.iterdir()} == RUN_FILES
    _check_folder(run)
    reference_bytes = reference["bytes"]["runs/pcdqn__seed=0/trials.csv"]
    assert (run / "trials.csv").read_bytes() == (tmp_path / "first" / "trials.csv").read_bytes() == reference_bytes


def test_grid_killed_at_random_moments_resumes_to_the_uninterrupted_bytes(
        reference: dict[str, Any], tmp_path: Path) -> None:
    args = ["grid", SMOKE_YAML, "--out", "out", "--jobs", "1", "--no-progress"]
    # an invocation lasts at least its imports (about 2 s) and the report (1 to 2 s), even with nothing to run
    files = ["out/runs/*/trials.csv", "out/runs/*/DONE", "out/intervals.csv", "out/fig8_outcomes.png"]
    writes = ["out/runs/*/.model.zip.tmp-*", "out/.fig9_accumulated_reward.png.tmp-*"]
    kills, mid_write = _kill_repeatedly(args, tmp_path, tmp_path / "out", 2, (0.5, 3.0), files, writes, kills=8)
    # two more with two worker processes, which die with the grid process
    more, _ = _kill_repeatedly([*args[:-2], "2", "--no-progress"], tmp_path, tmp_path / "out", 3, (2.5, 3.0),
                               ["out/runs/*/.trials.csv.tmp-*"], kills=2)
    assert kills + more >= KILLS and mid_write >= 1  # at least one kill came while a file was being written
    done = run_cli(args, tmp_path)
    assert done.returncode == 0, done.stderr
    out = tmp_path / "out"
    _check_folder(out)
    assert {p.name for p in (out / "runs").iterdir()} == SMOKE_RUNS
    assert _grid_bytes(out) == reference["bytes"]
    assert _temporaries(out) == []


def test_tune_killed_at_random_moments_resumes_to_its_budget(tmp_path: Path) -> None:
    import optuna

    (tmp_path / "tune.yaml").write_text(yaml.safe_dump(TUNE, sort_keys=False))
    args = ["tune", "tune.yaml", "--out", "out", "--trials", TUNE_TRIALS]
    # an invocation lasts at least its imports (about 2.5 s) and writing the outputs, even with nothing to run;
    # the first kill comes in the middle of the first trial (a trial trains for about a second)
    files = [("running", "out/study.db", 0.3), "out/trials.csv", "out/best.yaml", "out/optimization_history.png"]
    writes = ["out/.optimization_history.png.tmp-*", "out/.trials.csv.tmp-*"]
    kills, mid_write = _kill_repeatedly(args, tmp_path, tmp_path / "out", 4, (0.5, 4.0), files, writes, kills=9)
    more, _ = _kill_repeatedly([*args, "--jobs", "2"], tmp_path, tmp_path / "out", 5, (4.0, 5.0), kills=1)
    assert kills + more >= KILLS and mid_write >= 1  # at least one kill came while a file was being written
    done = run_cli(args, tmp_path)
    assert done.returncode == 0, done.stderr
    out = tmp_path / "out"
    _check_folder(out)
    assert _temporaries(out) == []
    study = optuna.load_study(study_name="killtune", storage=f"sqlite:///{out / 'study.db'}")
    states = [t.state for t in study.trials]
    assert optuna.trial.TrialState.RUNNING not in states and optuna.trial.TrialState.WAITING not in states
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == TUNE_TRIALS
    retried = {t.system_attrs["failed_trial"] for t in study.trials if "failed_trial" in t.system_attrs}
    assert retried and all(study.trials[n].state == optuna.trial.TrialState.FAIL for n in retried)
    with open(out / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["state"] for r in rows] == [s.name for s in states]
    best = max(complete, key=lambda t: t.value)
    assert f"mean success {best.value:.4f}" in (out / "best.yaml").read_text()


# ---------------------------------------------------------------------------- full and read-only folders
def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    try:
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                              capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def _unmount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], capture_output=True, timeout=30)


def _file_size_limit(size: int) -> Any:
    """A ``preexec_fn``: files past ``size`` bytes cannot be written (EFBIG, the process is not killed)."""

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

    return limit


@pytest.fixture(params=["tmpfs", "file-size-limit"])
def full_folder(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[tuple[Path, bool]]:
    """A folder on a disk with 120 KiB free (a tmpfs: True), or a plain one (False: the CLI's files are limited).

    Where a tmpfs cannot be mounted, both parameters take the file-size limit.
    """
    folder = tmp_path / "full"
    if request.param == "tmpfs" and _mount_tmpfs(folder, "120k"):
        try:
            yield folder, True
        finally:
            _unmount(folder)
    else:
        folder.mkdir()
        yield folder, False


@pytest.fixture
def read_only_folder(tmp_path: Path) -> Iterator[Path]:
    """A read-only folder: a tmpfs remounted read-only, or (not root) a folder without write permission."""
    folder = tmp_path / "ro"
    if _mount_tmpfs(folder, "1m"):
        try:
            assert subprocess.run(["mount", "-o", "remount,ro", str(folder)], capture_output=True).returncode == 0
            yield folder
        finally:
            _unmount(folder)
        return
    if os.geteuid() == 0:
        pytest.skip("root without mount permission: no way to make a folder read-only")
    folder.mkdir()
    folder.chmod(0o555)
    try:
        yield folder
    finally:
        folder.chmod(0o755)


def _assert_one_line(done: subprocess.CompletedProcess[str], verb: str, *needles: str) -> str:
    assert done.returncode == 1, (done.returncode, done.stderr)  # the system's failure, not a usage error
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if not line.startswith("training ")]
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"sb3-pcdqn {verb}: error: "), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


FULL = ("No space left on device", "File too large", "database or disk is full", "disk I/O error")  # OS, SQLite


def test_a_full_disk_stops_every_verb_with_one_line(reference: dict[str, Any], tmp_path: Path,
                                                    full_folder: tuple[Path, bool]) -> None:
    folder, mounted = full_folder
    (tmp_path / "tune.yaml").write_text(yaml.safe_dump(TUNE, sort_keys=False))
    model = reference["out"] / "runs" / "pcdqn__seed=0" / "model.zip"
    cases = {  # a model.zip of the smoke grid is about 200 KB, more than the disk takes
        "train": ["train", SMOKE_YAML, "--out", folder / "run", "--no-progress"],
        "grid": ["grid", SMOKE_YAML, "--out", folder / "grid", "--no-progress"],
        "tune": ["tune", tmp_path / "tune.yaml", "--out", folder / "tune", "--trials", 1],
        "evaluate": ["evaluate", model, "--trials", 5, "--csv", folder / "evaluated.csv"],
    }
    for verb, args in cases.items():
        if verb == "evaluate" and mounted:  # its CSV is small: fill the disk first
            with pytest.raises(OSError), open(folder / "filler", "wb") as f:
                for _ in range(1000):
                    f.write(b"\0" * 4096)
                    f.flush()
        # without the tmpfs: files limited to 120 KiB, 32 KiB for tune (its study.db outgrows that at once)
        # and 64 bytes for evaluate's CSV
        limit = {"tune": 32 * 1024, "evaluate": 64}.get(verb, 120 * 1024)
        extra = {} if mounted else {"preexec_fn": _file_size_limit(limit)}
        line = _assert_one_line(run_cli(args, tmp_path, **extra), verb, str(folder))
        assert any(reason in line for reason in FULL), line
    assert not (folder / "run").exists()  # the failed run left nothing behind
    assert not (folder / "grid" / "runs").exists() or list((folder / "grid" / "runs").iterdir()) == []
    assert not (folder / "evaluated.csv").exists()
    assert _temporaries(folder) == []


def test_a_read_only_folder_stops_every_verb_with_one_line(reference: dict[str, Any], tmp_path: Path,
                                                           read_only_folder: Path) -> None:
    folder = read_only_folder
    (tmp_path / "tune.yaml").write_text(yaml.safe_dump(TUNE, sort_keys=False))
    model = reference["out"] / "runs" / "pcdqn__seed=0" / "model.zip"
    cases = {
        "train": ["train", SMOKE_YAML, "--out", folder / "run", "--no-progress"],
        "grid": ["grid", SMOKE_YAML, "--out", folder / "grid", "--no-progress"],
        "tune": ["tune", tmp_path / "tune.yaml", "--out", folder / "tune", "--trials", 1],
        "evaluate": ["evaluate", model, "--trials", 5, "--csv", folder / "trials.csv"],
        "compare": ["compare", f"{reference['out']}:pcdqn", "--out", folder / "compare.csv"],
    }
    for verb, args in cases.items():
        line = _assert_one_line(run_cli(args, tmp_path), verb, str(folder))
        assert "Read-only file system" in line or "Permission denied" in line, line
    assert list(folder.iterdir()) == []
