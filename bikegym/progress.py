"""Progress bars for long work: ``tqdm`` on a terminal, a plain line now and then in a log.

On a terminal (or in a notebook) :func:`progress_bar` is ``tqdm.auto.tqdm``. When its output is
not a terminal (a log file, a pipe, a CI job), redrawing the bar ten times a second fills the log
with hundreds of ``\\r``-joined updates on one line; there it writes instead one plain line, the
bar's own text with its ETA, at the start, at most every :data:`LOG_INTERVAL` seconds, and at the
end (``leave=False`` bars too, so that each stage leaves one line).

tqdm guards its output with a ``multiprocessing`` lock by default, a named semaphore made with
the first bar of a process. A pool worker that makes a bar (the identification's, hidden, in the
validation's workers) and is then terminated, as ``multiprocessing.Pool`` does on exit, never
releases it, and Python's resource tracker warns ``There appear to be 1 leaked semaphore
objects`` at the end. Each process only draws its own bars, so a thread lock is all they need
(tqdm's ``set_lock``).
"""

from __future__ import annotations

import sys
import threading
from typing import Any

from tqdm import std

__all__ = ["progress_bar", "LOG_INTERVAL"]

#: Seconds between two lines of a bar whose output is not a terminal.
LOG_INTERVAL = 30.0

_LOCKED = False


class _Lines:
    """A stream that keeps only whole lines: tqdm's bare ``\\r`` / ``\\n`` / cursor moves are dropped."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        if text.strip("\r\n") and not text.startswith("\x1b"):
            return self.stream.write(text)
        return 0

    def flush(self) -> None:
        getattr(self.stream, "flush", lambda: None)()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


class LogBar(std.tqdm):
    """A tqdm bar for output that is not a terminal: whole lines, at most every ``mininterval`` s."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["file"] = _Lines(kwargs.get("file") or sys.stderr)
        kwargs["mininterval"] = max(float(kwargs.get("mininterval", 0.0)), LOG_INTERVAL)
        kwargs["maxinterval"] = max(float(kwargs.get("maxinterval", 0.0)), kwargs["mininterval"])
        kwargs["dynamic_ncols"] = False
        kwargs.setdefault("ncols", 100)
        kwargs.setdefault("ascii", True)
        self._last_line = -float("inf")
        super().__init__(*args, **kwargs)

    def refresh(self, nolock: bool = False, lock_args: Any = None) -> bool:
        # set_postfix_str and friends refresh at once: in a log, only every mininterval
        if self.disable:  # a disabled bar is never set up (no _time), and draws nothing
            return False
        if self._time() - self._last_line < self.mininterval:
            return False
        return super().refresh(nolock=nolock, lock_args=lock_args)

    def display(self, msg: str | None = None, pos: int | None = None) -> bool:
        text = self.__str__() if msg is None else msg
        if text.strip():
            self.fp.write(text.rstrip("\r\n") + "\n")
            self.fp.flush()
            self._last_line = self._time()
        return True

    def moveto(self, n: int) -> None:  # no cursor moves in a log
        pass

    def close(self) -> None:
        self.leave = True  # one closing line per stage, with its total time
        super().close()


def _is_terminal(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def progress_bar(iterable: Any = None, **kwargs: Any) -> Any:
    """A progress bar with an ETA: ``tqdm.auto.tqdm(iterable, **kwargs)`` on a terminal or in a
    notebook, :class:`LogBar` (a line now and then) otherwise; with a process-local lock."""
    global _LOCKED
    from tqdm import autonotebook
    from tqdm.auto import tqdm

    if not _LOCKED:
        std.tqdm.set_lock(threading.RLock())  # inherited by tqdm.auto's class and LogBar
        _LOCKED = True
    notebook = autonotebook.tqdm is not std.tqdm  # tqdm.auto chose the notebook widget
    if notebook or _is_terminal(kwargs.get("file") or sys.stderr):
        return tqdm(iterable, **kwargs)
    return LogBar(iterable, **kwargs)
