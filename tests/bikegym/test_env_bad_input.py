"""Bad input to the treadmill envs, and what a failed reset or step leaves behind.

Found by a fuzz campaign (``tests/fuzz/fuzz_bad_input.py``): a reset that failed half-way left
the env on the old clock with the new episode's speed, a step that failed half-way left rows in
the log that the next step wrote again, pulse arguments were checked only with
``pulses="random"``, strings and bools were taken as numbers, and huge numbers overflowed.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import bikegym  # noqa: F401  (registers the env)
from bikegym.checks import NotANumberError
from bikegym.envs import TreadmillEnv, TreadmillVectorEnv
from bikegym.envs.perturbations import MAX_PULSE_PEAK, PulseDistribution, validate_pulses
from bikegym.nonlinear import ConstraintError

ZERO = np.zeros(1, dtype=np.float32)
#: The fuzz campaign's reset: seed 10 draws a roll of 82 deg, where the wheels cannot both touch.
HALF_RESET = dict(model="nonlinear", initial_noise=math.pi / 2, max_roll=math.radians(80))


def _fail_on_call(obj, name, n, error=ConstraintError):
    """Make ``obj.name`` raise ``error`` on its ``n``-th call (1-based), as the model does out of range."""
    inner = getattr(obj, name)
    calls = [0]

    def wrapped(*args, **kwargs):
        calls[0] += 1
        if calls[0] == n:
            raise error(f"{name} failed (test)")
        return inner(*args, **kwargs)

    setattr(obj, name, wrapped)


# -- 1. a failed reset leaves the env as it was ----------------------------------------------------
def _episode(env, steps=30):
    out = []
    for _ in range(steps):
        obs, reward, *_ = env.step(ZERO)
        out.append((obs.copy(), reward))
    return out


@pytest.mark.parametrize("how", ["drawn start", "forced"])
def test_a_failed_nonlinear_reset_leaves_the_episode_as_it_was(how):
    env = TreadmillEnv(record=True, **HALF_RESET)
    env.reset(seed=3)
    _episode(env, 20)
    before = (env.t, env.state.copy(), env.v, len(env.run_log()), env.np_random.bit_generator.state)
    if how == "forced":
        _fail_on_call(env._nl, "reset", 1)
        seed = 4
    else:
        seed = 10
    try:
        env.reset(seed=seed)
    except ConstraintError:
        pass
    else:
        pytest.skip("the nonlinear model accepts this start now")
    assert env.t == before[0] and np.array_equal(env.state, before[1]) and env.v == before[2]
    assert env.np_random.bit_generator.state == before[4]
    # the episode goes on as if the failed reset had not been called
    twin = TreadmillEnv(record=True, **HALF_RESET)
    twin.reset(seed=3)
    _episode(twin, 20)
    a, b = _episode(env, 10), _episode(twin, 10)
    assert all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(a, b, strict=True))
    log = env.run_log()
    assert len(log) == before[3] + 10 and log.metadata["seed"] == 3
    assert np.all(np.diff(log["t"]) > 0)


def test_a_failed_first_reset_leaves_a_fresh_env_asking_for_a_reset():
    # (Gymnasium's passive env checker, which gym.make adds, cannot take a failed first reset:
    # it has no reset data to compare the first step's with, and raises a TypeError of its own.)
    env = gym.make("bikegym/Treadmill-v0", disable_env_checker=True, **HALF_RESET)
    _fail_on_call(env.unwrapped._nl, "reset", 1)
    with pytest.raises(ConstraintError):
        env.reset(seed=10)
    with pytest.raises((RuntimeError, gym.error.ResetNeeded), match="reset"):
        env.step(ZERO)
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(ZERO)
    env.reset(seed=0)  # and a later reset works
    env.step(ZERO)


def test_a_failed_reset_without_a_seed_does_not_advance_the_generator():
    env = TreadmillEnv(**HALF_RESET)
    env.reset(seed=5)
    twin = TreadmillEnv(**HALF_RESET)
    twin.reset(seed=5)
    _fail_on_call(env._nl, "reset", 1)
    with pytest.raises(ConstraintError):
        env.reset()
    obs, _ = env.reset()
    obs_twin, _ = twin.reset()
    assert np.array_equal(obs, obs_twin) and env._episode == twin._episode


def test_a_failed_vector_reset_leaves_the_env_unusable_until_a_full_reset():
    envs = TreadmillVectorEnv(3, **HALF_RESET)
    envs.reset(seed=0)
    _fail_on_call(envs._nl, "reset", 1)
    with pytest.raises(ConstraintError):
        envs.reset(seed=10)
    with pytest.raises(RuntimeError, match=r"reset failed half-way.*call reset\(\)"):
        envs.step(np.zeros((3, 1), np.float32))
    with pytest.raises(ValueError, match="reset every sub-env"):
        envs.reset(options={"reset_mask": np.array([True, False, False])})
    envs.reset(seed=0)
    envs.step(np.zeros((3, 1), np.float32))


def test_the_fuzz_campaigns_vector_reset():
    envs = gym.make_vec(
        "bikegym/Treadmill-v0", num_envs=3, vectorization_mode="vector_entry_point", **HALF_RESET
    )
    try:
        envs.reset(seed=10)
    except ConstraintError:
        with pytest.raises(RuntimeError, match="call reset"):
            envs.step(np.zeros((3, 1), np.float32))
    else:
        envs.step(np.zeros((3, 1), np.float32))  # the model accepts the start now: no half-reset either


# -- 2. a step that fails mid-way keeps the log valid ------------------------------------------------
def test_a_constraint_error_mid_step_keeps_the_log_valid_and_ends_the_episode():
    env = TreadmillEnv(record=True, model="nonlinear", dt=0.05, pulses=None)
    env.reset(seed=0)
    env.step(ZERO)
    _fail_on_call(env._nl, "step", 4)  # the 4th physics step of the next control step
    with pytest.raises(ConstraintError):
        env.step(ZERO)
    log = env.run_log()
    assert len(log) == 10 + 3 and np.all(np.diff(log["t"]) > 0)
    assert env.t == pytest.approx(13 * 0.005) and "ConstraintError" in log.metadata["error"]
    with pytest.raises(RuntimeError, match=r"ended with an error .*call reset\(\)"):
        env.step(ZERO)
    assert len(env.run_log()) == 13  # unchanged
    env.reset(seed=1)
    env.step(ZERO)
    assert len(env.run_log()) == 10 and "error" not in env.run_log().metadata


def test_the_fuzz_campaigns_large_pulse_mid_step():
    """A 100 kN pulse (the largest allowed) throws the nonlinear bicycle beyond its valid range."""
    env = TreadmillEnv(record=True, model="nonlinear", max_roll=math.radians(80), pulses=[(0.02, 0.05, 1e5)])
    env.reset(seed=0)
    for _ in range(400):
        try:
            _, _, terminated, _, _ = env.step(ZERO)
        except ConstraintError:
            break
        if terminated:
            break
    log = env.run_log()  # valid whatever happened
    assert np.all(np.diff(log["t"]) > 0) and len(log) == round(env.t / 0.005)


def test_a_failed_vector_step_leaves_the_env_unusable_until_a_full_reset():
    envs = TreadmillVectorEnv(2, model="nonlinear", dt=0.05, pulses=None)
    envs.reset(seed=0)
    _fail_on_call(envs._nl, "step", 3)
    with pytest.raises(ConstraintError):
        envs.step(np.zeros((2, 1), np.float32))
    with pytest.raises(RuntimeError, match="step failed half-way"):
        envs.step(np.zeros((2, 1), np.float32))
    envs.reset(seed=0)
    envs.step(np.zeros((2, 1), np.float32))


# -- 3. every pulse argument is checked, and no string or bool is a number ----------------------------
@pytest.mark.parametrize("pulses", [None, "random", [(1.0, 0.2, 100.0)]])
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"pulse_shape": "foo"}, "pulse shape"),
        ({"pulse_width": (-1, 1)}, "pulse width"),
        ({"pulse_width": (0.001, 0.2)}, "physics step"),
        ({"pulse_impulse": (1.0, 2.0)}, "pulse impulse"),
        ({"pulse_impulse": ("16", "18", "24")}, "pulse impulse"),
        ({"pulse_impulse": (True, 18.0, 24.0)}, "pulse impulse"),
        ({"pulse_peak": (100.0, "200")}, "pulse peak"),
        ({"pulse_peak": "wide"}, "pulse peak"),
        ({"pulse_interval": (True, 10.0)}, "pulse interval"),
        ({"pulse_interval": None}, "pulse interval"),
        ({"pulse_width": (0.2, 1e9)}, "longest pulse"),
        ({"pulse_peak": (100.0, 1e9)}, "at most 100000 N"),
        ({"pulse_impulse": (1.0, 2.0, 1e300)}, "pulse impulse"),
    ],
)
def test_every_pulse_argument_is_checked_whatever_pulses_is(pulses, kwargs, message):
    with pytest.raises(ValueError, match=message):
        TreadmillEnv(pulses=pulses, **kwargs)
    with pytest.raises(ValueError, match=message):
        TreadmillVectorEnv(2, pulses=pulses, **kwargs)


def test_arguments_that_only_clash_for_random_pulses_are_fine_without_them():
    # the half sine with the measured shape's peak range leaves no width: only random pulses use both
    TreadmillEnv(pulses=None, pulse_shape="half_sine")
    TreadmillEnv(pulses=[(1.0, 0.2, 100.0)], pulse_shape="half_sine")
    with pytest.raises(ValueError, match="leaves no width"):
        TreadmillEnv(pulse_shape="half_sine")


@pytest.mark.parametrize(
    "pulse",
    [(True, 0.2, 100.0), (1.0, "0.2", 100.0), (1.0, 0.2, "100"), (1.0, 0.2, np.True_),
     {"start": 1.0, "duration": 0.2, "impulse": "20"}, {"start": False, "duration": 0.2, "peak": 100.0}],
)  # fmt: skip
def test_a_string_or_bool_in_a_pulse_is_not_a_number(pulse):
    with pytest.raises(NotANumberError, match="real number"):
        validate_pulses([pulse])
    with pytest.raises(ValueError, match="real number"):
        TreadmillEnv(pulses=[pulse])
    env = TreadmillEnv()
    with pytest.raises(ValueError, match="real number"):
        env.reset(options={"pulses": [pulse]})


@pytest.mark.parametrize(
    "kwargs",
    [
        {"speed": "4.3"}, {"speed": True}, {"speed": ("2", 7.0)}, {"dt": "0.01"}, {"belt_width": True},
        {"max_torque": "50"}, {"max_roll": np.True_}, {"initial_noise": "0.1"}, {"obs_noise": True},
        {"obs_noise": "0.1"}, {"alive_reward": "1"}, {"effort_reward": False}, {"terminate_off_belt": 1},
        {"terminate_off_belt": "no"},
    ],
)  # fmt: skip
def test_a_string_or_bool_is_no_env_number(kwargs):
    with pytest.raises((TypeError, ValueError)):
        TreadmillEnv(**kwargs)
    with pytest.raises((TypeError, ValueError)):
        TreadmillVectorEnv(2, **kwargs)


# -- 4. what could overflow is bounded ------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"pulses": [(0, 0.2, 1e200)]}, "largest peak 100000 N"),
        ({"pulses": [{"start": 0, "duration": 0.01, "impulse": 1e5}]}, "largest peak"),
        ({"max_torque": 1e308}, r"max_torque must be at most 100000 N m"),
        ({"speed": 10**400}, "speed must be a positive finite number"),
        ({"speed": (1.0, 10**400)}, "speed high"),
        ({"speed": 1e300}, "at most 1000 m/s"),
        ({"obs_noise": 1e300}, "obs_noise must be at most"),
        ({"alive_reward": 1e300}, "alive_reward must be between"),
        ({"pulse_peak": None, "pulse_width": (0.01, 0.02), "pulse_impulse": (1e4, 1e4, 1e4)}, "peaking at"),
    ],
)
def test_what_could_overflow_is_bounded_and_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TreadmillEnv(**kwargs)


def test_the_largest_pulse_gives_finite_observations_and_rewards():
    env = TreadmillEnv(pulses=[(0.0, 0.2, MAX_PULSE_PEAK)], max_torque=1e5, terminate_off_belt=False)
    env.reset(seed=0)
    for _ in range(100):
        obs, reward, terminated, _, _ = env.step(np.array([1e5], np.float32))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
        if terminated:
            break


def test_a_pulse_distribution_checks_its_numbers():
    with pytest.raises(NotANumberError):
        PulseDistribution(impulse=(16.1, "18.1", 24.4))
    with pytest.raises(ValueError, match="above the largest peak"):
        PulseDistribution(peak=None, impulse=(1e5, 1e5, 1e5))
    assert PulseDistribution() == PulseDistribution(impulse=[16.1, 18.1, 24.4])


def test_random_pulses_that_start_beyond_max_start_end_the_draws():
    """An interval of up to 1e300 s draws a pulse that never begins: the draws stop (they looped)."""
    import time

    for env in (TreadmillEnv(pulse_interval=(10.5, 1e300), pulse_peak=None, dt=0.5),
                TreadmillVectorEnv(2, pulse_interval=(10.5, 1e300), pulse_peak=None, dt=0.5)):  # fmt: skip
        t0 = time.perf_counter()
        env.reset(seed=1)
        for _ in range(60):
            env.step(np.zeros((2, 1) if isinstance(env, TreadmillVectorEnv) else 1, np.float32))
        assert time.perf_counter() - t0 < 20


def test_the_number_of_sub_envs_is_bounded():
    for n in (10**9, 65537):
        with pytest.raises(ValueError, match="num_envs must be at most 65536"):
            TreadmillVectorEnv(n)
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        TreadmillVectorEnv(True)
