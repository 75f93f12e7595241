"""Step 3 of the identification: zero-phase low-pass smoothing of the FIR results.

The paper smooths the FIR *outputs* with "a zero-phase low pass eighth-order Butterworth filter
with a cutoff frequency of 10 Hz"; the original code applied a 4th-order Butterworth at 5 Hz to the
FIR *coefficients* instead (docs/reference.md, "Identification"). Both are :func:`lowpass_zero_phase` with different
arguments: a Butterworth low-pass of ``order`` designed by :func:`scipy.signal.butter` (second-order
sections) and run forwards and backwards by :func:`scipy.signal.sosfiltfilt`, so the phase is zero
and the magnitude response is that of the filter squared (-6 dB at the cut-off).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter, sosfiltfilt

__all__ = ["lowpass_zero_phase", "PAPER_ORDER", "PAPER_CUTOFF", "CODE_ORDER", "CODE_CUTOFF"]

#: The paper's smoothing of the FIR outputs: 8th-order Butterworth at 10 Hz.
PAPER_ORDER, PAPER_CUTOFF = 8, 10.0
#: The original code's smoothing of the FIR coefficients: 4th-order Butterworth at 5 Hz.
CODE_ORDER, CODE_CUTOFF = 4, 5.0


def lowpass_zero_phase(
    x: ArrayLike, dt: float, cutoff: float = PAPER_CUTOFF, order: int = PAPER_ORDER, axis: int = 0
) -> NDArray[np.float64]:
    """Zero-phase Butterworth low-pass filter (forward-backward, :func:`scipy.signal.sosfiltfilt`).

    Parameters
    ----------
    x : array_like, shape (n, ...) (filtered along ``axis``)
        signal sampled every ``dt``
    dt : float
        sample period [s]
    cutoff : float
        cut-off frequency [Hz] of the designed filter, below the Nyquist frequency ``1 / (2 dt)``
    order : int
        order of the designed Butterworth filter (the forward-backward pass doubles its roll-off)
    axis : int
        time axis of ``x``

    Returns
    -------
    ndarray, same shape as ``x``

    Raises
    ------
    ValueError
        on a non-positive ``dt``, a cut-off outside (0, Nyquist), a non-positive ``order``, or a
        signal too short for the filter's edge padding.
    """
    x = np.asarray(x, dtype=float)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive sample period [s], got {dt!r}")
    nyquist = 0.5 / dt
    if not (math.isfinite(cutoff) and 0 < cutoff < nyquist):
        raise ValueError(f"cutoff must lie in (0, {nyquist:g}) Hz (the Nyquist frequency), got {cutoff!r}")
    if isinstance(order, bool) or int(order) != order or order < 1:
        raise ValueError(f"filter order must be a positive integer, got {order!r}")
    sos = butter(int(order), cutoff, btype="low", fs=1.0 / dt, output="sos")
    padlen = 3 * (2 * len(sos) + 1)
    if x.shape[axis] <= padlen:
        raise ValueError(
            f"a signal of {x.shape[axis]} samples is too short for an order-{order} zero-phase filter "
            f"(needs more than {padlen})"
        )
    return sosfiltfilt(sos, x, axis=axis)
