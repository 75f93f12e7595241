"""Progress bars: tqdm with a thread lock, so that pool workers leave no semaphore behind."""

from __future__ import annotations

import io
import subprocess
import sys
import time

import pytest

PROBE = """
import threading
from tqdm import std
{make}
with bar(total=3, disable={disable}) as b:
    b.update(3)
print(hasattr(std.TqdmDefaultWriteLock, "mp_lock"), isinstance(std.tqdm.get_lock(), type(threading.RLock())))
"""


def _probe(make: str, disable: bool) -> str:
    code = PROBE.format(make=make, disable=disable)
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()


@pytest.mark.parametrize("disable", [False, True])
def test_progress_bar_makes_no_multiprocessing_lock(disable):
    """A pool worker that draws (or hides) a bar and is then terminated, as multiprocessing.Pool
    does on exit, would leave tqdm's default semaphore lock for the resource tracker to warn about
    ("leaked semaphore objects"). progress_bar gives tqdm a thread lock instead."""
    assert _probe("from bikegym.progress import progress_bar as bar", disable) == ["False", "True"]
    # plain tqdm makes the semaphore: the probe can tell
    assert _probe("from tqdm.auto import tqdm as bar", disable) == ["True", "False"]


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_a_few_whole_lines_with_an_eta_not_hundreds_of_redraws(monkeypatch):
    from bikegym import progress

    log = io.StringIO()
    with progress.progress_bar(total=5000, desc="stage", file=log, mininterval=0) as bar:
        for _ in range(5000):
            bar.update(1)
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and log.getvalue().endswith("\n")
    assert len(lines) == 2  # the start and the end (the whole loop took far less than LOG_INTERVAL)
    assert lines[0].startswith("stage:   0%") and lines[-1].startswith("stage: 100%")
    assert "5000/5000" in lines[-1]
    log = io.StringIO()
    with progress.progress_bar(total=3, desc="postfix", file=log) as bar:
        for k in range(1000):  # set_postfix_str refreshes at once on a terminal
            bar.set_postfix_str(f"step {k}")
        bar.update(3)
    assert len(log.getvalue().splitlines()) == 2
    log = io.StringIO()
    with progress.progress_bar(total=3, file=log, disable=True) as bar:  # a hidden bar stays hidden
        bar.set_postfix_str("x")
        bar.update(3)
    assert log.getvalue() == ""
    # a long stage: one line per LOG_INTERVAL, each with the ETA
    monkeypatch.setattr(progress, "LOG_INTERVAL", 0.0)
    log = io.StringIO()
    for _ in progress.progress_bar(range(4), desc="slow", file=log, leave=False):
        time.sleep(0.02)
    lines = log.getvalue().splitlines()
    assert 3 <= len(lines) <= 6 and all(line.startswith("slow:") for line in lines)
    assert "<" in lines[2]  # [elapsed<remaining]
    assert lines[-1].startswith("slow: 100%")  # leave=False still ends the stage with a line


def test_a_terminal_gets_the_usual_tqdm_bar():
    from tqdm import std

    from bikegym import progress

    tty = _Tty()
    bar = progress.progress_bar(total=3, file=tty)
    assert type(bar) is std.tqdm or not isinstance(bar, progress.LogBar)
    bar.update(3)
    bar.close()
    assert "\r" in tty.getvalue()


def test_a_disabled_bar_in_a_log_takes_postfixes_and_writes_nothing():
    """``--no-progress`` in a log: the validation sets a postfix on its (disabled) bar."""
    from bikegym import progress

    log = io.StringIO()
    with progress.progress_bar(total=2, desc="validate", file=log, disable=True) as bar:
        bar.set_postfix_str("table3-252")
        bar.update(2)
    assert log.getvalue() == ""
