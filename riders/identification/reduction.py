"""Step 5 of the identification: backward parameter reduction guided by the covariance.

Schwab et al. 2013 ("Gray box model", Fig. 12, Table 2): start from the full eight-gain model;
remove the gain with the largest normalised covariance, refit the rest, and repeat until the VAF
falls below a threshold (90 %). The reduced model is the last one still at or above the
threshold; the whole path is kept.

The normalised covariance is ``cov_ii / theta_i^2`` (:func:`riders.identification.metrics.normalised_variance`),
the squared relative standard error: the paper says "normalised" without defining it, and this
makes gains of different units comparable and removes first the gain the data determine least
relative to its size (a gain fitted near zero has a huge one).

:func:`backward_reduction` is generic: it takes any ``refit(free, start) -> GrayBoxFit``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from riders.identification.graybox import GrayBoxFit

__all__ = ["ReductionStep", "ReductionPath", "backward_reduction"]


@dataclass(frozen=True, eq=False)
class ReductionStep:
    """One model of the reduction path.

    Attributes
    ----------
    free : tuple of str
        the gains in this model
    removed : str or None
        the gain removed to reach it from the previous step (None for the full model)
    fit : GrayBoxFit or None
        the fit, or None if no stable gain set of this structure was found
    error : str
        why ``fit`` is None
    """

    free: tuple[str, ...]
    removed: str | None
    fit: GrayBoxFit | None
    error: str = ""

    @property
    def vaf(self) -> float:
        """VAF [%] of this model (NaN if it could not be fitted)."""
        return self.fit.vaf if self.fit is not None else math.nan

    @property
    def gains(self) -> dict[str, float] | None:
        """All eight gains (removed ones 0), or None if not fitted."""
        return dict(self.fit.gains) if self.fit is not None else None

    def to_json(self) -> dict[str, Any]:
        """``{"gains", "kept", "vaf", "removed"}`` (and ``"error"`` when not fitted)."""
        out: dict[str, Any] = {
            "gains": self.gains,
            "kept": list(self.free),
            "vaf": None if math.isnan(self.vaf) else float(self.vaf),
            "removed": self.removed,
        }
        if self.fit is not None:
            out["normalised_variance"] = self.fit.to_json()["normalised_variance"]
        if self.error:
            out["error"] = self.error
        return out


@dataclass(frozen=True, eq=False)
class ReductionPath:
    """The backward reduction from the full model.

    Attributes
    ----------
    steps : tuple of ReductionStep
        step 0 is the full model; each later step has one gain fewer
    threshold : float
        the VAF threshold [%]
    """

    steps: tuple[ReductionStep, ...]
    threshold: float

    @property
    def reduced_index(self) -> int:
        """Index of the reduced model: the last step before the VAF first falls below the threshold.

        If even the full model is below the threshold this is 0 (see :attr:`full_below_threshold`).
        """
        for i, step in enumerate(self.steps):
            if not step.vaf >= self.threshold:  # NaN (no stable fit) counts as below
                return max(i - 1, 0)
        return len(self.steps) - 1

    @property
    def reduced(self) -> ReductionStep:
        """The reduced model's step."""
        return self.steps[self.reduced_index]

    @property
    def full_below_threshold(self) -> bool:
        """Whether the full model itself has a VAF below the threshold."""
        return not self.steps[0].vaf >= self.threshold

    def to_json(self) -> list[dict[str, Any]]:
        """The steps as a list of dicts (:meth:`ReductionStep.to_json`)."""
        return [s.to_json() for s in self.steps]


def backward_reduction(
    full: GrayBoxFit,
    refit: Callable[[tuple[str, ...], Mapping[str, float]], GrayBoxFit],
    threshold: float = 90.0,
    continue_below: bool = False,
    min_free: int = 1,
    callback: Callable[[ReductionStep], None] | None = None,
) -> ReductionPath:
    """Backward reduction (identification step 5).

    Parameters
    ----------
    full : GrayBoxFit
        the fit of the full model
    refit : callable
        ``refit(free, start)`` fits the model with the gains ``free`` (the others 0) from the
        starting gains ``start`` (the previous step's gains with the removed one set to 0) and
        returns a :class:`GrayBoxFit`; it may raise ``RuntimeError`` if the structure cannot be
        stabilised, which ends the path.
    threshold : float
        VAF threshold [%] (the paper: 90)
    continue_below : bool
        keep removing gains after the VAF has fallen below the threshold (down to ``min_free``
        gains, like the paper's Table 2); by default the path ends at the first step below it
    min_free : int
        fewest gains in a model
    callback : callable, optional
        called with each new step (progress reporting)

    Returns
    -------
    ReductionPath
    """
    if not (math.isfinite(threshold) and threshold <= 100.0):
        raise ValueError(f"threshold must be a VAF of at most 100 %, got {threshold!r}")
    if isinstance(min_free, bool) or int(min_free) != min_free or min_free < 1:
        raise ValueError(f"min_free must be a positive integer, got {min_free!r}")
    steps = [ReductionStep(full.free, None, full)]
    current = full
    while len(current.free) > min_free:
        if not continue_below and not steps[-1].vaf >= threshold:
            break
        k = int(np.argmax(current.normalised_variance))
        removed = current.free[k]
        free = tuple(g for g in current.free if g != removed)
        start = {**current.gains, removed: 0.0}
        try:
            fit = refit(free, start)
        except RuntimeError as exc:
            step = ReductionStep(free, removed, None, str(exc))
            steps.append(step)
            if callback is not None:
                callback(step)
            break
        step = ReductionStep(free, removed, fit)
        steps.append(step)
        if callback is not None:
            callback(step)
        current = fit
    return ReductionPath(tuple(steps), float(threshold))
