"""Seat-post force pulses: validation, sampling, and the documented random distribution."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy import stats
from scipy.integrate import quad
from scipy.optimize import brentq, minimize_scalar

from bikegym.data import run105
from bikegym.envs import TreadmillEnv, TreadmillVectorEnv
from bikegym.envs.dynamics import PHYSICS_DT
from bikegym.envs.perturbations import (
    MAX_START,
    MEASURED_SHAPE,
    NO_PULSE,
    SHAPE_AREA,
    SHAPE_WIDTH,
    SHAPES,
    Pulse,
    PulseDistribution,
    PulseTrack,
    draw_pulse,
    draw_schedule,
    pulse_force,
    pulse_steps,
    sample_pulse,
    sampled_force,
    shape_values,
    validate_pulses,
)
from bikegym.envs.pulse_fit import extract_pulses, fit_measured_shape, pulse_statistics

H = PHYSICS_DT
# Significance for the distribution tests. Seeds are fixed, so each test is deterministic; a
# p-value below ALPHA would mean the draws do not follow the documented distribution.
ALPHA = 1e-3


# -- sampling -----------------------------------------------------------------------------------
def test_sample_pulse_is_the_half_sine_at_step_midpoints():
    start, duration, peak = 1.2345, 0.2, -250.0
    k0, values = sample_pulse(start, duration, peak, H)
    k = k0 + np.arange(len(values))
    tm = (k + 0.5) * H
    assert tm[0] >= start > tm[0] - H  # first midpoint inside the pulse, the one before outside
    assert tm[-1] < start + duration <= tm[-1] + H
    assert_allclose(values, peak * np.sin(np.pi * (tm - start) / duration), rtol=0, atol=1e-12)
    assert len(values) == 40
    # the held force carries the pulse's impulse 2 peak duration / pi to second order in h
    assert_allclose(values.sum() * H, 2 * peak * duration / np.pi, rtol=(np.pi * H / duration) ** 2 / 12)


def test_sampled_force_matches_pulse_force_at_midpoints():
    pulses = [(0.3, 0.15, 200.0), (1.0, 0.25, -280.0), (2.0, 0.2, 150.0)]
    n = 500
    w = sampled_force(pulses, n, H)
    assert_array_equal(w, pulse_force((np.arange(n) + 0.5) * H, pulses))
    assert np.count_nonzero(w) == 30 + 50 + 40


def test_pulse_shorter_than_a_step_may_have_no_sample():
    k0, values = sample_pulse(0.0101, 0.001, 100.0, H)  # [0.0101, 0.0111) holds no midpoint
    assert k0 == NO_PULSE and len(values) == 0
    k0, values = sample_pulse(0.012, 0.001, 100.0, H)  # holds the midpoint 0.0125 of step 2
    assert k0 == 2 and len(values) == 1


def test_pulse_track_walks_a_fixed_schedule_and_skips_empty_pulses():
    rng = np.random.default_rng(0)
    track = PulseTrack(validate_pulses([(0.0101, 0.001, 1.0), (0.1, 0.02, 5.0)]), H)
    assert (track.k0, track.k_end) == (20, 24)  # loaded at once, the empty first pulse skipped
    assert_array_equal(track.values, sample_pulse(0.1, 0.02, 5.0, H)[1])
    track.advance(rng)
    assert track.k0 == track.k_end == NO_PULSE
    assert len(track.pulses) == 2
    assert rng.bit_generator.state == np.random.default_rng(0).bit_generator.state  # no draws


# -- validation -----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("pulses", "message"),
    [
        ("random", "sequence of"),
        (5.0, "sequence of"),
        ({"start": 1.0}, "sequence of"),
        ([(1.0, 0.2)], "triple"),
        ([(1.0, 0.2, 100.0, 1, 5.0)], "triple"),
        ([(1.0, 0.2, 100.0, 3.0)], "shape"),
        ([(1.0, 0.2, 100.0, "square")], "shape"),
        ([("a", 0.2, 100.0)], "numbers"),
        ([(1.0, 0.2, math.nan)], "finite"),
        ([(1.0, math.inf, 10.0)], "finite"),
        ([(-0.1, 0.2, 100.0)], "before the reset"),
        ([(1.0, 0.0, 100.0)], "positive duration"),
        ([(1.0, -0.2, 100.0)], "positive duration"),
        ([(1.0, 1e9, 100.0)], "1000000000.0 s, longer than the longest"),
        ([(1.0, 0.2, 100.0), (1.1, 0.2, 100.0)], "overlaps"),
        ([(2.0, 0.2, 100.0), (1.0, 0.2, 100.0)], "sorted"),
        ([{"start": 1.0, "duration": 0.2, "impulse": 0.0}], "non-zero impulse .* got 0.0"),
        ([{"start": 1.0, "duration": -0.2, "impulse": 20.0}], "positive duration_s, got -0.2"),
        ([{"start": 1.0, "duration": 0.2, "impulse": 20.0, "peak": 100.0}], "exactly one of"),
        ([{"start": 1.0, "impulse": 20.0}], "exactly one of"),
        ([{"start": 1.0, "duration": 0.2, "peak": 9.0, "colour": 1}], "colour"),
        ([{"start": 1.0, "duration": 0.2, "impulse": "big"}], "numbers"),
    ],
)
def test_malformed_pulse_lists_raise(pulses, message):
    with pytest.raises(ValueError, match=message):
        validate_pulses(pulses)


def test_valid_pulse_lists():
    assert validate_pulses([]).shape == (0, 4)
    touching = validate_pulses([(1.0, 0.2, 100.0), (1.2, 0.2, -100.0)])
    assert_array_equal(touching, [[1.0, 0.2, 100.0, 0], [1.2, 0.2, -100.0, 0]])  # triples: half sines
    assert validate_pulses(np.array([[0.0, 0.1, 3.0]])).shape == (1, 4)
    rows = validate_pulses([(0.0, 0.3, 200.0, "measured"), {"start": 1.0, "duration": 0.3, "impulse": -20.0}])
    assert_array_equal(rows[0], [0.0, 0.3, 200.0, 1])
    assert_allclose(rows[1], [1.0, 0.3, -20.0 / (0.3 * 2 / np.pi), 0], rtol=1e-15)


def test_a_pulse_given_by_its_impulse_carries_it():
    for shape in SHAPES:
        p = Pulse.from_impulse(2.0, 0.3, -20.0, shape)
        assert p.shape == SHAPES.index(shape) and p.peak < 0
        assert_allclose(p.impulse, -20.0, rtol=1e-14)
        _, values = sample_pulse(p.start, p.duration, p.peak, H, p.shape)
        assert_allclose(values.sum() * H, -20.0, rtol=5e-3)  # the held samples, midpoint rule
        # the continuous shape's integral (quadrature, not the grid that computed SHAPE_AREA)
        integral = quad(
            lambda t, p=p: pulse_force(np.array([t]), [p])[0], 2.0, 2.3, points=[2.045], limit=200
        )
        assert_allclose(integral[0], -20.0, rtol=1e-6)
    # the dict form of a schedule gives the same pulse
    row = validate_pulses([{"start": 2.0, "duration": 0.3, "impulse": -20.0, "shape": "measured"}])[0]
    assert_array_equal(row, Pulse.from_impulse(2.0, 0.3, -20.0, "measured"))


def test_measured_shape_constants():
    """Peak 1, area and 5 % width of the measured shape, independently of the grid in the module."""
    g = lambda s: shape_values(np.array([s]))[0][0]  # noqa: E731
    top = minimize_scalar(lambda s: -g(s), bounds=(0.1, 0.2), method="bounded", options={"xatol": 1e-10})
    assert_allclose(-top.fun, 1.0, atol=1e-8)
    assert_allclose(quad(g, 0, 1, points=[MEASURED_SHAPE["m"]], limit=200)[0], SHAPE_AREA[1], rtol=1e-6)
    s1 = brentq(lambda s: g(s) - 0.05, 1e-9, 0.1)
    s2 = brentq(lambda s: g(s) - 0.05, 0.5, 1 - 1e-12)
    assert_allclose(s2 - s1, SHAPE_WIDTH[1], atol=2e-5)
    assert_allclose(SHAPE_WIDTH[0], 1 - 2 * np.arcsin(0.05) / np.pi, rtol=1e-15)


def test_a_pulse_starting_at_1e25_s_never_begins_and_does_not_hang_reset():
    assert pulse_steps(1e25, 0.2, H) == (NO_PULSE, NO_PULSE)
    assert pulse_steps(MAX_START * 0.999, 0.2, H)[0] < NO_PULSE
    env = TreadmillEnv(pulses=[(1e25, 0.2, 200.0)], record=True)
    env.reset(seed=0)  # returned at once (it looped one step at a time before)
    env.step(np.zeros(1))
    assert env.pulses.shape == (1, 4) and not np.any(env.run_log()["w"])
    envs = TreadmillVectorEnv(2, pulses=[(1.0, 0.2, 100.0), (1e25, 0.2, 200.0)])
    envs.reset(seed=0)
    envs.step(np.zeros((2, 1)))


def test_a_1e9_s_pulse_or_pulse_width_is_an_error_naming_it():
    with pytest.raises(ValueError, match="1000000000.0 s, longer than the longest pulse 10.0 s"):
        TreadmillEnv(pulses=[(1.0, 1e9, 100.0)])
    with pytest.raises(ValueError, match="1000000000.0 s, longer than the longest"):
        TreadmillEnv(pulses=None).reset(options={"pulses": [(1.0, 1e9, 100.0)]})
    with pytest.raises(ValueError, match="pulse width high 1000000000.0 s"):
        TreadmillVectorEnv(2, pulse_width=(0.21, 1e9), pulse_interval=(5e9, 6e9), pulse_peak=None)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"peak": (-1.0, 10.0)}, "peak"),
        ({"peak": (10.0, 5.0)}, "peak"),
        ({"width": (0.0, 0.2)}, r"pulse width must be finite .* got \(0.0, 0.2\)"),
        ({"width": (-0.1, 0.2)}, r"pulse width .* got \(-0.1, 0.2\)"),
        ({"width": (0.2, math.nan)}, "pulse width"),
        ({"impulse": (0.0, 18.0, 24.0)}, r"pulse impulse .* got \(0.0, 18.0, 24.0\)"),
        ({"impulse": (-16.0, 18.0, 24.0)}, "pulse impulse"),
        ({"impulse": (16.0, 25.0, 24.0)}, "pulse impulse"),
        ({"impulse": (16.0, 24.0)}, "3 numbers"),
        ({"interval": (0.1, 1.0)}, "interval low"),  # shorter than the longest pulse
        ({"interval": 5.0}, "interval"),
        ({"shape": "square"}, "shape"),
        ({"shape": "half_sine"}, "peak at 84.43-176.7 N"),  # the default peak range: set peak=None
    ],
)
def test_bad_distribution_raises(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PulseDistribution(**kwargs)


def test_env_rejects_a_pulse_width_below_the_physics_step():
    with pytest.raises(ValueError, match="physics step"):
        TreadmillEnv(pulse_width=(0.001, 0.2), pulse_peak=None)


# -- the documented random distribution ----------------------------------------------------------
def _uniform_p(values, low, high):
    return stats.kstest(values, stats.uniform(loc=low, scale=high - low).cdf).pvalue


def _triangular_p(values, low, mode, high):
    c = (mode - low) / (high - low)
    return stats.kstest(values, stats.triang(c, loc=low, scale=high - low).cdf).pvalue


def _draw(dist, n, seed):
    rng = np.random.default_rng(seed)
    pulses, start = [], 0.0
    for _ in range(n):
        p = draw_pulse(rng, start, dist)
        pulses.append(p)
        start = p.start
    return pulses


def test_default_pulses_reproduce_run_105():
    """20000 default pulses: run 105's ranges of impulse, width, peak and interval, and its mean impulse."""
    dist = PulseDistribution()
    # the documented defaults (docs/environment.md, "Perturbations": the table of the default pulses)
    assert (dist.impulse, dist.width, dist.peak, dist.interval, dist.shape) == (
        (16.1, 18.1, 24.4), (0.21, 0.29), (160.0, 275.0), (5.7, 10.3), "measured"
    )  # fmt: skip
    pulses = _draw(dist, 20000, 20130101)
    p = np.array(pulses)
    impulse = np.array([abs(q.impulse) for q in pulses])
    width = p[:, 1] * SHAPE_WIDTH[1]
    intervals = np.diff(np.concatenate([[0.0], p[:, 0]]))
    magnitude, sign = np.abs(p[:, 2]), np.sign(p[:, 2])
    assert np.all(p[:, 3] == 1)
    # run 105 (bikegym/data/riderid/README.md): 16.1-24.4 N s, mean 19.5 N s
    assert impulse.min() >= 16.1 and impulse.max() <= 24.4
    assert dist.impulse_mean == pytest.approx((16.1 + 18.1 + 24.4) / 3, rel=1e-15)  # 19.53 N s, triangular
    assert abs(impulse.mean() - dist.impulse_mean) < 0.05  # its standard error is 0.013
    assert _triangular_p(impulse, 16.1, 18.1, 24.4) > ALPHA
    assert width.min() >= 0.21 and width.max() <= 0.29
    assert magnitude.min() >= 160.0 and magnitude.max() <= 275.0
    assert_allclose(magnitude, dist.peak_factor * impulse / width, rtol=1e-12)
    assert intervals.min() >= 5.7 and intervals.max() <= 10.3
    assert _uniform_p(intervals, 5.7, 10.3) > ALPHA
    assert stats.binomtest(int((sign > 0).sum()), len(sign), 0.5).pvalue > ALPHA
    # sign independent of magnitude: the magnitudes of pushes and of pulls have one distribution
    assert stats.ks_2samp(magnitude[sign > 0], magnitude[sign < 0]).pvalue > ALPHA
    # the width is uniform in the window that the peak range leaves for the impulse
    k = dist.peak_factor
    lo, hi = np.maximum(0.21, k * impulse / 275.0), np.minimum(0.29, k * impulse / 160.0)
    assert _uniform_p((width - lo) / (hi - lo), 0.0, 1.0) > ALPHA


