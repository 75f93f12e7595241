"""Human constraints of the learned rider (riders.rl.constraints) and the human-like pre-trained rider.

The wrapper and rider tests need no torch; the training smoke run and the rider-vs-training-env
equivalence skip without Stable-Baselines3.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from bikegym.envs.vector import TreadmillVectorEnv
from riders.ppo import PRETRAINED_DIR, PPORider, load_rider_file, save_rider_file
from riders.rl.config import ConfigError, config_to_dict, load_config, save_config
from riders.rl.constraints import constraints_of, sense, sensing_arrays
from riders.rl.wrappers import DelayWrapper, LQRCostReward, SensedObservation, table4_weights

ROOT = Path(__file__).resolve().parents[1]
HUMANLIKE_YAML = ROOT / "train" / "humanlike.yaml"
PPO_YAML = ROOT / "train" / "ppo.yaml"
HUMANLIKE_DIR = PRETRAINED_DIR / "humanlike"
has_sb3 = importlib.util.find_spec("stable_baselines3") is not None and importlib.util.find_spec("torch")


def _venv(n=2, steps=5, speed=4.0, **kw):
    return TreadmillVectorEnv(
        n, max_episode_steps=steps, autoreset_mode="SameStep", dt=0.02, speed=speed, **kw
    )


# ------------------------------------------------------------------------------------ config
def test_the_humanlike_config_round_trips(tmp_path):
    config = load_config(HUMANLIKE_YAML)
    opt = config.options
    assert opt.neuromuscular and opt.delay == 0.04 and "y_Q" not in opt.sensed
    assert config.env.kwargs["max_torque"] == 30.0
    save_config(config, tmp_path / "c.yaml")
    assert load_config(tmp_path / "c.yaml") == config


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("options.delay=0.03", "not a whole number of control periods"),
        ("options.delay=-0.02", "options.delay"),
        ("options.sensed=[phi, roll]", "options.sensed"),
        ("options.sensed=[phi, delta]", "'v' included"),
        ("options.coarse={psi: -1}", "options.coarse.psi"),
        ("options.lqr_cost={schedule: true, run_id: 252}", r"exactly one of Q or run_id \(or schedule"),
    ],
)
def test_bad_constraint_values_are_clear_errors(override, message):
    with pytest.raises(ConfigError, match=message):
        load_config(HUMANLIKE_YAML, overrides=[override])


# ---------------------------------------------------------------------------------- wrappers
def test_sensing_zeroes_unsensed_and_rounds_coarse_components():
    mask, q = sensing_arrays({"sensed": ["phi", "psi", "v"], "coarse": {"psi": 0.02}})
    obs = np.array([[0.013, 0.2, 0.3, 0.4, 0.031, 0.5, 0.6, 4.0]])
    assert_allclose(sense(obs, mask, q), [[0.013, 0, 0, 0, 0.04, 0, 0, 4.0]])
    env = SensedObservation(_venv(), ["phi", "psi", "v"], {"psi": 0.02})
    o, _ = env.reset(seed=[1, 2])
    o, *_ = env.step(np.full((2, 1), 3.0))
    assert np.all(o[:, [1, 2, 3, 5, 6]] == 0) and np.all(o[:, 7] == 4.0)
    assert_allclose(o[:, 4] / 0.02, np.round(o[:, 4] / 0.02), atol=1e-4)


def test_the_delay_applies_each_command_n_steps_later_and_resets_at_episode_ends():
    env = DelayWrapper(_venv(steps=5), 2, observe=True)
    obs, _ = env.reset(seed=[1, 2])
    assert obs.shape == (2, 10) and np.all(obs[:, 8:] == 0)
    applied, pending = [], []
    for k in range(5):
        obs, _, term, trunc, info = env.step(np.array([[k + 1.0], [-(k + 1.0)]]))
        applied.append(info["T_delta"] if k < 4 else info["final_info"]["T_delta"])
        pending.append(obs[:, 8:].copy() if k < 4 else np.stack(info["final_obs"])[:, 8:])
    assert_allclose(np.array(applied)[:, 0], [0, 0, 1, 2, 3])  # u_k reaches the handlebar at k + 2
    assert_allclose(pending[2][0], [2.0, 3.0])  # the pending commands, oldest first
    assert trunc.all() and np.all(obs[:, 8:] == 0)  # the episode ended: the delay line is empty
    _, _, _, _, info = env.step(np.array([[9.0], [9.0]]))
    assert_allclose(info["T_delta"], 0.0)  # a new episode starts with an empty delay line


def test_table4_cost_at_the_episodes_speed():
    Q = table4_weights([2.2, 4.3, 7.3])
    assert Q.shape == (3, 5, 5) and np.all(np.diag(Q[1]) > 0)
    # at a group's mean speed the weights are the group's median row of Table 4
    from riders.paper import RUN_SPEEDS, TABLE4

    v = np.mean([RUN_SPEEDS[r] for r in (251, 252, 253)])
    med = np.median([TABLE4[r].log10_xhat for r in (251, 252, 253)], axis=0)
    assert_allclose(np.diag(table4_weights([v])[0])[:4], 10.0 ** (-2 * med[:4]), rtol=1e-9)
    env = LQRCostReward(_venv(speed=(2.0, 7.5)), None, 1.0, schedule=True, keep_env_reward=True)
    _, info = env.reset(seed=[1, 2], options={"speed": [2.2, 7.3]})
    assert_allclose(env._Q, table4_weights([2.2, 7.3]))


# ---------------------------------------------------------------------------------- training
TINY = {
    "total_timesteps": 1024,
    "env": {"num_envs": 8, "duration": 4.0},
    "ppo": {"n_steps": 32, "batch_size": 128, "n_epochs": 1},
    "eval": {"freq": 0},
    "checkpoint": {"freq": 0},
}


def _tiny_config(**options):
    from riders.rl.config import apply_overrides, config_from_dict

    data = config_to_dict(load_config(HUMANLIKE_YAML))
    over = [f"{s}.{k}={json.dumps(v)}" for s, d in TINY.items() if isinstance(d, dict) for k, v in d.items()]
    over += [f"total_timesteps={TINY['total_timesteps']}"] + [
        f"options.{k}={json.dumps(v)}" for k, v in options.items()
    ]
    return config_from_dict(apply_overrides(data, over))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A rider of the human-like config trained for 1024 steps (a smoke run: it does not ride yet)."""
    if not has_sb3:
        pytest.skip("needs the [rl] extra (torch, stable-baselines3)")
    from riders.rl.training import train

    config = _tiny_config()
    return config, train(config, tmp_path_factory.mktemp("hl") / "a", progress=False)


