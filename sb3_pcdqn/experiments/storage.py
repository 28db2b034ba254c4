"""The Optuna storage that grids and studies share: embedded SQLite by default, PostgreSQL across machines.

:func:`storage_for` opens an RDB storage with heartbeats: a trial whose worker stops beating (killed,
or its machine gone) is failed and queued again. :func:`retry_orphans` does the same at once for a
study that no live process can be working on (the embedded storage under the folder lock).
"""

from __future__ import annotations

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