def test_the_sampled_default_pulses_measure_like_run_105():
    """Measured by the one routine that measures run 105: in its ranges (widths to a sample)."""
    env = TreadmillEnv(speed=7.0, terminate_off_belt=False, dt=0.05, record=True)
    env.reset(seed=5)
    for _ in range(int(300 / env.dt)):
        env.step(np.zeros(1))
    log = env.run_log()
    found = extract_pulses(log["t"], log["w"])
    assert len(found) == len([q for q in env.pulses if q[0] + q[1] <= log["t"][-1]]) >= 30
    st = pulse_statistics(found)
    assert 16.1 * 0.995 <= st["impulse"][0] and st["impulse"][2] <= 24.4 * 1.005
    assert 0.21 - H <= st["width"][0] and st["width"][2] <= 0.29 + H
    assert 160.0 * 0.95 <= st["peak"][0] and st["peak"][2] <= 275.0  # sampled below the spike's top
    assert 5.7 - H <= st["interval"][0] and st["interval"][2] <= 10.3 + H


def test_run_105_pulses_and_the_shape_fit():
    """The shipped run 105: the README's figures, and the least-squares fit gives MEASURED_SHAPE.

    The (min, mean, max) statistics are ``pulse_statistics(extract_pulses(...))`` of
    ``bikegym/data/riderid/run105.csv``, as bikegym/data/riderid/README.md ("Measured on it") and
    docs/environment.md ("Env beside run 105") quote them (there rounded to 3 digits).
    """
    run = run105()
    found = extract_pulses(run["t"], run["w"])
    st = pulse_statistics(found)
    assert len(found) == 8
    assert_allclose(st["impulse"], (16.09, 19.53, 24.40), atol=0.01)
    assert_allclose(st["width"], (0.21, 0.2356, 0.285), atol=1e-4)
    assert_allclose(st["peak"], (162.2, 215.4, 273.3), atol=0.1)
    assert_allclose([st["interval"][0], st["interval"][2]], (5.67, 10.32), atol=1e-9)
    fit = fit_measured_shape(run["t"], run["w"])
    for name, value in MEASURED_SHAPE.items():
        assert_allclose(fit.params[name], value, rtol=1e-3, err_msg=name)  # the constants: 4 digits
    # the residual documented in bikegym/envs/perturbations.py and docs/environment.md
    assert_allclose([fit.rms, fit.max_abs, fit.rms_data], [9.44, 37.7, 91.3], atol=0.05)
    # each fitted pulse carries its measured impulse to 4 %: the fit is not a shape of other pulses
    assert_allclose(fit.pulses[:, 2], [abs(p.impulse) for p in found], rtol=0.04)


