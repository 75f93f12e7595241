"""The nonlinear bicycle's right-hand side and its fixed-step integrator, on floats or arrays.

Every function here is straight-line arithmetic on floats or on NumPy arrays of one shape (one
value per bicycle), so the same source serves three ways:

* NumPy on arrays (``backend="numpy"``): a batch of N bicycles at once, pure NumPy;
* numba on floats (``backend="numba"``): the same source compiled by :func:`numba.njit`
  (:func:`kernels`), with a loop over the batch; one bicycle costs a few microseconds;
* NumPy on complex numbers: the complex-step derivatives of :meth:`NonlinearBicycle.linearize`.

Integration state (:data:`bikegym.conventions.NONLINEAR_STATE_NAMES`, here also ``STATE_NAMES``)::

    y = [phi, delta, phi_dot, delta_dot, psi, y_P, x_P, omega]

roll ``q4``, steer ``q7``, their rates ``u4, u7``, heading ``q3``, the rear contact's
position ``(x_P, y_P)`` [m] on the ground (belt) and the rear wheel's rate relative to the
rear frame ``omega = -u6`` [rad/s] (positive rolling forward). The pitch ``q5`` is not a
state: each evaluation solves the contact constraint ``h(q4, q5, q7) = 0`` for it by Newton's
method (:data:`NEWTON_ITERATIONS` iterations from the previous step's pitch, then the residual
is returned so the caller can check it).
"""

from __future__ import annotations

import types
from typing import Any

import numpy as np

from bikegym.conventions import NONLINEAR_STATE_NAMES
from bikegym.nonlinear import _generated as _g
from bikegym.nonlinear._generated import (
    accelerations_coast,
    accelerations_hold,
    constraint,
    contact,
    dependent,
    dependent_speeds,
    dynamics,
    holonomic,
)

__all__ = ["STATE_NAMES", "NEWTON_ITERATIONS", "kernels", "numba_available"]

#: Order of the integration state: an alias of :data:`bikegym.conventions.NONLINEAR_STATE_NAMES`.
STATE_NAMES = NONLINEAR_STATE_NAMES
#: Newton iterations for the pitch at each evaluation (quadratic convergence from a warm start:
#: within one physics step the pitch changes by less than 1e-3 rad, solved to round-off in two;
#: the third covers violent motion).
NEWTON_ITERATIONS = 3


def pitch(p, q4, q7, q5):
    """``(q5, h)``: the pitch after :data:`NEWTON_ITERATIONS` Newton steps from ``q5``, and the residual [m]."""
    for _ in range(NEWTON_ITERATIONS):
        h, dh = holonomic(p, q4, q5, q7)
        q5 = q5 - h / dh
    h, dh = holonomic(p, q4, q5, q7)
    return q5, h


def rhs(p, hold, phi, delta, phid, deltad, psi, om, q5, T4, T7, Fw):
    """Time derivative of the state (8 values), the pitch and the constraint residual.

    ``hold``: the rear wheel's rate ``omega`` is held (``omega' = 0``: the treadmill mode);
    otherwise it is free (coasting, no torque on the rear wheel).
    """
    q5, res = pitch(p, phi, delta, q5)
    D = dependent(constraint(p, phi, q5, delta))
    u6 = -om
    u3, u5, u8 = dependent_speeds(D, phid, u6, deltad)
    dyn = dynamics(p, phi, q5, delta, u3, phid, u5, u6, deltad, u8, T4, T7, Fw)
    if hold:
        a4, a7, _ = accelerations_hold(D, dyn)
        a6 = 0.0 * a4
    else:
        a4, a6, a7 = accelerations_coast(D, dyn)
    v = p[1] * (om - u5)  # rear contact speed over the ground, -rr (u5 + u6)
    return (phid, deltad, a4, a7, u3, v * np.sin(psi), v * np.cos(psi), -a6), q5, res


def rk4(p, hold, h, y0, y1, y2, y3, y4, y5, y6, y7, q5, T4, T7, Fw):
    """One classical Runge-Kutta (order 4) step of ``h`` [s] with the inputs held.

    Returns the 8 new states, the pitch at the new state and the largest constraint residual
    [m] met in the step.
    """
    k1, q5a, r1 = rhs(p, hold, y0, y1, y2, y3, y4, y7, q5, T4, T7, Fw)
    g = 0.5 * h
    k2, q5b, r2 = rhs(
        p, hold, y0 + g * k1[0], y1 + g * k1[1], y2 + g * k1[2], y3 + g * k1[3], y4 + g * k1[4],
        y7 + g * k1[7], q5a, T4, T7, Fw,
    )  # fmt: skip
    k3, q5c, r3 = rhs(
        p, hold, y0 + g * k2[0], y1 + g * k2[1], y2 + g * k2[2], y3 + g * k2[3], y4 + g * k2[4],
        y7 + g * k2[7], q5b, T4, T7, Fw,
    )  # fmt: skip
    k4, q5d, r4 = rhs(
        p, hold, y0 + h * k3[0], y1 + h * k3[1], y2 + h * k3[2], y3 + h * k3[3], y4 + h * k3[4],
        y7 + h * k3[7], q5c, T4, T7, Fw,
    )  # fmt: skip
    s = h / 6.0
    z0 = y0 + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
    z1 = y1 + s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    z2 = y2 + s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
    z3 = y3 + s * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
    z4 = y4 + s * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    z5 = y5 + s * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    z6 = y6 + s * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6])
    z7 = y7 + s * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7])
    q5e, r5 = pitch(p, z0, z1, q5d)
    res = np.maximum(
        np.maximum(np.maximum(np.abs(r1), np.abs(r2)), np.maximum(np.abs(r3), np.abs(r4))), np.abs(r5)
    )
    return z0, z1, z2, z3, z4, z5, z6, z7, q5e, res


