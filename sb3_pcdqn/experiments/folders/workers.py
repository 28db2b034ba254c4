"""What grid and tune processes share: the output folder's lock and the set-up of worker processes.

One process at a time works on an output folder: it holds an exclusive ``flock`` on ``OUT/.lock``,
which the system releases when the process dies, so a killed grid or tune never leaves the folder
locked. Worker processes are tied to their parent before they import anything heavy
(:mod:`sb3_pcdqn.lifeline`), so a rerun never races a stray worker of a killed parent.
"""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sb3_pcdqn.errors import GridBusyError


@contextmanager
def folder_lock(out_dir: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out_dir/.lock`` (raise :class:`~sb3_pcdqn.errors.GridBusyError` if taken).

    ``grid`` holds it while it works on a folder, ``tune`` while it works with the embedded storage.
    """
    with _lock(out_dir, wait=False):
        yield


@contextmanager
def brief_lock(out_dir: Path) -> Iterator[None]:
    """Wait for the folder lock (workers sharing a folder hold it only to write its shared files)."""
    with _lock(out_dir, wait=True):
        yield


@contextmanager
def _lock(out_dir: Path, wait: bool) -> Iterator[None]:
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / ".lock", "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise GridBusyError(f"another sb3-pcdqn process (grid or tune) is working on {out_dir}") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
