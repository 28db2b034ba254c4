"""The package's errors: one base class, each kind with the exit status the command line gives it.

- :class:`SettingError`, status 2: one value (or a combination of values) that a config's schema refuses:
  a minefield knob, a learner's ``algo`` key, a training setting; it carries the keys, the reason and
  whether the limit depends on other keys (``relational``), so that callers decide by its fields;
- :class:`ConfigError`, status 2: bad input (a config file, a command-line value, a saved model's
  config): a usage error, as argparse's own status 2;
- :class:`DivergenceError`, status 3: training diverged (a non-finite or absurd loss, Q-values or
  network parameters);
- :class:`GridBusyError`, status 4: another grid or tune process holds the output folder; try later;
- :class:`StorageError`, status 1: the Optuna storage failed (a full disk or a read-only file under
  an embedded ``study.db``, a server gone); a malformed URL or a refused login is a ``ConfigError``;
- :class:`TuneError`: a tune worker process failed, with the status of the worker's own error.

Every other failure the command line reports as one line: a ``ValueError`` (bad input that a lower
layer refused) with status 2, an operating-system error (a full disk, a read-only or forbidden folder)
or ``MemoryError`` with status 1, an interrupt with 130 (Ctrl-C, SIGINT) or 143 (SIGTERM). A worker of
a shared grid that stops with runs unfinished elsewhere is no error of its own: it names them and exits
5 (``cli.INCOMPLETE_STATUS``). :class:`SurplusTrial` never reaches a user: it ends an Optuna trial
that a worker started after the study's budget was full.
"""

from __future__ import annotations

import reprlib
from typing import Any, ClassVar


class PCDQNError(Exception):
    """Base class of the package's errors; :attr:`exit_status` is the command line's exit status for it."""

    exit_status: ClassVar[int] = 1


class SettingError(PCDQNError, ValueError):
    """A value a schema refuses: ``str(err)`` is the one-line message users see ("evaporation must be a
    number in (0, 1], got 2").

    :param keys: the setting(s) at fault, the one to blame first (a knob, an ``algo`` key, a train key).
    :param relational: the limit depends on other settings (``n_targets <= n_agents``, the shaped
        reward's bounds), so the value alone may be fine in another config.
    :param section: the config section the keys belong to (``"env"``, ``"algo"``, ``"train"``), once known.
    :param reason: the message without its leading key name ("must be a number in (0, 1], got 2"; by
        default the message with the first key's name taken off its start), for a caller that names the key
        itself (``FILE:LINE: env.evaporation: must be ...``).
    """

    exit_status = 2

    def __init__(self, message: str, keys: tuple[str, ...] = (), relational: bool = False,
                 section: str | None = None, reason: str | None = None) -> None:
        super().__init__(one_line(message))
        self.keys, self.relational, self.section = tuple(keys), relational, section
        text = one_line(message)
        first = f"{keys[0]} " if keys else ""
        self.reason = one_line(reason) if reason is not None else (
            text[len(first):] if first and text.startswith(first) else text)

    @property
    def key(self) -> str | None:
        """The first key at fault, or None."""
        return self.keys[0] if self.keys else None


class ConfigError(PCDQNError, ValueError):
    """A bad config: ``FILE:LINE: KEY: message`` (parts that are unknown are left out)."""

    exit_status = 2

    def __init__(self, message: str, source: str | None = None, key: str | None = None, line: int | None = None):
        message = one_line(message)
        if source is not None and not source.isprintable():  # a file name with control characters
            source = repr(source)
        if source is not None and len(source) > 120:
            source = f"{source[:60]}...{source[-57:]}"
        self.source, self.key, self.line, self.reason = source, key, line, message
        where = f"{source}:{line}" if source and line else (source or "")
        parts = [p for p in (where, key) if p]
        super().__init__(one_line(": ".join([*parts, message])))


class DivergenceError(PCDQNError, ValueError):
    """Training diverged: a non-finite or absurd loss, Q-values or network parameters; the message names the step."""

    exit_status = 3


class GridBusyError(PCDQNError, RuntimeError):
    """Another grid or tune process holds the output folder's lock."""

    exit_status = 4


class StorageError(PCDQNError):
    """The Optuna storage failed for a reason of the system (full disk, read-only file, lost server)."""


class TuneError(PCDQNError):
    """A tune worker failed; the message is its error's, :attr:`exit_status` its error's status."""

    def __init__(self, message: str, exit_status: int = 1) -> None:
        super().__init__(message)
        self.exit_status = exit_status  # type: ignore[misc]


class SurplusTrial(PCDQNError):
    """Ends an Optuna trial that a worker started after the study's budget was full (an expected FAIL)."""


def one_line(text: object) -> str:
    """``text`` as one line (line breaks become spaces)."""
    return " ".join(str(text).splitlines())


def short_repr(value: Any, limit: int = 60) -> str:
    """A short one-line repr of ``value`` for error messages (long or nested values are cut)."""
    try:
        text = _SHORT.repr(value)
    except Exception:  # an int too long for repr, or an object whose repr fails
        text = f"<an integer of {value.bit_length()} bits>" if isinstance(value, int) else f"<{type(value).__name__}>"
    text = " ".join(text.splitlines())  # reprs of custom objects may span lines
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _repr_settings() -> reprlib.Repr:
    short = reprlib.Repr()
    short.maxlevel, short.maxdict, short.maxlist, short.maxtuple, short.maxset = 2, 4, 6, 6, 6
    short.maxstring, short.maxlong, short.maxother = 40, 40, 40
    return short


_SHORT = _repr_settings()
