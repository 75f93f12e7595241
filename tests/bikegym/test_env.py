"""The single treadmill env: API conformance, exact physics, episode ends, rewards, bad input."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from numpy.testing import assert_allclose, assert_array_equal
from scipy import stats
from scipy.integrate import solve_ivp

import bikegym
from bikegym import Bicycle
from bikegym.envs import (
    OBS_NAMES,
    PHYSICS_DT,
    REWARD_TERMS,
    TreadmillEnv,
    discrete_model,
    max_episode_steps,
    pulse_force,
    sampled_force,
)
from bikegym.envs.config import draw_episode

ENV_ID = "bikegym/Treadmill-v0"
STATE = ("phi", "delta", "phi_dot", "delta_dot", "psi", "y_P")


@pytest.fixture(autouse=True)
def _no_display(monkeypatch):
    # "human" rendering must never open a window in the tests
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def rollout(env, actions, seed=0, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, info)]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        out.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            break
    return out


# -- registration and API conformance ---------------------------------------------------------------
def test_registered_with_vector_entry_point_and_60_s_episodes():
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "bikegym.envs.treadmill:TreadmillEnv"
    assert spec.vector_entry_point == "bikegym.envs.vector:TreadmillVectorEnv"
    assert spec.max_episode_steps * PHYSICS_DT == pytest.approx(60.0)
    env = gym.make(ENV_ID)
    assert isinstance(env.unwrapped, TreadmillEnv)
    assert env.unwrapped.dt == PHYSICS_DT and env.unwrapped.physics_dt == 0.005
    assert env.observation_space.shape == (8,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (1,) and env.action_space.high[0] == 50.0
    assert max_episode_steps(0.02) == 3000 and max_episode_steps(0.005) == 12000


def test_gymnasium_check_env_passes():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unbounded Box / unnormalised action: advice, not failure
        check_env(env.unwrapped)


@pytest.mark.rl
def test_sb3_check_env_passes():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sb3_check_env(gym.make(ENV_ID), warn=True)


def test_same_seed_gives_identical_episodes_and_different_seeds_differ():
    actions = np.random.default_rng(0).uniform(-3, 3, 3000)
    kwargs = dict(
        speed=(2.0, 7.0), initial_noise=0.01, obs_noise=0.002, pulse_interval=(0.5, 1.0), record=True
    )
    env_a, env_b = TreadmillEnv(**kwargs), TreadmillEnv(**kwargs)
    run_a, run_b = rollout(env_a, actions, seed=11), rollout(env_b, actions, seed=11)
    assert len(run_a) == len(run_b) > 10
    for step_a, step_b in zip(run_a, run_b, strict=True):
        assert data_equivalence(step_a, step_b, exact=True)
    assert env_a.run_log() == env_b.run_log()
    run_c = rollout(TreadmillEnv(**kwargs), actions, seed=12)
    assert not np.array_equal(run_a[1][0], run_c[1][0])


def test_seeded_reset_then_unseeded_resets_are_reproducible():
    """reset(seed) re-seeds np_random; later reset() continue its stream (Gymnasium's rule)."""
    env_a, env_b = TreadmillEnv(speed=(2.0, 7.0)), TreadmillEnv(speed=(2.0, 7.0))
    speeds_a = [env_a.reset(seed=5)[0][7]] + [env_a.reset()[0][7] for _ in range(4)]
    speeds_b = [env_b.reset(seed=5)[0][7]] + [env_b.reset()[0][7] for _ in range(4)]
    assert speeds_a == speeds_b
    assert len(set(speeds_a)) == 5  # each reset draws a new speed
    assert env_a.reset(seed=5)[0][7] == speeds_a[0]  # seeding again starts over


def test_speed_range_is_uniform_and_options_override():
    config = TreadmillEnv(speed=(2.0, 7.0)).config
    rng = np.random.default_rng(0)
    speeds = [draw_episode(rng, config).speed for _ in range(3000)]  # what each reset draws
    assert min(speeds) >= 2.0 and max(speeds) <= 7.0
    assert stats.kstest(speeds, stats.uniform(loc=2.0, scale=5.0).cdf).pvalue > 1e-3
    env = TreadmillEnv(speed=(2.0, 7.0))
    env.reset(seed=0)
    assert env.v == draw_episode(np.random.default_rng(np.random.SeedSequence(0)), config).speed
    obs, info = env.reset(options={"speed": 5.5})
    assert info["v"] == 5.5 and obs[7] == np.float32(5.5)
    assert env.reset()[1]["v"] != 5.5  # options hold for one episode only
    assert TreadmillEnv(speed=4.3).reset()[1]["v"] == 4.3


def test_observation_is_the_documented_state_vector():
    env = TreadmillEnv(initial_noise=0.02)
    obs, info = env.reset(seed=1)
    assert OBS_NAMES == ("phi", "delta", "phi_dot", "delta_dot", "psi", "y_P", "y_Q", "v")
    assert info["psi"] == 0.0 and info["y_P"] == 0.0
    assert all(0 < abs(info[name]) <= 0.02 for name in STATE[:4])
    for _ in range(50):
        obs, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
    assert obs.dtype == np.float32
    assert_array_equal(obs, np.array([info[name] for name in OBS_NAMES], dtype=np.float32))
    b = env.bicycle
    assert info["y_Q"] == pytest.approx(
        info["y_P"] + b.w * info["psi"] - b.c * math.cos(b.lam) * info["delta"], abs=1e-15
    )
    assert info["t"] == pytest.approx(50 * PHYSICS_DT)


def test_sensor_noise_has_the_given_std_and_leaves_the_physics_alone():
    std = np.array([0.01, 0.02, 0.1, 0.2, 0.005, 0.01, 0.01, 0.05])
    noisy, clean = TreadmillEnv(obs_noise=std, speed=7.0), TreadmillEnv(speed=7.0)
    noisy.reset(seed=2)
    clean.reset(seed=2)
    errors = []
    for _ in range(4000):
        obs, _, _, _, info = noisy.step(np.zeros(1))
        _, _, _, _, info_clean = clean.step(np.zeros(1))
        assert info == info_clean  # the noise has its own random stream
        errors.append(obs - np.array([info[n] for n in OBS_NAMES]))
    errors = np.array(errors)
    assert_allclose(errors.std(axis=0), std, rtol=0.05)  # 4000 samples: std error about 1.1 %
    assert_allclose(errors.mean(axis=0), 0.0, atol=4 * std.max() / math.sqrt(4000))


# -- physics: exact against an independent integration ---------------------------------------------
def _reference(bicycle, v, w, T, x0, h):
    """Integrate eqs. (1)-(3) of the paper directly (no state_space, no zoh) with solve_ivp.

    The inputs ``w[k]``, ``T[k]`` are held over ``[k h, (k+1) h)``; returns the state at ``k h``.
    """
    n = len(w)
    changes = [0] + [k for k in range(1, n) if w[k] != w[k - 1] or T[k] != T[k - 1]] + [n]
    states, s = [np.asarray(x0, dtype=float)], np.asarray(x0, dtype=float)
    for a, b in zip(changes[:-1], changes[1:], strict=True):
        times = np.arange(a, b + 1) * h
        sol = solve_ivp(lambda t, y, force, torque: _rhs(bicycle, v, y, force, torque), (times[0], times[-1]), s,
                        t_eval=times, args=(w[a], T[a]), method="DOP853", rtol=1e-12, atol=1e-14)  # fmt: skip
        states.extend(sol.y.T[1:])
        s = sol.y[:, -1]
    return np.array(states[:n])


@pytest.mark.parametrize(
    ("speed", "pulses", "stable"),
    [(7.0, [(0.5, 0.2, 250.0), (4.0, 0.15, -180.0)], True), (3.0, [(0.5, 0.2, 200.0)], False)],
)
def test_zero_torque_response_matches_solve_ivp_to_1e6_rad(speed, pulses, stable):
    bicycle = Bicycle.schwab2013()
    weave = bicycle.modes(speed).weave.real
    assert (weave < 0) == stable  # 7 m/s is above the weave speed 5.83 m/s, 3 m/s below
    env = TreadmillEnv(speed=speed, terminate_off_belt=False, record=True)
    env.reset(seed=0, options={"pulses": pulses})
    for _ in range(2000):  # 10 s, or until the unstable bicycle falls
        _, _, terminated, _, _ = env.step(np.zeros(1, dtype=np.float32))
        if terminated:
            break
    log = env.run_log()
    assert terminated != stable
    assert_array_equal(log["w"], sampled_force(pulses, len(log), PHYSICS_DT))
    reference = _reference(bicycle, speed, log["w"], log["T_delta"], np.zeros(6), PHYSICS_DT)
    simulated = np.column_stack([log[name] for name in STATE])
    assert np.abs(simulated[:, 0]).max() > 0.05  # a real response, not a trivial zero
    assert_allclose(simulated[:, :2], reference[:, :2], rtol=0, atol=1e-6)  # roll, steer [rad]
    assert_allclose(simulated, reference, rtol=0, atol=1e-9)  # in fact to round-off
    # Against the continuous half sine, the midpoint hold is a second-order approximation.
    times = np.arange(len(log)) * PHYSICS_DT
    schedule = np.array(pulses)

    def continuous_rhs(t, s):
        on = (t >= schedule[:, 0]) & (t < schedule[:, 0] + schedule[:, 1])
        force = float(
            np.sum(np.where(on, schedule[:, 2] * np.sin(np.pi * (t - schedule[:, 0]) / schedule[:, 1]), 0))
        )
        return _rhs(bicycle, speed, s, force, 0.0)

    continuous = solve_ivp(
        continuous_rhs, (0.0, times[-1]), np.zeros(6), t_eval=times, method="DOP853", rtol=1e-10, atol=1e-12,
        max_step=0.01,
    ).y.T  # fmt: skip
    assert_array_equal(pulse_force((np.arange(len(log)) + 0.5) * PHYSICS_DT, pulses), log["w"])
    scale = np.abs(simulated[:, 0]).max()
    assert np.abs(continuous[:, 0] - simulated[:, 0]).max() < 1e-3 * scale


def _rhs(bicycle, v, s, force, torque):
    """Eqs. (1)-(3): M q'' + v C1 q' + (g K0 + v^2 K2) q = Hfw w + [0, T]; psi', y_P'."""
    Minv = np.linalg.inv(bicycle.M)
    q, qd = s[:2], s[2:4]
    stiffness = bicycle.g * bicycle.K0 + v * v * bicycle.K2
    qdd = Minv @ (bicycle.Hfw * force + np.array([0.0, torque]) - v * bicycle.C1 @ qd - stiffness @ q)
    heading = math.cos(bicycle.lam) / bicycle.w
    return [qd[0], qd[1], qdd[0], qdd[1], (v * s[1] + bicycle.c * s[3]) * heading, v * s[4]]


def test_steer_torque_response_matches_solve_ivp():
    env = TreadmillEnv(speed=4.3, pulses=None, record=True, terminate_off_belt=False)
    torques = 2.0 * np.sin(np.arange(600) * 0.02)
    env.reset(seed=0)
    for T in torques:
        env.step(np.array([T], dtype=np.float32))
    log = env.run_log()
    assert_array_equal(log["T_delta"], torques.astype(np.float32).astype(float))
    reference = _reference(env.bicycle, 4.3, log["w"], log["T_delta"], np.zeros(6), PHYSICS_DT)
    assert_allclose(np.column_stack([log[n] for n in STATE]), reference, rtol=0, atol=1e-9)


def test_control_period_substeps_the_same_physics():
    """dt = 0.02 s holds the torque over 4 physics steps: the same states as dt = 0.005 s."""
    slow, fast = TreadmillEnv(dt=0.02, record=True), TreadmillEnv(record=True)
    options = {"pulses": [(0.05, 0.2, 230.0)]}
    slow.reset(seed=0, options=options)
    fast.reset(seed=0, options=options)
    assert slow.dt == 0.02 and slow.physics_dt == 0.005
    for T in np.random.default_rng(1).uniform(-2, 2, 100):
        _, _, _, _, info = slow.step(np.array([T]))
        forces = [fast.step(np.array([T]))[4]["w"] for _ in range(4)]
        assert_array_equal(slow.state, fast.state)
        assert info["w"] == pytest.approx(np.mean(forces), rel=1e-12, abs=1e-12)  # mean over the step
    assert_array_equal(slow.run_log().to_array(), fast.run_log().to_array())
    assert len(slow.run_log()) == 400


def test_discrete_model_is_the_env_model_and_caches_per_speed():
    env = TreadmillEnv(speed=(2.0, 7.0))
    env.reset(seed=4)
    Ad, BT, Bw = discrete_model(env.bicycle, env.v)
    for mine, theirs in zip(env.model(), (Ad, BT, Bw), strict=True):
        assert_array_equal(mine, theirs)
    A_stack, _, _ = discrete_model(env.bicycle, [2.0, env.v, 7.0])
    assert_array_equal(A_stack[1], Ad)  # stacked discretisation equals the single one
    assert Ad.shape == (6, 6) and BT.shape == (6,) and Bw.shape == (6,)
    env.reset(options={"speed": 3.0})
    env.reset(options={"speed": 3.0})
    assert len(env._models) == 2


# -- episode end --------------------------------------------------------------------------------------
def test_fall_terminates():
    env = gym.make(ENV_ID, speed=2.0, pulses=None, terminate_off_belt=False)
    env.reset(seed=0)
    for _ in range(2000):
        _, reward, terminated, truncated, info = env.step(np.array([5.0], dtype=np.float32))
        if terminated:
            break
    assert terminated and not truncated
    assert info["fallen"] and abs(info["phi"]) > math.radians(45)
    assert info["reward_terms"]["alive_reward"] == 0.0


def test_off_belt_terminates_or_not_as_asked():
    # 7 m/s is self-stable: a small constant torque makes a steady turn that drifts off the belt
    for flag in (True, False):
        env = gym.make(ENV_ID, speed=7.0, pulses=None, terminate_off_belt=flag)
        env.reset(seed=0)
        left = False
        for _ in range(3000):
            _, _, terminated, _, info = env.step(np.array([0.5], dtype=np.float32))
            left = left or info["off_belt"]
            if terminated or (left and not flag):
                break
        assert left and not info["fallen"]
        assert max(abs(info["y_P"]), abs(info["y_Q"])) > 0.5
        assert terminated == flag
    narrow = gym.make(ENV_ID, speed=7.0, pulses=None, belt_width=0.2)
    narrow.reset(seed=0)
    steps = 0
    while not narrow.step(np.array([0.5], dtype=np.float32))[2]:
        steps += 1
    assert 0 < steps < 3000


def test_truncation_by_time_limit():
    env = gym.make(ENV_ID, speed=7.0, pulses=None, max_episode_steps=25)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, dtype=np.float32))[2:4] for _ in range(25)]
    assert flags[-1] == (False, True)
    assert all(f == (False, False) for f in flags[:-1])


