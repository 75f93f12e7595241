"""Human constraints of the learned rider (riders.ppo.constraints) and the human-like pre-trained rider.

The wrapper and rider tests need no torch; the training smoke run and the rider-vs-training-env
equivalence skip without Stable-Baselines3.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from bikegym.envs.vector import TreadmillVectorEnv
from riders import paper
from riders.ppo import PRETRAINED_DIR, PPORider, load_rider_file, save_rider_file
from riders.ppo.constraints import check_constraints, constraints_of, sense, sensing_arrays
from riders.rl.config import ConfigError, config_to_dict, load_config, save_config
from riders.rl.wrappers import (
    DelayWrapper,
    LQRCostReward,
    SensedObservation,
    TorqueRateCost,
    table4_weights,
)
from tests.helpers import HUMANLIKE_STUDY_SH, HUMANLIKE_YAML, PPO_YAML, TINY_HUMANLIKE

HUMANLIKE_DIR = PRETRAINED_DIR / "humanlike"


def _venv(n=2, steps=5, speed=4.0, **kw):
    return TreadmillVectorEnv(
        n, max_episode_steps=steps, autoreset_mode="SameStep", dt=0.02, speed=speed, **kw
    )


# ------------------------------------------------------------------------------------ config
def test_the_humanlike_config_round_trips(tmp_path):
    config = load_config(HUMANLIKE_YAML)
    opt = config.options  # the values train/humanlike.yaml sets
    assert opt.neuromuscular and not opt.policy_copy and opt.delay == 0.0 and opt.gain_schedule == 2
    assert (
        "delta" not in opt.sensed and "y_Q" not in opt.sensed and config.env.kwargs["lateral_reward"] == 0.0
    )
    assert config.env.kwargs["max_torque"] == 30.0
    save_config(config, tmp_path / "c.yaml")
    assert load_config(tmp_path / "c.yaml") == config


def test_every_variant_of_the_study_script_is_a_valid_config():
    """train/humanlike_study.sh's overrides give valid configs with the constraint each names."""
    import re
    import shlex

    from riders.rl.config import apply_overrides, config_from_dict

    script = HUMANLIKE_STUDY_SH.read_text()
    default = re.search(r"variants=\$\{\*:-([^}]*)\}", script).group(1).split()
    cases = dict(re.findall(r"^\s+(\w+)\) (.*?) ;;$", script, flags=re.M))
    assert sorted(default) == sorted(set(cases) - {"*"})
    configs = {}
    for name in default:
        body = cases[name]
        base = HUMANLIKE_YAML if "cfg=train/humanlike.yaml" in body else PPO_YAML
        words = shlex.split(body.split("set --", 1)[1])
        over = [w for k, w in zip(words, words[1:], strict=False) if k == "-s"]
        configs[name] = config_from_dict(apply_overrides(config_to_dict(load_config(base)), over))
    assert configs["humanlike"] == load_config(HUMANLIKE_YAML)
    assert configs["plain"] == load_config(PPO_YAML)
    # the values the script's variants set
    assert configs["lag"].options.neuromuscular and configs["delay"].options.delay == 0.04
    assert configs["effort"].env.kwargs["effort_reward"] == 5.0
    assert (
        configs["table4"].options.lqr_cost.schedule and configs["table4"].options.lqr_cost.alive_bonus == 0.0
    )
    assert configs["table4alive"].options.lqr_cost.alive_bonus == 10.0


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("options.delay=0.03", "not a whole number of control periods"),
        ("options.delay=-0.02", "options.delay"),
        ("options.sensed=[phi, roll]", "options.sensed"),
        ("options.sensed=[phi, delta]", "'v' included"),
        ("options.coarse={psi: -1}", "options.coarse.psi"),
        ("options.lqr_cost={schedule: true, run_id: 252}", r"exactly one of Q or run_id \(or schedule"),
        ("options.torque_rate_cost=-1.0", r"options.torque_rate_cost.*non-negative weight"),
        ("options.torque_rate_cost=.nan", r"options.torque_rate_cost = nan .*finite number"),
        ("options.gain_schedule=5", r"options.gain_schedule = 5 .*degree 0-4"),
        ("normalize.obs_scale=null", r"options.gain_schedule = 2 .*fixed scales"),
        ("options.observe_lag=false", r"options.policy_copy = False .*observe_lag, observe_delay"),
    ],
)
def test_bad_constraint_values_are_clear_errors(override, message):
    extra = {  # what makes the override the only wrong value
        "normalize.obs_scale=null": ["options.gain_schedule=2", "normalize.obs_offset=null"],
        "options.observe_lag=false": ["options.policy_copy=false", "options.observe_delay=false"],
    }.get(override, [])
    with pytest.raises(ConfigError, match=message):
        load_config(HUMANLIKE_YAML, overrides=[*extra, override])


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


