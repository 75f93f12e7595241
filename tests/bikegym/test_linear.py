"""Exact zero-order-hold discretisation."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.signal import cont2discrete

from bikegym import Bicycle, zoh


def test_scalar_closed_form():
    a, b, dt = -2.0, 3.0, 0.1
    Ad, Bd = zoh([[a]], [[b]], dt)
    assert_allclose(Ad, [[np.exp(a * dt)]], rtol=1e-14)
    assert_allclose(Bd, [[b / a * (np.exp(a * dt) - 1)]], rtol=1e-14)


def test_matches_scipy_cont2discrete_and_stacks():
    bike = Bicycle.schwab2013()
    A, B = bike.state_space(np.array([2.0, 4.3, 7.3]))
    Ad, Bd = zoh(A, B, 0.005)
    assert Ad.shape == (3, 4, 4) and Bd.shape == (3, 4, 2)
    for i in range(3):
        ref = cont2discrete((A[i], B[i], np.eye(4), np.zeros((4, 2))), 0.005, method="zoh")
        assert_allclose(Ad[i], ref[0], atol=1e-13)
        assert_allclose(Bd[i], ref[1], atol=1e-13)


@pytest.mark.parametrize("dt", [0.0, -0.01, np.nan])
def test_bad_dt(dt):
    with pytest.raises(ValueError, match="dt must be a positive"):
        zoh(np.eye(2), np.ones((2, 1)), dt)


def test_bad_shapes():
    with pytest.raises(ValueError, match="zoh: A must be"):
        zoh(np.eye(2), np.ones((3, 1)), 0.01)