@pytest.mark.rl
def test_a_short_training_of_the_humanlike_config_is_deterministic(tiny_run, tmp_path):
    from riders.rl.training import train

    config, run = tiny_run
    a = PPORider.load(run)
    b = PPORider.load(train(config, tmp_path / "b", progress=False))
    assert a.constraints == constraints_of(config_to_dict(config))
    for k in a._arrays:
        assert_array_equal(a._arrays[k], b._arrays[k])
    PPORider.load(run, config=config)  # its constraints are the config's
    with pytest.raises(ValueError, match="constraints do not match the config .*ppo.yaml.*delay = 0.04"):
        PPORider.load(run, config=PPO_YAML)


@pytest.mark.rl
def test_the_rider_rides_exactly_as_the_training_env_fed_its_policy(tiny_run):
    """The training wrappers (sensing, lag, delay, bound) and PPORider's own steps agree."""
    from riders.rl.training import make_vector_env

    config = _tiny_config(sensor_noise=0.0)
    n, steps = 3, 150
    stack = make_vector_env(config, num_envs=n)
    plain = TreadmillVectorEnv(
        n, max_episode_steps=10_000, autoreset_mode="SameStep", dt=0.02, speed=(2.0, 7.5), max_torque=30.0
    )
    speeds = {"speed": [2.5, 4.0, 6.5]}
    o_stack, _ = stack.reset(seed=[5, 6, 7], options=speeds)
    o_plain, _ = plain.reset(seed=[5, 6, 7], options=speeds)
    rider = PPORider.load(tiny_run[1])
    inv = np.sqrt(rider._arrays["obs_var"] + rider.meta["epsilon"])
    start = np.ones(n, bool)
    for _ in range(steps):
        raw = np.asarray(o_stack, dtype=np.float64) * inv + rider._mean  # undo the fixed normalisation
        a = np.clip(rider.policy_mean(raw), -1, 1)[:, None]
        o_stack, _, _, _, i_stack = stack.step(a)
        T, _ = rider.predict(o_plain, episode_start=start)
        o_plain, _, term, trunc, i_plain = plain.step(T)
        start = term | trunc  # (a fall: both envs start the same new episode)
        assert_allclose(i_plain["T_delta"], i_stack["T_delta"], rtol=1e-5, atol=1e-6)
    assert_allclose(i_plain["phi"], i_stack["phi"], rtol=1e-5, atol=1e-8)


@pytest.mark.rl
def test_a_rider_file_edited_to_other_constraints_than_its_config_is_refused(tiny_run, tmp_path):
    meta, arrays = load_rider_file(Path(tiny_run[1]) / "rider.npz")
    meta["constraints"]["delay"] = 0.02  # claims another delay than its own training config
    path = tmp_path / "edited.npz"
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)
    with pytest.raises(ValueError, match="not a valid PPO rider file: its constraints do not match its own"):
        PPORider.load(path)
    with pytest.raises(ValueError, match="constraints do not match"):
        save_rider_file(tmp_path / "x.npz", {k: v for k, v in meta.items() if k != "format"}, arrays)
