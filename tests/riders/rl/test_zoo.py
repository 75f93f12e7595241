"""train/zoo/ppo.yml and riders.rl.zoo: the zoo hyperparameter file, its wrappers, the zoo-run exporter.

The exporter is tested on a run folder laid out as rl-baselines3-zoo writes one (its
``config.yml`` dumped the way zoo dumps it), with a model trained by SB3 on single envs wrapped
as zoo wraps them, so that it needs no rl_zoo3; one test runs zoo itself when it is installed
(the ``[zoo]`` extra, not in the test command).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections import OrderedDict

import gymnasium as gym
import numpy as np
import pytest
import yaml
from numpy.testing import assert_allclose

import bikegym  # noqa: F401  (registers the env)
from riders.rl.config import ConfigError, config_to_dict, load_config
from riders.rl.wrappers import FixedObsNormalizationEnv, ScaledActionEnv
from riders.rl.zoo import read_zoo_yaml, zoo_config, zoo_hyperparams
from tests.helpers import PPO_YAML, ROOT, ZOO_YML, importable

ENV = "bikegym/Treadmill-v0"


def test_the_zoo_file_trains_what_train_ppo_yaml_trains():
    zoo = config_to_dict(zoo_config(zoo_hyperparams(ZOO_YML)))
    ours = config_to_dict(load_config(PPO_YAML))
    for section in ("env", "options", "normalize", "ppo"):
        assert zoo[section] == ours[section], section
    assert zoo["total_timesteps"] == ours["total_timesteps"]


def test_the_single_env_wrappers_transform_as_the_batched_ones():
    hp = zoo_hyperparams(ZOO_YML)
    (obs_spec,), (act_spec,) = (list(w.values()) for w in hp["env_wrapper"])
    kwargs = dict(hp["env_kwargs"])
    env = gym.make(ENV, **kwargs)
    wrapped = ScaledActionEnv(FixedObsNormalizationEnv(env, **obs_spec), **act_spec)
    assert wrapped.action_space.low[0] == -1.0 and wrapped.action_space.high[0] == 1.0
    assert env.unwrapped.dt == 0.02 and env.spec.max_episode_steps == 3000
    raw, _ = env.reset(seed=5)
    obs, _ = wrapped.reset(seed=5)
    assert_allclose(obs, (raw - np.array(obs_spec["offset"])) / np.array(obs_spec["scale"]), rtol=1e-6)
    _, _, _, _, info = wrapped.step(np.array([0.3], dtype=np.float32))
    assert info["T_delta"] == pytest.approx(3.0)  # 0.3 of 10 N m
    _, _, _, _, info = wrapped.step(np.array([4.0], dtype=np.float32))
    assert info["T_delta"] == pytest.approx(10.0)  # clipped to [-1, 1] (documented)
    with pytest.raises(ValueError, match="scale positive"):
        FixedObsNormalizationEnv(env, [0.0] * 8, [0.0] * 8)
    with pytest.raises(ValueError, match="torque_scale"):
        ScaledActionEnv(env, -1.0)


def test_zoo_ordered_dict_yaml_is_read_without_python_objects(tmp_path):
    path = tmp_path / "config.yml"
    path.write_text(yaml.dump(OrderedDict([("n_timesteps", 10.0), ("gamma", 0.9)])))  # as zoo writes it
    assert read_zoo_yaml(path) == {"n_timesteps": 10.0, "gamma": 0.9}
    path.write_text("!!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        read_zoo_yaml(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"normalize": {"norm_obs": True, "norm_reward": True}}, "norm_obs true"),
        ({"normalize": "dict(norm_obs=False)"}, "Python text"),
        (
            {"env_wrapper": ["riders.rl.wrappers.FixedObsNormalizationEnv"]},
            "no riders.rl.wrappers.ScaledActionEnv",
        ),
        ({"env_wrapper": ["gymnasium.wrappers.ClipAction"]}, "cannot be described by a rider file"),
        ({"learning_rate": "exp_1e-3"}, "lin_<number>"),
        ({"gamma": 1.5}, r"ppo.gamma"),
    ],
)
def test_zoo_settings_a_rider_file_cannot_describe_are_refused(change, message):
    hp = zoo_hyperparams(ZOO_YML)
    hp.update(change)
    with pytest.raises(ConfigError, match=message):
        zoo_config(hp)


def make_zoo_run(tmp_path, timesteps=512):
    """A run folder as rl_zoo3.train writes it, from SB3 on zoo-style wrapped single envs (for the
    tests marked ``rl``)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    hp = zoo_hyperparams(ZOO_YML)
    (obs_spec,), (act_spec,) = (list(w.values()) for w in hp["env_wrapper"])

    def wrap(env):
        return ScaledActionEnv(FixedObsNormalizationEnv(env, **obs_spec), **act_spec)

    venv = make_vec_env(ENV, n_envs=2, seed=0, env_kwargs=hp["env_kwargs"], wrapper_class=wrap)
    pk = dict(hp["policy_kwargs"])
    model = PPO(
        "MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, policy_kwargs=pk, seed=0, device="cpu"
    )
    model.learn(timesteps)
    run = tmp_path / "logs" / "ppo" / "bikegym-Treadmill-v0_1"
    (run / "bikegym-Treadmill-v0").mkdir(parents=True)
    model.save(run / "bikegym-Treadmill-v0.zip")
    saved = OrderedDict(sorted({**hp, "n_envs": 2, "n_steps": 128, "batch_size": 64, "n_epochs": 1}.items()))
    (run / "bikegym-Treadmill-v0" / "config.yml").write_text(yaml.dump(saved))
    (run / "bikegym-Treadmill-v0" / "args.yml").write_text(yaml.dump(OrderedDict([("seed", 0)])))
    return run, model, wrap, hp


