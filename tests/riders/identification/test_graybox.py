"""Identification step 4: the sampled-data gray box reproduces the env, and its fit and Jacobian."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_allclose

import bikegym  # noqa: F401  (registers the env)
from riders import paper
from riders.base import rollout
from riders.controller import GAIN_NAMES, as_gains
from riders.identification.graybox import GrayBoxProblem, SampledLoop, fit_graybox, stabilising_start
from riders.identification.metrics import correlation_matrix, parameter_covariance
from riders.identified import IdentifiedRider
from riders.remnant import RemnantRider, remnant_torque

RUN = 252
SPEED = paper.RUN_SPEEDS[RUN]
GAINS = as_gains(dict(paper.TABLE3[RUN].gains))
PULSES = [(1.0, 0.2, 250.0), (6.0, 0.17, -180.0), (11.5, 0.23, 210.0), (17.0, 0.15, -260.0)]


def _env(speed: float, duration: float):
    return gym.make(
        "bikegym/Treadmill-v0",
        speed=speed,
        terminate_off_belt=False,
        max_episode_steps=int(round(duration / 0.005)),
    )


@pytest.fixture(scope="module")
def log252():
    return rollout(
        _env(SPEED, 22.0), IdentifiedRider(GAINS, speed=SPEED), seed=0, duration=22.0, pulses=PULSES
    )


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def test_loop_reproduces_the_env_log(log252):
    """The gray box is the env's sampled-data loop: same response to the logged force (to the
    float32 rounding of the env's observations, which the rider reads)."""
    y = SampledLoop("schwab2013", SPEED).simulate(GAINS, log252.w)
    assert _rel(y[:, 1], log252.delta) < 1e-6
    assert _rel(y[:, 0], log252.phi) < 1e-6


def test_loop_reproduces_a_delayed_rider_and_a_remnant():
    run, delay = 256, 0.030
    v, g = paper.RUN_SPEEDS[run], as_gains(dict(paper.TABLE3[run].gains))
    torque = remnant_torque(4000, 0.005, 0.3, seed=3)
    rider = RemnantRider(IdentifiedRider(g, speed=v, delay=delay), torque)
    log = rollout(_env(v, 20.0), rider, seed=1, duration=20.0, pulses=PULSES[:3])
    y = SampledLoop("schwab2013", v).simulate(g, log.w, delay_steps=6, torque=torque)
    assert _rel(y[:, 1], log.delta) < 1e-6
    without = SampledLoop("schwab2013", v).simulate(g, log.w, delay_steps=6)
    assert _rel(without[:, 1], log.delta) > 1e-2  # the remnant matters


