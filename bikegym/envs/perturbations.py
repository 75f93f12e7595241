"""Lateral force pulses at the seat post: schedules, their random draw, and their sampling.

A pulse ``(start, duration, peak)`` is a half sine of the seat-post force ``w`` [N]::

    w(t) = peak * sin(pi (t - start) / duration)   for start <= t < start + duration, else 0

with ``start`` [s] measured from the env's reset, ``duration`` [s] > 0, and ``peak`` [N] of
either sign (positive pushes the bicycle to the right). A schedule is a sequence of pulses
sorted by start and not overlapping (``start[i+1] >= start[i] + duration[i]``).

Default random schedule (:class:`PulseDistribution`), like the paper's experiments
(Schwab et al. 2013, "Experiments"; docs/reference.md, "The experiments"):

============  ======================================  =====
quantity      distribution                            unit
============  ======================================  =====
``|peak|``    uniform on ``peak = (150, 280)``        N
sign          +1 or -1 with probability 1/2 each      --
duration      uniform on ``duration = (0.15, 0.25)``  s
interval      uniform on ``interval = (5, 10)``       s
============  ======================================  =====

The interval is the time from one pulse's start to the next one's; the first pulse starts one
interval after the reset. The pulses are drawn one at a time from the env's ``np_random``
(:func:`draw_pulse`) as the episode reaches them (:class:`PulseTrack`), so an episode of any
length has them.

**Sampling.** The env holds the force constant over each physics step ``[k h, (k + 1) h)`` at
its value at the step's midpoint ``(k + 1/2) h`` (:func:`sample_pulse`); this held value is the
``w`` that the physics sees and the log records.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Pulse",
    "PulseDistribution",
    "PulseTrack",
    "draw_pulse",
    "draw_schedule",
    "validate_pulses",
    "sample_pulse",
    "pulse_steps",
    "pulse_values",
    "sampled_force",
    "pulse_force",
    "NO_PULSE",
]

#: Sample index used for "no further pulse".
NO_PULSE = 2**62


class Pulse(NamedTuple):
    """One half-sine pulse of the seat-post force."""

    start: float  # [s] after reset
    duration: float  # [s]
    peak: float  # [N], signed


def _range(name: str, value: object, minimum: float, strict: bool) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) of numbers, got {value!r}") from None
    bad_lo = lo <= minimum if strict else lo < minimum
    if not (math.isfinite(lo) and math.isfinite(hi)) or bad_lo or hi < lo:
        bound = f"> {minimum}" if strict else f">= {minimum}"
        raise ValueError(f"{name} must be a finite range (low, high) with {bound} low <= high, got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class PulseDistribution:
    """Distribution of the random pulses (see the module docstring).

    Parameters
    ----------
    peak : (float, float)
        range of the peak magnitude [N], 0 <= low <= high
    duration : (float, float)
        range of the duration [s], 0 < low <= high
    interval : (float, float)
        range of the time from one pulse's start to the next [s]; low >= duration high, so
        that pulses never overlap
    """

    peak: tuple[float, float] = (150.0, 280.0)  # [N]
    duration: tuple[float, float] = (0.15, 0.25)  # [s]
    interval: tuple[float, float] = (5.0, 10.0)  # [s]

    def __post_init__(self) -> None:
        object.__setattr__(self, "peak", _range("pulse peak", self.peak, 0.0, strict=False))
        object.__setattr__(self, "duration", _range("pulse duration", self.duration, 0.0, strict=True))
        object.__setattr__(self, "interval", _range("pulse interval", self.interval, 0.0, strict=True))
        if self.interval[0] < self.duration[1]:
            raise ValueError(
                f"pulse interval low ({self.interval[0]} s) must be at least the longest pulse "
                f"duration ({self.duration[1]} s) so that pulses do not overlap"
            )


def draw_pulse(rng: np.random.Generator, previous_start: float, dist: PulseDistribution) -> Pulse:
    """Draw the pulse after one that started at ``previous_start`` [s] (0 for the first).

    Draws four uniforms ``u = rng.random(4)``: the interval, the duration, the peak magnitude,
    and the sign (``+`` if ``u[3] < 0.5``).
    """
    u0, u1, u2, u3 = rng.random(4).tolist()
    interval = dist.interval[0] + (dist.interval[1] - dist.interval[0]) * u0
    duration = dist.duration[0] + (dist.duration[1] - dist.duration[0]) * u1
    magnitude = dist.peak[0] + (dist.peak[1] - dist.peak[0]) * u2
    return Pulse(previous_start + interval, duration, magnitude if u3 < 0.5 else -magnitude)


def draw_schedule(rng: np.random.Generator, horizon: float, dist: PulseDistribution | None = None) -> NDArray:
    """All random pulses starting before ``horizon`` [s], drawn as the env draws them.

    Returns
    -------
    ndarray, shape (P, 3)
        rows ``(start [s], duration [s], peak [N])``
    """
    dist = PulseDistribution() if dist is None else dist
    pulses, start = [], 0.0
    while True:
        pulse = draw_pulse(rng, start, dist)
        if pulse.start >= horizon:
            return np.array(pulses, dtype=float).reshape(-1, 3)
        pulses.append(pulse)
        start = pulse.start


def validate_pulses(pulses: object) -> NDArray:
    """Check a pulse schedule and return it as an array of shape (P, 3).

    Raises
    ------
    ValueError
        naming the pulse, if it is not a triple of finite numbers, ``start < 0``,
        ``duration <= 0``, or the schedule is not sorted by start without overlaps.
    """
    if isinstance(pulses, str | bytes) or not isinstance(pulses, Sequence | np.ndarray):
        raise ValueError(
            f"pulses must be a sequence of (start_s, duration_s, peak_N) triples, got {pulses!r}"
        )
    rows = []
    for i, p in enumerate(pulses):
        try:
            row = np.asarray(p, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"pulse {i} must be (start_s, duration_s, peak_N) numbers, got {p!r}") from None
        if row.shape != (3,):
            raise ValueError(f"pulse {i} must be a triple (start_s, duration_s, peak_N), got {p!r}")
        if not np.all(np.isfinite(row)):
            raise ValueError(f"pulse {i} must be finite, got {p!r}")
        start, duration, _ = row
        if start < 0:
            raise ValueError(f"pulse {i} starts before the reset (start_s = {start!r} < 0)")
        if duration <= 0:
            raise ValueError(f"pulse {i} needs a positive duration_s, got {duration!r}")
        if rows and start < rows[-1][0] + rows[-1][1]:
            raise ValueError(
                f"pulse {i} (start {start!r} s) overlaps or precedes pulse {i - 1}, which ends at "
                f"{rows[-1][0] + rows[-1][1]!r} s: pulses must be sorted by start and not overlap"
            )
        rows.append(row)
    return np.array(rows, dtype=float).reshape(-1, 3)


def _first_midpoint_at_or_after(time: float, h: float) -> int:
    """Smallest k >= 0 with (k + 1/2) h >= time, in the floating point of :func:`sample_pulse`."""
    k = max(0, math.ceil(time / h - 0.5))
    while k > 0 and (k - 1 + 0.5) * h >= time:
        k -= 1
    while (k + 0.5) * h < time:
        k += 1
    return k


def pulse_steps(start: float, duration: float, physics_dt: float) -> tuple[int, int]:
    """The physics steps ``k0 <= k < k_end`` whose midpoints ``(k + 1/2) h`` lie in the pulse."""
    k0 = _first_midpoint_at_or_after(start, physics_dt)
    return k0, max(k0, _first_midpoint_at_or_after(start + duration, physics_dt))


def pulse_values(
    start: float, duration: float, peak: float, k0: int, k_end: int, physics_dt: float
) -> NDArray:
    """The half sine at the midpoints of steps ``k0 .. k_end - 1`` [N], shape (k_end - k0,)."""
    tm = (np.arange(k0, k_end) + 0.5) * physics_dt
    return peak * np.sin(np.pi * ((tm - start) / duration))


def sample_pulse(start: float, duration: float, peak: float, physics_dt: float) -> tuple[int, NDArray]:
    """The held force samples of one pulse: its midpoint values on the physics grid.

    Parameters
    ----------
    start, duration : float
        [s]
    peak : float
        [N]
    physics_dt : float
        physics step ``h`` [s]

    Returns
    -------
    k0 : int
        first physics step ``k`` whose midpoint ``(k + 1/2) h`` lies in ``[start, start + duration)``
        (:data:`NO_PULSE` if none does: a pulse shorter than ``h`` may fall between midpoints)
    values : ndarray, shape (L,)
        the force [N] held over steps ``k0 .. k0 + L - 1``
    """
    k0, k_end = pulse_steps(start, duration, physics_dt)
    if k_end == k0:
        return NO_PULSE, np.zeros(0)
    return k0, pulse_values(start, duration, peak, k0, k_end, physics_dt)


def sampled_force(pulses: ArrayLike, num_samples: int, physics_dt: float) -> NDArray:
    """The held force ``w[k]`` [N], shape (num_samples,), that the env applies for a schedule."""
    w = np.zeros(int(num_samples))
    for start, duration, peak in validate_pulses(pulses):
        k0, values = sample_pulse(start, duration, peak, physics_dt)
        if k0 < num_samples:
            n = min(len(values), num_samples - k0)
            w[k0 : k0 + n] = values[:n]
    return w


def pulse_force(t: ArrayLike, pulses: ArrayLike) -> NDArray:
    """The continuous-time half-sine force ``w(t)`` [N] of a schedule at times ``t`` [s]."""
    t = np.asarray(t, dtype=float)
    w = np.zeros(t.shape)
    for start, duration, peak in validate_pulses(pulses):
        inside = (t >= start) & (t < start + duration)
        w = np.where(inside, peak * np.sin(np.pi * ((t - start) / duration)), w)
    return w


@functools.lru_cache(maxsize=64)
def _first_draw_step(interval_low: float, physics_dt: float) -> int:
    return _first_midpoint_at_or_after(interval_low, physics_dt)


class PulseTrack:
    """The pulses of one episode as the physics meets them, one at a time.

    Both envs keep one per (sub-)env and call :meth:`advance` whenever the physics step index
    reaches :attr:`k_end`, so random pulses are drawn from the env's generator at the same
    moments in both: the first when the episode reaches the earliest time it may start
    (``interval[0]`` after the reset), each next one when the previous one ends. A fixed
    schedule's first pulse is loaded at once (it draws nothing). The force samples
    (:attr:`values`) are computed when first asked for, which the envs do when the pulse begins.

    Parameters
    ----------
    source : PulseDistribution or ndarray, shape (P, 3)
        random pulses, or a fixed (validated) schedule
    physics_dt : float
        [s]

    Attributes
    ----------
    k0 : int
        first physics step of the current (or next) pulse, :data:`NO_PULSE` when none is left
    k_end : int
        one past its last step (``k0 == k_end`` while the next random pulse is not drawn yet)
    pulses : list of Pulse
        the pulses drawn or loaded so far, the current one included
    """

    def __init__(self, source: PulseDistribution | NDArray, physics_dt: float) -> None:
        self.physics_dt = h = float(physics_dt)
        self.pulses: list[Pulse] = []
        self._values: NDArray | None = None
        self._next = 0
        if isinstance(source, PulseDistribution):
            self._dist, self._fixed = source, None
            self.k0 = self.k_end = self.first_step(source, h)
        else:
            self._dist, self._fixed = None, [Pulse(*p) for p in np.asarray(source).tolist()]
            self.k0 = self.k_end = NO_PULSE
            self.advance(None)

    @staticmethod
    def first_step(source: PulseDistribution, physics_dt: float) -> int:
        """:attr:`k0` (and :attr:`k_end`) of a new track of random pulses, before it draws."""
        return _first_draw_step(source.interval[0], float(physics_dt))

    def advance(self, rng: np.random.Generator | None) -> None:
        """Move to the next pulse with at least one sample (drawing it from ``rng`` if random)."""
        h = self.physics_dt
        self._values = None
        while True:
            if self._dist is not None:
                previous = self.pulses[-1].start if self.pulses else 0.0
                pulse = draw_pulse(rng, previous, self._dist)  # type: ignore[arg-type]
            elif self._next < len(self._fixed):  # type: ignore[arg-type]
                pulse = self._fixed[self._next]  # type: ignore[index]
                self._next += 1
            else:
                self.k0 = self.k_end = NO_PULSE
                return
            self.pulses.append(pulse)
            k0, k_end = pulse_steps(pulse.start, pulse.duration, h)
            if k_end > k0:
                self.k0, self.k_end = k0, k_end
                return

    @property
    def values(self) -> NDArray:
        """The current pulse's held force samples [N], shape (k_end - k0,) (empty if none)."""
        if self.k0 == self.k_end:
            return np.zeros(0)
        if self._values is None:
            p = self.pulses[-1]
            self._values = pulse_values(p.start, p.duration, p.peak, self.k0, self.k_end, self.physics_dt)
        return self._values
