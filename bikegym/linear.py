"""Exact discretisation of linear systems: one function for the env, the riders and the gray box.

A zero-order hold over a step ``dt`` is exact for piecewise-constant inputs::

    x[k+1] = Ad x[k] + Bd u[k],   [[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] dt)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

__all__ = ["zoh"]


def zoh(A: ArrayLike, B: ArrayLike, dt: float) -> tuple[NDArray, NDArray]:
    """Zero-order-hold discretisation of ``x' = A x + B u``.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
    B : array_like, shape (..., n, m)
    dt : float
        sample period [s], positive

    Returns
    -------
    Ad : ndarray, shape (..., n, n)
    Bd : ndarray, shape (..., n, m)
        stacked over the leading axes, computed without a Python loop (``scipy.linalg.expm``
        accepts stacks).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite time step [s], got {dt!r}")
    n, m = A.shape[-1], B.shape[-1]
    if A.shape[-2] != n or B.shape[-2] != n:
        raise ValueError(f"zoh: A must be (..., n, n) and B (..., n, m); got {A.shape} and {B.shape}")
    lead = np.broadcast_shapes(A.shape[:-2], B.shape[:-2])
    big = np.zeros(lead + (n + m, n + m))
    big[..., :n, :n] = A
    big[..., :n, n:] = B
    E = expm(big * dt)
    return E[..., :n, :n], E[..., :n, n:]
