"""Pulses measured in a force record, and the least-squares fit of the measured-like shape.

:func:`extract_pulses` finds the pulses of a seat-post force record (run 105, or an env's
log) and measures each one the same way; :func:`fit_measured_shape` fits the parametric shape
of :mod:`bikegym.envs.perturbations` (``shape="measured"``) to them. The constants
:data:`~bikegym.envs.perturbations.MEASURED_SHAPE` are this fit's result on run 105
(``bikegym.data.run105()``); ``tests/bikegym/test_perturbations.py`` refits and compares.

Measurement of one pulse (both for run 105 and for the env):

* the record's offset (its median, 1.68 N in run 105) is subtracted;
* a pulse is a run of samples whose magnitude exceeds ``detect`` (50 N), runs closer than
  0.2 s merged; its peak is the largest magnitude; it extends from the first to the last
  sample of the contiguous stretch above 5 % of that peak;
* ``width`` = the number of those samples times the sample period; ``impulse`` = their sum
  times the sample period (the force's integral over the pulse, rectangle rule);
* ``start`` is the time of its first sample, and ``interval`` the time between starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bikegym.envs.perturbations import shape_values

__all__ = ["MeasuredPulse", "ShapeFit", "extract_pulses", "fit_measured_shape", "pulse_statistics"]


@dataclass(frozen=True)
class MeasuredPulse:
    """One pulse found in a force record (see the module docstring)."""

    start: float  # [s] time of its first sample above 5 % of its peak
    width: float  # [s] samples above 5 % of the peak times the sample period
    peak: float  # [N] signed
    impulse: float  # [N s] signed
    first: int  # index of its first sample
    samples: NDArray  # the force of its samples [N], offset removed


def extract_pulses(
    t: ArrayLike, w: ArrayLike, detect: float = 50.0, level: float = 0.05
) -> list[MeasuredPulse]:
    """The pulses of the force record ``w`` [N] sampled at times ``t`` [s] (module docstring)."""
    return _extract_pulses(np.asarray(t, dtype=float), np.asarray(w, dtype=float), detect, level)


def _extract_pulses(
    t: NDArray[np.float64], w: NDArray[np.float64], detect: float, level: float
) -> list[MeasuredPulse]:
    if t.shape != w.shape or t.ndim != 1 or len(t) < 2:
        raise ValueError(f"t and w must be 1-D of one length >= 2, got shapes {t.shape} and {w.shape}")
    h = float(np.median(np.diff(t)))
    w = w - np.median(w)
    a = np.abs(w)
    hits = np.flatnonzero(a > detect)
    if not len(hits):
        return []
    groups = np.split(hits, np.flatnonzero(np.diff(hits) > round(0.2 / h)) + 1)
    pulses = []
    for g in groups:
        k = int(g[np.argmax(a[g])])
        threshold = level * a[k]
        lo = k
        while lo > 0 and a[lo - 1] > threshold:
            lo -= 1
        hi = k
        while hi < len(a) - 1 and a[hi + 1] > threshold:
            hi += 1
        seg = w[lo : hi + 1]
        pulses.append(MeasuredPulse(t[lo], len(seg) * h, float(w[k]), float(seg.sum() * h), lo, seg.copy()))
    return pulses


def pulse_statistics(*records: list[MeasuredPulse]) -> dict[str, tuple[float, float, float]]:
    """(min, mean, max) of ``|impulse|`` [N s], ``width`` [s], ``|peak|`` [N] and ``interval`` [s].

    Each argument is the pulses of one record (:func:`extract_pulses`); intervals are taken
    between starts within a record.
    """
    pulses = [p for record in records for p in record]
    rows = {
        "impulse": [abs(p.impulse) for p in pulses],
        "width": [p.width for p in pulses],
        "peak": [abs(p.peak) for p in pulses],
        "interval": [x for record in records for x in np.diff([p.start for p in record]).tolist()],
    }
    nan = float("nan")
    return {
        key: (float(min(v)), float(np.mean(v)), float(max(v))) if v else (nan, nan, nan)
        for key, v in rows.items()
    }


@dataclass(frozen=True)
class ShapeFit:
    """Result of :func:`fit_measured_shape`."""

    params: dict[str, float]  # the shape's parameters (as MEASURED_SHAPE)
    pulses: NDArray  # (P, 3): each pulse's fitted start [s], duration [s], impulse [N s] (positive)
    rms: float  # RMS residual over all fitted samples [N]
    max_abs: float  # largest residual [N]
    rms_data: float  # RMS of the fitted samples themselves [N]


def _model(shape: dict[str, float], tt: NDArray, start: float, duration: float, impulse: float) -> NDArray:
    unit, area = shape_values((tt - start) / duration, shape)
    return impulse / (duration * area) * unit


def fit_measured_shape(t: ArrayLike, w: ArrayLike, b: float = 2.0, margin: int = 4) -> ShapeFit:
    """Fit the measured-like shape to the pulses of a record by least squares.

    The model of pulse ``i`` is ``J_i / (D_i A) g((t - t0_i) / D_i)`` with the shape ``g`` of
    :func:`~bikegym.envs.perturbations.shape_values` (peak 1, area ``A``); its parameters
    ``a, c, m, sigma`` are shared by all pulses, ``t0_i, D_i, J_i`` are each pulse's own, and
    the plateau's decay exponent ``b`` is fixed (2: the force falls quadratically to zero at the
    pulse's end). Left free, ``b`` trades off against the durations: the fit drifts to a long
    tail below 5 % of the peak (``b`` 13.7, durations 2.5 times the widths) for an RMS residual
    of 8.4 N instead of 9.4 N, and the duration stops meaning the pulse's length.

    The residual is taken on each pulse's samples above 5 % of its peak plus ``margin`` samples
    either side; pulses are flipped to positive first. :func:`scipy.optimize.least_squares`
    (trust region reflective, within bounds) from a fixed start.
    """
    from scipy.optimize import least_squares

    t = np.asarray(t, dtype=float)
    w = np.asarray(w, dtype=float)
    found = extract_pulses(t, w)
    if not found:
        raise ValueError("fit_measured_shape: the record holds no pulse above 50 N")
    w0 = w - np.median(w)
    windows = []
    for p in found:
        kk = np.arange(max(0, p.first - margin), min(len(t), p.first + len(p.samples) + margin))
        windows.append((t[kk], np.sign(p.peak) * w0[kk]))

    def shape_of(q: NDArray) -> dict[str, float]:
        return {"a": q[0], "b": b, "c": q[1], "m": q[2], "sigma": q[3]}

    def residual(q: NDArray) -> NDArray:
        shape = shape_of(q)
        return np.concatenate(
            [_model(shape, tt, *q[4 + 3 * i : 7 + 3 * i]) - ww for i, (tt, ww) in enumerate(windows)]
        )

    q0 = [1.0, 0.5, 0.15, 0.03]
    for p in found:
        q0 += [p.start, p.width, abs(p.impulse)]
    lower = [0.2, 0.0, 0.02, 0.005] + [-np.inf, 0.05, 1.0] * len(found)
    upper = [6.0, 20.0, 0.6, 0.2] + [np.inf, 2.0, 100.0] * len(found)
    fit = least_squares(residual, q0, bounds=(lower, upper), x_scale="jac")
    data = np.concatenate([ww for _, ww in windows])
    return ShapeFit(
        params={k: float(v) for k, v in shape_of(fit.x).items()},
        pulses=fit.x[4:].reshape(-1, 3),
        rms=float(np.sqrt(np.mean(fit.fun**2))),
        max_abs=float(np.abs(fit.fun).max()),
        rms_data=float(np.sqrt(np.mean(data**2))),
    )
