"""Progress bars for long work: ``tqdm``, with a lock that leaves no semaphore behind.

tqdm guards its output with a ``multiprocessing`` lock by default, a named semaphore made with
the first bar of a process. A pool worker that makes a bar (the identification's, hidden, in the
validation's workers) and is then terminated, as ``multiprocessing.Pool`` does on exit, never
releases it, and Python's resource tracker warns ``There appear to be 1 leaked semaphore
objects`` at the end. Each process only draws its own bars, so a thread lock is all they need
(tqdm's ``set_lock``).
"""

from __future__ import annotations

import threading
from typing import Any

__all__ = ["progress_bar"]

_LOCKED = False


def progress_bar(iterable: Any = None, **kwargs: Any) -> Any:
    """``tqdm.auto.tqdm(iterable, **kwargs)``, after giving tqdm a process-local lock."""
    global _LOCKED
    from tqdm import std
    from tqdm.auto import tqdm

    if not _LOCKED:
        std.tqdm.set_lock(threading.RLock())  # inherited by tqdm.auto's class
        _LOCKED = True
    return tqdm(iterable, **kwargs)