def test_custom_ranges_are_respected():
    dist = PulseDistribution(
        impulse=(1.0, 1.2, 2.0), width=(0.05, 0.1), peak=None, interval=(1.0, 2.0), shape=0
    )
    sched = draw_schedule(np.random.default_rng(1), 300.0, dist)
    gaps = np.diff(np.concatenate([[0.0], sched[:, 0]]))
    assert sched[:, 0].max() < 300.0 and len(sched) > 150
    assert np.all(sched[:, 3] == 0)
    assert _uniform_p(gaps, 1.0, 2.0) > ALPHA
    assert _uniform_p(sched[:, 1] * SHAPE_WIDTH[0], 0.05, 0.1) > ALPHA
    impulse = np.abs(sched[:, 2]) * sched[:, 1] * SHAPE_AREA[0]
    assert _triangular_p(impulse, 1.0, 1.2, 2.0) > ALPHA


def test_env_first_pulses_follow_the_distribution():
    """The env draws its pulses from np_random, the first one 5.7 s after the reset.

    Sampled with the batched env, whose sub-env i is the single env seeded 100 + i
    (tests/bikegym/test_vector_env.py).
    """
    n = 2000
    envs = TreadmillVectorEnv(n, speed=7.0, dt=0.25, terminate_off_belt=False)
    envs.reset(seed=100)
    for _ in range(22):  # 5.5 s: before the earliest start of a first pulse, 5.7 s
        envs.step(np.zeros((n, 1)))
    assert all(len(envs.pulses(i)) == 0 for i in range(n))
    envs.step(np.zeros((n, 1)))
    first = np.array([envs.pulses(i)[0] for i in range(n)])
    assert _uniform_p(first[:, 0], 5.7, 10.3) > ALPHA
    impulse = np.abs(first[:, 2]) * first[:, 1] * SHAPE_AREA[1]
    assert _triangular_p(impulse, 16.1, 18.1, 24.4) > ALPHA
    assert stats.binomtest(int((first[:, 2] > 0).sum()), len(first), 0.5).pvalue > ALPHA
    single = TreadmillEnv(speed=7.0, dt=0.25, terminate_off_belt=False)
    single.reset(seed=100 + 17)
    for _ in range(23):
        single.step(np.zeros(1))
    assert_array_equal(single.pulses, envs.pulses(17))


