"""The rider's neuromuscular lag ``G_nm``: one small LTI block, continuous and discrete.

Schwab et al. 2013, eq. 14: the command ``u`` [N m] of the rider's controller reaches the
handlebar as the steer torque::

    T_delta(s) = G_nm(s) u(s),   G_nm(s) = wc^2 / (s^2 + 2 zeta wc s + wc^2)

with ``wc = 2 pi 2.17 rad/s`` and ``zeta = 1/sqrt(2)`` (:data:`WC_DEFAULT`, :data:`ZETA_DEFAULT`;
the printed ``sqrt(2)`` is a misprint, :data:`ZETA_PRINTED`). Its users:

* :func:`neuromuscular_state_space` -- the continuous block (observer canonical form), which
  :func:`riders.controller.rider_state_space` builds the identified rider and the gray box's
  rider model around;
* :func:`lag_matrices` and :class:`NeuromuscularLag` -- the block for a command held over each
  control period, batched: the action wrapper of the learned riders
  (:class:`riders.rl.wrappers.NeuromuscularLagWrapper`) and the PPO rider
  (:class:`riders.PPORider`).

Discrete block
--------------
The command is held constant over each control period ``[t_k, t_k + dt)`` (the policy acts once
per period), and the env holds the applied torque constant over the period too. The torque
:class:`NeuromuscularLag` hands the env for period ``k`` is the *mean* of the continuous lag
output over that period, which is a discrete LTI system (exact for the held command)::

    z_{k+1} = Ad z_k + Bd u_k,     T_k = Cm z_k + Dm u_k

with ``Ad, Bd`` the zero-order-hold discretisation of :func:`neuromuscular_state_space`
(:func:`bikegym.linear.zoh`) and ``[Cm, Dm] = [q_z, q_u] / dt`` from the same discretisation of
the system augmented with ``q' = C z`` (the integral of the output over the period). The lag has
unit DC gain and ``z_0 = 0`` at the start of every episode (the rider's arms at rest).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bikegym.checks import integer, positive_number
from bikegym.linear import zoh

__all__ = [
    "WC_DEFAULT",
    "ZETA_DEFAULT",
    "ZETA_PRINTED",
    "check_lag",
    "neuromuscular_state_space",
    "lag_matrices",
    "NeuromuscularLag",
]

#: Neuromuscular cut-off frequency [rad/s] (the paper: 2.17 Hz).
WC_DEFAULT = 2.0 * math.pi * 2.17
#: Neuromuscular damping ratio used by the paper's code (docs/reference.md, "Misprints").
ZETA_DEFAULT = 1.0 / math.sqrt(2.0)
#: The damping ratio as printed in the paper (a misprint: it destabilises most Table 3 riders).
ZETA_PRINTED = math.sqrt(2.0)


def check_lag(wc: float, zeta: float) -> tuple[float, float]:
    """``(wc, zeta)`` as positive finite floats, else an error naming them."""
    return (
        positive_number(wc, "wc (neuromuscular cut-off)", "rad/s"),
        positive_number(zeta, "zeta (neuromuscular damping ratio)"),
    )


def neuromuscular_state_space(
    wc: float = WC_DEFAULT, zeta: float = ZETA_DEFAULT
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """``G_nm(s) = wc^2 / (s^2 + 2 zeta wc s + wc^2)`` in observer canonical form.

    Parameters
    ----------
    wc : float
        cut-off frequency [rad/s], default ``2 pi 2.17``
    zeta : float
        damping ratio [-], default ``1/sqrt(2)`` (docs/reference.md: the printed ``sqrt(2)`` is a misprint)

    Returns
    -------
    A : ndarray, shape (2, 2)
    B : ndarray, shape (2, 1)
    C : ndarray, shape (1, 2)
    D : ndarray, shape (1, 1)
        unit DC gain; input and output in the same unit (N m for the rider).
    """
    wc, zeta = check_lag(wc, zeta)
    A = np.array([[-2.0 * zeta * wc, 1.0], [-(wc**2), 0.0]])
    B = np.array([[0.0], [wc**2]])
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 1))
    return A, B, C, D


def lag_matrices(
    dt: float, wc: float = WC_DEFAULT, zeta: float = ZETA_DEFAULT
) -> tuple[NDArray, NDArray, NDArray, float]:
    """Discrete lag for the control period ``dt`` [s] with the period-mean output (module docstring).

    Returns
    -------
    Ad : ndarray, shape (2, 2)
    Bd : ndarray, shape (2,)
    Cm : ndarray, shape (2,)
    Dm : float
        ``z_{k+1} = Ad z_k + Bd u_k``, ``T_k = Cm . z_k + Dm u_k``
    """
    dt = positive_number(dt, "dt", "s")
    A, B, C, _ = neuromuscular_state_space(wc, zeta)
    # augmented state [z, q] with q' = C z: q(dt) - q(0) is the integral of the output
    A_aug = np.zeros((3, 3))
    A_aug[:2, :2] = A
    A_aug[2, :2] = C[0]
    B_aug = np.zeros((3, 1))
    B_aug[:2] = B
    Ad_aug, Bd_aug = zoh(A_aug, B_aug, dt)
    return Ad_aug[:2, :2].copy(), Bd_aug[:2, 0].copy(), Ad_aug[2, :2] / dt, float(Bd_aug[2, 0] / dt)


class NeuromuscularLag:
    """``G_nm`` on a batch of ``n`` command channels, one per (sub-)env.

    Parameters
    ----------
    n : int
        batch size
    dt : float
        control period [s]
    wc, zeta : float
        cut-off [rad/s] and damping ratio [-] of ``G_nm``

    Examples
    --------
    A held command of 1 N m reaches 1 N m at the handlebar after the lag has settled:

    >>> lag = NeuromuscularLag(1, 0.02)
    >>> T = [float(lag.step(np.array([1.0]))[0]) for _ in range(100)]
    >>> round(T[0], 4), round(T[-1], 6)
    (0.0112, 1.0)
    """

    def __init__(self, n: int, dt: float, wc: float = WC_DEFAULT, zeta: float = ZETA_DEFAULT) -> None:
        self.n = integer(n, "n (batch size)", minimum=1)
        self.dt = float(dt)
        self.wc = float(wc)
        self.zeta = float(zeta)
        self.Ad, self.Bd, self.Cm, self.Dm = lag_matrices(self.dt, self.wc, self.zeta)
        self.z = np.zeros((self.n, 2))

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Zero the lag state of the rows where ``mask`` (shape (n,)) is true (all if ``None``)."""
        if mask is None:
            self.z[:] = 0.0
        else:
            self.z[np.asarray(mask, dtype=bool)] = 0.0

    def step(self, u: ArrayLike) -> NDArray[np.float64]:
        """Torques ``T_k`` [N m], shape (n,), for the commands ``u_k`` [N m], shape (n,); advances the state."""
        u = np.asarray(u, dtype=np.float64).reshape(-1)
        if u.shape != (self.n,):
            raise ValueError(f"command must have shape ({self.n},), got {np.shape(u)}")
        T = self.z @ self.Cm + self.Dm * u
        self.z = self.z @ self.Ad.T + np.outer(u, self.Bd)
        return T
