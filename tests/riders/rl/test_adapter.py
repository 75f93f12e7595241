"""The SB3 VecEnv adapter over the batched env, and the batched training wrappers.

The wrapper tests need NumPy only; the adapter tests skip without Stable-Baselines3.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from bikegym.envs import TreadmillEnv, TreadmillVectorEnv
from riders.neuromuscular import lag_matrices
from riders.rl.wrappers import (
    FixedObsNormalization,
    LQRCostReward,
    NeuromuscularLagWrapper,
    ScaledAction,
    ended_values,
)

KW = dict(speed=(2.0, 7.5), dt=0.02)


def vector_env(n=4, steps=100, **kw):
    return TreadmillVectorEnv(n, max_episode_steps=steps, autoreset_mode="SameStep", **{**KW, **kw})


# ------------------------------------------------------------------------------------------ wrappers
def test_scaled_action_maps_unit_actions_to_torque_and_clips():
    env = ScaledAction(vector_env(3), torque_scale=10.0)
    assert env.single_action_space.low[0] == -1 and env.single_action_space.high[0] == 1
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([[0.25], [-2.0], [1.5]], np.float32))
    assert_allclose(info["T_delta"], [2.5, -10.0, 10.0])
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((2, 1)))
    with pytest.raises(ValueError, match="torque_scale"):
        ScaledAction(vector_env(1), 0.0)


def test_wrappers_need_same_step_autoreset():
    base = TreadmillVectorEnv(2, autoreset_mode="NextStep", **KW)
    for make in (lambda e: NeuromuscularLagWrapper(e), lambda e: LQRCostReward(e, np.ones(5), 1.0)):
        with pytest.raises(ValueError, match="SAME_STEP"):
            make(base)


def test_neuromuscular_lag_wrapper_applies_g_nm_and_resets_with_the_episode():
    n = 3
    env = NeuromuscularLagWrapper(vector_env(n, steps=7))
    env.reset(seed=1, options={"pulses": []})
    rng = np.random.default_rng(0)
    u = rng.uniform(-3, 3, size=(12, n))
    Ad, Bd, Cm, Dm = lag_matrices(0.02)
    z = np.zeros((n, 2))
    for k in range(12):
        _, _, term, trunc, info = env.step(u[k][:, None])
        expected = z @ Cm + Dm * u[k]
        done = term | trunc
        applied = ended_values(info, "T_delta", done)
        assert_allclose(applied, expected, rtol=1e-12, atol=1e-12)
        assert_allclose(info["command"], u[k])
        z = z @ Ad.T + np.outer(u[k], Bd)
        z[done] = 0.0  # the arms are at rest when a new episode starts
    assert (k + 1) > 7  # at least one episode ended (7-step time limit) and the lag was reset


def test_observed_lag_state_is_appended_to_observations_and_final_observations():
    n = 2
    env = NeuromuscularLagWrapper(vector_env(n, steps=3), observe=True)
    assert env.single_observation_space.shape == (10,)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (n, 10) and np.all(obs[:, 8:] == 0)
    Ad, Bd, Cm, Dm = lag_matrices(0.02)
    z = np.zeros((n, 2))
    for k in range(3):
        u = np.array([[1.0], [-2.0]])
        obs, _, term, trunc, info = env.step(u)
        z = z @ Ad.T + np.outer(u[:, 0], Bd)
        if k < 2:
            assert_allclose(obs[:, 8:], z, rtol=1e-6)
    assert trunc.all()  # the episodes ended at step 3: the lag state went to final_obs ...
    assert_allclose(np.stack(info["final_obs"])[:, 8:], z, rtol=1e-6)
    assert np.all(obs[:, 8:] == 0)  # ... and the new episodes start at rest


def test_lqr_cost_reward_is_minus_the_quadratic_cost_of_the_true_state():
    n, dt = 4, 0.02
    Q = np.diag([1.0, 0.1, 50.0, 20.0, 400.0])
    R, scale, bonus, penalty = 0.5, 2.0, 1.5, 3.0
    env = LQRCostReward(vector_env(n, steps=400, obs_noise=0.01), Q, R, scale, bonus, penalty)
    _, info = env.reset(seed=3)
    rng = np.random.default_rng(1)
    int_delta = np.zeros(n)
    prev = np.asarray(info["delta"], float)
    ended = 0
    for _ in range(400):
        a = rng.uniform(-2, 2, size=(n, 1))
        _, reward, term, trunc, info = env.step(a)
        done = term | trunc

        def get(key, info=info, done=done):
            out = np.zeros(n)
            out[~done] = np.asarray(info[key])[~done] if (~done).any() else 0.0
            out[done] = np.asarray(info["final_info"][key])[done] if done.any() else 0.0
            return out

        delta = get("delta")
        int_delta = int_delta + dt * (prev + delta) / 2
        x = np.stack([get("phi_dot"), get("delta_dot"), get("phi"), delta, int_delta], axis=1)
        u = get("T_delta")
        cost = np.array([xi @ Q @ xi for xi in x]) + R * u**2
        expected = dt * (bonus * (1 - term) - cost / scale) - penalty * term
        assert_allclose(reward, expected, rtol=1e-10, atol=1e-12)
        assert_allclose(info["reward_terms"]["lqr_cost"], cost, rtol=1e-10)
        prev = np.where(done, info["delta"], delta)
        int_delta[done] = 0.0
        ended += int(done.sum())
    assert ended > 0


def test_lqr_cost_of_a_table4_run_gives_that_runs_table5_gains():
    """``options.lqr_cost.run_id`` weights: their LQR design is Table 5's (Schwab et al. 2013)."""
    from scipy.linalg import solve_continuous_are

    from riders.lqr import LQR_GAIN_ORDER, lqr_gains, lqr_plant
    from riders.paper import RUN_SPEEDS, TABLE4, TABLE5
    from riders.rl.config import LQRCostSection
    from riders.rl.wrappers import lqr_weights

    for run in (252, 190, 256):
        Q, R = lqr_weights(LQRCostSection(run_id=run))
        A, B = lqr_plant(None, RUN_SPEEDS[run])
        X = solve_continuous_are(A, B, Q, np.array([[R]]))
        k = -(B.T @ X / R)[0]
        # the same design as riders.lqr from Table 4's weights (paper heading convention) ...
        ref = lqr_gains(None, RUN_SPEEDS[run], 10.0 ** np.array(TABLE4[run].log10_xhat), heading="paper")
        assert_allclose(k, [ref[name] for name in LQR_GAIN_ORDER], rtol=1e-8)
        # ... and Table 5's gains, to the rounding of Table 4's log10 weights to 0.1 decade
        # (one rounding step of 0.05 decade moves xhat by 12 %)
        table = TABLE5[run].gains
        assert_allclose(k, [table[name] for name in LQR_GAIN_ORDER], rtol=0.15, atol=0.5)


