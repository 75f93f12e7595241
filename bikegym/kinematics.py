"""Heading and lateral-position kinematics of the linear bicycle (Schwab et al. 2013, eqs. 2-4).

::

    psi_dot = (v delta + c delta_dot) cos(lam) / w          (2)
    y_P_dot = v psi                                        (3)
    y_Q     = y_P + w psi - c delta cos(lam)               (4, as corrected in docs/reference.md)

``psi`` is the heading (yaw) of the rear frame [rad], ``y_P`` and ``y_Q`` the lateral positions
[m] of the rear and front wheel contacts, all positive to the right. The extracted eq. 4 of the
paper is garbled; the form above is the exact linear front-contact position.

The augmented state is ``x = [phi, delta, phi_dot, delta_dot, psi, y_P]``
(:data:`bikegym.conventions.TREADMILL_STATE_NAMES`, here also :data:`AUGMENTED_STATE_NAMES`);
the environment and the LQR rider both use :func:`augmented_state_space`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bikegym.bicycle import Bicycle
from bikegym.conventions import TREADMILL_STATE_NAMES

__all__ = [
    "AUGMENTED_STATE_NAMES",
    "heading_coefficient",
    "augmented_state_space",
    "front_contact_row",
    "front_contact_lateral",
]

#: Order of the augmented state: an alias of :data:`bikegym.conventions.TREADMILL_STATE_NAMES`.
AUGMENTED_STATE_NAMES = TREADMILL_STATE_NAMES


def heading_coefficient(bicycle: Bicycle) -> float:
    """``cos(lam) / w`` [1/m]: the heading rate per unit ``v delta + c delta_dot``.

    For the Meijaard 2007 benchmark this is 0.932408349308974.
    """
    return math.cos(bicycle.lam) / bicycle.w


def augmented_state_space(bicycle: Bicycle, v: ArrayLike) -> tuple[NDArray, NDArray]:
    """The bicycle state space with heading and rear-contact lateral position appended.

    Parameters
    ----------
    bicycle : Bicycle
    v : float or array_like, shape S
        forward speed(s) [m/s]

    Returns
    -------
    A : ndarray, shape S + (6, 6)
        for x = [phi, delta, phi_dot, delta_dot, psi, y_P]
    B : ndarray, shape S + (6, 2)
        for inputs [T_phi, T_delta] [N m]
    """
    v = np.asarray(v, dtype=float)
    A4, B4 = bicycle.state_space(v)
    k = heading_coefficient(bicycle)
    A = np.zeros(v.shape + (6, 6))
    A[..., :4, :4] = A4
    A[..., 4, 1] = v * k  # psi_dot from delta
    A[..., 4, 3] = bicycle.c * k  # psi_dot from delta_dot
    A[..., 5, 4] = v  # y_P_dot = v psi
    B = np.zeros(v.shape + (6, 2))
    B[..., :4, :] = B4
    return A, B


def front_contact_row(bicycle: Bicycle) -> NDArray:
    """Row vector ``C``, shape (6,), with ``y_Q = C @ x`` for the augmented state."""
    return np.array([0.0, -bicycle.c * math.cos(bicycle.lam), 0.0, 0.0, bicycle.w, 1.0])


def front_contact_lateral(bicycle: Bicycle, x: ArrayLike) -> NDArray:
    """Front-contact lateral position ``y_Q`` [m] of augmented state(s) ``x``, shape (..., 6)."""
    return np.asarray(x, dtype=float) @ front_contact_row(bicycle)