def test_env_applies_its_drawn_pulses_over_a_long_run():
    """A self-stable bicycle (7 m/s) free of the belt edges meets a pulse every 5.7-10.3 s."""
    env = TreadmillEnv(speed=7.0, terminate_off_belt=False, dt=0.05, record=True)
    env.reset(seed=3)
    for _ in range(int(400 / env.dt)):
        _, _, terminated, _, _ = env.step(np.zeros(1))
        assert not terminated
    log = env.run_log()
    pulses = np.array(log.metadata["pulses"])
    assert len(pulses) >= 38 and pulses.shape[1] == 4
    gaps = np.diff(np.concatenate([[0.0], pulses[:, 0]]))
    assert gaps.min() >= 5.7 and gaps.max() <= 10.3
    assert_array_equal(log["w"], sampled_force(pulses, len(log), H))


def test_fixed_schedules_of_every_form_reach_both_envs_alike():
    sched = [
        (0.1, 0.2, 150.0),
        (0.4, 0.3, -230.0, "measured"),
        {"start": 0.8, "duration": 0.25, "impulse": 18.0},
    ]
    env = TreadmillEnv(pulses=sched, record=True, terminate_off_belt=False)
    env.reset(seed=0)
    for _ in range(240):
        env.step(np.zeros(1))
    log = env.run_log()
    assert_array_equal(log["w"], sampled_force(sched, len(log), H))
    assert_allclose(log["w"][80:140].min(), -230.0, rtol=0.05)  # the measured spike, sampled
    envs = TreadmillVectorEnv(2, pulses=sched, terminate_off_belt=False)
    envs.reset(seed=[0, 1])
    ws = []
    for _ in range(240):
        _, _, _, _, info = envs.step(np.zeros((2, 1)))
        ws.append(info["w"][0])
    assert_array_equal(np.array(ws), log["w"])


def test_pulses_command_prints_both_sides(capsys):
    from riders.cli.pulses import main

    assert main(["--episodes", "2", "--duration", "30", "--seed", "4"]) == 0
    out = capsys.readouterr().out
    lines = {line.split("[")[0].strip(): line for line in out.splitlines()}
    assert "run 105 (8 pulses)" in out
    impulse = [float(x) for x in lines["impulse"].split("]")[1].split()]
    assert_allclose(impulse[:3], (16.1, 19.5, 24.4), atol=0.05)  # run 105 (bikegym/data/riderid/README.md)
    assert 16.0 <= impulse[3] <= impulse[4] <= impulse[5] <= 24.5  # the env's
    assert main(["--duration", "-1"]) == 2
    assert "duration must be a positive" in capsys.readouterr().err
