"""The NumPy rider file (riders.ppo): every bad field is refused naming the file and the field, and
the loader never unpickles (the file is the format to share; SB3 run folders are trusted-only)."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

from riders.ppo import PPORider, load_rider_file, save_rider_file
from riders.ppo.rider_file import MAX_TORQUE_SCALE
from tests.riders.ppo.test_rider import synthetic


def _write_raw(path, meta, arrays):
    """A rider file written without the writer's validation (as a file from elsewhere may be)."""
    full = {"format": "bikegym-ppo-rider", "version": 1, **meta}
    np.savez(path, meta=np.array(json.dumps(full)), **arrays)
    return path


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("epsilon", -1e-8, "meta 'epsilon' must be a non-negative variance offset, got -1e-08"),
        ("epsilon", "small", "meta 'epsilon' must be a non-negative"),
        ("clip_obs", 0.0, "meta 'clip_obs' must be a positive bound"),
        ("clip_obs", -5.0, "meta 'clip_obs' must be a positive bound"),
        ("clip_obs", math.nan, "meta 'clip_obs' must be a positive bound"),
        ("torque_scale", 1e300, f"meta 'torque_scale' must be a torque in \\(0, {MAX_TORQUE_SCALE:g}\\] N m"),
        ("torque_scale", "10", "meta 'torque_scale' must be a torque"),
        ("dt", True, "meta 'dt' must be a positive control period \\[s\\], got True"),
        ("dt", [0.02], "meta 'dt' must be a positive control period"),
        ("n_layers", True, "meta 'n_layers' must be a positive integer, got True"),
        ("activation", ["tanh"], "meta 'activation' \\['tanh'\\] is not one of"),
        ("observe_lag", "yes", "meta 'observe_lag' must be true or false"),
        (
            "neuromuscular",
            {"wc": "fast", "zeta": 0.7},
            "meta 'neuromuscular' 'wc' must be a positive frequency",
        ),
        ("neuromuscular", [1, 2], "meta 'neuromuscular' must be null or"),
    ],
)
def test_bad_meta_fields_are_refused_naming_file_and_field(tmp_path, key, value, message):
    meta, arrays = synthetic()
    meta[key] = value
    path = _write_raw(tmp_path / "bad.npz", meta, arrays)
    with pytest.raises(ValueError, match=message) as exc:
        PPORider.load(path)
    assert str(path) in str(exc.value)
    with pytest.raises(ValueError, match=message):  # the writer refuses what the loader refuses
        save_rider_file(tmp_path / "never.npz", meta, arrays)
    assert not (tmp_path / "never.npz").exists()


@pytest.mark.parametrize(
    "name, change, message",
    [
        ("w0", lambda a: a + 1j * a, "array 'w0' must hold real numbers, got complex numbers"),
        ("b1", lambda a: a.astype(str), "array 'b1' must hold real numbers, got strings"),
        ("obs_var", lambda a: a > 0, "array 'obs_var' must hold real numbers, got booleans"),
        ("log_std", lambda a: np.array([np.inf]), "array 'log_std' holds non-finite values"),
        ("obs_var", lambda a: -a, "array 'obs_var' holds negative values"),
    ],
)
def test_bad_arrays_are_refused_naming_file_and_array(tmp_path, name, change, message):
    meta, arrays = synthetic()
    arrays[name] = change(arrays[name])
    path = _write_raw(tmp_path / "bad.npz", meta, arrays)
    with pytest.raises(ValueError, match=message) as exc:
        load_rider_file(path)
    assert str(path) in str(exc.value)


def test_meta_that_is_not_a_json_string_is_refused(tmp_path):
    meta, arrays = synthetic()
    path = tmp_path / "m.npz"
    np.savez(path, meta=np.arange(3.0), **arrays)
    with pytest.raises(ValueError, match="'meta' must be a JSON string"):
        load_rider_file(path)


class _Payload:
    """Unpickling this object would create a marker file (a harmless stand-in for any code)."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (self.marker,))


def test_the_rider_file_loader_never_unpickles(tmp_path):
    marker = tmp_path / "code-ran"
    meta, arrays = synthetic()
    arrays["w0"] = np.array([_Payload(marker)], dtype=object)
    path = tmp_path / "crafted.npz"
    np.savez(path, meta=np.array(json.dumps({"format": "bikegym-ppo-rider", "version": 1, **meta})), **arrays)
    with np.load(path, allow_pickle=True) as z:  # the payload is real: pickle would run it
        z["w0"]
    assert marker.exists()
    marker.unlink()
    with pytest.raises(ValueError, match="array 'w0' holds Python objects .* refused"):
        PPORider.load(path)
    with pytest.raises(ValueError, match="only pickle can load"):
        PPORider.load(tmp_path / "crafted.npz")
    assert not marker.exists()


def test_a_valid_file_still_loads(tmp_path):
    meta, arrays = synthetic(neuromuscular=True, observe_lag=False)
    rider = PPORider.load(save_rider_file(tmp_path / "ok.npz", meta, arrays))
    assert rider.neuromuscular is not None and rider.torque_scale == 10.0
