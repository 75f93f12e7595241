"""The env's physics backend for ``model="nonlinear"``: the nonlinear Whipple bicycle on the belt.

The envs call this module only where the physics is advanced and the front contact computed;
the reward, end conditions, perturbations and RunLog do not know which model ran. With
``model="linear"`` (the default, the paper's) the envs use :mod:`bikegym.envs.dynamics` as
before.

On the treadmill the rear wheel's rate relative to the rear frame is held at ``v / rR``
(``mode="hold"`` of :mod:`bikegym.nonlinear`): the rider pedals at the cadence that keeps the
bicycle on a belt running at ``v``, and the pedalling torque is whatever that takes. The belt,
at constant speed, is an inertial frame, so the bicycle rides on it as on the ground.

Each physics step (200 Hz) is :data:`N_SUB` classical RK4 steps with the steer torque and the
seat-post force held, the pitch solved at every stage (:mod:`bikegym.nonlinear.kernels`).
A bicycle whose roll is beyond ``max_roll`` (it has fallen) or whose steer is beyond
:data:`MAX_STEER` (90 deg: the handlebar has spun round, a crash; the model has no steering
stop) is not stepped further and counts as fallen (the envs' end condition, through
:meth:`NonlinearSingle.roll_for_end`), so the model is never asked for a roll near 90 deg,
where its knife-edge contact stops being defined; ``max_roll`` must therefore be at most
:data:`MAX_ROLL_NONLINEAR`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bikegym.bicycle import Bicycle, BicycleParameters

__all__ = [
    "MODELS",
    "N_SUB",
    "MAX_ROLL_NONLINEAR",
    "resolve_model",
    "NonlinearSingle",
    "NonlinearBatch",
]

#: The physics a treadmill env can run.
MODELS = ("linear", "nonlinear")
#: RK4 steps per 5 ms physics step (the integration error is then below 1e-6 rad over 10 s of a
#: perturbed ride against solve_ivp, tests/test_nonlinear_env.py).
N_SUB = 1
#: Largest ``max_roll`` [rad] for the nonlinear model (80 deg): from there a falling bicycle
#: needs more than one physics step to reach 90 deg.
MAX_ROLL_NONLINEAR = math.radians(80.0)
#: Largest steer [rad] the env steps the nonlinear model at (beyond it the bicycle counts as fallen).
MAX_STEER = math.pi / 2
#: Kernels the envs use (:func:`bikegym.nonlinear.kernels`): "auto" (numba if installed), "numba"
#: or "numpy"; read when an env is made (the benchmark switches it to time both).
BACKEND = "auto"
#: Largest contact-constraint residual [m] accepted after a step.
RESIDUAL_LIMIT = 1e-9


def resolve_model(model: object, bicycle: object) -> tuple[Any, Any]:
    """``(bicycle for the config, NonlinearBicycle or None)`` for the envs' ``model`` and ``bicycle``.

    For ``"linear"`` the bicycle is passed on unchanged. For ``"nonlinear"`` it must be
    :class:`~bikegym.BicycleParameters`, a name (``"schwab2013"``: Table 6, ``"benchmark"``)
    or None (Table 6); the config then gets the linear :class:`~bikegym.Bicycle` of the same
    parameters (for the geometry the renderer and logs use).

    Raises
    ------
    ValueError
        for an unknown ``model``.
    TypeError
        for ``model="nonlinear"`` with a :class:`~bikegym.Bicycle` (matrices alone) or anything
        else that is not parameters.
    """
    if not isinstance(model, str) or model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if model == "linear":
        return bicycle, None
    from bikegym.nonlinear import NonlinearBicycle

    if bicycle is None:
        bicycle = "schwab2013"
    if isinstance(bicycle, str):
        nonlinear = NonlinearBicycle.from_name(bicycle)
    elif isinstance(bicycle, BicycleParameters):
        nonlinear = NonlinearBicycle.from_parameters(bicycle)
    elif isinstance(bicycle, Bicycle):
        raise TypeError(
            "model='nonlinear' needs the bicycle's physical parameters (bikegym.BicycleParameters or "
            f"a name such as 'schwab2013'), got a bikegym.Bicycle ({bicycle.name!r}): its canonical "
            "matrices alone do not define the nonlinear model"
        )
    else:
        raise TypeError(
            "model='nonlinear' needs bicycle=BicycleParameters or a name ('schwab2013', 'benchmark'), "
            f"got {type(bicycle).__name__}"
        )
    linear = Bicycle.from_parameters(nonlinear.params, name=nonlinear.name)
    return linear, nonlinear


def check_max_roll(max_roll: float) -> None:
    if not max_roll <= MAX_ROLL_NONLINEAR:
        raise ValueError(
            f"max_roll must be at most {MAX_ROLL_NONLINEAR!r} rad (80 deg) with model='nonlinear' "
            f"(the model's contact is undefined at 90 deg), got {max_roll!r}"
        )


def _fail(where: str, res: float, phi: float) -> None:
    from bikegym.nonlinear import ConstraintError

    raise ConstraintError(
        f"{where}: the nonlinear bicycle left its valid range (contact-constraint residual {res!r} m, "
        f"roll {phi!r} rad)"
    )


class _Nonlinear:
    """What the single and the batched nonlinear physics share: the bicycle, its kernels, the step."""

    def __init__(self, bicycle: Any, physics_dt: float, max_roll: float, backend: str | None) -> None:
        from bikegym.nonlinear import kernels

        check_max_roll(max_roll)
        self.bicycle = bicycle
        self.backend = kernels(BACKEND if backend is None else backend)
        self.p = bicycle.p
        self.dt = float(physics_dt)
        self.max_roll = float(max_roll)
        self.rR = bicycle.params.rR


class NonlinearSingle(_Nonlinear):
    """One nonlinear bicycle for :class:`~bikegym.envs.TreadmillEnv` (floats, numba when installed)."""

    def __init__(self, bicycle: Any, physics_dt: float, max_roll: float, backend: str | None = None) -> None:
        super().__init__(bicycle, physics_dt, max_roll, backend)
        self.x_P = 0.0
        self.omega = 0.0
        self.q5 = bicycle.params.lam

    def reset(self, speed: float, x0: Any) -> None:
        """Start at speed [m/s] from the augmented state ``x0`` (6,), rear contact at x_P = 0."""
        self.x_P = 0.0
        self.omega = float(speed) / self.rR
        self.q5 = self.bicycle.pitch(float(x0[0]), float(x0[1]))

    def step(self, x: list, T: float, w: float) -> list:
        """One physics step of the augmented state ``x`` (6 floats) under ``T`` [N m], ``w`` [N]."""
        if abs(x[0]) > self.max_roll or abs(x[1]) > MAX_STEER:  # fallen: not stepped further
            return x
        out = self.backend.step(self.p, True, self.dt, N_SUB, *x, self.x_P, self.omega, self.q5, 0.0, T, w)
        if not out[9] <= RESIDUAL_LIMIT:
            _fail("TreadmillEnv", out[9], out[0])
        self.x_P, self.q5 = out[6], out[8]
        return [out[0], out[1], out[2], out[3], out[4], out[5]]

    def front(self, x: list) -> float:
        """Front contact lateral position ``y_Q`` [m] of the augmented state ``x``."""
        return float(self.backend.front_lateral(self.p, x[0], x[1], x[4], x[5], self.q5))

    def roll_for_end(self, x: list) -> float:
        """The roll the end condition sees: infinite once the steer is beyond :data:`MAX_STEER`."""
        return x[0] if abs(x[1]) <= MAX_STEER else math.inf


class NonlinearBatch(_Nonlinear):
    """N nonlinear bicycles for :class:`~bikegym.envs.TreadmillVectorEnv` (one kernel call per step)."""

    def __init__(
        self, bicycle: Any, num_envs: int, physics_dt: float, max_roll: float, backend: str | None = None
    ) -> None:
        super().__init__(bicycle, physics_dt, max_roll, backend)
        n = int(num_envs)
        self.x_P = np.zeros(n)
        self.omega = np.zeros(n)
        self.q5 = np.full(n, bicycle.params.lam)
        self._Y = np.zeros((8, n))
        self._zero = np.zeros(n)

    def reset(self, idx: NDArray, speeds: NDArray, x0: NDArray) -> None:
        """Sub-envs ``idx`` start at ``speeds`` (len(idx),) from augmented states ``x0`` (len(idx), 6)."""
        self.x_P[idx] = 0.0
        self.omega[idx] = np.asarray(speeds, dtype=float) / self.rR
        self.q5[idx] = [
            self.bicycle.pitch(float(a), float(b)) for a, b in zip(x0[:, 0], x0[:, 1], strict=True)
        ]

    def step(self, x: NDArray, T: NDArray, w: NDArray | None) -> NDArray:
        """One physics step of the augmented states ``x`` (6, N); returns a new array."""
        Y = self._Y
        Y[:6] = x
        Y[6] = self.x_P
        Y[7] = self.omega
        q5 = self.q5.copy()
        old = None
        fallen = (np.abs(x[0]) > self.max_roll) | (np.abs(x[1]) > MAX_STEER)
        any_fallen = bool(fallen.any())
        if any_fallen:
            old = (Y.copy(), q5.copy())
        with np.errstate(all="ignore"):  # a fallen bicycle's step is computed, then discarded
            res = self.backend.step_batch(
                self.p, True, self.dt, N_SUB, Y, q5, self._zero, T, self._zero if w is None else w
            )
        if any_fallen:  # fallen bicycles are not stepped further
            Y[:, fallen] = old[0][:, fallen]  # type: ignore[index]
            q5[fallen] = old[1][fallen]  # type: ignore[index]
            res[fallen] = 0.0
        if not res.max(initial=0.0) <= RESIDUAL_LIMIT:
            i = int(np.flatnonzero(~(res <= RESIDUAL_LIMIT))[0])
            _fail(f"TreadmillVectorEnv sub-env {i}", float(res[i]), float(Y[0, i]))
        self.x_P = Y[6].copy()
        self.q5 = q5
        return Y[:6].copy()

    def front(self, x: NDArray) -> NDArray:
        """Front contact lateral positions ``y_Q`` [m], shape (N,)."""
        return self.backend.front_batch(self.p, x[0], x[1], x[4], x[5], self.q5)

    def roll_for_end(self, x: NDArray) -> NDArray:
        """The roll the end condition sees: infinite where the steer is beyond :data:`MAX_STEER`."""
        beyond = np.abs(x[1]) > MAX_STEER
        return np.where(beyond, np.inf, x[0]) if beyond.any() else x[0]
