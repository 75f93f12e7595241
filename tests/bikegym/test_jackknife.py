"""The nonlinear bicycle near a jackknife: where the front contact constraint cannot be solved.

Where the front wheel rolls perpendicular to the line between the contacts (steer about 92 deg
upright, less when rolled), the constraint cannot be solved for the yaw, pitch and front wheel
rates. The kernels report a jackknife margin at every stage; ``simulate`` and ``derivatives``
refuse a state below ``JACKKNIFE_LIMIT`` with ``ConstraintError``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from bikegym.nonlinear import JACKKNIFE_LIMIT, ConstraintError, NonlinearBicycle, kernels, numba_available
from bikegym.nonlinear import _generated as g
from tests.helpers import random_batch_state

#: Singular steer [deg] of the benchmark bicycle at roll 0, 57 and 69 deg (positive steer).
BENCHMARK_SINGULAR = {0.0: 91.7696, 57.0: 89.0376, 69.0: 74.8289}


@pytest.fixture(scope="module")
def benchmark() -> NonlinearBicycle:
    return NonlinearBicycle.benchmark()


def _state(bike: NonlinearBicycle, phi: float, delta: float, speed: float = 2.0, delta_dot: float = 0.0):
    x = bike.upright(speed)
    x[0], x[1], x[3] = phi, delta, delta_dot
    return x


def _det_ad(bike: NonlinearBicycle, phi: float, delta: float) -> float:
    """The determinant of the constraint matrix's dependent columns (yaw, pitch, front wheel rates)."""
    A = np.array(g.constraint(bike.p, phi, bike.pitch(phi, delta), delta)).reshape(3, 6)
    return float(np.linalg.det(A[:, [0, 2, 5]]))


def singular_steer(bike: NonlinearBicycle, roll_deg: float) -> float:
    """The steer [rad] in (50, 100) deg where det Ad = 0 at roll ``roll_deg``."""
    phi = math.radians(roll_deg)
    return brentq(lambda d: _det_ad(bike, phi, d), math.radians(50), math.radians(100), xtol=1e-15)


def test_the_margin_is_the_determinant_normalised(benchmark):
    """det Ad = margin x |yaw column| x |front wheel column| x (pitch column's vertical entry); 1 upright."""
    assert benchmark.jackknife(benchmark.upright(4.0)) == pytest.approx(1.0, abs=1e-15)
    rng = np.random.default_rng(0)
    for phi, delta in rng.uniform([-1.2, -1.5], [1.2, 1.5], (20, 2)):
        A = np.array(g.constraint(benchmark.p, phi, benchmark.pitch(phi, delta), delta)).reshape(3, 6)
        assert abs(A[2, 0]) < 1e-15 and abs(A[2, 5]) < 1e-15  # yaw and wheel spin move it horizontally
        scale = np.hypot(A[0, 0], A[1, 0]) * np.hypot(A[0, 5], A[1, 5]) * A[2, 2]
        margin = benchmark.jackknife(_state(benchmark, phi, delta))
        assert np.linalg.det(A[:, [0, 2, 5]]) == pytest.approx(margin * scale, rel=1e-12, abs=1e-15)
        assert -1.0 <= margin <= 1.0


@pytest.mark.parametrize("roll_deg", sorted(BENCHMARK_SINGULAR))
def test_the_three_singular_configurations_are_refused(benchmark, roll_deg):
    """At the singular steer of roll 0, 57 and 69 deg (and from 3 deg before it, steering into it)."""
    delta = singular_steer(benchmark, roll_deg)
    assert math.degrees(delta) == pytest.approx(BENCHMARK_SINGULAR[roll_deg], abs=1e-4)
    phi = math.radians(roll_deg)
    assert abs(benchmark.jackknife(_state(benchmark, phi, delta))) < 1e-12
    for x in (_state(benchmark, phi, delta), _state(benchmark, phi, delta - math.radians(3), delta_dot=4.0)):
        for backend in ("numpy", "numba") if numba_available() else ("numpy",):
            with pytest.raises(
                ConstraintError, match=r"step 0: the front contact constraint is near singular"
            ):
                benchmark.simulate(x, np.zeros((5, 3)), mode="coast", backend=backend)
        with pytest.raises(ConstraintError, match="near singular"):
            benchmark.derivatives(x, mode="coast")


