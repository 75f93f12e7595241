"""The time left of a batch, from the cases it computes only.

Cached cases take no time, so a rate of cases per second over a batch that reads most of them
back says nothing about the rest, and the cases of a batch seldom cost the same (a delay profile
takes six plain runs; the costliest go first). :class:`CostEta` counts instead, for the cases
that are computed, their rough relative costs (``costs=`` of :func:`riders.experiments.run_cases`;
1 each without) and the time each took on its worker, estimated from the completions: ``W``
workers take the cases in the order they were submitted, so case ``k >= W`` starts when the
``(k - W + 1)``-th case finishes. The rate is worker-seconds per unit of cost,

    rate = sum(duration of each finished case) / sum(cost of each finished case)

and the time left is the work left shared by the workers, or the longest single case left if
that is longer (the end of a batch waits for its last case):

    left = max(sum_j max(0, rate * cost_j - running_j) / min(W, n_left), max_j (rate * cost_j - running_j))

over the cases not finished (``running_j``: how long case ``j`` has run, 0 if queued). Before the
first case finishes the rate is ``prior`` (the rate measured in an earlier run of the same batch,
e.g. the report's, kept in its cache folder) if there is one, else unknown. The clock is injected
(``clock=``) so that the arithmetic is tested without waiting.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

__all__ = ["CostEta", "format_seconds"]


class CostEta:
    """The ETA of a batch of ``costs`` (of the cases to compute, in submission order) on ``workers``."""

    def __init__(
        self,
        costs: Sequence[float],
        workers: int,
        prior: float | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.costs = [float(c) for c in costs]
        if any(c < 0 for c in self.costs):
            raise ValueError(f"costs must be >= 0, got {min(self.costs)}")
        self.workers = max(1, int(workers))
        self.prior = prior
        self.clock = clock
        self.t0 = clock()
        n = len(self.costs)
        self.start: list[float | None] = [self.t0 if k < self.workers else None for k in range(n)]
        self.finished = [False] * n
        self.n_done = 0
        self.busy = 0.0  # [worker-s] time the finished cases took
        self.done_cost = 0.0

    def done(self, index: int) -> None:
        """Case ``index`` (its place in ``costs``) has finished now."""
        if self.finished[index]:
            return
        now = self.clock()
        start = self.start[index]
        self.busy += now - (self.t0 if start is None else start)
        self.done_cost += self.costs[index]
        self.finished[index] = True
        following = self.workers + self.n_done  # the next queued case takes the freed worker
        self.n_done += 1
        if following < len(self.costs) and self.start[following] is None:
            self.start[following] = now

    @property
    def rate(self) -> float | None:
        """Worker-seconds per unit of cost: measured once a case with a cost has finished, else ``prior``."""
        if self.done_cost > 0:
            return self.busy / self.done_cost
        return self.prior

    def remaining(self) -> float | None:
        """Seconds left (None: unknown yet; 0 when every case has finished)."""
        left = [k for k, f in enumerate(self.finished) if not f]
        if not left:
            return 0.0
        rate = self.rate
        if rate is None:
            return None
        now = self.clock()
        work = []
        for k in left:
            start = self.start[k]
            ran = 0.0 if start is None else now - start
            work.append(max(0.0, rate * self.costs[k] - ran))
        return max(sum(work) / min(self.workers, len(left)), max(work))

    def total(self) -> float | None:
        """Seconds of the whole batch as now estimated (elapsed + remaining)."""
        rest = self.remaining()
        return None if rest is None else self.clock() - self.t0 + rest


def format_seconds(seconds: float | None) -> str:
    """``"?"`` (unknown), ``"45 s"``, ``"3 min 20 s"``, ``"1 h 05 min"``."""
    if seconds is None:
        return "?"
    s = int(round(max(0.0, seconds)))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"