def test_the_torque_rate_cost_pays_for_handlebar_torque_changes_and_resets_at_episode_ends():
    inner, plain = _venv(steps=4), _venv(steps=4)
    env = TorqueRateCost(inner, weight=3.0, unit=30.0)
    env.reset(seed=[1, 2])
    plain.reset(seed=[1, 2])
    torques = [[1.0, -2.0], [1.5, -2.0], [0.5, 1.0], [-1.0, 0.0], [2.0, 2.0]]
    previous = np.zeros(2)
    for k, T in enumerate(torques):
        _, r, term, trunc, info = env.step(np.array(T)[:, None])
        _, r_plain, *_ = plain.step(np.array(T)[:, None])
        term_k = -(((np.array(T) - previous) / (30.0 * 0.02)) ** 2)
        assert_allclose(info["reward_terms"]["torque_rate"], term_k, rtol=1e-12)
        assert_allclose(r, r_plain + 0.02 * 3.0 * term_k, rtol=1e-12)  # on top of the env's reward
        previous = np.array(T)
        if k == 3:  # the 4-step episodes end here: the next episode's first change is from 0
            assert trunc.all()
            previous = np.zeros(2)
    env.reset(seed=[1, 2], options={"reset_mask": [True, False]})
    assert_allclose(env.previous, [0.0, 2.0])  # only the reset sub-env forgets its torque
    with pytest.raises(ValueError, match="weight must be positive"):
        TorqueRateCost(_venv(), weight=0.0, unit=30.0)


def test_the_gain_schedule_features_are_the_inputs_times_powers_of_the_speed():
    from riders.ppo.constraints import schedule_features
    from riders.rl.wrappers import ScheduleFeatures

    h = np.arange(16.0).reshape(2, 8) / 10
    s = h[:, 7:8]
    assert_allclose(schedule_features(h, 2), np.hstack([h, s * h, s * s * h]), rtol=1e-15)
    assert_array_equal(schedule_features(h, 0), h)
    env = ScheduleFeatures(_venv(), 2)
    obs, _ = env.reset(seed=[1, 2])
    assert obs.shape == (2, 24) and env.single_observation_space.shape == (24,)
    assert_allclose(obs[:, 16:], obs[:, 7:8] ** 2 * obs[:, :8], rtol=1e-6)


def test_rider_files_from_before_the_torque_rate_cost_load_as_without_it():
    config = config_to_dict(load_config(PPO_YAML))  # an MLP, every command observed, no rate cost
    stored = constraints_of(config)
    del (
        stored["torque_rate_cost"],
        stored["gain_schedule"],
        stored["policy_copy"],
    )  # written before they existed
    check_constraints(stored, config, "old.npz", "its config")
    config["options"]["torque_rate_cost"] = 2.0
    with pytest.raises(ValueError, match=r"torque_rate_cost = 0.0 \(the config gives 2.0\)"):
        check_constraints(stored, config, "old.npz", "the config")


# -------------------------------------------------------------------------- the rider file
@pytest.fixture(scope="module")
def humanlike():
    return PPORider.pretrained("humanlike")


def test_the_humanlike_rider_predicts_one_observation_and_a_batch(humanlike):
    assert humanlike.neuromuscular and humanlike.delay == 0.0 and humanlike.max_torque == 30.0
    assert humanlike.gain_schedule == 2 and len(humanlike._layers) == 1  # a gain-scheduled linear feedback
    obs = np.array([0.02, 0.01, 0.1, 0.0, 0.0, 0.1, 0.1, 4.0], dtype=np.float32)
    command = 30.0 * float(humanlike.policy_mean(np.r_[obs, 0.0, 0.0][None])[0])  # [N m], lag at rest
    a, state = humanlike.predict(obs, episode_start=[True])
    assert a.shape == (1,) and len(state) == 3  # count, held command, lag state (no delay line)
    assert 0.0 < a[0] / command < 0.05  # G_nm from rest passes little of a step in its first period
    batch = np.stack([obs, -obs])
    batch[1, 7] = 4.0
    b, state = humanlike.predict(batch, episode_start=[True, True])
    assert b.shape == (2, 1) and state[2].shape == (2, 2)
    assert_allclose(b[0, 0], a[0], rtol=1e-6)  # row 0 as the single observation
    assert b[1, 0] != b[0, 0]