def test_upright_with_no_input_stays_exactly_upright():
    env = TreadmillEnv(pulses=None)
    env.reset(seed=0)
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(np.zeros(1))
    assert not np.any(obs[:7]) and not terminated
    assert reward == pytest.approx(PHYSICS_DT)


# -- rewards --------------------------------------------------------------------------------------------
def test_reward_is_the_weighted_sum_of_named_terms():
    weights = dict(alive_reward=2.0, lateral_reward=0.3, heading_reward=4.0, effort_reward=0.7)
    env = TreadmillEnv(dt=0.01, belt_width=0.8, max_torque=20.0, **weights)
    env.reset(seed=0, options={"pulses": [(0.0, 0.2, 250.0)]})
    for _ in range(40):
        _, reward, terminated, _, info = env.step(np.array([3.0]))
    terms = info["reward_terms"]
    assert tuple(terms) == REWARD_TERMS
    expected = {
        "alive_reward": 1.0,
        "lateral_reward": -(info["y_P"] ** 2 + info["y_Q"] ** 2) / 2 / 0.4**2,
        "heading_reward": -(info["psi"] ** 2),
        "effort_reward": -((3.0 / 20.0) ** 2),
    }
    for name in REWARD_TERMS:
        assert terms[name] == pytest.approx(expected[name], rel=1e-12, abs=1e-300)
    assert expected["lateral_reward"] < 0 and expected["heading_reward"] < 0
    assert reward == pytest.approx(0.01 * sum(weights[n] * terms[n] for n in REWARD_TERMS), rel=1e-12)


