"""The Optuna storage that grids and studies share: embedded SQLite by default, PostgreSQL across machines.

:func:`storage_for` opens an RDB storage with heartbeats: a trial whose worker stops beating (killed,
or its machine gone) is failed and queued again. :func:`retry_orphans` does the same at once for a
study that no live process can be working on (the embedded storage under the folder lock).
:func:`storage_faults` turns a database failure met while working on a study (a server lost, a full
disk) into one :class:`~sb3_pcdqn.errors.StorageError` line.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import optuna

from sb3_pcdqn.errors import ConfigError, StorageError

#: what a database error says when the system, not the URL, is the cause (a StorageError, not a ConfigError)
SYSTEM_FAILURES = ("disk is full", "disk I/O", "readonly", "read-only")


def storage_for(url: str, heartbeat_s: int = 10) -> optuna.storages.RDBStorage:
    """An RDB storage with heartbeats; a killed worker's trial is failed and queued again."""
    import time
    import warnings

    import sqlalchemy.exc

    last: Exception | None = None
    for attempt in range(5):  # workers starting together race to create the tables: try again
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(
                    url, heartbeat_interval=heartbeat_s, grace_period=3 * heartbeat_s,
                    heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=3),
                )
        except Exception as err:  # SQLAlchemy raises many kinds for a bad URL or an unreachable server
            last = err
            if not isinstance(err, sqlalchemy.exc.DBAPIError) or any(
                    text in str(err) for text in ("authentication", *SYSTEM_FAILURES)):
                break  # a malformed URL, an unknown dialect, a bad password, a full disk: trying again will not help
            time.sleep(0.5 * (attempt + 1))
    shown = hide_password(url)
    reason = str(last).replace(url, shown)
    message = f"cannot open storage {shown!r}: {type(last).__name__}: {reason}".splitlines()[0]
    if any(text in reason for text in SYSTEM_FAILURES):
        raise StorageError(message) from None
    raise ConfigError(message, key=None if url.startswith("sqlite:") else "--storage") from None  # a file: the path


def database_error(err: BaseException) -> BaseException | None:
    """The SQLAlchemy error behind ``err``: itself, or one it was raised from or while handling (Optuna's
    own code can fail on a lost server while it records a trial, and raise something else), else None."""
    import sqlalchemy.exc

    seen: set[int] = set()
    cause: BaseException | None = err
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, sqlalchemy.exc.SQLAlchemyError):
            return cause
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return None


def storage_error(url: str, err: BaseException) -> StorageError:
    """``storage URL: failed (Kind: the database's first line)``, the password hidden."""
    shown = hide_password(url)
    reason = str(getattr(err, "orig", None) or err).replace(url, shown).strip().splitlines()
    return StorageError(f"storage {shown}: failed ({type(err).__name__}: {reason[0] if reason else 'no reason given'})")


@contextmanager
def storage_faults(url: str) -> Iterator[None]:
    """Inside, a database failure (a server gone, a full disk) becomes one :class:`StorageError` line; and a
    heartbeat thread that dies of one prints nothing (the caller's next storage call reports it)."""
    _quiet_heartbeats()
    try:
        yield
    except StorageError:
        raise
    except Exception as err:
        cause = database_error(err)
        if cause is None:
            raise
        raise storage_error(url, cause) from None


def _quiet_heartbeats() -> None:
    """Route threads' uncaught database errors (Optuna's heartbeat thread) to silence; others as before."""
    import threading

    if getattr(threading.excepthook, "quiet_database_errors", False):
        return
    previous = threading.excepthook

    def hook(args: Any) -> None:
        if args.exc_value is None or database_error(args.exc_value) is None:
            previous(args)

    hook.quiet_database_errors = True  # type: ignore[attr-defined]
    threading.excepthook = hook


def hide_password(url: str) -> str:
    """The URL with its password masked, for messages."""
    try:
        import sqlalchemy

        return str(sqlalchemy.engine.make_url(url).render_as_string(hide_password=True))
    except Exception:  # not a URL SQLAlchemy can parse: nothing to hide
        return url


def retry_orphans(study: optuna.Study) -> list[int]:
    """Fail every RUNNING trial of ``study`` and queue it again (as a stale heartbeat would); their numbers.

    Only for a study no live process works on (the embedded storage under the folder lock).
    """
    from optuna.storages._heartbeat import BaseHeartbeat

    storage = study._storage  # Optuna's cache over the RDB storage; it hands out the RDB's retry callback
    assert isinstance(storage, BaseHeartbeat)
    callback = storage.get_heartbeat_stale_trial_callback()
    failed = []
    for trial in study.get_trials(deepcopy=True, states=(optuna.trial.TrialState.RUNNING,)):
        try:
            storage.set_trial_state_values(trial._trial_id, state=optuna.trial.TrialState.FAIL)
        except optuna.exceptions.UpdateFinishedTrialError:
            continue
        failed.append(trial.number)
        if callback is not None:
            callback(study, storage.get_trial(trial._trial_id))
    return failed