def _episode_starts_reset(rider, fresh, moving):
    """Step two rows, restart row 0: it rides as a fresh rider's first step; row 1 keeps its state."""
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(2, 8)) * [0.02, 0.02, 0.1, 0.2, 0.02, 0.1, 0.1, 0] + np.array([0] * 7 + [4.0])
    for k in range(6):
        _, state = rider.predict(obs, episode_start=np.array([k == 0, k == 0]))
    assert all(np.all(state[i] != 0) for i in moving)
    a, state = rider.predict(obs, episode_start=np.array([True, False]))
    f, fstate = fresh.predict(obs[:1], episode_start=[True])
    assert_allclose(a[0], f[0], rtol=1e-12)  # (a batch and a single row may differ in the last bit)
    for s, fs in zip(state, fstate, strict=True):
        assert_allclose(np.asarray(s)[0], np.asarray(fs)[0], rtol=1e-12, atol=1e-15)  # row 0 from rest
    assert all(np.all(state[i][1] != 0) for i in moving)  # row 1 kept its state


def test_episode_starts_reset_the_humanlike_riders_lag():
    _episode_starts_reset(PPORider.pretrained("humanlike"), PPORider.pretrained("humanlike"), moving=[2])


def test_the_humanlike_rider_rides_the_env_period_that_divides_its_own(humanlike):
    fine = humanlike.with_dt(0.005)
    assert fine.hold == 4 and fine.delay_steps == 0
    with pytest.raises(ValueError, match="can ride an env whose period divides it"):
        PPORider.pretrained("humanlike", dt=0.003)
    with pytest.raises(ValueError, match="unknown pre-trained rider 'human'"):
        PPORider.pretrained("human")


def test_the_shipped_humanlike_rider_was_trained_by_the_committed_config():
    config = load_config(HUMANLIKE_YAML)
    assert load_config(HUMANLIKE_DIR / "config.yaml") == config  # the copy shipped beside the rider
    meta, _ = load_rider_file(HUMANLIKE_DIR / "rider.npz")
    check_constraints(meta["constraints"], config_to_dict(config), "rider.npz", "train/humanlike.yaml")
    with pytest.raises(
        ValueError, match="constraints do not match the config .*ppo.yaml.*policy_copy = False"
    ):
        PPORider.load(HUMANLIKE_DIR, config=PPO_YAML)
    with pytest.raises(ValueError, match="records no human constraints"):
        PPORider.load(PRETRAINED_DIR, config=HUMANLIKE_YAML)


def test_the_shipped_identification_is_of_the_shipped_rider():
    """``identified.json`` (the study's record, read by the report) belongs to ``rider.npz``."""
    data = json.loads((HUMANLIKE_DIR / "identified.json").read_text())
    meta, _ = load_rider_file(HUMANLIKE_DIR / "rider.npz")
    check_constraints(data["constraints"], meta["config"], "identified.json", "the shipped rider")
    assert [e["run"] for e in data["identified"]] == list(paper.RUN_IDS)  # all 15 Table 3 speeds
    for e in data["identified"]:  # each pass is what the issue defines it to be
        within = all(1 / 1.5 <= e["ratio_to_fit"][k] <= 1.5 for k in e["ratio_to_fit"])
        assert e["pass"] == (e["human_structure"] and within and e["reduced_vaf"] >= 90.0)


def test_the_humanlike_rider_passes_the_gain_test_at_most_table3_speeds():
    """Issue 14's gain goal, on the shipped identification (9 of 15; docs/ppo.md, 'The human-like rider')."""
    data = json.loads((HUMANLIKE_DIR / "identified.json").read_text())
    assert sum(e["pass"] for e in data["identified"]) > len(data["identified"]) / 2
    assert all(e["reduced_vaf"] >= 90.0 for e in data["identified"])