def step(p, hold, dt, n_sub, y0, y1, y2, y3, y4, y5, y6, y7, q5, T4, T7, Fw):
    """``n_sub`` RK4 steps of ``dt / n_sub`` [s]: one physics step with the inputs held.

    Returns the 8 new states, the new pitch and the largest constraint residual [m].
    """
    h = dt / n_sub
    res = 0.0 * q5
    for _ in range(n_sub):
        y0, y1, y2, y3, y4, y5, y6, y7, q5, r = rk4(
            p, hold, h, y0, y1, y2, y3, y4, y5, y6, y7, q5, T4, T7, Fw
        )
        res = np.maximum(res, r)
    return y0, y1, y2, y3, y4, y5, y6, y7, q5, res


def front_lateral(p, phi, delta, psi, y_P, q5):
    """Front contact lateral position ``y_Q`` [m] (along n2, the belt's cross direction)."""
    ax, ay = contact(p, phi, q5, delta)
    return y_P + ax * np.sin(psi) + ay * np.cos(psi)


def step_batch_numpy(p, hold, dt, n_sub, Y, Q5, T4, T7, Fw):
    """:func:`step` on a batch in place: ``Y`` (8, N) states, ``Q5`` (N,) pitches; returns the residuals (N,)."""
    out = step(p, hold, dt, n_sub, *Y, Q5, T4, T7, Fw)
    Y[...] = out[:8]
    Q5[...] = out[8]
    return out[9]


def _step_batch_loop(p, hold, dt, n_sub, Y, Q5, T4, T7, Fw):  # compiled by numba only
    n = Y.shape[1]
    res = np.empty(n)
    for i in range(n):
        out = step(
            p, hold, dt, n_sub, Y[0, i], Y[1, i], Y[2, i], Y[3, i], Y[4, i], Y[5, i], Y[6, i], Y[7, i],
            Q5[i], T4[i], T7[i], Fw[i],
        )  # fmt: skip
        Y[0, i], Y[1, i], Y[2, i], Y[3, i] = out[0], out[1], out[2], out[3]
        Y[4, i], Y[5, i], Y[6, i], Y[7, i] = out[4], out[5], out[6], out[7]
        Q5[i] = out[8]
        res[i] = out[9]
    return res


def _front_batch_loop(p, phi, delta, psi, y_P, q5):  # compiled by numba only
    n = phi.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = front_lateral(p, phi[i], delta[i], psi[i], y_P[i], q5[i])
    return out


_GENERATED = (
    _g.constraint, _g.dynamics, _g.holonomic, _g.contact, _g.energy, _g.dependent, _g.dependent_speeds,
    _g.accelerations_coast, _g.accelerations_hold,
)  # fmt: skip
_KERNELS = (pitch, rhs, rk4, step, front_lateral, _step_batch_loop, _front_batch_loop)
_cache: dict[str, Any] = {}


def numba_available() -> bool:
    """Whether numba can be imported (a core dependency; the pure NumPy path remains for platforms without it)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def kernels(backend: str = "auto") -> types.SimpleNamespace:
    """The kernels of ``backend``: ``"numpy"``, ``"numba"`` or ``"auto"`` (numba if installed).

    Returns a namespace with ``step`` (floats or arrays), ``step_batch(p, hold, dt, n_sub, Y,
    Q5, T4, T7, Fw)`` (in place on ``Y`` (8, N) and ``Q5`` (N,), returns residuals (N,)),
    ``pitch``, ``rhs``, ``front_lateral`` (floats or arrays), ``front_batch`` (arrays) and
    ``backend`` (the name). The numba kernels are
    compiled at first use and cached on disk.
    """
    if backend == "auto":
        backend = "numba" if numba_available() else "numpy"
    if backend not in ("numpy", "numba"):
        raise ValueError(f"backend must be 'auto', 'numpy' or 'numba', got {backend!r}")
    if backend in _cache:
        return _cache[backend]
    if backend == "numpy":
        ns = types.SimpleNamespace(
            backend="numpy", step=step, step_batch=step_batch_numpy, pitch=pitch, rhs=rhs,
            front_lateral=front_lateral, front_batch=front_lateral,
        )  # fmt: skip
    else:
        if not numba_available():
            raise ImportError("backend='numba' needs numba, a core dependency of bikegym: pip install numba")
        import numba

        glob: dict[str, Any] = {
            "np": np, "cos": np.cos, "sin": np.sin, "sqrt": np.sqrt, "NEWTON_ITERATIONS": NEWTON_ITERATIONS,
        }  # fmt: skip
        for f in _GENERATED + _KERNELS:
            clone = types.FunctionType(f.__code__, glob, f.__name__, f.__defaults__, f.__closure__)
            clone.__module__ = f.__module__
            clone.__qualname__ = f.__qualname__
            glob[f.__name__] = numba.njit(cache=True, error_model="numpy")(clone)
        ns = types.SimpleNamespace(
            backend="numba", step=glob["step"], step_batch=glob["_step_batch_loop"], pitch=glob["pitch"],
            rhs=glob["rhs"], front_lateral=glob["front_lateral"], front_batch=glob["_front_batch_loop"],
        )  # fmt: skip
    _cache[backend] = ns
    return ns
