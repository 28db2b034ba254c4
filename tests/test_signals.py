"""SIGTERM (what schedulers send) stops a command as Ctrl-C does: the workers stopped, the runs in flight
removed, one line on stderr, and the documented status (143; 130 for SIGINT), whether the signal reaches
the parent alone or the whole process group."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from cli_helpers import CLI, tiny_tune

from sb3_pcdqn.experiments.folders.files import is_temporary
from sb3_pcdqn.experiments.folders.run_folder import RUN_FILES

GRID = {"name": "sig", "env": {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20},
        "algo": {"learning_starts": 200, "buffer_size": 5000, "batch_size": 32},
        # runs long enough (seconds each) that the signal, sent 1 s into the first, finds the grid running even
        # on a loaded machine; a signal stops them at once, so the length costs nothing
        "train": {"trials": 4000, "interval": 20, "n_worlds": 2}, "grid": {"seed": [0, 1, 2, 3]}}
CASES = {  # name: (command after the config, signal, to the whole group)
    "grid_jobs_2_sigterm": (["--jobs", "2", "--no-pack"], signal.SIGTERM, False),
    "grid_jobs_2_ctrl_c": (["--jobs", "2", "--no-pack"], signal.SIGINT, True),
    "grid_pack_sigterm": ([], signal.SIGTERM, False),
    "tune_jobs_2_sigterm": (["--jobs", "2", "--trials", "20"], signal.SIGTERM, False),
}


def _default_signals() -> None:
    """In the command's process, before it starts: SIGINT and SIGTERM as a terminal gives them. A shell starts a
    background job with SIGINT ignored, and a command started so keeps ignoring it (as it should); the test
    may run under such a job."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _children(pid: int) -> list[str]:
    return subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()


def _alive(pid: str) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("case", list(CASES))
def test_a_signal_stops_the_command_and_its_workers_in_one_line(tmp_path: Path, case: str) -> None:
    extra, signum, group = CASES[case]
    verb = case.split("_")[0]
    path = tmp_path / f"{verb}.yaml"
    path.write_text(yaml.safe_dump(GRID if verb == "grid" else {**tiny_tune("sig"), "tune": {
        **tiny_tune("sig")["tune"], "pruner": "none"}}))
    out = tmp_path / "out"
    proc = subprocess.Popen([*CLI, verb, str(path), "--out", str(out), "--no-progress", *extra], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_default_signals)
    try:
        deadline = time.monotonic() + 120
        started = (lambda: list(out.glob("runs/*/config.yaml"))) if verb == "grid" else \
            (lambda: (out / "study.db").is_file() and len(_children(proc.pid)) >= 2)
        while not started() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)  # into the runs
        workers = _children(proc.pid)
        assert proc.poll() is None, proc.communicate()
        (os.killpg if group else os.kill)(proc.pid, signum)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    status, word = (143, "terminated (SIGTERM)") if signum == signal.SIGTERM else (130, "interrupted")
    assert (proc.returncode, stderr) == (status, f"sb3-pcdqn {verb}: {word}\n")
    deadline = time.monotonic() + 5  # the resource tracker ends when it sees its parent's pipe close
    while [pid for pid in workers if _alive(pid)] and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in workers if _alive(pid)], "a worker outlived the command"
    if verb == "grid":
        for run in (out / "runs").iterdir():  # finished runs, or none: the runs in flight went with the signal
            assert sorted(p.name for p in run.iterdir()) == sorted(RUN_FILES), run
        assert not [p for p in out.rglob(".*") if is_temporary(p)]