# ---------------------------------------------------------------------------------- training
def _tiny_config(**options):
    """``train/humanlike.yaml`` on the ``TINY_HUMANLIKE`` budget, with ``options.<key>`` overrides."""
    from riders.rl.config import apply_overrides, config_from_dict

    data = config_to_dict(load_config(HUMANLIKE_YAML))
    over = [*TINY_HUMANLIKE, *(f"options.{k}={json.dumps(v)}" for k, v in options.items())]
    return config_from_dict(apply_overrides(data, over))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A rider of the human-like config trained for 1024 steps (a smoke run: it does not ride yet)."""
    from riders.rl.training import train

    config = _tiny_config()
    return config, train(config, tmp_path_factory.mktemp("hl") / "a", progress=False)


@pytest.fixture(scope="module")
def tiny_delayed_run(tmp_path_factory):
    """The same smoke run with a 20 ms delay whose pending command the policy sees (the copy on)."""
    from riders.rl.training import train

    config = _tiny_config(delay=0.02, policy_copy=True)
    return config, train(config, tmp_path_factory.mktemp("hl") / "d", progress=False)


@pytest.mark.rl
def test_episode_starts_reset_the_lag_and_the_delay_line(tiny_delayed_run):
    rider = PPORider.load(tiny_delayed_run[1], dt=0.02)  # at its training period
    assert rider.delay_steps == 1
    fresh = PPORider.load(tiny_delayed_run[1], dt=0.02)
    _episode_starts_reset(rider, fresh, moving=[2, 3])  # lag, pending command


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
    with pytest.raises(
        ValueError, match="constraints do not match the config .*ppo.yaml.*policy_copy = False"
    ):
        PPORider.load(run, config=PPO_YAML)


@pytest.mark.rl
@pytest.mark.parametrize(
    ("run", "options"), [("tiny_run", {}), ("tiny_delayed_run", {"delay": 0.02, "policy_copy": True})]
)
def test_the_rider_rides_exactly_as_the_training_env_fed_its_policy(run, options, request):
    """The training wrappers (sensing, lag, delay, bound) and PPORider's own steps agree."""
    from riders.rl.training import make_vector_env

    tiny_run = request.getfixturevalue(run)
    config = _tiny_config(sensor_noise=0.0, **options)
    n, steps = 3, 150
    stack = make_vector_env(config, num_envs=n)
    plain = TreadmillVectorEnv(  # the training env without the wrappers (same speed range, bound, rewards)
        n,
        max_episode_steps=10_000,
        autoreset_mode="SameStep",
        dt=0.02,
        speed=tuple(config.env.speed),
        **config.env.kwargs,
    )
    speeds = {"speed": [2.5, 4.0, 6.5]}
    o_stack, _ = stack.reset(seed=[5, 6, 7], options=speeds)
    o_plain, _ = plain.reset(seed=[5, 6, 7], options=speeds)
    rider = PPORider.load(tiny_run[1], dt=0.02)  # the training env's period
    inv = np.sqrt(rider._arrays["obs_var"] + rider.meta["epsilon"])
    start = np.ones(n, bool)
    for _ in range(steps):
        # undo the fixed normalisation of the schedule's first block [o, s o, s^2 o] (o itself)
        raw = np.asarray(o_stack, dtype=np.float64)[:, : inv.size] * inv + rider._mean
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
    meta["constraints"]["delay"] = 0.04  # claims another delay than its own training config
    path = tmp_path / "edited.npz"
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)
    with pytest.raises(ValueError, match="not a valid PPO rider file: its constraints do not match its own"):
        PPORider.load(path)
    with pytest.raises(ValueError, match="constraints do not match"):
        save_rider_file(tmp_path / "x.npz", {k: v for k, v in meta.items() if k != "format"}, arrays)


@pytest.mark.rl
def test_the_rider_at_the_envs_200_hz_rides_as_at_its_training_period(tiny_delayed_run):
    """Held commands and the delay line at 0.005 s give the 0.02 s ride exactly (sampled alike).

    The rider's lag is removed here (its policy's lag inputs dropped): the lag's period-mean
    output at 0.02 s is a coarser torque than its 0.005 s one (``tests/riders/ppo/test_rider.py``).
    """
    meta, arrays = load_rider_file(Path(tiny_delayed_run[1]) / "rider.npz")
    meta["config"]["options"].update(neuromuscular=False, observe_lag=False)
    meta.update(neuromuscular=None, observe_lag=False, constraints=constraints_of(meta["config"]))
    width = arrays["obs_mean"].size
    keep = np.r_[0:8, 10:width]  # observation and pending commands, no lag state
    blocks = arrays["w0"].shape[1] // width  # the gain schedule's blocks [o, s o, s^2 o]
    arrays.update(
        obs_mean=arrays["obs_mean"][keep],
        obs_var=arrays["obs_var"][keep],
        w0=arrays["w0"][:, np.concatenate([keep + j * width for j in range(blocks)])],
    )
    coarse = PPORider(meta, arrays, dt=0.02)
    fine = coarse.with_dt(0.005)
    assert coarse.delay_steps == 1 and fine.delay_steps == 4 and fine.neuromuscular is None
    logs = []
    for rider, dt in ((coarse, 0.02), (fine, 0.005)):
        env = TreadmillVectorEnv(1, max_episode_steps=10_000, autoreset_mode="SameStep", dt=dt, speed=5.0)
        obs, _ = env.reset(seed=[3])
        phi = []
        for k in range(int(round(1.5 / dt))):
            T, _ = rider.predict(obs, episode_start=[k == 0])
            obs, _, _, _, info = env.step(T)
            phi.append(float(info["phi"][0]))
        logs.append(np.array(phi))
    assert np.abs(logs[0]).max() > 1e-3  # it moved
    assert_allclose(logs[1][3::4], logs[0], rtol=1e-9, atol=1e-12)


