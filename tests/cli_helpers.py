"""What the CLI and fuzz tests share: how to start ``sb3-pcdqn``, running many cases at once, a time limit."""

from __future__ import annotations

import contextlib
import shutil
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

_EXE = shutil.which("sb3-pcdqn")
CLI = [_EXE] if _EXE else [sys.executable, "-m", "sb3_pcdqn.cli"]
"""The command line that starts the CLI: the installed script, else ``python -m sb3_pcdqn.cli``."""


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
