"""The PPO rider: its file format, NumPy inference, control-period hold, lag, errors, and the pre-trained rider.

None of these tests needs torch or Stable-Baselines3 (the rider runs on NumPy alone); the check
against SB3's own ``predict`` is in ``tests/riders/rl/test_train_smoke.py``.
"""

from __future__ import annotations

import math
import sys
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_allclose

import bikegym  # noqa: F401  (registers the env)
from riders.neuromuscular import NeuromuscularLag, lag_matrices
from riders.ppo import PRETRAINED_DIR, PPORider, load_rider_file, save_rider_file
from tests.helpers import PPO_YAML

OBS_SCALE = np.array([0.1, 0.1, 0.5, 1.0, 0.1, 0.25, 0.25, 1.6])
OBS_OFFSET = np.array([0, 0, 0, 0, 0, 0, 0, 4.75])


def synthetic(seed: int = 0, hidden=(16, 16), neuromuscular: bool = False, dt: float = 0.02, **meta_changes):
    """A small random rider (meta, arrays) with known weights."""
    rng = np.random.default_rng(seed)
    arrays = {"obs_mean": OBS_OFFSET.copy(), "obs_var": OBS_SCALE**2 - 1e-8, "log_std": np.array([-1.0])}
    width = 8
    for i, h in enumerate([*hidden, 1]):
        arrays[f"w{i}"] = rng.normal(scale=1.0 / math.sqrt(width), size=(h, width))
        arrays[f"b{i}"] = rng.normal(scale=0.1, size=h)
        width = h
    meta = {
        "dt": dt,
        "torque_scale": 10.0,
        "activation": "tanh",
        "n_layers": len(hidden) + 1,
        "clip_obs": 10.0,
        "epsilon": 1e-8,
        "neuromuscular": {"wc": 2 * math.pi * 2.17, "zeta": 1 / math.sqrt(2)} if neuromuscular else None,
    }
    meta.update(meta_changes)
    return meta, arrays


def manual_command(meta, arrays, obs):
    """Independent NumPy forward pass of the module docstring's steps 1-3."""
    z = np.clip(
        (obs - arrays["obs_mean"]) / np.sqrt(arrays["obs_var"] + meta["epsilon"]),
        -meta["clip_obs"],
        meta["clip_obs"],
    )
    h = z
    n = meta["n_layers"]
    for i in range(n - 1):
        h = np.tanh(h @ arrays[f"w{i}"].T + arrays[f"b{i}"])
    a = h @ arrays[f"w{n - 1}"].T + arrays[f"b{n - 1}"]
    return meta["torque_scale"] * np.clip(a[:, 0], -1, 1)


def random_obs(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 8)) * OBS_SCALE
    obs[:, 7] = rng.uniform(2, 7.5, size=n)
    return obs.astype(np.float32)


def test_predict_is_the_documented_forward_pass():
    meta, arrays = synthetic()
    rider = PPORider(meta, arrays)
    obs = random_obs(50)
    action, state = rider.predict(obs, episode_start=np.ones(50, bool))
    assert action.shape == (50, 1) and action.dtype == np.float32
    assert_allclose(action[:, 0], manual_command(meta, arrays, obs.astype(np.float64)), rtol=1e-6, atol=1e-6)
    # single observation: shape (1,)
    a1, _ = PPORider(meta, arrays).predict(obs[3])
    assert a1.shape == (1,)
    assert_allclose(a1[0], action[3, 0], rtol=1e-6)
    # actions are clipped to +-torque_scale
    big = obs.copy()
    big[:, 0] = 5.0
    assert np.all(np.abs(rider.predict(big, episode_start=np.ones(50, bool))[0]) <= 10.0 + 1e-6)


def test_stochastic_actions_are_seeded_and_spread_by_log_std():
    meta, arrays = synthetic(hidden=(8,))
    arrays["log_std"] = np.array([-3.0])
    obs = np.tile(random_obs(1), (4000, 1))
    mean = PPORider(meta, arrays).policy_mean(obs)
    assert abs(mean[0]) < 0.8  # well inside [-1, 1]: the spread is not clipped
    r1 = PPORider(meta, arrays, seed=3)
    a1 = r1.predict(obs, deterministic=False)[0][:, 0]
    a2 = PPORider(meta, arrays, seed=3).predict(obs, deterministic=False)[0][:, 0]
    assert_allclose(a1, a2)
    assert np.std(a1 / 10.0 - mean) == pytest.approx(math.exp(-3.0), rel=0.05)
    assert_allclose(np.mean(a1 / 10.0 - mean), 0.0, atol=4 * math.exp(-3.0) / math.sqrt(4000))


