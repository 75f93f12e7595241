"""Beyond the paper: the rider's time delay, by profiling the gray-box fit over delays.

Schwab et al. 2013 set the delay to zero because the identification with a delay ran into
numerical trouble. In the sampled-data model a delay of ``n`` samples is an ``n``-step delay line
on the rider's torque (:class:`riders.identification.graybox.SampledLoop`), exact in discrete
time, so the fit can be repeated for each delay on a grid (default 0-150 ms in 5 ms steps) and
the delay with the smallest criterion ``V_N`` chosen. Each fit starts from the previous delay's
gains, so the profile follows one branch of solutions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from riders.identification.graybox import GrayBoxFit

__all__ = ["DelayProfile", "delay_grid", "profile_delay"]


def delay_grid(max_delay: float = 0.150, dt: float = 0.005) -> NDArray[np.int64]:
    """Delays ``0, dt, ..., max_delay`` in samples (``max_delay`` rounded down to whole samples)."""
    if not (math.isfinite(max_delay) and max_delay >= 0):
        raise ValueError(f"max_delay must be a non-negative time [s], got {max_delay!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive sample period [s], got {dt!r}")
    return np.arange(int(math.floor(max_delay / dt + 1e-9)) + 1)


@dataclass(frozen=True, eq=False)
class DelayProfile:
    """The gray-box fit as a function of the rider's delay.

    Attributes
    ----------
    delay_steps : ndarray of int, shape (k,)
        delays tried [samples]
    dt : float
        sample period [s]
    fits : tuple of GrayBoxFit or None
        the fit at each delay (None where no stable gain set was found)
    """

    delay_steps: NDArray[np.int64]
    dt: float
    fits: tuple[GrayBoxFit | None, ...]

    @property
    def delays(self) -> NDArray[np.float64]:
        """Delays tried [s], shape (k,)."""
        return np.asarray(self.delay_steps * self.dt, dtype=np.float64)

    @property
    def vaf(self) -> NDArray[np.float64]:
        """VAF [%] at each delay (NaN where not fitted), shape (k,)."""
        return np.array([f.vaf if f is not None else math.nan for f in self.fits])

    @property
    def cost(self) -> NDArray[np.float64]:
        """``V_N`` [rad^2] at each delay (inf where not fitted), shape (k,)."""
        return np.array([f.cost if f is not None else math.inf for f in self.fits])

    @property
    def best_index(self) -> int:
        """Index of the delay with the smallest ``V_N``."""
        return int(np.argmin(self.cost))

    @property
    def best(self) -> GrayBoxFit:
        """The fit at the best delay."""
        fit = self.fits[self.best_index]
        assert fit is not None
        return fit

    @property
    def delay(self) -> float:
        """The estimated delay [s]."""
        return float(self.delays[self.best_index])

    def to_json(self) -> dict[str, Any]:
        """``{"delay", "gains", "kept", "vaf", "grid", "vaf_profile"}``."""
        best = self.best
        return {
            "delay": self.delay,
            "gains": {k: float(v) for k, v in best.gains.items()},
            "kept": list(best.free),
            "vaf": float(best.vaf),
            "grid": [float(d) for d in self.delays],
            "vaf_profile": [None if math.isnan(v) else float(v) for v in self.vaf],
        }


def profile_delay(
    fit_at: Callable[[int, Sequence[Mapping[str, float]]], GrayBoxFit],
    delay_steps: Sequence[int] | NDArray[np.int64],
    dt: float,
    start: Mapping[str, float] | None = None,
    callback: Callable[[int, GrayBoxFit | None], None] | None = None,
) -> DelayProfile:
    """Fit the model at each delay of ``delay_steps``, each warm-started from the previous one.

    Parameters
    ----------
    fit_at : callable
        ``fit_at(n_delay, starts)`` returns the :class:`GrayBoxFit` at a delay of ``n_delay``
        samples from the starting gains ``starts``; it may raise ``RuntimeError`` where no stable
        gain set exists.
    delay_steps : sequence of int
        delays [samples], in the order to fit them (increasing is natural)
    dt : float
        sample period [s]
    start : mapping, optional
        starting gains for the first delay
    callback : callable, optional
        ``callback(n_delay, fit)`` after each delay (progress)

    Returns
    -------
    DelayProfile

    Raises
    ------
    RuntimeError
        if no delay could be fitted.
    """
    steps = np.asarray(delay_steps, dtype=int)
    if steps.ndim != 1 or steps.size == 0 or np.any(steps < 0):
        raise ValueError(
            f"delay_steps must be a non-empty list of non-negative integers, got {delay_steps!r}"
        )
    fits: list[GrayBoxFit | None] = []
    previous = dict(start) if start is not None else None
    for nd in steps:
        starts = [previous] if previous is not None else []
        if start is not None and previous != start:
            starts.append(dict(start))
        try:
            fit = fit_at(int(nd), starts)
        except RuntimeError:
            fit = None
        fits.append(fit)
        if fit is not None:
            previous = dict(fit.gains)
        if callback is not None:
            callback(int(nd), fit)
    if all(f is None for f in fits):
        raise RuntimeError(f"no stable fit at any delay of {list(steps)} samples")
    return DelayProfile(steps, float(dt), tuple(fits))
