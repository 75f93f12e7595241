"""The rider's LTI realisation (riders.controller): gains, G_nm, state space, discretisation."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from riders import paper
from riders.controller import (
    GAIN_NAMES,
    WC_DEFAULT,
    ZETA_DEFAULT,
    ZETA_PRINTED,
    as_gains,
    as_outer_gains,
    delay_steps,
    discretize_rider,
    gains_from_vector,
    gains_vector,
    neuromuscular_state_space,
    rider_state_names,
    rider_state_space,
    rider_transfer_function,
    simulate_rider,
)

GAIN_SETS = {
    "reduced_252": paper.table3_gains(252),
    "full_256": paper.table2_gains(256, 0),
    "intermediate_249": paper.table2_gains(249, 3),
    "only_kphi_i": {"kphi_i": -3.0},
    "all_eight": dict(zip(GAIN_NAMES, [30.0, -5.0, 20.0, -0.5, -10.0, 100.0, -3.0, -0.2], strict=True)),
}


def ss_freq(A, B, C, D, s):
    """C (sI - A)^-1 B + D at the complex frequencies s, shape (len(s), p, m)."""
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(si * np.eye(n) - A, B) + D for si in s])


# -- gains ------------------------------------------------------------------------------------
def test_as_gains_fills_missing_with_zero_and_keeps_order():
    g = as_gains({"kdelta_i": 177.45}, kphi_p=41.51)
    assert tuple(g) == GAIN_NAMES
    assert g["kdelta_i"] == 177.45 and g["kphi_p"] == 41.51 and g["kphi_i"] == 0.0


@pytest.mark.parametrize(
    "bad, exc, match",
    [
        ({"kphi_x": 1.0}, ValueError, "kphi_x"),
        ({"kphi_p": float("nan")}, ValueError, "kphi_p must be finite"),
        ({"kdelta_i": float("inf")}, ValueError, "kdelta_i must be finite"),
        ({"kphi_p": "1"}, TypeError, "kphi_p must be a real number"),
        ({"kphi_p": True}, TypeError, "kphi_p must be a real number"),
    ],
)
def test_as_gains_rejects_bad_input(bad, exc, match):
    with pytest.raises(exc, match=match):
        as_gains(bad)


def test_as_gains_rejects_non_mapping():
    with pytest.raises(TypeError, match="mapping"):
        as_gains([1.0, 2.0])


def test_gain_vector_round_trip():
    g = GAIN_SETS["all_eight"]
    assert gains_from_vector(gains_vector(g)) == as_gains(g)
    with pytest.raises(ValueError, match=r"shape \(8,\)"):
        gains_from_vector(np.ones(5))


def test_outer_gains_validation():
    assert as_outer_gains(None) is None
    assert as_outer_gains({"ky_p": 2.0}) == {"kpsi_p": 0.0, "ky_p": 2.0}
    with pytest.raises(ValueError, match="k_y"):
        as_outer_gains({"k_y": 1.0})
    with pytest.raises(ValueError, match="finite"):
        as_outer_gains({"ky_p": float("nan")})


# -- neuromuscular lag ------------------------------------------------------------------------
def test_neuromuscular_lag_poles_and_gain():
    A, B, C, D = neuromuscular_state_space()
    wc, zeta = WC_DEFAULT, ZETA_DEFAULT
    assert_allclose(wc, 2 * math.pi * 2.17)
    poles = np.sort_complex(np.linalg.eigvals(A))
    expected = np.sort_complex(
        wc * np.array([-zeta + 1j * math.sqrt(1 - zeta**2), -zeta - 1j * math.sqrt(1 - zeta**2)])
    )
    assert_allclose(poles, expected, rtol=1e-12)
    dc = ss_freq(A, B, C, D, [0.0])[0, 0, 0]
    assert_allclose(dc, 1.0, rtol=1e-12)
    # |G_nm(j wc)| = 1 / (2 zeta)
    assert_allclose(abs(ss_freq(A, B, C, D, [1j * wc])[0, 0, 0]), 1 / (2 * zeta), rtol=1e-12)


@pytest.mark.parametrize("wc, zeta", [(0.0, 0.7), (-1.0, 0.7), (10.0, 0.0), (10.0, float("nan"))])
def test_neuromuscular_lag_rejects_bad_parameters(wc, zeta):
    with pytest.raises(ValueError, match="wc|zeta"):
        neuromuscular_state_space(wc, zeta)


# -- rider state space vs its transfer function -------------------------------------------------
@pytest.mark.parametrize("name", sorted(GAIN_SETS))
@pytest.mark.parametrize("zeta", [ZETA_DEFAULT, ZETA_PRINTED])
def test_rider_state_space_matches_transfer_function(name, zeta):
    gains = GAIN_SETS[name]
    A, B, C, D = rider_state_space(gains, zeta=zeta)
    tf = rider_transfer_function(gains, zeta=zeta)
    omega = np.array([0.1, 0.7, 2.0, 2 * math.pi * 2.17, 30.0, 300.0])
    s = 1j * omega
    expected = np.array([tf(si) for si in s]).reshape(len(s), 1, 2)
    assert_allclose(ss_freq(A, B, C, D, s), expected, rtol=1e-10)
    assert len(rider_state_names(gains)) == A.shape[0]


def test_rider_state_space_is_minimal_and_layout():
    reduced = GAIN_SETS["reduced_252"]
    A, B, C, D = rider_state_space(reduced)
    assert rider_state_names(reduced) == ("int_u", "nm1", "nm2")
    assert_allclose(B[0], [0.0, 177.45])  # int_u' = kphi_i phi + kdelta_i delta; Table 3, run 252
    Ao, Bo, Co, Do = rider_state_space(reduced, outer_loop={"ky_p": 0.5, "kpsi_p": 2.0})
    assert Bo.shape == (3, 4) and Do.shape == (1, 4)
    assert_allclose(Ao, A)
    assert_allclose(Bo[:, :2], B)
    assert_allclose(Bo[2, 2:], WC_DEFAULT**2 * np.array([2.0, 0.5]))
    # without integral gains the integrator is left out unless kept
    no_int = {"kphi_p": 1.0, "kphi_d": 2.0}
    assert rider_state_space(no_int)[0].shape == (2, 2)
    assert rider_state_space(no_int, keep_integrator=True)[0].shape == (3, 3)
    assert rider_state_names(no_int, keep_integrator=True) == ("int_u", "nm1", "nm2")
    # kdd gives direct feedthrough wc^2 kdd (no differentiation anywhere)
    full = GAIN_SETS["full_256"]
    # Table 2, run 256, full model: kphi_dd = -6.67, kdelta_dd = -0.59
    assert_allclose(rider_state_space(full)[3], WC_DEFAULT**2 * np.array([[-6.67, -0.59]]))


def test_rider_without_neuromuscular_lag():
    gains = {"kphi_p": 3.0, "kdelta_i": 5.0, "kdelta_p": -1.0}
    A, B, C, D = rider_state_space(gains, neuromuscular=False)
    tf = rider_transfer_function(gains, neuromuscular=False)
    s = 1j * np.array([0.3, 3.0, 30.0])
    expected = np.array([tf(si) for si in s]).reshape(len(s), 1, 2)
    assert_allclose(ss_freq(A, B, C, D, s), expected, rtol=1e-12)
    with pytest.raises(ValueError, match="improper"):
        rider_state_space(GAIN_SETS["reduced_252"], neuromuscular=False)


# -- discretisation ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["reduced_252", "full_256", "all_eight"])
@pytest.mark.parametrize("dt", [0.005, 0.01])
def test_discrete_rider_step_response_matches_continuous(name, dt):
    """ZOH is exact for a step: the discrete rider's samples equal the continuous step response."""
    gains = GAIN_SETS[name]
    disc = discretize_rider(*rider_state_space(gains), dt)
    tf = rider_transfer_function(gains)
    n = 400
    t = dt * np.arange(n)
    for j in range(2):
        y = np.zeros((n, 2))
        y[:, j] = 1.0
        discrete = simulate_rider(disc, y)
        cont = control.step_response(tf[0, j], T=t).outputs
        scale = np.max(np.abs(cont))
        assert_allclose(discrete, cont, rtol=0, atol=1e-6 * scale)


