"""The rider's linear feedback law of Schwab et al. 2013 (eqs. 11-14) as an LTI system.

Continuous rider
----------------
The rider torque is (docs/conventions.md, ``docs/reference.md``)::

    T_delta = + G_nm(s) [K_phi(s) phi + K_delta(s) delta],   K_x(s) = kx_p + kx_i/s + kx_d s + kx_dd s^2
    G_nm(s) = wc^2 / (s^2 + 2 zeta wc s + wc^2),              wc = 2 pi 2.17 rad/s, zeta = 1/sqrt(2)

with the gains exactly as printed in the paper's Tables 2, 3 and 5 (positive ``kphi_p`` steers
into the fall). ``kx_dd s^2 G_nm(s)`` has relative degree 0, so with the neuromuscular lag the rider
is a *proper* LTI system with inputs ``y = [phi, delta]`` [rad] and output ``T_delta`` [N m]: no
derivative of a measured signal is ever taken. :func:`rider_state_space` realises it with the
states (in this order)::

    z = [int_u, m1, m2]      [N m s, N m, N m/s]

``int_u = int (kphi_i phi + kdelta_i delta) dt`` is the integral part (one state serves both
channels, which keeps the realisation minimal; it is left out when both integral gains are 0
unless ``keep_integrator=True``); ``m1, m2`` are the two states of ``G_nm`` in observer
canonical form (``a1 = 2 zeta wc``, ``a0 = wc^2``)::

    m1' = -a1 m1 + m2 + sum_j b1_j y_j,   m2' = -a0 m1 + wc^2 int_u + sum_j b0_j y_j,
    T   = m1 + sum_j d_j y_j

with, per channel ``j`` (``phi``, ``delta``; numerator ``wc^2 (kdd s^2 + kd s + kp)``),
``d = wc^2 kdd``, ``b1 = wc^2 (kd - a1 kdd)``, ``b0 = wc^2 (kp - a0 kdd)``. ``m1`` is the
neuromuscular torque less its direct feedthrough [N m]. Without ``G_nm`` (only for riders with no
rate gains) the rider is ``T = int_u + kphi_p phi + kdelta_p delta``.

Discrete rider (how every sampled-data user steps it)
-----------------------------------------------------
:func:`discretize_rider` holds the rider's inputs constant over each control period ``dt``
(zero-order hold on ``y``, :func:`bikegym.linear.zoh`): ``Ad, Bd = zoh(A, B, dt)``, ``Cd = C``,
``Dd = D``. At control step ``k`` the rider

1. reads ``y_k = [phi_k, delta_k]`` from the observation (indices 0 and 1),
2. outputs ``T_k = Cd z_k + Dd y_k``,
3. updates ``z_{k+1} = Ad z_k + Bd y_k``,

and the torque applied over ``[t_k, t_k + dt)`` is ``T_{k - n_d}`` (zero for ``k < n_d``), where
``n_d = delay / dt`` is the length of the optional delay line (:func:`delay_steps`, the
convention's :func:`bikegym.conventions.delay_steps`; a delay must be a whole number of control
periods, so the delay is exact). ``z_0 = 0`` at the start of every
episode. :func:`simulate_rider` runs exactly these steps on a given input sequence; the identified
rider (:mod:`riders.identified`) and the gray box (:mod:`riders.identification`) follow it.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bikegym.conventions import GAIN_NAMES, GAIN_UNITS, OUTER_GAIN_NAMES, delay_steps
from bikegym.linear import zoh
from riders.neuromuscular import WC_DEFAULT, ZETA_DEFAULT, ZETA_PRINTED, check_lag, neuromuscular_state_space

# GAIN_NAMES (the eight gains in the paper's column order), GAIN_UNITS, OUTER_GAIN_NAMES (the
# gains of the lateral-position/heading outer loop, an extension beyond the paper: T_delta +=
# G_nm(s) (kpsi_p psi + ky_p y_P)) and delay_steps are bikegym.conventions', re-exported here
__all__ = [
    "GAIN_NAMES",
    "GAIN_UNITS",
    "OUTER_GAIN_NAMES",
    "as_outer_gains",
    "outer_loop_argument",
    "WC_DEFAULT",
    "ZETA_DEFAULT",
    "ZETA_PRINTED",
    "as_gains",
    "gains_vector",
    "gains_from_vector",
    "neuromuscular_state_space",
    "rider_state_space",
    "rider_state_names",
    "rider_transfer_function",
    "discretize_rider",
    "delay_steps",
    "simulate_rider",
]

_CHANNELS = ("phi", "delta")


def as_gains(gains: Mapping[str, Any] | None = None, **more: Any) -> dict[str, float]:
    """Validate rider gains and return all eight by name (missing ones are 0).

    Parameters
    ----------
    gains : mapping of str to float, optional
        gains by the names of :data:`GAIN_NAMES` (units :data:`GAIN_UNITS`)
    **more : float
        further gains by name (override ``gains``)

    Returns
    -------
    dict
        ``{name: float}`` for every name of :data:`GAIN_NAMES`, in that order.

    Raises
    ------
    ValueError
        on an unknown gain name (naming it and listing the valid ones) or a non-finite value.
    TypeError
        if ``gains`` is not a mapping or a value is not a real number.

    Examples
    --------
    >>> as_gains({"kphi_p": 41.51, "kdelta_i": 177.45})["kdelta_i"]
    177.45
    """
    if gains is None:
        gains = {}
    if not isinstance(gains, Mapping):
        raise TypeError(f"gains must be a mapping of gain name to value, got {type(gains).__name__}")
    merged = {**dict(gains), **more}
    unknown = [k for k in merged if k not in GAIN_NAMES]
    if unknown:
        raise ValueError(f"unknown gain name(s) {unknown}: expected names from {list(GAIN_NAMES)}")
    out = {}
    for name in GAIN_NAMES:
        value = merged.get(name, 0.0)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            if isinstance(value, np.ndarray) and value.shape == ():
                value = value.item()
            else:
                raise TypeError(f"gain {name} must be a real number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"gain {name} must be finite, got {value!r} {GAIN_UNITS[name]}")
        out[name] = value
    return out


def as_outer_gains(outer_loop: Mapping[str, Any] | None) -> dict[str, float] | None:
    """Validate outer-loop gains (:data:`OUTER_GAIN_NAMES`, missing ones are 0); ``None`` stays ``None``.

    Raises ``ValueError`` on an unknown name or a non-finite value, ``TypeError`` on a non-mapping.
    """
    if outer_loop is None:
        return None
    if not isinstance(outer_loop, Mapping):
        raise TypeError(
            f"outer-loop gains must be a mapping of name to value, got {type(outer_loop).__name__}"
        )
    unknown = [k for k in outer_loop if k not in OUTER_GAIN_NAMES]
    if unknown:
        raise ValueError(
            f"unknown outer-loop gain name(s) {unknown}: expected names from {list(OUTER_GAIN_NAMES)}"
        )
    out = {}
    for name in OUTER_GAIN_NAMES:
        value = outer_loop.get(name, 0.0)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise TypeError(f"outer-loop gain {name} must be a real number, got {value!r}") from None
        if not math.isfinite(value):
            raise ValueError(f"outer-loop gain {name} must be finite, got {value!r}")
        out[name] = value
    return out


def outer_loop_argument(outer_loop: Any, outer: Any, stacklevel: int = 2) -> Any:
    """The ``outer_loop`` argument, or the value given under its deprecated name ``outer``.

    ``outer`` (the keyword's name before it was ``outer_loop``, like ``ScheduledRider``'s and
    ``IdentifiedRider.from_paper``'s) still works, with a ``DeprecationWarning``;
    ``stacklevel`` as :func:`warnings.warn`'s, counted from the caller of this function.

    Raises
    ------
    TypeError
        if both are given
    """
    if outer is None:
        return outer_loop
    warnings.warn(
        "the keyword 'outer' is deprecated: it is now 'outer_loop' (the same values)",
        DeprecationWarning,
        stacklevel=stacklevel + 1,
    )
    if outer_loop is not None and outer_loop is not False:
        raise TypeError("give outer_loop, or the deprecated outer, not both")
    return outer


def gains_vector(gains: Mapping[str, Any]) -> NDArray[np.float64]:
    """The gains as an array, shape (8,), in the order of :data:`GAIN_NAMES`."""
    g = as_gains(gains)
    return np.array([g[n] for n in GAIN_NAMES])


def gains_from_vector(values: ArrayLike) -> dict[str, float]:
    """Inverse of :func:`gains_vector`: ``values`` of shape (8,) in :data:`GAIN_NAMES` order."""
    arr = np.asarray(values, dtype=float)
    if arr.shape != (len(GAIN_NAMES),):
        raise ValueError(f"gain vector must have shape ({len(GAIN_NAMES)},), got {arr.shape}")
    return as_gains(dict(zip(GAIN_NAMES, arr.tolist(), strict=True)))


def _has_integrator(g: Mapping[str, float], keep_integrator: bool) -> bool:
    return keep_integrator or g["kphi_i"] != 0.0 or g["kdelta_i"] != 0.0


def rider_state_names(
    gains: Mapping[str, Any], neuromuscular: bool = True, keep_integrator: bool = False
) -> tuple[str, ...]:
    """Names of the states of :func:`rider_state_space` with the same arguments, in order."""
    g = as_gains(gains)
    names = ("int_u",) if _has_integrator(g, keep_integrator) else ()
    return names + (("nm1", "nm2") if neuromuscular else ())


def rider_state_space(
    gains: Mapping[str, Any],
    wc: float = WC_DEFAULT,
    zeta: float = ZETA_DEFAULT,
    neuromuscular: bool = True,
    keep_integrator: bool = False,
    outer_loop: Mapping[str, Any] | None = None,
    *,
    outer: Mapping[str, Any] | None = None,
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The rider ``T_delta = G_nm(s) [K_phi(s), K_delta(s)] [phi, delta]`` as a proper LTI system.

    Parameters
    ----------
    gains : mapping
        rider gains by the names of :data:`GAIN_NAMES` (missing ones are 0), as printed in the paper
    wc, zeta : float
        neuromuscular cut-off [rad/s] and damping ratio [-] (see :func:`neuromuscular_state_space`)
    neuromuscular : bool
        include ``G_nm``. Without it the rider is proper only if all ``kd`` and ``kdd`` gains are
        zero; otherwise use :func:`riders.loop.closed_loop`, which feeds the rates back from
        the bicycle's states.
    keep_integrator : bool
        keep the integrator state ``int_u`` even if both integral gains are 0 (a fixed state
        layout, e.g. for a gray-box fit); by default it is then left out, so the realisation is
        minimal.
    outer_loop : mapping, optional
        gains of the lateral-position/heading outer loop (:data:`OUTER_GAIN_NAMES`, an extension
        beyond the paper). When given, the rider has two more inputs ``[psi, y_P]`` [rad, m],
        entering through the same ``G_nm`` states with numerator ``wc^2 k`` (no new states).
    outer : mapping, optional
        deprecated name of ``outer_loop`` (:func:`outer_loop_argument`)

    Returns
    -------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, 2) or (n, 4) with ``outer_loop``
        inputs ``[phi, delta]`` [rad] (then ``[psi, y_P]`` [rad, m] with ``outer_loop``)
    C : ndarray, shape (1, n)
    D : ndarray, shape (1, 2) or (1, 4)
        output ``T_delta`` [N m]; states as :func:`rider_state_names` and the module docstring.

    Raises
    ------
    ValueError
        on bad gains (see :func:`as_gains`), bad ``wc``/``zeta``, or derivative gains without
        ``neuromuscular``.

    Examples
    --------
    >>> A, B, C, D = rider_state_space({"kphi_p": 41.51, "kphi_d": 28.22, "kdelta_i": 177.45, "kdelta_d": -3.19})
    >>> A.shape, B.shape, C.shape, D.shape
    ((3, 3), (3, 2), (1, 3), (1, 2))
    """
    g = as_gains(gains)
    o = as_outer_gains(outer_loop_argument(outer_loop, outer))
    ni = 1 if _has_integrator(g, keep_integrator) else 0
    n_in = 2 if o is None else 4
    ki = np.array([g["kphi_i"], g["kdelta_i"]])
    if not neuromuscular:
        bad = {k: g[k] for k in ("kphi_d", "kphi_dd", "kdelta_d", "kdelta_dd") if g[k] != 0.0}
        if bad:
            raise ValueError(
                f"without the neuromuscular lag the rider with derivative gains {bad} is improper "
                "(it would differentiate phi and delta); use neuromuscular=True, or "
                "riders.loop.closed_loop(..., neuromuscular=False), which uses the bicycle's rates"
            )
        A = np.zeros((ni, ni))
        B = np.zeros((ni, n_in))
        C = np.ones((1, ni))
        D = np.zeros((1, n_in))
        D[0, :2] = g["kphi_p"], g["kdelta_p"]
        if o is not None:
            D[0, 2:] = o["kpsi_p"], o["ky_p"]
        if ni:
            B[0, :2] = ki
        return A, B, C, D

    wc, zeta = check_lag(wc, zeta)
    a1, a0, w2 = 2.0 * zeta * wc, wc**2, wc**2
    n = ni + 2
    A = np.zeros((n, n))
    B = np.zeros((n, n_in))
    C = np.zeros((1, n))
    D = np.zeros((1, n_in))
    m1, m2 = ni, ni + 1
    # the lag block itself: G_nm's A and C (observer canonical form, riders.neuromuscular); its
    # input matrix is replaced by the numerators wc^2 (kdd s^2 + kd s + kp) of the channels
    A_nm, _, C_nm, _ = neuromuscular_state_space(wc, zeta)
    A[m1:, m1:], C[0, m1:] = A_nm, C_nm[0]
    for j, ch in enumerate(_CHANNELS):
        kp, kd, kdd = g[f"k{ch}_p"], g[f"k{ch}_d"], g[f"k{ch}_dd"]
        D[0, j] = w2 * kdd
        B[m1, j] = w2 * (kd - a1 * kdd)
        B[m2, j] = w2 * (kp - a0 * kdd)
    if ni:
        B[0, :2] = ki  # int_u' = kphi_i phi + kdelta_i delta
        A[m2, 0] = w2
    if o is not None:
        B[m2, 2] = w2 * o["kpsi_p"]
        B[m2, 3] = w2 * o["ky_p"]
    return A, B, C, D


def rider_transfer_function(
    gains: Mapping[str, Any],
    wc: float = WC_DEFAULT,
    zeta: float = ZETA_DEFAULT,
    neuromuscular: bool = True,
):
    """The rider's continuous transfer function, shape 1 x 2 (``[phi, delta] -> T_delta``).

    Built from polynomials, independently of :func:`rider_state_space` (which the tests check it
    against)::

        T/y_j = wc^2 (kdd s^3 + kd s^2 + kp s + ki) / (s (s^2 + 2 zeta wc s + wc^2))

    Without ``neuromuscular`` this is ``(kdd s^3 + kd s^2 + kp s + ki) / s`` (improper if a
    derivative gain is non-zero; python-control represents it but cannot realise it).

    Returns
    -------
    control.TransferFunction
        with inputs ``["phi", "delta"]`` and output ``["T_delta"]``; common factors ``s`` are
        cancelled where the integral gain is 0.
    """
    import control

    g = as_gains(gains)
    if neuromuscular:
        wc, zeta = check_lag(wc, zeta)
    nums, dens = [], []
    for ch in _CHANNELS:
        num = np.array([g[f"k{ch}_dd"], g[f"k{ch}_d"], g[f"k{ch}_p"], g[f"k{ch}_i"]])
        den = np.array([1.0, 0.0])
        if g[f"k{ch}_i"] == 0.0:  # cancel the common s
            num, den = num[:-1], np.array([1.0])
        if neuromuscular:
            num = wc**2 * num
            den = np.polymul(den, [1.0, 2.0 * zeta * wc, wc**2])
        num = np.trim_zeros(num, "f")
        nums.append(num if num.size else np.array([0.0]))
        dens.append(den)
    return control.TransferFunction([nums], [dens], inputs=["phi", "delta"], outputs=["T_delta"])


def discretize_rider(
    A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, dt: float
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Zero-order-hold discretisation of the rider for the control period ``dt`` [s].

    ``Ad, Bd = bikegym.linear.zoh(A, B, dt)``, ``Cd = C``, ``Dd = D``: exact for inputs held
    constant over each period (see the module docstring for how the discrete rider steps).

    Returns
    -------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, 2)
    Cd : ndarray, shape (1, n)
    Dd : ndarray, shape (1, 2)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    D = np.asarray(D, dtype=float)
    n = A.shape[0]
    if A.ndim != 2 or B.ndim != 2 or C.ndim != 2 or D.ndim != 2:
        raise ValueError(
            f"discretize_rider: A, B, C, D must be 2-D, got shapes {A.shape}, {B.shape}, {C.shape}, {D.shape}"
        )
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
        raise ValueError(
            f"discretize_rider: inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}"
        )
    if n == 0:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite time step [s], got {dt!r}")
        return A.copy(), B.copy(), C.copy(), D.copy()
    Ad, Bd = zoh(A, B, dt)
    return Ad, Bd, C.copy(), D.copy()


def simulate_rider(
    discrete: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike],
    y: ArrayLike,
    n_delay: int = 0,
    z0: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Run the discrete rider on a sequence of inputs, exactly as the env riders step it.

    Parameters
    ----------
    discrete : tuple (Ad, Bd, Cd, Dd)
        from :func:`discretize_rider`
    y : array_like, shape (N, m)
        inputs at the control steps: ``[phi_k, delta_k]`` [rad] (``m = 2``), with
        ``[psi_k, y_P_k]`` appended for a rider with an outer loop (``m = 4``)
    n_delay : int
        length of the delay line in control periods (:func:`delay_steps`)
    z0 : array_like, shape (n,), optional
        initial rider state (default 0)

    Returns
    -------
    ndarray, shape (N,)
        applied torque ``T_delta`` [N m] at each step: ``T_{k - n_delay}``, 0 before the delay
        line has filled.
    """
    Ad, Bd, Cd, Dd = (np.asarray(m, dtype=float) for m in discrete)
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] != Bd.shape[1]:
        raise ValueError(f"y must have shape (N, {Bd.shape[1]}) (the rider's inputs per step), got {y.shape}")
    if int(n_delay) != n_delay or n_delay < 0:
        raise ValueError(f"n_delay must be a non-negative integer, got {n_delay!r}")
    n = Ad.shape[0]
    z = np.zeros(n) if z0 is None else np.asarray(z0, dtype=float).reshape(n)
    out = np.zeros(len(y))
    for k, yk in enumerate(y):
        out[k] = (Cd @ z + Dd @ yk)[0]
        z = Ad @ z + Bd @ yk
    if n_delay:
        out = np.concatenate([np.zeros(min(n_delay, len(out))), out[: max(len(out) - n_delay, 0)]])
    return out