@pytest.mark.rl
def test_an_exported_zoo_model_rides_as_the_model(tmp_path, capsys):
    from riders.cli.export_zoo import main
    from riders.ppo import PPORider

    run, model, wrap, hp = make_zoo_run(tmp_path)
    assert main(["export", str(run)]) == 0
    assert "rider.npz" in capsys.readouterr().out
    rider = PPORider.load(run / "rider.npz", dt=0.02)  # at its training period
    assert rider.dt == 0.02 and rider.meta["num_timesteps"] == model.num_timesteps
    # the same torque as the model on the same observations (raw for the rider, wrapped for the
    # model), along a real episode
    (obs_spec,) = hp["env_wrapper"][0].values()
    offset, scale = np.array(obs_spec["offset"]), np.array(obs_spec["scale"])
    wrapped = wrap(gym.make(ENV, **hp["env_kwargs"]))
    obs, _ = wrapped.reset(seed=3)
    for _ in range(50):
        a_model, _ = model.predict(obs, deterministic=True)
        a_rider, _ = rider.predict(obs * scale + offset)
        assert_allclose(a_rider, 10.0 * a_model, rtol=1e-4, atol=1e-5)
        obs, _, term, trunc, _ = wrapped.step(a_model)
        if term or trunc:
            break


@pytest.mark.rl
def test_export_errors_exit_2(tmp_path, capsys):
    from riders.cli.export_zoo import main

    assert main(["export", str(tmp_path)]) == 2
    assert "is not a zoo run folder" in capsys.readouterr().err
    run, _, _, _ = make_zoo_run(tmp_path, timesteps=256)
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    assert main(["export", str(run), "--model", str(tmp_path / "bad.zip")]) == 2
    assert "is not a Stable-Baselines3 model zip" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.rl
@pytest.mark.skipif(not importable("rl_zoo3"), reason="needs rl_zoo3 (the [zoo] extra)")
def test_rl_zoo3_trains_with_the_file_and_the_run_exports(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV, "--gym-packages", "bikegym"]
    cmd += ["-conf", str(ZOO_YML), "-n", "8192", "--eval-freq", "-1", "--num-threads", "1", "--seed", "0"]
    cmd += ["-f", str(tmp_path / "logs")]
    subprocess.run(cmd, check=True, cwd=tmp_path, env=env, capture_output=True, timeout=600)
    from riders.ppo import PPORider
    from riders.rl.zoo import export_zoo_run

    path = export_zoo_run(tmp_path / "logs" / "ppo" / "bikegym-Treadmill-v0_1")
    rider = PPORider.load(path)
    assert rider.meta["num_timesteps"] == 8192 and rider.meta["torque_scale"] == 10.0
