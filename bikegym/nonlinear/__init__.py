"""The nonlinear Whipple-Carvallo bicycle (``model="nonlinear"`` of the treadmill envs).

* :class:`NonlinearBicycle`: parameters, contact-constraint (pitch) solve, derivatives,
  ``linearize(v)``, energy, contact positions;
* :mod:`~bikegym.nonlinear.kernels`: the right-hand side and the fixed-step RK4 integrator on
  floats or arrays, pure NumPy or compiled by numba (a core dependency);
* :mod:`~bikegym.nonlinear.derive`: the SymPy (Kane's method) derivation that writes
  :mod:`~bikegym.nonlinear._generated` (SymPy is needed only to run it).

The integration state's names are :data:`bikegym.conventions.NONLINEAR_STATE_NAMES`,
re-exported here; ``STATE_NAMES`` is an alias of it. See ``docs/nonlinear.md``.
"""

from bikegym.conventions import NONLINEAR_STATE_NAMES
from bikegym.nonlinear.kernels import NEWTON_ITERATIONS, STATE_NAMES, kernels, numba_available
from bikegym.nonlinear.model import (
    JACKKNIFE_LIMIT,
    MAX_ROLL,
    MODES,
    ConstraintError,
    NonlinearBicycle,
    moore_parameters,
)

__all__ = [
    "NonlinearBicycle",
    "ConstraintError",
    "moore_parameters",
    "kernels",
    "numba_available",
    "MODES",
    "MAX_ROLL",
    "JACKKNIFE_LIMIT",
    "NONLINEAR_STATE_NAMES",
    "STATE_NAMES",
    "NEWTON_ITERATIONS",
]