def test_default_reward_pays_staying_up_with_little_effort():
    env = TreadmillEnv(pulses=None)
    env.reset(seed=0)
    lazy = env.step(np.zeros(1))[1]
    env.reset(seed=0)
    busy = env.step(np.array([40.0]))[1]
    assert lazy == pytest.approx(PHYSICS_DT) and busy < lazy
    assert busy > 0  # staying up beats falling even at high effort


# -- actions and bad input --------------------------------------------------------------------------------
def test_out_of_range_actions_are_clipped_and_reported():
    env = TreadmillEnv(max_torque=20.0)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([35.0], dtype=np.float32))
    assert info["T_delta"] == 20.0 and info["action_clipped"] == -15.0
    _, _, _, _, info = env.step(np.array([-21.5]))
    assert info["T_delta"] == -20.0 and info["action_clipped"] == 1.5
    _, _, _, _, info = env.step(np.array([1.25]))
    assert info["T_delta"] == 1.25 and info["action_clipped"] == 0.0


@pytest.mark.parametrize(
    ("action", "error", "message"),
    [
        (np.array([np.nan], dtype=np.float32), ValueError, "finite"),
        (np.array([np.inf]), ValueError, "finite"),
        (np.array([-np.inf]), ValueError, "finite"),
        (np.array([1.0, 2.0]), ValueError, r"shape \(1,\)"),
        (np.array(1.0), ValueError, r"shape \(1,\)"),
        (np.zeros((1, 1)), ValueError, r"shape \(1,\)"),
        ([], ValueError, r"shape \(1,\)"),
        (np.array(["a"]), TypeError, "real"),
        (np.array([1 + 1j]), TypeError, "real"),
    ],
)
def test_bad_actions_raise_without_touching_the_state(action, error, message):
    env = TreadmillEnv()
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.array([1.0]))
    before = env.state
    with pytest.raises(error, match=message):
        env.step(action)
    assert_array_equal(env.state, before)
    assert env.t == pytest.approx(10 * PHYSICS_DT)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"speed": 0.0}, "positive"),
        ({"speed": -4.0}, "positive"),
        ({"speed": math.nan}, "positive"),
        ({"speed": (3.0, 2.0)}, "low <= high"),
        ({"speed": (0.0, 2.0)}, "positive"),
        ({"speed": (1.0, 2.0, 3.0)}, "range"),
        ({"speed": "fast"}, "number"),
        ({"belt_width": -1.0}, "belt_width"),
        ({"belt_width": 0.0}, "belt_width"),
        ({"dt": 0.007}, "multiple"),
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.005}, "dt"),
        ({"max_torque": 0.0}, "max_torque"),
        ({"max_roll": 2.0}, "max_roll"),
        ({"max_roll": 0.0}, "max_roll"),
        ({"pulses": "sometimes"}, "random"),
        ({"pulses": [(1.0, 0.2)]}, "triple"),
        ({"pulses": [(1.0, -0.2, 100.0)]}, "duration"),
        ({"pulses": [(1.0, 0.2, 100.0), (1.1, 0.2, 100.0)]}, "overlap"),
        ({"pulse_peak": (300.0, 200.0)}, "peak"),
        ({"pulse_interval": (0.1, 0.2)}, "interval"),
        ({"initial_noise": -0.1}, "initial_noise"),
        ({"obs_noise": -0.1}, "obs_noise"),
        ({"obs_noise": [0.1, 0.2]}, "obs_noise"),
        ({"effort_reward": math.inf}, "effort_reward"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_bad_arguments_raise_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TreadmillEnv(**kwargs)


def test_bad_bicycle_type_raises():
    with pytest.raises(TypeError, match="bicycle"):
        TreadmillEnv(bicycle=42)
    with pytest.raises(ValueError, match="unknown bicycle"):
        TreadmillEnv(bicycle="penny-farthing")
    assert TreadmillEnv(bicycle="benchmark").bicycle.name == "benchmark"


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"speed": 0.0}, "positive"),
        ({"speed": -2.0}, "positive"),
        ({"pulses": [(1.0, 0.2, "big")]}, "numbers"),
        ({"pulses": [(-1.0, 0.2, 100.0)]}, "before the reset"),
        ({"pulses": 3}, "sequence"),
        ({"speeed": 3.0}, "unknown reset option"),
    ],
)
def test_bad_reset_options_raise(options, message):
    with pytest.raises(ValueError, match=message):
        TreadmillEnv().reset(seed=0, options=options)


