"""Hostile PPO rider files: small files that declared huge sizes or absurd numbers (a fuzz campaign).

A 10-30 kB ``rider.npz`` with ``n_layers = 1e8`` ran out of memory after 26 s, one with
``constraints.delay = 1e7`` allocated 3.7 GiB in ``predict``; a huge ``wc``, a deeply nested
``meta`` or ``config.options = 5`` raised raw errors (also through ``bikegym-evaluate-ppo``);
weights of 1e308 passed and ``predict`` returned NaN. Each is now refused, naming the file and
the entry, before anything is allocated.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from riders.ppo import PPORider, load_rider_file
from riders.ppo.rider_file import MAX_LAYERS, MAX_WEIGHT
from tests.riders.ppo.test_rider import synthetic

PRETRAINED = "riders/ppo/pretrained/rider.npz"


def _write_raw(path, meta, arrays, compressed=False):
    full = {"format": "bikegym-ppo-rider", "version": 1, **meta}
    (np.savez_compressed if compressed else np.savez)(path, meta=np.array(json.dumps(full)), **arrays)
    return path


def _refused(path, needle):
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="is not a valid PPO rider file") as info:
        load_rider_file(path)
    assert time.perf_counter() - t0 < 5
    assert needle in str(info.value), str(info.value)
    return str(info.value)


def _constraints(**changes):
    c = {
        "neuromuscular": None, "observe_lag": False, "delay": 0.0, "observe_delay": False,
        "sensed": ["phi", "delta", "phi_dot", "delta_dot", "psi", "y_P", "y_Q", "v"], "coarse": {},
        "sensor_noise": [0.0] * 8, "max_torque": 50.0, "torque_scale": 10.0, "effort_reward": 0.1,
        "lqr_cost": None, "torque_rate_cost": 0.0, "gain_schedule": None, "policy_copy": False,
    }  # fmt: skip
    c.update(changes)
    return c


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"n_layers": 100_000_000}, f"must be at most {MAX_LAYERS}"),
        ({"n_layers": 10**400}, "must be at most"),
        ({"dt": 1e-300}, "control period of"),
        ({"dt": 10**400}, "'dt' must be a positive control period"),
        ({"neuromuscular": {"wc": 1e300, "zeta": 0.7}}, "'wc' must be a positive frequency [rad/s] of at most"),
        ({"neuromuscular": {"wc": 10**400, "zeta": 0.7}}, "'wc' must be a positive frequency"),
        ({"neuromuscular": {"wc": 13.6, "zeta": 1e9}}, "'zeta'"),
        ({"constraints": _constraints(delay=1e7)}, "delay must be a delay of 0-1 s"),
        ({"constraints": _constraints(delay="0.1")}, "delay must be a delay"),
        ({"constraints": _constraints(sensor_noise=[1e300] * 8)}, "sensor_noise must hold numbers"),
        ({"constraints": _constraints(coarse={"phi": -1.0})}, "coarse must hold numbers"),
        ({"constraints": _constraints(), "config": {"options": 5}}, "meta config 'options' must be a JSON object"),
        ({"constraints": _constraints(), "config": {"env": [1]}}, "meta config 'env' must be a JSON object"),
        ({"constraints": _constraints(), "config": {"env": {"kwargs": 5}}}, "cannot be read as a training config"),
        ({"constraints": _constraints(), "config": {"options": {"delay": "x"}}}, "meta config"),
        ({"config": 5}, "meta config must be a JSON object"),
        ({"deep": json.loads("[" * 500 + "]" * 500)}, "nested more than"),
    ],
)  # fmt: skip
def test_a_hostile_meta_is_refused_before_anything_is_allocated(tmp_path, change, needle):
    meta, arrays = synthetic()
    meta.update(change)
    _refused(_write_raw(tmp_path / "r.npz", meta, arrays), needle)


def test_meta_json_too_deep_for_python_is_refused(tmp_path):
    meta, arrays = synthetic()
    text = json.dumps({"format": "bikegym-ppo-rider", "version": 1, **meta})
    text = text[:-1] + ', "deep": ' + "[" * 100_000 + "]" * 100_000 + "}"
    path = tmp_path / "r.npz"
    np.savez_compressed(path, meta=np.array(text), **arrays)
    _refused(path, "nested too deeply")


@pytest.mark.parametrize(
    ("name", "value", "needle"),
    [
        ("w0", 1e308, f"not below {MAX_WEIGHT:g}"),
        ("b1", -1e7, "'b1' holds a value of magnitude"),
        ("obs_mean", 1e300, "'obs_mean'"),
        ("log_std", 800.0, "'log_std' must be within"),
        ("obs_var", 0.0, "input scales"),
    ],
)
def test_weights_of_an_absurd_magnitude_are_refused(tmp_path, name, value, needle):
    meta, arrays = synthetic()
    arrays[name] = np.full_like(arrays[name], value)
    if name == "obs_var":
        meta["epsilon"] = 1e-300
    _refused(_write_raw(tmp_path / "r.npz", meta, arrays), needle)


def test_the_largest_allowed_weights_give_a_finite_command():
    meta, arrays = synthetic()
    for key in list(arrays):
        if key[0] in "wb":
            arrays[key] = np.sign(arrays[key]) * (MAX_WEIGHT * 0.999)
    rider = PPORider(meta, arrays)
    obs = np.full((3, 8), 1e3)
    action, _ = rider.predict(obs, episode_start=np.ones(3, bool))
    assert np.all(np.isfinite(action))


def test_a_small_file_declaring_a_huge_array_is_refused(tmp_path):
    # a compressed entry declaring 1e8 float64 (800 MB) in a file of a few kB
    meta, arrays = synthetic()
    path = _write_raw(
        tmp_path / "r.npz", meta, {**arrays, "w0": np.zeros((100_000_000 // 8, 8))}, compressed=True
    )
    assert path.stat().st_size < 2_000_000
    with pytest.raises(ValueError, match="corrupt|do not take|not a valid"):
        load_rider_file(path)


def test_the_shipped_riders_are_within_the_bounds():
    for path in (PRETRAINED, "riders/ppo/pretrained/humanlike/rider.npz"):
        load_rider_file(path)


def test_evaluate_ppo_refuses_a_hostile_rider_with_one_line(tmp_path, capsys):
    from riders.cli.evaluate_ppo import main

    meta, arrays = synthetic()
    for change in ({"n_layers": 100_000_000}, {"constraints": _constraints(), "config": {"options": 5}}):
        path = _write_raw(tmp_path / "r.npz", {**meta, **change}, arrays)
        code = main(
            ["--rider", str(path), "--episodes", "1", "--duration", "1", "--no-progress", "--no-cache"]
        )
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1 and "not a valid PPO rider file" in err, err