def test_the_audit_reproducer_stops_before_the_energy_blows_up(benchmark):
    """69 deg of roll, 69.7 deg of steer turning at 4 rad/s: refused at the first step (it used to
    integrate on, from 976 J to 366,724 J within five 5 ms steps, without an error)."""
    x = _state(benchmark, 1.2, 1.2162, delta_dot=4.0)
    assert benchmark.energy(x) == pytest.approx(976.377, abs=1e-3)
    with pytest.raises(
        ConstraintError, match=r"step 0: .*jackknife margin 0\.03.* phi = 1\.2 rad, delta = 1\.2162 rad"
    ):
        benchmark.simulate(x, np.zeros((5, 3)), dt=0.005, mode="coast")
    # from 1.0 rad of steer the ride gets to within the limit and stops there, the states before it sound
    x[1] = 1.0
    k = kernels("numpy")
    y, q5, energy = tuple(x), benchmark.pitch(x[0], x[1]), benchmark.energy(x)
    for _ in range(100):
        out = k.step(benchmark.p, False, 0.005, 1, *y, q5, 0.0, 0.0, 0.0)
        if not out[10] >= JACKKNIFE_LIMIT:
            break
        y, q5 = tuple(out[:8]), out[8]
    else:
        pytest.fail("the ride did not reach the jackknife limit")
    assert benchmark.energy(np.array(y)) == pytest.approx(energy, rel=1e-5)
    with pytest.raises(ConstraintError, match="near singular"):
        benchmark.simulate(x, np.zeros((100, 3)), dt=0.005, mode="coast")


def test_an_adaptive_integration_into_the_jackknife_stops_with_the_error(benchmark):
    """solve_ivp on derivatives (DOP853, rtol 1e-10) used to shrink its step without end; now it stops."""
    calls = [0]

    def f(_t, y):
        calls[0] += 1
        return benchmark.derivatives(y, mode="coast")

    for delta in (1.2162, 1.0):
        calls[0] = 0
        x = _state(benchmark, 1.2, delta, delta_dot=4.0)
        with pytest.raises(
            ConstraintError, match="derivatives: the front contact constraint is near singular"
        ):
            solve_ivp(f, (0.0, 0.5), x, method="DOP853", rtol=1e-10, atol=1e-12)
        assert calls[0] < 1000


def test_ordinary_rides_are_far_from_the_limit(benchmark):
    """Upright at 0.7 rad of steer (more than any controlled ride) the margin is 0.76, at 1.2 rad 0.37."""
    for delta, expected in ((0.35, 0.937), (0.7, 0.760), (1.2, 0.371)):
        assert benchmark.jackknife(_state(benchmark, 0.0, delta)) == pytest.approx(expected, abs=1e-3)
    assert JACKKNIFE_LIMIT == 0.1


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
@pytest.mark.parametrize("hold", [0, 1, 2])
def test_numba_equals_numpy_with_the_new_outputs(benchmark, hold):
    """Margin, drive torque and power of the batch step: compiled == NumPy (1e-12), every mode."""
    rng = np.random.default_rng(4)
    N = 16
    Y, Q, T, w = random_batch_state(benchmark, rng, N)
    om_set = Y[7].copy()
    Y2, Q2 = Y.copy(), Q.copy()
    zero = np.zeros(N)
    for _ in range(50):
        a = kernels("numba").step_batch_full(benchmark.p, hold, 0.005, 1, Y, Q, zero, T, w, om_set)
        b = kernels("numpy").step_batch_full(benchmark.p, hold, 0.005, 1, Y2, Q2, zero, T, w, om_set)
        for u, v in zip(a, b, strict=True):
            assert_allclose(u, v, rtol=1e-12, atol=1e-12)
    assert_allclose(Y, Y2, rtol=1e-12, atol=1e-12)
    # the float kernels (the single env's) give the same 13 outputs
    args = (benchmark.p, hold, 0.005, 1, *Y[:, 3], Q[3], 0.0, T[3], w[3], om_set[3])
    one, ref = kernels("numba").step(*args), kernels("numpy").step(*args)
    assert len(one) == len(ref) == 13
    assert_allclose(one, ref, rtol=1e-12, atol=1e-12)