def test_impulse_response_equals_stepping_the_loop():
    loop = SampledLoop("schwab2013", SPEED)
    A, B, C = loop.matrices(GAINS, delay_steps=3)
    n = 600
    h = loop.impulse_response(GAINS, n, delay_steps=3)
    s = np.zeros(A.shape[0])
    ref = np.zeros((n, 2))
    for k in range(n):
        ref[k] = C @ s
        s = A @ s + B[:, 0] * (1.0 if k == 0 else 0.0)
    assert_allclose(h, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert h[0].tolist() == [0.0, 0.0]  # no direct feedthrough from w


def test_unstable_gains_are_rejected_not_penalised():
    loop = SampledLoop("schwab2013", SPEED)
    bad = as_gains(kphi_p=-50.0)
    assert loop.spectral_radius(bad) > 1.0
    with pytest.raises(ValueError, match="unstable"):
        loop.impulse_response(bad, 100)
    problem = GrayBoxProblem(
        loop, np.ones(500), np.zeros(500), ("kphi_p",), {k: GAINS[k] for k in GAINS if k != "kphi_p"}
    )
    assert problem.predict([-50.0]) is None
    assert np.all(np.isnan(problem.residuals([-50.0])))
    assert math.isinf(problem.cost([-50.0]))
    assert problem.stable([GAINS["kphi_p"]])


def test_fit_recovers_the_true_gains_from_the_exact_response(log252):
    loop = SampledLoop("schwab2013", SPEED)
    target = loop.simulate(GAINS, log252.w)[:, 1]
    free = ("kphi_p", "kphi_d", "kdelta_i", "kdelta_d")
    fit = fit_graybox(GrayBoxProblem(loop, log252.w, target, free), n_walk=60, n_score=15, seed=1)
    assert_allclose([fit.gains[k] for k in free], [GAINS[k] for k in free], rtol=1e-6)
    assert fit.vaf == pytest.approx(100.0, abs=1e-8)
    assert fit.spectral_radius < 1.0
    # the search is reproducible
    again = fit_graybox(GrayBoxProblem(loop, log252.w, target, free), n_walk=60, n_score=15, seed=1)
    assert_allclose(again.theta, fit.theta, rtol=0, atol=0)


def test_covariance_against_a_finite_difference_jacobian(log252):
    """Eq. 23 from the problem's Jacobian equals eq. 23 from an independent central difference."""
    loop = SampledLoop("schwab2013", SPEED)
    rng = np.random.default_rng(0)
    target = loop.simulate(GAINS, log252.w)[:, 1] + 1e-4 * rng.standard_normal(log252.w.size)
    free = GAIN_NAMES
    problem = GrayBoxProblem(loop, log252.w, target, free)
    theta = problem.theta(GAINS)
    J = problem.jacobian(theta)  # forward differences, as in the least-squares iterations
    Jc = problem.jacobian(theta, central=True)  # as for the reported covariance
    steps = 1e-5 * np.maximum(np.abs(theta), 1.0)
    fd = np.column_stack(
        [
            (problem.predict(theta + h * e) - problem.predict(theta - h * e)) / (2 * h)
            for h, e in zip(steps, np.eye(8), strict=True)
        ]
    )
    for i in range(8):
        assert_allclose(J[:, i], fd[:, i], rtol=0, atol=1e-4 * np.abs(fd[:, i]).max(), err_msg=free[i])
        assert_allclose(Jc[:, i], fd[:, i], rtol=0, atol=1e-5 * np.abs(fd[:, i]).max(), err_msg=free[i])
    r = problem.residuals(theta)
    cov, ref = parameter_covariance(Jc, r), parameter_covariance(fd, r)
    assert_allclose(np.diag(cov), np.diag(ref), rtol=1e-3)
    assert_allclose(correlation_matrix(cov), correlation_matrix(ref), rtol=0, atol=1e-4)


def test_stabilising_start_finds_a_stable_rider():
    loop = SampledLoop("schwab2013", 2.15)
    problem = GrayBoxProblem(loop, np.ones(100), np.zeros(100), ("kphi_p", "kphi_d", "kdelta_i", "kdelta_d"))
    starts = stabilising_start(problem, [as_gains(kphi_p=-100.0)])  # an unstable start is skipped
    assert starts and all(problem.stable(s) for s in starts)
    with pytest.raises(RuntimeError, match="no stable gain set"):
        stabilising_start(GrayBoxProblem(loop, np.ones(100), np.zeros(100), ("kdelta_dd",)), maxiter=50)


def test_sampled_loop_rider_equals_discretize_rider():
    """The gray box's per-structure hold (``Bd = Gamma B``) equals the riders' own discretisation
    (:func:`riders.controller.discretize_rider`) to rounding, for every structure it meets."""
    from riders.controller import discretize_rider, rider_state_space
    from riders.identification.graybox import SampledLoop

    loop = SampledLoop("schwab2013", 4.0)
    cases = [
        {"kphi_p": 30.0, "kphi_d": 28.0, "kdelta_i": 150.0, "kdelta_d": -3.0},
        {"kphi_p": 10.0, "kphi_d": 5.0, "kdelta_i": 50.0, "kdelta_d": -1.0},  # same structure, cached
        {"kphi_p": 30.0, "kphi_d": 28.0, "kphi_dd": 1.0, "kdelta_d": -3.0},  # no integrator
        {"kdelta_p": 5.0, "kphi_i": 2.0},
    ]
    for gains in cases:
        got = loop.rider(gains)
        want = discretize_rider(*rider_state_space(gains, loop.wc, loop.zeta), loop.dt)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12 * np.abs(w).max())
    assert len(loop._holds) == 2  # one hold per structure: with an integrator (3 states), without (2)
