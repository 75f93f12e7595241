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

A failed refit is a failed search, not a finding: a nested model (the parent's gains less one)
can fit no better than its parent, whose optimum includes it. So where a step fits better than
the step before it by more than :data:`MEND_TOLERANCE` VAF points, the parent's fit failed (its
refit started from an unstable point and the search ended in a poor local minimum): the parent
is refitted from the child's gains (the removed gain at zero, a stable start inside the parent's
structure), the path after it is dropped, and the reduction goes on from the mended parent
(which may then remove another gain). Where the path ends at the first step below the
threshold (``continue_below=False``), one more refit, not kept in the path, checks that step
the same way: a failed fit there would end the reduction too early. The mended step records the VAF of its failed fit
(``mended_from``). A failure that cannot be mended (the restart raises or does not fit better)
is kept and marked (``failed``); :attr:`ReductionPath.unmended` lists those steps. A path
without such a failure is not touched.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from riders.identification.graybox import GrayBoxFit

__all__ = ["MEND_TOLERANCE", "MAX_MENDS", "ReductionStep", "ReductionPath", "backward_reduction"]

#: VAF points [%] by which a nested model may fit better than its parent before the parent's
#: fit counts as failed (the optimiser's tolerances leave differences of hundredths).
MEND_TOLERANCE = 1.0
#: Most restarts in one reduction (each raises one step's VAF by more than MEND_TOLERANCE).
MAX_MENDS = 16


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
    mended_from : float or None
        the VAF [%] of this step's first fit where that fit failed (a nested model fitted better)
        and was replaced by a restart from the nested model's gains; None if it never failed
    failed : str
        why this step's fit is kept although a nested model fits better (it could not be mended);
        empty if it did not fail
    """

    free: tuple[str, ...]
    removed: str | None
    fit: GrayBoxFit | None
    error: str = ""
    mended_from: float | None = None
    failed: str = ""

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
        if self.mended_from is not None:
            out["mended_from"] = float(self.mended_from)
        if self.failed:
            out["failed"] = self.failed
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

    @property
    def mended(self) -> list[int]:
        """Indices of the steps whose failed fit was restarted and mended."""
        return [i for i, s in enumerate(self.steps) if s.mended_from is not None]

    @property
    def unmended(self) -> list[int]:
        """Indices of the steps whose fit failed (a nested model fits better) and could not be mended."""
        return [i for i, s in enumerate(self.steps) if s.failed]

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
        with failed refits mended where a restart could (module docstring)
    """
    if not (math.isfinite(threshold) and threshold <= 100.0):
        raise ValueError(f"threshold must be a VAF of at most 100 %, got {threshold!r}")
    if isinstance(min_free, bool) or int(min_free) != min_free or min_free < 1:
        raise ValueError(f"min_free must be a positive integer, got {min_free!r}")
    steps = [ReductionStep(full.free, None, full)]
    current = full
    mends = 0
    while len(current.free) > min_free:
        # below the threshold the path ends; one more refit only checks that the step below it
        # did not fail (a probe: not part of the path unless it reveals a failure)
        probe = not continue_below and not steps[-1].vaf >= threshold
        k = int(np.argmax(current.normalised_variance))
        removed = current.free[k]
        free = tuple(g for g in current.free if g != removed)
        start = {**current.gains, removed: 0.0}
        try:
            fit = refit(free, start)
        except RuntimeError as exc:
            if probe:
                break
            step = ReductionStep(free, removed, None, str(exc))
            steps.append(step)
            if callback is not None:
                callback(step)
            break
        step = ReductionStep(free, removed, fit)
        if fit.vaf > current.vaf + MEND_TOLERANCE and not steps[-1].failed:
            # a nested model fits better than its parent: the parent's fit failed
            if mends < MAX_MENDS:
                mends += 1
                j = _mend(steps, fit, refit)
                if (
                    j is not None
                ):  # steps[j] mended: the path after it is dropped, the reduction goes on from it
                    mended = steps[j].fit
                    assert mended is not None
                    current = mended
                    continue
            else:
                steps[-1] = _mark_failed(steps[-1], fit, f"more than {MAX_MENDS} restarts in this reduction")
        if probe:
            break
        steps.append(step)
        if callback is not None:
            callback(step)
        current = fit
    return ReductionPath(tuple(steps), float(threshold))


def _mark_failed(step: ReductionStep, nested: GrayBoxFit, why: str) -> ReductionStep:
    assert step.fit is not None
    note = (
        f"a nested model ({', '.join(nested.free)}) fits better (VAF {nested.vaf:.2f} % against "
        f"{step.fit.vaf:.2f} %): the fit failed and {why}"
    )
    return dataclasses.replace(step, failed=note)


def _mend(
    steps: list[ReductionStep],
    nested: GrayBoxFit,
    refit: Callable[[tuple[str, ...], Mapping[str, float]], GrayBoxFit],
) -> int | None:
    """Restart the failed fit of ``steps[-1]`` from the better ``nested`` model's gains (module docstring).

    Returns the index of the step the reduction goes on from (the mended one, or an earlier one
    mended in turn where the mended step now fits better than its own parent), with the path
    after it dropped; None where the restart did not mend the step (it is then marked failed).
    """
    j = len(steps) - 1
    better = nested
    while True:
        step = steps[j]
        assert step.fit is not None
        again: GrayBoxFit | None
        try:
            again = refit(step.free, dict(better.gains))  # the nested model's removed gains at 0
        except RuntimeError as exc:
            again, why = None, f"its restart found no stable gain set ({exc})"
        else:
            why = f"its restart from the nested model's gains did not fit better (VAF {again.vaf:.2f} %)"
        if again is None or not again.vaf > step.fit.vaf:
            steps[j] = _mark_failed(step, better, why)
            # the first step could not be mended: go on as before; a later one was: go on from it
            return None if j == len(steps) - 1 else j + 1
        first = step.mended_from if step.mended_from is not None else step.fit.vaf
        steps[j] = dataclasses.replace(step, fit=again, mended_from=first)
        del steps[j + 1 :]
        if j == 0 or not again.vaf > steps[j - 1].vaf + MEND_TOLERANCE:
            return j
        better, j = again, j - 1  # the mended step fits better than its own parent: mend that too
