"""VAF (eq. 21) and parameter covariance (eqs. 23-24), and the generic backward reduction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from riders.identification.graybox import GrayBoxFit
from riders.identification.metrics import (
    correlation_matrix,
    normalised_variance,
    parameter_covariance,
    vaf,
)
from riders.identification.reduction import backward_reduction


def test_vaf_known_values():
    y = np.array([1.0, -2.0, 3.0, 0.5])
    assert vaf(y, y) == 100.0  # a perfect fit
    assert vaf(y, np.zeros(4)) == 0.0
    assert vaf([1.0, 1.0], [1.0, 0.0]) == pytest.approx(50.0, rel=1e-15)
    assert vaf(y, -y) == pytest.approx(-300.0, rel=1e-15)  # worse than nothing
    with pytest.raises(ValueError, match="identically zero"):
        vaf(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="same shape"):
        vaf(y, y[:3])


def test_covariance_of_a_linear_model_is_eq23():
    """For y = X theta + e the Jacobian is X: cov = rho (X^T X / n)^-1, rho = mean(e^2)."""
    rng = np.random.default_rng(0)
    n, p = 500, 3
    X = rng.standard_normal((n, p)) * [1.0, 10.0, 0.1]
    e = rng.standard_normal(n) * 0.3
    cov = parameter_covariance(X, e)
    rho = np.mean(e**2)
    assert_allclose(cov, rho * np.linalg.inv(X.T @ X / n), rtol=1e-10)
    assert_allclose(parameter_covariance(-X, e), cov, rtol=1e-12)  # sign of psi does not matter
    assert_allclose(np.diag(correlation_matrix(cov)), 1.0, rtol=1e-12)


def test_covariance_of_an_undetermined_parameter_is_infinite():
    X = np.column_stack([np.arange(10.0), np.zeros(10), np.ones(10)])
    cov = parameter_covariance(X, np.ones(10))
    assert math.isinf(cov[1, 1])
    assert np.isfinite(cov[0, 0]) and np.isfinite(cov[2, 2])
    nv = normalised_variance(cov, [1.0, 2.0, 0.0])
    assert math.isinf(nv[1]) and math.isinf(nv[2])  # undetermined, and estimated as exactly 0
    assert nv[0] == pytest.approx(cov[0, 0])


def _linear_fit(X: np.ndarray, y: np.ndarray, free: tuple[str, ...], names: tuple[str, ...]) -> GrayBoxFit:
    """A GrayBoxFit of the linear model y = X theta on the columns ``free`` (for the reduction)."""
    cols = [names.index(k) for k in free]
    A = X[:, cols]
    theta, *_ = np.linalg.lstsq(A, y, rcond=None)
    out = A @ theta
    gains = dict.fromkeys(
        ("kphi_p", "kphi_i", "kphi_d", "kphi_dd", "kdelta_p", "kdelta_i", "kdelta_d", "kdelta_dd"), 0.0
    )
    gains.update(zip(free, theta.tolist(), strict=True))
    return GrayBoxFit(
        gains=gains,
        free=free,
        theta=theta,
        delay_steps=0,
        dt=0.005,
        vaf=vaf(y, out),
        cost=float(np.mean((y - out) ** 2)),
        covariance=parameter_covariance(A, y - out),
        output=out,
        response=out,
        spectral_radius=0.5,
        nfev=1,
    )


def test_backward_reduction_removes_the_absent_parameters_first_and_stops_at_the_threshold():
    rng = np.random.default_rng(1)
    names = ("kphi_p", "kphi_i", "kphi_d", "kphi_dd", "kdelta_p", "kdelta_i", "kdelta_d", "kdelta_dd")
    n = 2000
    X = rng.standard_normal((n, 8))
    truth = np.array([3.0, 0.0, 3.0, 0.0, 0.0, 3.0, 3.0, 0.0])  # each true one carries 25 % of the variance
    y = X @ truth + 0.05 * rng.standard_normal(n)
    full = _linear_fit(X, y, names, names)
    calls = []

    def refit(free, start):
        calls.append((free, dict(start)))
        return _linear_fit(X, y, free, names)

    path = backward_reduction(full, refit, threshold=90.0)
    removed = [s.removed for s in path.steps[1:]]
    assert set(removed[:4]) == {"kphi_i", "kphi_dd", "kdelta_p", "kdelta_dd"}
    assert path.reduced.free == ("kphi_p", "kphi_d", "kdelta_i", "kdelta_d")
    assert path.reduced.vaf > 99.0
    assert path.steps[-1].vaf < 90.0  # the path ends at the first step below the threshold
    assert len(path.steps) == 6
    # each refit starts from the previous gains with the removed one set to 0
    assert calls[0][1][removed[0]] == 0.0
    json_steps = path.to_json()
    assert json_steps[0]["removed"] is None and json_steps[1]["removed"] == removed[0]
    # continue_below walks down to one gain, like Table 2
    longer = backward_reduction(full, refit, threshold=90.0, continue_below=True)
    assert len(longer.steps) == 8 and len(longer.steps[-1].free) == 1
    assert longer.reduced_index == 4


def test_reduction_ends_where_no_stable_fit_exists():
    rng = np.random.default_rng(2)
    names = ("kphi_p", "kphi_i", "kphi_d", "kphi_dd", "kdelta_p", "kdelta_i", "kdelta_d", "kdelta_dd")
    X = rng.standard_normal((300, 8))
    y = X @ np.arange(1.0, 9.0)
    full = _linear_fit(X, y, names, names)

    def refit(free, start):
        raise RuntimeError("no stable gain set")

    path = backward_reduction(full, refit)
    assert len(path.steps) == 2 and path.steps[1].fit is None and math.isnan(path.steps[1].vaf)
    assert path.reduced_index == 0 and "no stable" in path.to_json()[1]["error"]