def test_fixed_and_empty_pulse_schedules():
    env = TreadmillEnv(pulses=[(0.1, 0.2, 200.0)], record=True)
    env.reset(seed=0)
    for _ in range(100):
        env.step(np.zeros(1))
    assert_array_equal(env.run_log()["w"], sampled_force([(0.1, 0.2, 200.0)], 100, PHYSICS_DT))
    env.reset(options={"pulses": []})
    for _ in range(100):
        env.step(np.zeros(1))
    assert not np.any(env.run_log()["w"])


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        TreadmillEnv().step(np.zeros(1))


# -- rendering ------------------------------------------------------------------------------------------
def test_rgb_array_frames_show_roll_and_position():
    env = TreadmillEnv(render_mode="rgb_array", speed=3.0)
    env.reset(seed=0, options={"pulses": [(0.0, 0.25, 280.0)]})
    upright = env.render()
    assert upright.shape == (400, 600, 3) and upright.dtype == np.uint8
    for _ in range(200):
        env.step(np.zeros(1))
    leaning = env.render()
    assert abs(env.state[0]) > 0.1
    rear_changed = np.any(upright[:, 360:] != leaning[:, 360:], axis=2).sum()
    top_changed = np.any(upright[:, :360] != leaning[:, :360], axis=2).sum()
    assert rear_changed > 500 and top_changed > 500


