"""Progress bars: tqdm with a thread lock, so that pool workers leave no semaphore behind."""

from __future__ import annotations

import subprocess
import sys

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