@pytest.mark.rl
def test_a_gain_scheduled_linear_rider_is_the_trained_policy(tmp_path):
    """The rider file of ``options.gain_schedule`` gives the SB3 policy's mean on the same inputs.

    With ``policy_copy: false`` the policy's weights on the efference copy (lag state, pending
    command) stay exactly zero through training: only the value net reads them.
    """
    import torch
    from stable_baselines3 import PPO

    from riders.ppo.constraints import schedule_features
    from riders.rl.training import copy_columns, fixed_obs_scales, train

    config = _tiny_config(gain_schedule=1, policy_copy=False, torque_rate_cost=1.0, delay=0.02)
    run = train(config, tmp_path / "linear", progress=False)
    rider = PPORider.load(run, config=config)
    assert rider.gain_schedule == 1 and len(rider._layers) == 1  # one linear layer, no hidden ones
    w = rider._layers[0][0]
    assert w.shape == (1, 22)  # on [o, s o] of 8 observations, 2 lag states, 1 pending command
    cols = copy_columns(config)
    assert cols == [8, 9, 10, 19, 20, 21] and np.all(w[:, cols] == 0) and np.all(np.delete(w, cols) != 0)
    rng = np.random.default_rng(3)
    x = rng.normal(size=(5, 11)) * [0.05, 0.0, 0.3, 0.5, 0.05, 0.1, 0.0, 0.0, 2.0, 20.0, 2.0]  # no delta, y_Q
    x[:, 7] = [2.2, 3.2, 4.3, 6.1, 7.3]
    offset, scale = fixed_obs_scales(config)
    features = schedule_features((x - offset) / scale, 1)
    model = PPO.load(Path(run) / "model.zip", device="cpu")
    with torch.no_grad():
        mean = model.policy.get_distribution(torch.as_tensor(features, dtype=torch.float32)).distribution.mean
    assert_allclose(rider.policy_mean(x), mean.numpy()[:, 0], rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------------------------- the study
def test_the_human_fit_with_a_40_ms_delay_falls_at_4_25_m_s():
    """docs/ppo.md, 'The delay': people's identified controller does not ride with 40 ms more delay."""
    from riders.studies.humanlike import LIGHT, human_fit_with_delay

    res = human_fit_with_delay(0.04, (252,), LIGHT)
    (entry,) = res["identified"]
    assert entry["fell"] and not entry["reduced"] and not entry["pass"]


@pytest.mark.slow
def test_a_fast_lateral_position_loop_is_identified_as_a_steer_angle_gain():
    """docs/ppo.md, 'Why these constraints': people's controller with a lateral-position loop.

    With a slow loop (tau_y = 4 s) the reduced model at 2.19 m/s keeps the human set; with a fast
    one (1.5 s) it keeps kdelta_p in place of kphi_p.
    """
    from riders.studies.humanlike import LIGHT, human_fit_with_delay

    (slow,) = human_fit_with_delay(0.0, (250,), LIGHT, tau_y=4.0)["identified"]
    (fast,) = human_fit_with_delay(0.0, (250,), LIGHT, tau_y=1.5)["identified"]
    assert slow["human_structure"] and slow["pass"] and fast["outer"]["ky_p"] > 2.5 * slow["outer"]["ky_p"]
    assert "kdelta_p" in fast["reduced"] and "kphi_p" not in fast["reduced"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "give riders"),
        (["some_run", "--human-fit-tau-y", "4"], "--human-fit-tau-y needs --human-fit-delay"),
        (["--human-fit-delay", "0", "--human-fit-tau-y", "-1"], "must be a positive time constant"),
        (["--human-fit-delay", "0.003"], "not a whole number of control periods"),
        (["--human-fit-delay", "-1"], r"must be a delay in \[0, 1\] s"),
        (["some_run", "--episodes", "0"], "expected a positive integer, got '0'"),
        (["some_run", "--runs", "250,x"], "--runs '250,x': invalid literal"),
        (["some_run", "--runs", "999"], "unknown run id 999"),
    ],
)
def test_the_study_command_refuses_bad_input_with_exit_2(argv, message, tmp_path, capsys):
    from riders.cli.humanlike_study import main

    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path)])
    assert exc.value.code == 2 and re.search(message, capsys.readouterr().err)