def test_human_mode_without_display_warns_and_does_not_fail():
    env = gym.make(ENV_ID, render_mode="human")
    with pytest.warns(UserWarning, match="no display"):
        env.reset(seed=0)
    assert env.render() is None
    env.step(np.zeros(1, dtype=np.float32))
    env.close()


def test_bikegym_import_does_not_import_rendering_backends():
    import subprocess
    import sys

    code = "import sys, bikegym, gymnasium as gym; gym.make('bikegym/Treadmill-v0'); print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    assert bikegym.RunLog is not None


# -- bad input found by fuzzing (issue 12) ----------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"belt_width": 1e-300}, ValueError, "belt_width must be at least 0.01 m"),
        ({"max_torque": 1e-300}, ValueError, "max_torque must be at least 0.01 N m"),
        ({"dt": 1e6}, ValueError, "dt must be at most 1 s"),
        ({"dt": 1.005}, ValueError, "dt must be at most 1 s"),
        ({"speed": True}, TypeError, "speed must be a positive finite number"),
        ({"speed": "4"}, TypeError, "speed must be a positive finite number"),
        ({"speed": ("2", "7")}, TypeError, "speed low"),
        ({"speed": 1e300}, ValueError, "at most 1000 m/s"),
        ({"belt_width": True}, TypeError, "belt_width"),
        ({"max_roll": "0.5"}, TypeError, "max_roll"),
        ({"initial_noise": 10.0}, ValueError, "initial_noise must be between 0 and 1.5708"),
        ({"obs_noise": True}, ValueError, "obs_noise"),
        ({"obs_noise": "0.1"}, ValueError, "obs_noise"),
        ({"alive_reward": False}, TypeError, "alive_reward"),
        ({"terminate_off_belt": "no"}, TypeError, "terminate_off_belt must be True or False"),
        ({"record": "no"}, TypeError, "record must be True or False"),
        ({"record": 1}, TypeError, "record must be True or False"),
        ({"belt_widht": 1.0}, TypeError, "did you mean 'belt_width'"),
    ],
)
def test_fuzzed_arguments_are_refused(kwargs, error, message):
    with pytest.raises(error, match=message):
        TreadmillEnv(**kwargs)