def test_fixed_observation_normalisation_transforms_final_observations_too():
    offset = np.array([0, 0, 0, 0, 0, 0, 0, 4.75])
    scale = np.array([0.1, 0.1, 0.5, 1.0, 0.1, 0.25, 0.25, 1.6])
    raw = vector_env(2, steps=5)
    env = FixedObsNormalization(vector_env(2, steps=5), offset, scale)
    o_raw, _ = raw.reset(seed=0)
    o, _ = env.reset(seed=0)
    assert_allclose(o, (o_raw - offset) / scale, rtol=1e-6)
    for _ in range(5):
        a = np.full((2, 1), 1.0, np.float32)
        r_raw = raw.step(a)
        r = env.step(a)
    assert r[3].all() and r_raw[3].all()  # both truncated at step 5
    for i in range(2):
        assert_allclose(r[4]["final_obs"][i], (r_raw[4]["final_obs"][i] - offset) / scale, rtol=1e-5)
    with pytest.raises(ValueError, match="scale"):
        FixedObsNormalization(raw, offset, -scale)


# ------------------------------------------------------------------------------------------- adapter
@pytest.fixture
def sb3():
    """The adapter module and SB3's VecEnv tools (for the tests marked ``rl``)."""
    from types import SimpleNamespace

    from stable_baselines3.common.utils import check_for_correct_spaces
    from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecEnv, VecMonitor, VecNormalize

    from riders.rl.adapter import SB3VecEnvAdapter

    return SimpleNamespace(
        Adapter=SB3VecEnvAdapter,
        DummyVecEnv=DummyVecEnv,
        VecCheckNan=VecCheckNan,
        VecEnv=VecEnv,
        VecMonitor=VecMonitor,
        VecNormalize=VecNormalize,
        check_for_correct_spaces=check_for_correct_spaces,
    )


def dummy(sb3, n=4, steps=100, **kw):
    kw = {**KW, **kw}
    return sb3.DummyVecEnv([lambda: gym.wrappers.TimeLimit(TreadmillEnv(**kw), steps) for _ in range(n)])