def test_save_load_roundtrip_leaves_no_temp_files(tmp_path):
    meta, arrays = synthetic()
    path = save_rider_file(tmp_path / "rider.npz", meta, arrays)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rider.npz"]
    meta2, arrays2 = load_rider_file(path)
    assert meta2["dt"] == 0.02 and meta2["format"] == "bikegym-ppo-rider"
    for k in arrays:
        assert_allclose(arrays2[k], arrays[k])
    rider = PPORider.load(tmp_path)  # a run folder
    obs = random_obs(7)
    assert_allclose(
        rider.predict(obs, episode_start=np.ones(7, bool))[0][:, 0],
        manual_command(meta, arrays, obs.astype(float)),
        rtol=1e-6,
        atol=1e-6,
    )
    rider.save(tmp_path / "copy")
    assert (tmp_path / "copy" / "rider.npz").is_file()


def test_hold_over_env_steps_that_divide_the_training_period():
    meta, arrays = synthetic(dt=0.02)
    slow = PPORider(meta, arrays, dt=0.02)
    fast = PPORider(meta, arrays, dt=0.005)
    assert (fast.hold, slow.hold) == (4, 1)
    obs = random_obs(12, seed=5)
    out = np.array([fast.predict(obs[k], episode_start=[k == 0])[0][0] for k in range(12)])
    expected = np.repeat(manual_command(meta, arrays, obs[::4].astype(float)), 4)
    assert_allclose(out, expected, rtol=1e-6, atol=1e-6)
    # an episode start restarts the count: the policy acts on that observation
    a, state = fast.predict(obs[1], episode_start=[True])
    assert_allclose(a[0], manual_command(meta, arrays, obs[1:2].astype(float))[0], rtol=1e-6)
    assert state[0].tolist() == [1]
    assert fast.with_dt(0.01).hold == 2


@pytest.mark.parametrize("dt", [0.015, 0.04, 0.0, -0.01, math.nan])
def test_a_period_that_does_not_divide_the_training_period_is_refused(dt):
    meta, arrays = synthetic(dt=0.02)
    with pytest.raises(ValueError, match="control period"):
        PPORider(meta, arrays, dt=dt)


def test_neuromuscular_rider_passes_its_command_through_the_lag():
    meta, arrays = synthetic(neuromuscular=True)
    rider = PPORider(meta, arrays, dt=0.02)  # at its training period: one policy step per env step
    obs = random_obs(30, seed=2)
    T = np.array([rider.predict(obs[k], episode_start=[k == 0])[0][0] for k in range(30)])
    u = manual_command(meta, arrays, obs.astype(float))
    # the period-mean lag output, stepped independently of NeuromuscularLag
    Ad, Bd, Cm, Dm = lag_matrices(0.02)
    z, expected = np.zeros(2), []
    for uk in u:
        expected.append(Cm @ z + Dm * uk)
        z = Ad @ z + Bd * uk
    assert_allclose(T, expected, rtol=1e-6, atol=1e-7)
    assert abs(T[0]) < 0.05 * abs(u[0])  # the arms start at rest
    # an episode start zeroes the lag
    again = rider.predict(obs[0], episode_start=[True])[0][0]
    assert_allclose(again, T[0], rtol=1e-6)


def test_a_rider_that_observes_its_lag_feeds_the_lag_state_to_the_policy():
    meta, arrays = synthetic(neuromuscular=True, observe_lag=True)
    rng = np.random.default_rng(4)
    arrays["obs_mean"] = np.concatenate([OBS_OFFSET, [0.0, 0.0]])
    arrays["obs_var"] = np.concatenate([OBS_SCALE, [10.0, 136.0]]) ** 2
    arrays["w0"] = rng.normal(scale=0.3, size=(16, 10))
    rider = PPORider(meta, arrays, dt=0.02)
    obs = random_obs(6, seed=8).astype(float)
    Ad, Bd, Cm, Dm = lag_matrices(0.02)
    z = np.zeros(2)
    for k in range(6):
        T = rider.predict(obs[k], episode_start=[k == 0])[0][0]
        u = manual_command(meta, arrays, np.concatenate([obs[k], z])[None, :])[0]
        assert_allclose(T, Cm @ z + Dm * u, rtol=1e-5, atol=1e-7)
        z = Ad @ z + Bd * u
    with pytest.raises(ValueError, match=r"shape \(10,\)"):
        PPORider(meta, {**arrays, "obs_mean": OBS_OFFSET})
    with pytest.raises(ValueError, match="observe_lag needs the neuromuscular lag"):
        PPORider({**meta, "neuromuscular": None}, arrays)


def test_period_mean_lag_matches_a_fine_simulation_of_g_nm():
    """The discrete lag's torque is the mean of the continuous G_nm output over each period."""
    from scipy.signal import lsim

    from riders.controller import neuromuscular_state_space

    dt, fine = 0.02, 400
    rng = np.random.default_rng(0)
    u = rng.normal(size=40)
    A, B, C, D = neuromuscular_state_space()
    t = np.arange(len(u) * fine) * (dt / fine)
    _, y, _ = lsim((A, B, C, D), np.repeat(u, fine), t, interp=False)
    mean = y.reshape(len(u), fine).mean(axis=1)  # midpoint-free rectangle rule on a fine grid
    lag = NeuromuscularLag(1, dt)
    T = np.array([lag.step([uk])[0] for uk in u])
    assert_allclose(T, mean, atol=2e-3 * np.abs(u).max())
    # unit DC gain
    lag.reset()
    for _ in range(200):
        last = lag.step([2.5])[0]
    assert last == pytest.approx(2.5, rel=1e-9)


