"""Heading and lateral-position kinematics (Schwab et al. 2013, eqs. 2-4)."""

import math

import numpy as np
from numpy.testing import assert_allclose
from scipy.linalg import expm

from bikegym import Bicycle, augmented_state_space, heading_coefficient
from bikegym.kinematics import front_contact_lateral


def test_benchmark_heading_coefficient_meijaard2007():
    # Meijaard et al. 2007, eq. (14): psi_dot = (v delta + c delta_dot) cos(lam) / w, with the
    # benchmark's lam = pi/10 and w = 1.02 m (their Table 1): cos(pi/10) / 1.02.
    assert_allclose(heading_coefficient(Bicycle.benchmark()), 0.932408349308974, rtol=0, atol=1e-15)


def test_augmented_structure_matches_equations():
    bike = Bicycle.schwab2013()
    v = 4.3
    A, B = augmented_state_space(bike, v)
    A4, B4 = bike.state_space(v)
    assert_allclose(A[:4, :4], A4)
    assert_allclose(A[:4, 4:], 0.0)
    k = math.cos(bike.lam) / bike.w
    assert_allclose(A[4], [0, v * k, 0, bike.c * k, 0, 0])
    assert_allclose(A[5], [0, 0, 0, 0, v, 0])
    assert_allclose(B[:4], B4)
    assert_allclose(B[4:], 0.0)
    As, _ = augmented_state_space(bike, np.array([2.0, 4.3]))
    assert_allclose(As[1], A)


def test_steady_turn_by_hand():
    """Hold roll and steer fixed (kinematics only): a circle of radius w / (delta cos(lam)).

    With delta constant, psi = v delta cos(lam) / w * t and y_P = v^2 delta cos(lam) / (2 w) t^2,
    which is the small-angle arc of a circle of radius R = w / (delta cos lam). The front contact
    sits ahead by w psi and is shifted by the trail: y_Q = y_P + w psi - c delta cos(lam).
    """
    bike = Bicycle.schwab2013()
    v, delta, t = 3.0, 0.02, 1.7
    A, _ = augmented_state_space(bike, v)
    Akin = A.copy()
    Akin[:4, :] = 0.0  # freeze the bicycle state: kinematics alone
    x0 = np.array([0.0, delta, 0.0, 0.0, 0.0, 0.0])
    x = expm(Akin * t) @ x0
    k = math.cos(bike.lam) / bike.w
    assert_allclose(x[4], v * delta * k * t, rtol=1e-12)
    assert_allclose(x[5], v**2 * delta * k * t**2 / 2, rtol=1e-12)
    R = 1.0 / (delta * k)
    assert_allclose(x[5], (v * t) ** 2 / (2 * R), rtol=1e-12)
    yq = front_contact_lateral(bike, x)
    assert_allclose(yq, x[5] + bike.w * x[4] - bike.c * delta * math.cos(bike.lam), rtol=1e-12)