@pytest.mark.rl
def test_adapter_matches_dummy_vec_env_of_single_envs_under_the_same_seeds(sb3):
    """Same seeds: identical observations, rewards, dones, terminal observations and time-out flags."""
    n = 5
    adapter = sb3.Adapter(vector_env(n, steps=120, obs_noise=0.002))
    ref = dummy(sb3, n, steps=120, obs_noise=0.002)
    adapter.seed(11)
    ref.seed(11)
    assert_array_equal(adapter.reset(), ref.reset())
    rng = np.random.default_rng(0)
    kinds = set()
    for k in range(500):
        a = rng.uniform(-4, 4, size=(n, 1)).astype(np.float32)
        o1, r1, d1, i1 = adapter.step(a)
        o2, r2, d2, i2 = ref.step(a)
        assert_array_equal(o1, o2, err_msg=f"step {k}")
        assert r1.dtype == r2.dtype == np.float32
        assert_array_equal(r1, r2)
        assert_array_equal(d1, d2)
        for i in range(n):
            assert i1[i]["TimeLimit.truncated"] == i2[i]["TimeLimit.truncated"]
            if d1[i]:
                assert_array_equal(i1[i]["terminal_observation"], i2[i]["terminal_observation"])
                assert i1[i]["fallen"] == i2[i]["fallen"]
                kinds.add("timeout" if i1[i]["TimeLimit.truncated"] else "terminated")
            else:
                assert "terminal_observation" not in i1[i]
    assert kinds == {"timeout", "terminated"}  # both kinds of episode end were compared


@pytest.mark.rl
def test_adapter_passes_sb3_vecenv_checks(sb3):
    venv = sb3.Adapter(vector_env(6, steps=50), info_keys=("t",))
    assert isinstance(venv, sb3.VecEnv)
    assert venv.num_envs == 6
    sb3.check_for_correct_spaces(venv, venv.observation_space, venv.action_space)
    assert venv.observation_space == gym.spaces.Box(-np.inf, np.inf, (8,), np.float32)
    checked = sb3.VecNormalize(sb3.VecMonitor(sb3.VecCheckNan(venv, raise_exception=True)))
    checked.seed(0)
    obs = checked.reset()
    assert obs.shape == (6, 8) and obs.dtype == np.float32
    episodes = 0
    for _ in range(120):
        obs, rew, done, infos = checked.step(np.zeros((6, 1), np.float32))
        assert obs.shape == (6, 8) and rew.shape == (6,) and done.shape == (6,) and len(infos) == 6
        assert all("t" in info for info in infos)
        episodes += sum("episode" in info for info in infos)  # VecMonitor saw the episode ends
    assert episodes >= 6
    assert venv.get_attr("dt") == [0.02] * 6
    assert venv.env_method("pulses", 0, indices=[0, 1])[0].shape[1] == 4  # (start, duration, peak, shape)
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 6
    assert sb3.Adapter(ScaledAction(vector_env(2), 10.0)).env_is_wrapped(ScaledAction) == [True, True]
    with pytest.raises(ValueError, match="all sub-envs"):
        venv.set_attr("dt", 0.01, indices=[0])
    venv.close()


@pytest.mark.rl
def test_adapter_seeds_and_options_are_used_once(sb3):
    n = 3
    venv = sb3.Adapter(vector_env(n))
    venv.seed(42)
    venv.set_options({"speed": 3.3})
    first = venv.reset()
    assert_allclose(first[:, 7], 3.3, rtol=1e-6)
    venv.seed(42)
    venv.set_options([{"speed": 2.5}, {"speed": 3.0}, {"speed": 6.0}])
    assert_allclose(venv.reset()[:, 7], [2.5, 3.0, 6.0], rtol=1e-6)
    again = venv.reset()  # no seed, no options: new draws from the range
    assert np.all((again[:, 7] >= 2.0) & (again[:, 7] <= 7.5))
    assert venv._seeds == [None] * n and venv._options == [{}] * n


@pytest.mark.rl
def test_adapter_rejects_an_env_without_same_step_autoreset(sb3):
    with pytest.raises(ValueError, match="SAME_STEP"):
        sb3.Adapter(TreadmillVectorEnv(2, autoreset_mode="NextStep", **KW))
    with pytest.raises(TypeError, match="VectorEnv"):
        sb3.Adapter(TreadmillEnv(**KW))


@pytest.mark.rl
def test_lag_wrapped_adapter_matches_the_documented_torque(sb3):
    """End to end: the adapter over the lag wrapper applies G_nm to the scaled policy action."""
    venv = sb3.Adapter(
        ScaledAction(NeuromuscularLagWrapper(vector_env(2, steps=1000)), 10.0), info_keys=("T_delta",)
    )
    venv.seed(0)
    venv.reset()
    Ad, Bd, Cm, Dm = lag_matrices(0.02)
    z = np.zeros(2)
    u = 10.0 * float(np.float32(0.3))  # the command of the float32 policy action
    for _ in range(20):
        _, _, done, infos = venv.step(np.full((2, 1), 0.3, np.float32))
        T = Cm @ z + Dm * u
        z = Ad @ z + Bd * u
        assert not done.any()
        assert_allclose([info["T_delta"] for info in infos], [T, T], rtol=1e-12)
    assert math.isclose(T, 3.0, rel_tol=0.05)
