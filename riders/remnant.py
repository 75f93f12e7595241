"""A rider remnant for simulated experiments: coloured noise added to the rider's steer torque.

The paper's decomposition ``y = G(q) w + v`` (eq. 15) attributes ``v`` to the human remnant:
the part of the rider's action not linearly related to the perturbation. A simulated rider gets
one as a random steer torque added to its own, :func:`remnant_torque`: Gaussian white noise
through a causal Butterworth low-pass filter (default 2nd order at 2.17 Hz, which with
``zeta = 1/sqrt(2)`` is exactly the shape of the neuromuscular lag ``G_nm``, i.e. white noise
at the rider's neural command), scaled to a given RMS. :class:`RemnantRider` adds such a torque
sequence to any rider's output, step by step.

The level that gives FIR VAFs like the paper's (60-80 % on steer) is set by the validation
harness (:func:`riders.studies.validation.calibrate_remnant`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import butter, sosfilt

from riders.base import Rider
from riders.controller import WC_DEFAULT

__all__ = ["remnant_torque", "RemnantRider", "REMNANT_CUTOFF", "REMNANT_ORDER"]

#: Default cut-off [Hz] of the remnant's colouring filter: the neuromuscular cut-off, 2.17 Hz.
REMNANT_CUTOFF = WC_DEFAULT / (2 * math.pi)
#: Default order of the colouring filter.
REMNANT_ORDER = 2


def remnant_torque(
    n: int,
    dt: float,
    rms: float,
    seed: int | np.random.Generator | None,
    cutoff: float = REMNANT_CUTOFF,
    order: int = REMNANT_ORDER,
) -> NDArray[np.float64]:
    """A coloured-noise steer torque, one value per control step.

    Parameters
    ----------
    n : int
        number of samples
    dt : float
        sample period [s]
    rms : float
        root mean square of the returned sequence [N m] (exactly, over the ``n`` samples);
        0 gives zeros
    seed : int, Generator or None
        fixes the noise (None: fresh entropy)
    cutoff : float
        cut-off [Hz] of the Butterworth low-pass colouring the noise (below ``1 / (2 dt)``)
    order : int
        its order

    Returns
    -------
    ndarray, shape (n,)
        zero-mean torque [N m]; the filter is run over a burn-in of ``20 / cutoff`` seconds
        first, so the sequence is stationary from its first sample.
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n must be a positive number of samples, got {n!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive sample period [s], got {dt!r}")
    if not (math.isfinite(rms) and rms >= 0):
        raise ValueError(f"rms must be a non-negative torque [N m], got {rms!r}")
    if not (math.isfinite(cutoff) and 0 < cutoff < 0.5 / dt):
        raise ValueError(f"cutoff must lie in (0, {0.5 / dt:g}) Hz, got {cutoff!r}")
    if isinstance(order, bool) or int(order) != order or order < 1:
        raise ValueError(f"order must be a positive integer, got {order!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    burn = int(math.ceil(20.0 / cutoff / dt))
    white = rng.standard_normal(int(n) + burn)
    coloured = sosfilt(butter(int(order), cutoff, fs=1.0 / dt, output="sos"), white)[burn:]
    coloured = coloured - coloured.mean()
    if rms == 0.0:
        return np.zeros(int(n))
    return coloured * (rms / math.sqrt(float(np.mean(coloured**2))))


class RemnantRider(Rider):
    """A rider with a remnant: ``base``'s steer torque plus ``torque[k]`` at control step ``k``.

    ``k`` counts control steps since the start of the episode (``episode_start`` or
    :meth:`reset`); after the last sample the remnant is 0. Works on single observations (one
    episode at a time), as :func:`riders.base.rollout` runs it.

    Parameters
    ----------
    base : Rider
        the rider
    torque : array_like, shape (steps,)
        remnant torque [N m] per control step
    name : str, optional
        label (default: the base rider's name + " + remnant")
    """

    def __init__(self, base: Rider, torque: ArrayLike, name: str | None = None) -> None:
        if not isinstance(base, Rider):
            raise TypeError(f"base must be a riders.base.Rider, got {type(base).__name__}")
        torque = np.asarray(torque, dtype=float)
        if torque.ndim != 1 or not np.all(np.isfinite(torque)):
            raise ValueError(f"torque must be a finite 1-D sequence [N m], got shape {torque.shape}")
        self.base = base
        self.torque = torque
        self.dt = base.dt
        self.name = name or f"{getattr(base, 'name', type(base).__name__)} + remnant"
        self._k = 0

    def reset(self) -> None:
        self.base.reset()
        self._k = 0

    def _act(self, obs: NDArray, state: Any, episode_start: NDArray | None) -> tuple[NDArray, Any]:
        if obs.shape[0] != 1:
            raise ValueError(f"RemnantRider steps one episode at a time; got a batch of {obs.shape[0]}")
        if episode_start is not None and bool(episode_start[0]):
            self._k = 0
        action, new_state = self.base.predict(obs, state, episode_start)
        extra = self.torque[self._k] if self._k < self.torque.size else 0.0
        self._k += 1
        return np.asarray(action, dtype=np.float64).reshape(1) + extra, new_state
