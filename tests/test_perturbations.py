"""Seat-post force pulses: validation, sampling, and the documented random distribution."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy import stats

from bikegym.envs import TreadmillEnv, TreadmillVectorEnv
from bikegym.envs.dynamics import PHYSICS_DT
from bikegym.envs.perturbations import (
    NO_PULSE,
    PulseDistribution,
    PulseTrack,
    draw_pulse,
    draw_schedule,
    pulse_force,
    sample_pulse,
    sampled_force,
    validate_pulses,
)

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
        ([(1.0, 0.2)], "triple"),
        ([(1.0, 0.2, 100.0, 3.0)], "triple"),
        ([("a", 0.2, 100.0)], "numbers"),
        ([(1.0, 0.2, math.nan)], "finite"),
        ([(1.0, math.inf, 10.0)], "finite"),
        ([(-0.1, 0.2, 100.0)], "before the reset"),
        ([(1.0, 0.0, 100.0)], "positive duration"),
        ([(1.0, -0.2, 100.0)], "positive duration"),
        ([(1.0, 0.2, 100.0), (1.1, 0.2, 100.0)], "overlaps"),
        ([(2.0, 0.2, 100.0), (1.0, 0.2, 100.0)], "sorted"),
    ],
)
def test_malformed_pulse_lists_raise(pulses, message):
    with pytest.raises(ValueError, match=message):
        validate_pulses(pulses)


def test_valid_pulse_lists():
    assert validate_pulses([]).shape == (0, 3)
    touching = validate_pulses([(1.0, 0.2, 100.0), (1.2, 0.2, -100.0)])
    assert_array_equal(touching, [[1.0, 0.2, 100.0], [1.2, 0.2, -100.0]])
    assert validate_pulses(np.array([[0.0, 0.1, 3.0]])).shape == (1, 3)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"peak": (-1.0, 10.0)},
        {"peak": (10.0, 5.0)},
        {"duration": (0.0, 0.2)},
        {"duration": (0.2, math.nan)},
        {"interval": (0.1, 1.0)},  # shorter than the longest pulse
        {"interval": 5.0},
    ],
)
def test_bad_distribution_raises(kwargs):
    with pytest.raises(ValueError):
        PulseDistribution(**kwargs)


def test_env_rejects_a_pulse_duration_below_the_physics_step():
    with pytest.raises(ValueError, match="physics step"):
        TreadmillEnv(pulse_duration=(0.001, 0.2))


# -- the documented random distribution ----------------------------------------------------------
def _uniform_p(values, low, high):
    return stats.kstest(values, stats.uniform(loc=low, scale=high - low).cdf).pvalue


def test_default_pulses_follow_the_documented_distributions():
    """20000 pulses of the default distribution against the table in the module docstring."""
    dist = PulseDistribution()
    assert (dist.peak, dist.duration, dist.interval) == ((150.0, 280.0), (0.15, 0.25), (5.0, 10.0))
    rng = np.random.default_rng(20130101)
    pulses, start = [], 0.0
    for _ in range(20000):
        p = draw_pulse(rng, start, dist)
        pulses.append(p)
        start = p.start
    p = np.array(pulses)
    intervals = np.diff(np.concatenate([[0.0], p[:, 0]]))
    magnitude, sign = np.abs(p[:, 2]), np.sign(p[:, 2])
    assert intervals.min() >= 5.0 and intervals.max() <= 10.0
    assert p[:, 1].min() >= 0.15 and p[:, 1].max() <= 0.25
    assert magnitude.min() >= 150.0 and magnitude.max() <= 280.0
    assert _uniform_p(intervals, 5.0, 10.0) > ALPHA
    assert _uniform_p(p[:, 1], 0.15, 0.25) > ALPHA
    assert _uniform_p(magnitude, 150.0, 280.0) > ALPHA
    assert stats.binomtest(int((sign > 0).sum()), len(sign), 0.5).pvalue > ALPHA
    # sign independent of magnitude: the magnitudes of pushes and of pulls have one distribution
    assert stats.ks_2samp(magnitude[sign > 0], magnitude[sign < 0]).pvalue > ALPHA


def test_custom_ranges_are_respected():
    dist = PulseDistribution(peak=(10.0, 20.0), duration=(0.05, 0.1), interval=(1.0, 2.0))
    sched = draw_schedule(np.random.default_rng(1), 300.0, dist)
    gaps = np.diff(np.concatenate([[0.0], sched[:, 0]]))
    assert sched[:, 0].max() < 300.0 and len(sched) > 150
    assert _uniform_p(gaps, 1.0, 2.0) > ALPHA
    assert _uniform_p(sched[:, 1], 0.05, 0.1) > ALPHA
    assert _uniform_p(np.abs(sched[:, 2]), 10.0, 20.0) > ALPHA


def test_env_first_pulses_follow_the_distribution():
    """The env draws its pulses from np_random, the first one 5 s after the reset.

    Sampled with the batched env, whose sub-env i is the single env seeded 100 + i
    (tests/test_vector_env.py).
    """
    n = 2000
    envs = TreadmillVectorEnv(n, speed=7.0, dt=0.25, terminate_off_belt=False)
    envs.reset(seed=100)
    for _ in range(20):  # 5 s: the earliest start of a first pulse
        envs.step(np.zeros((n, 1)))
    assert all(len(envs.pulses(i)) == 0 for i in range(n))
    envs.step(np.zeros((n, 1)))
    first = np.array([envs.pulses(i)[0] for i in range(n)])
    assert _uniform_p(first[:, 0], 5.0, 10.0) > ALPHA
    assert _uniform_p(first[:, 1], 0.15, 0.25) > ALPHA
    assert _uniform_p(np.abs(first[:, 2]), 150.0, 280.0) > ALPHA
    assert stats.binomtest(int((first[:, 2] > 0).sum()), len(first), 0.5).pvalue > ALPHA
    single = TreadmillEnv(speed=7.0, dt=0.25, terminate_off_belt=False)
    single.reset(seed=100 + 17)
    for _ in range(21):
        single.step(np.zeros(1))
    assert_array_equal(single.pulses, envs.pulses(17))


def test_env_applies_its_drawn_pulses_over_a_long_run():
    """A self-stable bicycle (7 m/s) free of the belt edges meets a pulse every 5-10 s."""
    env = TreadmillEnv(speed=7.0, terminate_off_belt=False, dt=0.05, record=True)
    env.reset(seed=3)
    for _ in range(int(400 / env.dt)):
        _, _, terminated, _, _ = env.step(np.zeros(1))
        assert not terminated
    log = env.run_log()
    pulses = np.array(log.metadata["pulses"])
    assert len(pulses) >= 40
    gaps = np.diff(np.concatenate([[0.0], pulses[:, 0]]))
    assert gaps.min() >= 5.0 and gaps.max() <= 10.0
    assert_array_equal(log["w"], sampled_force(pulses, len(log), H))
