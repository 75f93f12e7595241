"""Closed loop of bicycle and rider (riders.loop) against the paper's Table 3 and python-control."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import linear_sum_assignment

from bikegym import Bicycle
from riders import paper
from riders.controller import ZETA_PRINTED, rider_state_space
from riders.loop import closed_loop, closed_loop_eigenvalues, closed_loop_matrices, pade_state_space

BIKE = Bicycle.schwab2013()


def match_eigenvalues(computed, printed):
    """Largest distance of a one-to-one pairing of two eigenvalue sets."""
    d = np.abs(np.asarray(computed)[:, None] - np.asarray(printed)[None, :])
    i, j = linear_sum_assignment(d)
    return d[i, j].max()


def freq(sys_or_mats, omega):
    A, B, C, D = sys_or_mats
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D for w in omega])


@pytest.mark.parametrize("run_id", paper.RUN_IDS)
def test_table3_eigenvalues(run_id):
    """Table 3: eigenvalues of the reduced loop without G_nm at the exact speed, to 0.02 1/s."""
    row = paper.TABLE3[run_id]
    eig = closed_loop_eigenvalues(BIKE, row.speed, row.gains, neuromuscular=False)
    assert eig.shape == (5,)
    assert match_eigenvalues(eig, row.eigenvalues) < 0.02


@pytest.mark.parametrize("run_id", paper.RUN_IDS)
def test_table3_riders_stable_with_neuromuscular_lag(run_id):
    """With G_nm (zeta = 1/sqrt(2), the code's value) every Table 3 rider stabilises the bicycle."""
    row = paper.TABLE3[run_id]
    eig = closed_loop_eigenvalues(BIKE, row.speed, row.gains)
    assert eig.shape == (7,)  # 4 bicycle + int_u + 2 neuromuscular states, as the paper says
    assert eig[0].real < -0.5  # the slowest mode decays faster than exp(-0.5 t)


def test_printed_zeta_destabilises_most_table3_riders():
    """With the printed zeta = sqrt(2) most of the 15 loops are unstable (docs/reference.md)."""
    unstable = [
        r
        for r in paper.RUN_IDS
        if closed_loop_eigenvalues(BIKE, paper.RUN_SPEEDS[r], paper.table3_gains(r), zeta=ZETA_PRINTED)[
            0
        ].real
        > 0
    ]
    assert len(unstable) > len(paper.RUN_IDS) / 2


def test_eigenvalues_sorted_slowest_first():
    eig = closed_loop_eigenvalues(BIKE, 4.25, paper.table3_gains(252))
    assert np.all(np.diff(eig.real) <= 0)


@pytest.mark.parametrize(
    "gains", [paper.table3_gains(252), paper.table2_gains(256, 0), paper.table2_gains(249, 3)]
)
def test_closed_loop_matches_python_control_feedback(gains):
    """The hand-assembled loop equals control.feedback of bicycle and rider (positive feedback)."""
    v = 4.25
    A, B = BIKE.state_space(v)
    Bin = np.column_stack([B @ BIKE.Hfw, B[:, 1]])  # inputs [w, T_delta]
    plant = control.ss(A, Bin, np.eye(4)[:2], np.zeros((2, 2)))  # outputs [phi, delta]
    rider = control.ss(*rider_state_space(gains))
    # y = P_yw w + P_yu T, T = K y  ->  closed loop from w to y
    P_yw = plant[:, 0]
    P_yu = plant[:, 1]
    loop = control.feedback(P_yu, rider, sign=+1)  # T_remnant -> y
    ours = closed_loop(BIKE, v, gains)
    omega = np.array([0.3, 1.0, 3.0, 10.0])
    H = freq((ours.A, ours.B, ours.C, ours.D), omega)
    ref_r = np.array([loop(1j * w) for w in omega]).reshape(len(omega), 2)
    K = np.array([rider(1j * w) for w in omega]).reshape(len(omega), 1, 2)
    Pw = np.array([P_yw(1j * w) for w in omega]).reshape(len(omega), 2)
    Pu = np.array([P_yu(1j * w) for w in omega]).reshape(len(omega), 2)
    ref_w = np.array(
        [Pw[k] + Pu[k] * (K[k] @ Pw[k]) / (1 - K[k] @ Pu[k]) for k in range(len(omega))]
    ).reshape(-1, 2)
    assert_allclose(H[:, :2, 1], ref_r, rtol=1e-9)
    assert_allclose(H[:, :2, 0], ref_w, rtol=1e-9)
    # rider torque output: T = K y + T_remnant
    T_w = np.array([K[k] @ ref_w[k] for k in range(len(omega))]).ravel()
    assert_allclose(H[:, 2, 0], T_w, rtol=1e-9)
    assert_allclose(ours.D[2], [0.0, 1.0])


def test_closed_loop_without_lag_is_the_limit_of_a_fast_lag():
    """The no-G_nm loop (rates from the bicycle, kdd through the algebraic loop) is G_nm with wc -> inf."""
    gains = paper.table2_gains(256, 0)  # all eight gains, including kdd
    omega = np.array([0.2, 1.0, 4.0])
    bare = freq(closed_loop_matrices(BIKE, 7.34, gains, neuromuscular=False), omega)
    fast = freq(closed_loop_matrices(BIKE, 7.34, gains, wc=2 * math.pi * 2000.0), omega)
    assert_allclose(bare, fast, rtol=2e-3, atol=1e-9)


def test_delay_pade_matches_exact_delay():
    """Delay through a Pade approximant: the loop's frequency response matches exp(-s tau) exactly
    to 1e-6 at frequencies well inside the rider's bandwidth."""
    gains, v, tau = paper.table3_gains(252), 4.25, 0.03
    sys = closed_loop(BIKE, v, gains, delay=tau)
    assert sys.nstates == 7 + 5
    omega = np.array([0.5, 2.0, 6.0])
    H = freq((sys.A, sys.B, sys.C, sys.D), omega)[:, :2, 0]
    A, B = BIKE.state_space(v)
    Ar, Br, Cr, Dr = rider_state_space(gains)
    ref = []
    for w in omega:
        s = 1j * w
        Pw = np.linalg.solve(s * np.eye(4) - A, B @ BIKE.Hfw)[:2]
        Pu = np.linalg.solve(s * np.eye(4) - A, B[:, 1])[:2]
        K = (Cr @ np.linalg.solve(s * np.eye(Ar.shape[0]) - Ar, Br) + Dr)[0] * np.exp(-s * tau)
        ref.append(Pw + Pu * (K @ Pw) / (1 - K @ Pu))
    assert_allclose(H, np.array(ref), rtol=1e-6)


def test_pade_state_space():
    A, B, C, D = pade_state_space(0.05, 3)
    s = 1j * 4.0
    val = (C @ np.linalg.solve(s * np.eye(3) - A, B) + D)[0, 0]
    assert_allclose(val, np.exp(-s * 0.05), rtol=1e-6)
    assert pade_state_space(0.0)[0].shape == (0, 0)
    with pytest.raises(ValueError, match="pade_order"):
        pade_state_space(0.05, 0)
    with pytest.raises(ValueError, match="delay"):
        pade_state_space(-0.05)


def test_outer_loop_adds_heading_and_position():
    sys = closed_loop(BIKE, 4.25, paper.table3_gains(252), outer_loop={"ky_p": 1.0})
    assert sys.output_labels == ["phi", "delta", "T_delta", "psi", "y_P"]
    assert sys.state_labels[:6] == ["phi", "delta", "phi_dot", "delta_dot", "psi", "y_P"]
    # without the outer loop, y_P has an eigenvalue at 0 in the augmented loop (no position feedback)
    eig = closed_loop_eigenvalues(BIKE, 4.25, paper.table3_gains(252), outer_loop={"ky_p": 0.0})
    assert abs(eig[0]) < 1e-9


def test_bad_input():
    with pytest.raises(ValueError, match="speed"):
        closed_loop(BIKE, float("nan"), paper.table3_gains(252))
    with pytest.raises(ValueError, match="kphi_q"):
        closed_loop(BIKE, 4.0, {"kphi_q": 1.0})
    with pytest.raises(TypeError, match="bicycle"):
        closed_loop(42, 4.0, paper.table3_gains(252))
    with pytest.raises(ValueError, match="unknown bicycle"):
        closed_loop("tandem", 4.0, paper.table3_gains(252))


def test_one_signature_for_the_loop_its_arrays_and_its_eigenvalues():
    import inspect

    sig = inspect.signature(closed_loop_matrices)
    assert list(inspect.signature(closed_loop).parameters) == list(sig.parameters)
    assert list(inspect.signature(closed_loop_eigenvalues).parameters) == list(sig.parameters)
    args = (BIKE, 4.25, paper.table3_gains(252), True, 0.02)
    kwargs = {"zeta": 0.5, "pade_order": 3, "outer_loop": {"ky_p": 0.1}}
    A, B, C, D = closed_loop_matrices(*args, **kwargs)
    sys = closed_loop(*args, **kwargs)
    assert_allclose(sys.A, A) and assert_allclose(sys.D, D)
    assert sys.nstates == A.shape[0] and sys.state_labels[-1] == "pade3"
    lam = np.linalg.eigvals(A)
    assert_allclose(np.sort_complex(closed_loop_eigenvalues(*args, **kwargs)), np.sort_complex(lam))
    with pytest.raises(TypeError, match="neuromuscular must be True or False"):
        closed_loop(BIKE, 4.25, paper.table3_gains(252), neuromuscular="no")
    with pytest.raises(TypeError, match="unexpected keyword"):
        closed_loop_eigenvalues(BIKE, 4.25, paper.table3_gains(252), neuromusclar=False)
    with pytest.raises(TypeError, match="speed must be a finite real number"):
        closed_loop_matrices(BIKE, "4.25", paper.table3_gains(252))


@pytest.mark.parametrize("func", [closed_loop_matrices, closed_loop, closed_loop_eigenvalues])
def test_old_argument_order_warns_and_gives_the_same_loop(func):
    """(bicycle, gains, speed) still works for one release: the same numbers, a DeprecationWarning
    naming the new order; the new order (bicycle, speed, gains) warns nothing."""
    gains, kwargs = paper.table3_gains(252), {"delay": 0.02, "outer_loop": {"ky_p": 0.1}}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = func(BIKE, 4.25, gains, True, **kwargs)
    with pytest.warns(DeprecationWarning, match=rf"{func.__name__}\(bicycle, speed, gains") as record:
        old = func(BIKE, gains, 4.25, True, **kwargs)
    assert [w.filename for w in record] == [__file__]  # once, pointing at the caller
    if func is closed_loop:
        assert old.state_labels == new.state_labels and old.output_labels == new.output_labels
        old, new = (old.A, old.B, old.C, old.D), (new.A, new.B, new.C, new.D)
    if func is closed_loop_eigenvalues:
        np.testing.assert_array_equal(old, new)
    else:
        for a, b in zip(old, new, strict=True):
            np.testing.assert_array_equal(a, b)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # by name, either order is the new one
        func(BIKE, gains=gains, speed=4.25)