def test_observation_of_the_wrong_shape_is_a_clear_error():
    meta, arrays = synthetic()
    rider = PPORider(meta, arrays)
    for bad in (np.zeros(7), np.zeros((3, 9)), np.zeros((2, 2, 8))):
        with pytest.raises(ValueError, match=r"observation must have shape \(8,\)"):
            rider.predict(bad)
    with pytest.raises(ValueError, match="finite"):
        rider.predict(np.full(8, np.nan))


def test_missing_model_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no rider.npz"):
        PPORider.load(tmp_path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        PPORider.load(tmp_path / "nothing.npz")


def test_corrupt_model_file_is_a_clear_error(tmp_path):
    meta, arrays = synthetic()
    good = save_rider_file(tmp_path / "good.npz", meta, arrays)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip archive" * 10)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    for path in (garbage, truncated):
        with pytest.raises(ValueError, match="not a valid PPO rider file"):
            PPORider.load(path)
    # a readable archive with inconsistent contents
    bad_meta, bad_arrays = synthetic()
    bad_arrays["w1"] = bad_arrays["w1"][:, :5]
    with pytest.raises(ValueError, match="layer 1"):
        save_rider_file(tmp_path / "bad.npz", bad_meta, bad_arrays)
    with zipfile.ZipFile(tmp_path / "nometa.npz", "w") as z:
        with z.open("obs_mean.npy", "w") as f:
            np.lib.format.write_array(f, np.zeros(8))
    with pytest.raises(ValueError, match="no 'meta'"):
        PPORider.load(tmp_path / "nometa.npz")
    with pytest.raises(ValueError, match="activation"):
        PPORider(*synthetic(activation="sigmoid"))


def test_importing_riders_does_not_import_torch():
    import subprocess

    code = "import riders, bikegym; riders.PPORider; import riders.rl.wrappers, riders.rl.config, riders.studies.heldout; import sys; print('torch' in sys.modules, 'stable_baselines3' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


# ------------------------------------------------------------------------------- the pre-trained rider


def test_pretrained_rider_loads_and_rides_one_episode_in_the_plain_env():
    rider = PPORider.pretrained(dt=0.005)  # the env's default control period
    assert rider.train_dt == pytest.approx(0.02) and rider.hold == 4
    env = gym.make("bikegym/Treadmill-v0", speed=4.3)
    obs, _ = env.reset(seed=123)
    start, steps, terminated, truncated = True, 0, False, False
    while not (terminated or truncated):
        action, _ = rider.predict(obs, episode_start=[start])
        start = False
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
    assert not terminated, f"the pre-trained rider fell or left the belt after {steps * 0.005:.2f} s"
    assert steps == 12000
    env.close()


def test_pretrained_rider_was_made_by_the_shipped_config():
    """The committed rider's config is riders/ppo/pretrained/config.yaml, which is train/ppo.yaml."""
    from riders.rl.config import config_from_dict, load_config

    rider = PPORider.pretrained()
    made_by = config_from_dict(rider.meta["config"])
    assert made_by == load_config(PRETRAINED_DIR / "config.yaml")
    assert made_by == load_config(PPO_YAML)
    assert rider.meta["num_timesteps"] <= 2_010_000  # the goal: at most 2 M env steps (+ one rollout)
    assert (PRETRAINED_DIR / "rider.npz").stat().st_size < 100_000


@pytest.mark.parametrize("which", ["default", "humanlike"])
def test_pretrained_rider_survives_a_few_episodes_at_every_speed(which):
    from riders.studies.heldout import evaluate_rider

    result = evaluate_rider(PPORider.pretrained(which), episodes=4, seed=7_000_000)
    assert result.survival() == 1.0, result.summary()


@pytest.mark.slow
@pytest.mark.parametrize("which", ["default", "humanlike"])
def test_pretrained_rider_meets_the_99_percent_goal_on_held_out_episodes(which):
    """The issues' acceptance test: 100 held-out 60 s episodes at each of five speeds."""
    from riders.studies.heldout import HELDOUT_SEED, evaluate_rider

    rider = PPORider.pretrained(which, dt=0.02)  # the held-out evaluation rides at the training period
    result = evaluate_rider(rider, episodes=100, seed=HELDOUT_SEED)
    for row in result.summary():
        assert row["survival"] >= 0.99, row


def test_rollout_retimes_a_ppo_rider_to_the_env():
    """rollout() re-times a rider that has with_dt (the PPO rider) instead of refusing it."""
    from riders.base import rollout

    rider = PPORider.pretrained(dt=0.02)
    env = gym.make("bikegym/Treadmill-v0", speed=4.3, dt=0.005)
    log = rollout(env, rider, seed=1, duration=2.0, pulses=[(0.5, 0.2, 200.0)])
    assert len(log) == 400 and not log.metadata["fallen"]
    assert rider.dt == 0.02  # the caller's rider is untouched