def test_discrete_rider_step_order_and_delay():
    """T_k = Cd z_k + Dd y_k, then z_{k+1} = Ad z_k + Bd y_k; the delay line shifts T by n_d steps."""
    gains = GAIN_SETS["full_256"]
    Ad, Bd, Cd, Dd = disc = discretize_rider(*rider_state_space(gains), 0.005)
    rng = np.random.default_rng(0)
    y = rng.normal(size=(50, 2))
    out = simulate_rider(disc, y)
    assert_allclose(out[0], Dd @ y[0])  # z_0 = 0: the first output is the feedthrough only
    z1 = Bd @ y[0]
    assert_allclose(out[1], (Cd @ z1 + Dd @ y[1])[0])
    delayed = simulate_rider(disc, y, n_delay=6)
    assert_allclose(delayed[:6], 0.0)
    assert_allclose(delayed[6:], out[:-6])


def test_delay_steps():
    assert delay_steps(0.0, 0.005) == 0
    assert delay_steps(0.03, 0.005) == 6
    with pytest.raises(ValueError, match="whole number"):
        delay_steps(0.0312, 0.005)
    with pytest.raises(ValueError, match="non-negative"):
        delay_steps(-0.01, 0.005)
    with pytest.raises(ValueError, match="dt"):
        delay_steps(0.01, 0.0)


def test_discretize_rider_rejects_bad_shapes():
    A, B, C, D = rider_state_space(GAIN_SETS["reduced_252"])
    with pytest.raises(ValueError, match="inconsistent shapes"):
        discretize_rider(A, B[:2], C, D, 0.005)
    with pytest.raises(ValueError, match="dt"):
        discretize_rider(A, B, C, D, -1.0)
    with pytest.raises(ValueError, match=r"shape \(N, 2\)"):
        simulate_rider(discretize_rider(A, B, C, D, 0.005), np.zeros((5, 3)))