def test_the_smallest_belt_and_torque_give_finite_rewards():
    env = TreadmillEnv(belt_width=0.01, max_torque=0.01, terminate_off_belt=False, pulses=[(0.0, 0.2, 280.0)])
    env.reset(seed=0)
    for _ in range(100):
        _, reward, _, _, info = env.step(np.array([5.0]))
        assert math.isfinite(reward) and all(math.isfinite(v) for v in info["reward_terms"].values())


def test_record_is_a_strict_flag_also_when_switched():
    env = TreadmillEnv()
    env.record = True
    assert env.record is True
    with pytest.raises(TypeError, match="record must be True or False"):
        env.record = "no"
    assert env.record is True


def test_speeds_outside_the_meant_range_warn_and_inside_do_not():
    from bikegym.envs.config import SPEED_RANGE, SpeedRangeWarning

    assert SPEED_RANGE == (0.5, 10.0)
    with pytest.warns(SpeedRangeWarning, match="speed = 100 m/s is outside 0.5-10 m/s"):
        gym.make(ENV_ID, speed=100.0)
    with pytest.warns(SpeedRangeWarning, match="speed high"):
        TreadmillEnv(speed=(2.0, 12.0))
    env = TreadmillEnv()
    with pytest.warns(SpeedRangeWarning, match=r"options\['speed'\] = 0.2 m/s"):
        env.reset(seed=0, options={"speed": 0.2})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        TreadmillEnv(speed=(0.5, 10.0)).reset(seed=0, options={"speed": 7.5})


