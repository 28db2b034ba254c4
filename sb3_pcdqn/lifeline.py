"""A worker process's tie to the grid or tune process that started it, made before anything heavy is imported.

``grid --jobs N`` and ``tune --jobs N`` start their workers with the ``spawn`` method: a fresh interpreter
that imports this package (and torch, SB3, Optuna: seconds) before it runs any code of the pool. A tie
made only then leaves a window in which a killed parent leaves workers that train on unseen. So the
parent starts its workers inside :func:`spawning_workers`, which puts its pid in the environment
(:data:`PARENT_ENV`), and the first statement of ``sb3_pcdqn/__init__.py`` is :func:`bind_to_parent`,
which reads it (standard library only, a few milliseconds after the interpreter starts):

- on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the worker when its parent dies;
- then the parent's pid is compared with ``os.getppid()``: if the parent died before the ``prctl`` (the
  worker was re-parented), the worker exits at once with status :data:`ORPHAN_STATUS`.

Either way no worker outlives its parent, at any moment of its start. The variable is removed from the
worker's environment once read, so the worker's own child processes are not taken for orphans.

A worker ignores SIGINT (a Ctrl-C reaches every process of the terminal's group): its parent stops it.
The command line handles SIGINT and SIGTERM inside :func:`signals_handled`: the handler calls
:func:`stop_workers` before it interrupts the parent (``KeyboardInterrupt``, or :class:`Terminated`
for SIGTERM), so that the parent, which would otherwise wait for its workers' runs to end, stops at
once; its exit status is then :data:`SIGNAL_STATUS`'s.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

PARENT_ENV = "SB3_PCDQN_PARENT_PID"
ORPHAN_STATUS = 70  # a worker whose parent died before it was tied to it (nobody reads it: it is for ps and logs)
_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent dies (nothing elsewhere)."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except OSError:  # pragma: no cover - no libc: the pid check below still catches a dead parent at start
            pass


def bind_to_parent() -> None:
    """Tie this process to the parent named in :data:`PARENT_ENV`, if any (see the module docstring)."""
    value = os.environ.pop(PARENT_ENV, None)
    if value is None:
        return
    die_with_parent()
    if not value.isdigit() or os.getppid() != int(value):
        os._exit(ORPHAN_STATUS)  # the parent is gone already: do nothing, write nothing
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the parent's to handle: it stops its workers


def stop_workers(timeout: float = 10.0) -> None:
    """Terminate this process's worker processes (``multiprocessing.active_children``) and wait for them."""
    import multiprocessing

    children = multiprocessing.active_children()
    for child in children:
        child.terminate()
    for child in children:
        child.join(timeout)


@contextmanager
def spawning_workers() -> Iterator[None]:
    """Name this process as the parent of the worker processes started inside the block."""
    before = os.environ.get(PARENT_ENV)
    os.environ[PARENT_ENV] = str(os.getpid())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(PARENT_ENV, None)
        else:  # pragma: no cover - nested: a parent's own value
            os.environ[PARENT_ENV] = before


# ---------------------------------------------------------------------------- the parent's signals
class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the main thread is, as Ctrl-C raises ``KeyboardInterrupt`` (Optuna and the runners
    treat both alike: the trial in flight is failed, the run in flight removes its folder)."""


SIGNAL_STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""The exit status of a command stopped by a signal: 128 + its number, as a shell reports a process it killed."""


def _on_signal(signum: int, frame: object) -> None:
    """Stop the worker processes, then interrupt the main thread (a second signal of the kind kills at once)."""
    signal.signal(signum, signal.SIG_DFL)
    stop_workers()
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


@contextmanager
def signals_handled() -> Iterator[None]:
    """SIGINT and SIGTERM handled by :func:`_on_signal` inside (in the main thread, where a caller set neither)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {signum: signal.getsignal(signum) for signum in SIGNAL_STATUS}
    for signum, handler in before.items():
        if handler in (signal.default_int_handler, signal.SIG_DFL):
            signal.signal(signum, _on_signal)
    try:
        yield
    finally:
        for signum, handler in before.items():
            if handler in (signal.default_int_handler, signal.SIG_DFL):
                signal.signal(signum, handler)
