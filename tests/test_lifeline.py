"""Worker processes are tied to their grid or tune parent before they import anything heavy (sb3_pcdqn.lifeline).

The tie is the first statement of ``sb3_pcdqn/__init__.py``: a spawned worker reads its parent's pid from
the environment, asks the kernel to kill it with that parent, and exits at once if the parent is already
gone. The slow test kills a grid with SIGKILL at ten moments of its workers' start and checks that no
worker is left, and that the resumed grid gives the bytes of an uninterrupted one.
"""

from __future__ import annotations

import ast
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from cli_helpers import CLI, run_cli, tiny_tune

from sb3_pcdqn import lifeline

PACKAGE = Path(lifeline.__file__).resolve().parent
SMOKE_YAML = PACKAGE / "grids" / "smoke.yaml"
SMOKE_RUNS = sorted(f"{v}__seed={s}" for v in ("pcdqn", "d3qn_per") for s in (0, 1))
REPORT_FILES = ("intervals.csv", "summary.csv", "summary.md")
TUNE = tiny_tune("lifeline")  # a tune that starts two workers at once


def _child(code: str, parent: str | None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != lifeline.PARENT_ENV}
    if parent is not None:
        env[lifeline.PARENT_ENV] = parent
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)


def test_a_worker_whose_parent_is_gone_exits_at_once_and_does_nothing() -> None:
    # this test process is the child's parent; naming another pid is what a re-parented orphan sees
    done = _child("import sb3_pcdqn; print('imported')", parent=str(os.getppid()))
    assert (done.returncode, done.stdout, done.stderr) == (lifeline.ORPHAN_STATUS, "", "")
    done = _child("import sb3_pcdqn; print('imported')", parent="not-a-pid")
    assert done.returncode == lifeline.ORPHAN_STATUS and done.stdout == ""


def test_a_worker_of_a_live_parent_runs_and_its_own_children_are_not_bound() -> None:
    code = "import os, sb3_pcdqn; print(repr(os.environ.get('SB3_PCDQN_PARENT_PID')))"
    done = _child(code, parent=str(os.getpid()))
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["None"]  # read and removed: a grandchild is never taken for an orphan
    done = _child("import sb3_pcdqn; print('ok')", parent=None)  # no variable: any other program is left alone
    assert (done.returncode, done.stdout) == (0, "ok\n")


def test_the_tie_comes_before_every_other_import_of_the_package() -> None:
    """The package's first statements are the lifeline's import and call, and the lifeline imports nothing but
    the standard library, so the tie is made before torch, SB3 or Optuna are loaded."""
    body = [node for node in ast.parse((PACKAGE / "__init__.py").read_text()).body
            if not (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant))]  # the docstring
    first, second = body[0], body[1]
    assert isinstance(first, ast.ImportFrom) and first.module == "sb3_pcdqn.lifeline"
    assert [alias.name for alias in first.names] == ["bind_to_parent"]
    assert isinstance(second, ast.Expr) and isinstance(second.value, ast.Call)
    called = second.value.func
    assert isinstance(called, ast.Name) and called.id == (first.names[0].asname or "bind_to_parent")
    imported = set()
    for node in ast.walk(ast.parse(Path(lifeline.__file__).read_text())):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add((node.module or "").split(".")[0])
    assert imported <= set(sys.stdlib_module_names) | {"__future__"}, imported
    lone = subprocess.run([sys.executable, "-c", "import importlib.util, sys; spec = importlib.util."
                           f"spec_from_file_location('lifeline', {str(lifeline.__file__)!r}); m = importlib.util."
                           "module_from_spec(spec); spec.loader.exec_module(m); print([k for k in ('torch', 'numpy') "
                           "if k in sys.modules])"], capture_output=True, text=True, timeout=60)
    assert lone.stdout.strip() == "[]", lone.stderr  # run alone, the lifeline loads neither


# ------------------------------------------------------------------------------------------------ SIGKILL
def _session(sid: int) -> list[int]:
    """The live (not zombie) processes of session ``sid``."""
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError, IndexError):
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # state, ppid, pgrp, session
            alive.append(int(entry.name))
    return alive


def _kill_during_worker_start(args: list[str], cwd: Path, moments: list[float]) -> None:
    """Start ``args`` (a CLI with ``--jobs 2``) in a session of its own, SIGKILL it ``moment`` seconds after its
    first worker appears, and check that no process of the session is alive 5 s later; for every moment."""
    for moment in moments:
        proc = subprocess.Popen(args, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
        deadline = time.monotonic() + 60
        while not [p for p in _session(proc.pid) if p != proc.pid] and proc.poll() is None:
            assert time.monotonic() < deadline, "no worker started"
            time.sleep(0.01)
        assert proc.poll() is None, f"{args[len(CLI)]} ended before it started a worker"
        time.sleep(moment)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 5
        while _session(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _session(proc.pid) == [], f"workers alive 5 s after {args[len(CLI)]} was killed {moment:.2f} s in"


@pytest.mark.slow  # ten grid starts and five tune starts of two workers each, two full grids: about two minutes
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc and relies on PR_SET_PDEATHSIG")
def test_no_worker_outlives_a_grid_or_tune_killed_at_any_moment_of_their_start(tmp_path: Path) -> None:
    done = run_cli(["grid", SMOKE_YAML, "--out", "ref", "--jobs", "1", "--no-progress"], tmp_path)
    assert done.returncode == 0, done.stderr
    moments = [0.1 + i * (3.0 - 0.1) / 9 for i in range(10)]  # after the first worker appears
    _kill_during_worker_start([*CLI, "grid", str(SMOKE_YAML), "--out", "out", "--jobs", "2", "--no-progress"],
                              tmp_path, moments)
    done = run_cli(["grid", SMOKE_YAML, "--out", "out", "--jobs", "2", "--no-progress"], tmp_path)
    assert done.returncode == 0, done.stderr
    names = [*(f"runs/{r}/trials.csv" for r in SMOKE_RUNS), *REPORT_FILES]
    assert {n: (tmp_path / "out" / n).read_bytes() for n in names} == {n: (tmp_path / "ref" / n).read_bytes()
                                                                      for n in names}
    (tmp_path / "tune.yaml").write_text(yaml.safe_dump(TUNE, sort_keys=False))
    _kill_during_worker_start([*CLI, "tune", "tune.yaml", "--out", "tuned", "--trials", "4", "--jobs", "2"],
                              tmp_path, moments[::2])