def _snapshot(env):
    base = env.unwrapped
    return (base.state.copy(), base.t, base.v, base.np_random.bit_generator.state, base.pulses.copy())


@pytest.mark.parametrize(
    ("options", "error", "message"),
    [
        ({"speed": 1e300}, ValueError, "at most 1000 m/s"),
        ({"speed": True}, TypeError, "speed"),
        ({"speed": "4"}, TypeError, "speed"),
        ({"speed": 5.0, "pulses": [(1.0, -0.2, 100.0)]}, ValueError, "duration"),
        ({"reset_mask": np.array([True])}, ValueError, "reset_mask is an option of the vector env"),
    ],
)
def test_a_refused_reset_leaves_the_episode_as_it_was(options, error, message):
    env, twin = TreadmillEnv(pulses=[(0.05, 0.2, 200.0)]), TreadmillEnv(pulses=[(0.05, 0.2, 200.0)])
    for e in (env, twin):
        e.reset(seed=3, options={"speed": 5.0})
        for _ in range(20):
            e.step(np.array([0.5]))
    before = _snapshot(env)
    with pytest.raises(error, match=message):
        env.reset(seed=9, options=options)
    after = _snapshot(env)
    assert_array_equal(after[0], before[0]) and after[1:3] == before[1:3] and after[3] == before[3]
    for _ in range(20):  # and it goes on exactly as the untouched twin
        assert data_equivalence(env.step(np.array([0.5])), twin.step(np.array([0.5])))


