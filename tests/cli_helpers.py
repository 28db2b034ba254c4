"""What the CLI and fuzz tests share: how to run ``sb3-pcdqn``, running many cases at once, a time limit."""

from __future__ import annotations

import contextlib
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

_EXE = shutil.which("sb3-pcdqn")
CLI = [_EXE] if _EXE else [sys.executable, "-m", "sb3_pcdqn.cli"]
"""The command line that starts the CLI: the installed script, else ``python -m sb3_pcdqn.cli``."""


def tiny_tune(name: str) -> dict[str, Any]:
    """A tune file's contents that trains for about a second a trial (a random sampler, an 8x8 field)."""
    return {
        "name": name,
        "env": {"size": 8, "n_agents": 2, "n_mines": 3, "max_steps": 20},
        "algo": {"learning_starts": 200, "buffer_size": 5000, "batch_size": 32},
        "train": {"trials": 60, "interval": 20, "n_worlds": 2},
        "grid": {"seed": [0]},
        "tune": {"sampler": "random", "objective_trials": 20, "startup_trials": 2, "heartbeat_s": 60},
    }


def run_cli(args: Sequence[object], cwd: Path, timeout: float = 300, cli: Sequence[str] = CLI,
            **kwargs: Any) -> subprocess.CompletedProcess[str]:
    """``sb3-pcdqn ARGS`` (each argument through ``str``) in ``cwd``, its output captured as text.

    ``timeout`` (seconds) fails a hang instead of stalling the suite; ``kwargs`` go to ``subprocess.run``.
    """
    return subprocess.run([*cli, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          **kwargs)


def start_cli(args: Sequence[object], cwd: Path, text: bool = False) -> subprocess.Popen[Any]:
    """``sb3-pcdqn ARGS`` started in ``cwd`` with its stdout and stderr piped (to kill it, or wait for it)."""
    return subprocess.Popen([*CLI, *map(str, args)], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=text)


def run_cases(cases: Iterable[str], run_case: Callable[[str, Path], Any], root: Path) -> dict[str, Any]:
    """``run_case(case, root)`` for every case, four at a time (each one is a fresh process: ~2 s of imports)."""
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {case: pool.submit(run_case, case, root) for case in cases}
        return {case: future.result() for case, future in futures.items()}


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise TimeoutError in the block once it has run ``seconds`` (a hang fails the test, not stalls it)."""

    def expire(signum: int, frame: Any) -> None:
        raise TimeoutError(f"no answer within {seconds} s: a hang")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
