"""Progress of a count towards a total, shown the same way by ``train``, ``grid``, ``demo`` and ``learn``.

On a terminal it is a tqdm bar redrawn in place. Anywhere else (stderr redirected to a file, a pipe,
a CI log) it is plain lines, never carriage-return frames: a line each time another tenth of the total
is done, or 30 s after the previous line if anything was done since, and a last line at the end::

    train pcdqn__seed=0: 400/2000 trials (20%), 23 s, success 12.3% (last 100 trials)

The text after the elapsed time is the caller's ``status`` (e.g. the running success rate).
"""

from __future__ import annotations

import sys
import time
from typing import IO, Any

LINE_EVERY_SHARE = 0.1
"""Without a terminal: a line each time this share of the total is done ..."""
LINE_EVERY_S = 30.0
"""... or this many seconds after the previous line, whichever comes first."""


def is_terminal(stream: IO[str]) -> bool:
    """Whether ``stream`` is an interactive terminal (a closed or odd stream is not)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """A count towards ``total`` in ``unit`` s, with a status text.

    :param total: the count at which the work is done.
    :param unit: what is counted, singular (``"trial"``, ``"step"``, ``"run"``).
    :param desc: what is being done, the start of every line.
    :param initial: the count already done.
    :param enabled: False shows nothing.
    :param stream: where to write (default: stderr).
    :param terminal: draw a bar (True) or plain lines (False); default: whether ``stream`` is a terminal.
    """

    def __init__(self, total: int, unit: str, desc: str = "", initial: int = 0, enabled: bool = True,
                 stream: IO[str] | None = None, terminal: bool | None = None) -> None:
        self.total, self.unit, self.desc = max(int(total), 1), unit, desc
        self.done = self._shown = int(initial)
        self.status = ""
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.terminal = is_terminal(self.stream) if terminal is None else terminal
        self._t0 = self._last = time.monotonic()
        self._bar: Any = None
        if enabled and self.terminal:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.done, unit=unit, desc=desc or None, file=self.stream,
                             dynamic_ncols=True)

    def update(self, done: int, status: str | None = None) -> None:
        """Set the count to ``done`` (capped at the total) and, if given, the status text."""
        done = min(int(done), self.total)
        if status is not None:
            self.status = status
        if not self.enabled:
            self.done = done
            return
        if self._bar is not None:
            if status is not None:
                self._bar.set_postfix_str(status, refresh=False)
            if done > self.done:
                self._bar.update(done - self.done)
            self.done = done
            return
        self.done = done
        now = time.monotonic()
        moved = done - self._shown
        if moved > 0 and (moved >= self.total * LINE_EVERY_SHARE or now - self._last >= LINE_EVERY_S
                          or done == self.total):
            self._line(now)

    def write(self, text: str) -> None:
        """A line of its own (above the bar on a terminal)."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        """Finish the display: close the bar, or write the last line if the count moved since the previous one."""
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.refresh()
            self._bar.close()
            self._bar = None
        elif self.done > self._shown:
            self._line(time.monotonic())

    def _line(self, now: float) -> None:
        share = 100 * self.done / self.total
        elapsed = now - self._t0
        text = f"{self.done}/{self.total} {self.unit}s ({share:.0f}%), {elapsed:.0f} s"
        if self.status:
            text += f", {self.status}"
        print(f"{self.desc}: {text}" if self.desc else text, file=self.stream, flush=True)
        self._shown, self._last = self.done, now

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