def test_bad_seeds_are_refused():
    for seed in (True, -1, 1.5, "0"):
        with pytest.raises(ValueError, match="seed must be None or a non-negative integer"):
            TreadmillEnv().reset(seed=seed)


def test_one_place_for_the_arguments_and_their_defaults():
    """ENV_DEFAULTS is the signature of both envs and the docstring's gym.make example."""
    import ast
    import inspect

    from bikegym.envs import TreadmillVectorEnv
    from bikegym.envs.config import ENV_DEFAULTS
    from bikegym.envs.rewards import DEFAULT_WEIGHTS

    params = inspect.signature(TreadmillEnv).parameters
    assert list(params) == [*ENV_DEFAULTS, "record", "render_mode"]
    assert {k: p.default for k, p in params.items() if k in ENV_DEFAULTS} == dict(ENV_DEFAULTS)
    vparams = inspect.signature(TreadmillVectorEnv).parameters
    assert list(vparams)[4:] == list(ENV_DEFAULTS)
    assert {k: ENV_DEFAULTS[k] for k in DEFAULT_WEIGHTS} == DEFAULT_WEIGHTS
    # the docstring's example names every argument with its default
    example = inspect.cleandoc(
        TreadmillEnv.__doc__.split("## Arguments")[1].split("```")[1].removeprefix("python")
    )
    call = next(
        node
        for node in ast.walk(ast.parse(example))
        if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "make"
    )
    values = {kw.arg: eval(ast.unparse(kw.value), {"math": math}) for kw in call.keywords}
    assert set(values) == {*ENV_DEFAULTS, "record", "render_mode"}
    for name, default in ENV_DEFAULTS.items():
        assert values[name] == default, name
    # the config carries them: a default env's config equals one built from the defaults
    assert TreadmillEnv().config.weights == DEFAULT_WEIGHTS


def test_the_env_reports_leaving_the_linear_range_per_step_and_per_episode():
    """|phi|, |delta| or |psi| above LINEAR_RANGE = 0.35 rad: info["beyond_linear"] at that step,
    info["left_linear_range"] from then to the episode's end (and in the log), cleared by reset."""
    from bikegym.envs.rewards import LINEAR_RANGE

    assert LINEAR_RANGE == 0.35
    env = TreadmillEnv(speed=2.0, pulses=None, record=True, terminate_off_belt=False, initial_noise=0.01)
    env.reset(seed=1)  # uncontrolled at 2 m/s: the capsize grows until the fall at 45 deg
    beyond, left, states = [], [], []
    terminated = False
    while not terminated:
        _, _, terminated, _, info = env.step(np.zeros(1))
        beyond.append(info["beyond_linear"])
        left.append(info["left_linear_range"])
        states.append([info["phi"], info["delta"], info["psi"]])
    states = np.abs(np.array(states))
    assert_array_equal(beyond, (states > 0.35).any(axis=1))
    assert_array_equal(left, np.logical_or.accumulate(beyond))
    assert not beyond[0] and beyond[-1] and left[-1] and info["fallen"]
    assert env.run_log().metadata["left_linear_range"] is True
    env.reset(seed=1, options={"pulses": []})
    _, _, _, _, info = env.step(np.zeros(1))
    assert info["left_linear_range"] is False and env.run_log().metadata["left_linear_range"] is False