# -- the envs -----------------------------------------------------------------------------------
def _bang_bang(i: int) -> float:
    """+-50 N m, switching every 20 control steps: it steers a 4.3 m/s bicycle into a jackknife."""
    return 50.0 if (i // 20) % 2 == 0 else -50.0


JACKKNIFE_RIDE = dict(
    model="nonlinear", speed=4.3, pulses=None, terminate_off_belt=False, max_roll=math.radians(80)
)


@pytest.mark.parametrize("roll_deg", sorted(BENCHMARK_SINGULAR))
def test_the_physics_layer_does_not_step_a_jackknifed_bicycle(roll_deg):
    """NonlinearSingle and NonlinearBatch at the three singular configurations: a fall, state kept.

    (Upright the singular steer, 91.8 deg, is beyond the env's 90 deg steer limit, which ends the
    ride first; at 57 and 69 deg of roll it is within it, and the jackknife check ends it.)
    """
    from bikegym.envs.physics import NonlinearBatch, NonlinearSingle

    bike = NonlinearBicycle.benchmark()
    delta = singular_steer(bike, roll_deg)
    x0 = [math.radians(roll_deg), delta, 0.0, 0.0, 0.0, 0.0]
    single = NonlinearSingle(bike, 0.005, math.radians(80))
    single.reset(2.0, x0)
    assert single.step(list(x0), 0.0, 0.0) == x0
    assert single.roll_for_end(x0) == math.inf and single.torque == 0.0
    assert single.singular == (delta < math.pi / 2)
    batch = NonlinearBatch(bike, 3, 0.005, math.radians(80))
    X = np.zeros((6, 3))
    X[:, 1] = x0  # sub-env 1 jackknifes, 0 and 2 ride upright
    batch.reset(np.arange(3), np.full(3, 2.0), X.T)
    out = batch.step(X, np.zeros(3), None)
    assert_allclose(out[:, 1], x0, rtol=0, atol=0)
    assert batch.singular.tolist() == [False, delta < math.pi / 2, False]
    assert batch.roll_for_end(out).tolist() == [0.0, math.inf, 0.0]
    batch.reset(np.array([1]), np.array([2.0]), np.zeros((1, 6)))
    assert not batch.singular.any()


def test_a_jackknife_ends_the_episode_as_a_fall():
    """Full steer torque back and forth at 4.3 m/s (max_roll 80 deg): the front wheel jackknifes at
    about 60 deg of roll; the episode ends, fallen, constraint_singular, the state before that step."""
    from gymnasium.vector import AutoresetMode

    from bikegym.envs import TreadmillEnv, TreadmillVectorEnv

    env = TreadmillEnv(**JACKKNIFE_RIDE)
    env.reset(seed=0)
    infos = []
    for i in range(400):
        _, _, terminated, truncated, info = env.step(np.array([_bang_bang(i)], np.float32))
        infos.append(info)
        if terminated:
            break
    assert terminated and not truncated
    assert info["fallen"] and info["constraint_singular"] and not infos[-2]["constraint_singular"]
    assert abs(info["phi"]) < math.radians(80) and abs(info["delta"]) < math.pi / 2  # not the other ends
    x = env.nonlinear.upright(4.3)
    x[:6] = env.state
    x[6] = 0.0  # (the forward position does not enter the margin)
    assert env.nonlinear.jackknife(x) >= JACKKNIFE_LIMIT  # the discarded step's start: still valid
    frozen = env.state
    env.step(np.zeros(1, np.float32))
    assert_allclose(env.state, frozen, rtol=0, atol=0)
    # the vector env: sub-env 1 takes that ride, 0 and 2 ride without torque, all as the single env
    vec = TreadmillVectorEnv(3, autoreset_mode=AutoresetMode.DISABLED, **JACKKNIFE_RIDE)
    vec.reset(seed=[5, 0, 7])
    for i in range(len(infos)):
        actions = np.array([[0.0], [_bang_bang(i)], [0.0]], np.float32)
        _, _, terminated, _, vinfo = vec.step(actions)
    assert terminated.tolist() == [False, True, False]
    assert vinfo["constraint_singular"].tolist() == [False, True, False]
    assert vinfo["fallen"].tolist() == [False, True, False]
    for key in ("phi", "delta", "T_rear", "P_rear", "v_rear"):
        assert vinfo[key][1] == pytest.approx(info[key], rel=1e-12, abs=1e-12), key
