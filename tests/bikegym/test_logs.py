"""RunLog: the log the identification reads. Lossless files, validation, and the env's recording."""

from __future__ import annotations

import os

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from bikegym import RunLog
from bikegym.envs import PHYSICS_DT, TreadmillEnv, discrete_model
from bikegym.logs import COLUMN_UNITS, COLUMNS, METADATA_KEYS

STATE = ("phi", "delta", "phi_dot", "delta_dot", "psi", "y_P")


def awkward_log(n: int = 50) -> RunLog:  # n >= 4
    """Values that a lossy format would change: thirds, tiny and huge numbers, -0.0."""
    rng = np.random.default_rng(0)
    cols = {name: rng.standard_normal(n) / 3.0 for name in COLUMNS}
    cols["t"] = np.arange(n) * PHYSICS_DT
    cols["phi"][:4] = [-0.0, 5e-324, 1.7976931348623157e308, 1e-300]
    cols["v"] = np.full(n, 4.3)
    meta = {
        "bicycle": "schwab2013",
        "speed": 4.3,
        "seed": 12,
        "rider": None,
        "note": "é ∂",
        "pulses": [[1.0, 0.2, -150.5]],
    }
    return RunLog(cols, meta)


def test_columns_units_and_metadata_keys_are_the_documented_ones():
    assert COLUMNS == ("t", "v", "phi", "delta", "phi_dot", "delta_dot", "psi", "y_P", "y_Q", "w", "T_delta")
    assert COLUMN_UNITS["w"] == "N" and COLUMN_UNITS["T_delta"] == "N m" and COLUMN_UNITS["phi"] == "rad"
    log = RunLog(_columns(2))
    assert all(log.metadata[key] is None for key in METADATA_KEYS)
    assert log.phi is log["phi"] and len(log) == 2


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_round_trip_is_lossless(tmp_path, suffix):
    log = awkward_log()
    path = log.save(tmp_path / f"run{suffix}")
    back = RunLog.load(path)
    assert back == log
    for name in COLUMNS:  # bit for bit, the sign of zero included
        assert back[name].tobytes() == log[name].tobytes()
    assert back.metadata["note"] == "é ∂" and back.metadata["pulses"] == [[1.0, 0.2, -150.5]]
    assert [p.name for p in tmp_path.iterdir()] == [f"run{suffix}"]  # no temporary file left


def test_csv_layout_is_documented(tmp_path):
    path = awkward_log(4).to_csv(tmp_path / "run.csv")
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("# bikegym-runlog 1 {")
    assert lines[1] == ",".join(COLUMNS)
    assert len(lines) == 6
    empty = RunLog({c: np.zeros(0) for c in COLUMNS}, {"speed": 2.0})
    assert RunLog.from_csv(empty.to_csv(tmp_path / "empty.csv")) == empty


def test_unknown_suffix_raises(tmp_path):
    with pytest.raises(ValueError, match="expected .csv or .npz"):
        awkward_log().save(tmp_path / "run.txt")
    with pytest.raises(ValueError, match="expected .csv or .npz"):
        RunLog.load(tmp_path / "run.json")


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = awkward_log().to_csv(tmp_path / "run.csv")
    before = path.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    other = awkward_log(10)
    with pytest.raises(OSError, match="disk full"):
        other.to_csv(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]


# -- validation ------------------------------------------------------------------------------------
def _columns(n=4):
    cols = {c: np.zeros(n) for c in COLUMNS}
    cols["t"] = np.arange(n) * PHYSICS_DT
    return cols


@pytest.mark.parametrize(
    ("change", "error", "message"),
    [
        (lambda c: c.pop("w"), ValueError, r"missing column\(s\) \['w'\]"),
        (lambda c: [c.pop("phi"), c.pop("delta")], ValueError, r"\['phi', 'delta'\]"),
        (lambda c: c.update(extra=np.zeros(4)), ValueError, "unexpected column.*extra"),
        (lambda c: c.update(phi=np.array(["a", "b", "c", "d"])), TypeError, "'phi'.*real"),
        (lambda c: c.update(delta=np.zeros(4, dtype=complex)), TypeError, "'delta'.*real"),
        (lambda c: c.update(w=np.zeros((4, 1))), ValueError, "'w'.*1-D"),
        (lambda c: c.update(T_delta=np.array([0.0, np.nan, 0.0, 0.0])), ValueError, "'T_delta'.*row 1"),
        (lambda c: c.update(y_Q=np.zeros(3)), ValueError, "'y_Q' has 3 rows"),
        (lambda c: c.update(t=np.array([0.0, 0.01, 0.01, 0.02])), ValueError, "'t'.*increasing.*row 2"),
    ],
)
def test_bad_columns_raise_naming_the_column(change, error, message):
    cols = _columns()
    change(cols)
    with pytest.raises(error, match=message):
        RunLog(cols)


def test_bad_metadata_raises():
    with pytest.raises(TypeError, match="JSON"):
        RunLog(_columns(), {"bicycle": object()})
    with pytest.raises(TypeError, match="'speed'"):
        RunLog(_columns(), {"speed": "fast"})
    with pytest.raises(TypeError, match="keys must be strings"):
        RunLog(_columns(), {1: 2})
    log = RunLog(_columns(), {"speed": np.float64(3.0), "seed": np.int64(4), "x": np.arange(2)})
    assert log.metadata["speed"] == 3.0 and type(log.metadata["seed"]) is int and log.metadata["x"] == [0, 1]


def test_bad_files_raise_clear_errors(tmp_path):
    good = awkward_log(4).to_csv(tmp_path / "good.csv")
    text = good.read_text(encoding="utf-8").splitlines()
    cases = {
        "nomagic.csv": (["t,v"] + text[1:], ValueError, "not a bikegym run log"),
        "badjson.csv": (["# bikegym-runlog 1 {nope"] + text[1:], ValueError, "not valid JSON"),
        "missing.csv": (
            [text[0], text[1].replace(",w,", ",")]
            + [r.rsplit(",", 2)[0] + "," + r.rsplit(",", 1)[1] for r in text[2:]],
            ValueError,
            r"missing column\(s\) \['w'\]",
        ),  # fmt: skip
        "short.csv": (text[:2] + [text[2].rsplit(",", 1)[0]], ValueError, "line 3 has 10 fields"),
        "word.csv": (
            text[:2] + [text[2].replace(text[2].split(",")[2], "abc", 1)],
            TypeError,
            "column 'phi'",
        ),
    }
    for name, (lines, error, message) in cases.items():
        path = tmp_path / name
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        with pytest.raises(error, match=message):
            RunLog.from_csv(path)
    np.savez(tmp_path / "plain.npz", t=np.zeros(2))
    with pytest.raises(ValueError, match="not a bikegym run log"):
        RunLog.load_npz(tmp_path / "plain.npz")


# -- the env's recording ---------------------------------------------------------------------------------
def test_env_log_rows_are_the_sampled_data_system():
    """Row k: state at t[k], inputs held over [t[k], t[k] + h); row k+1 = Ad row k + Bd inputs."""
    env = TreadmillEnv(speed=(2.0, 7.0), record=True, initial_noise=0.01, pulse_interval=(0.5, 1.0))
    obs, info = env.reset(seed=21)
    infos = [info]
    actions = np.random.default_rng(0).uniform(-3, 3, 800)
    for a in actions:
        _, _, terminated, _, info = env.step(np.array([a], dtype=np.float32))
        infos.append(info)
        if terminated:
            break
    log = env.run_log(rider="random")
    n = len(log)
    assert n == len(infos) - 1 > 100
    assert_array_equal(log["t"], np.arange(n) * PHYSICS_DT)
    for name in (*STATE, "y_Q", "v"):  # row k holds the state that step k started from
        assert_array_equal(log[name], [i[name] for i in infos[:-1]])
    assert_array_equal(log["T_delta"], [i["T_delta"] for i in infos[1:]])
    assert_array_equal(log["w"], [i["w"] for i in infos[1:]])
    assert np.count_nonzero(log["w"]) > 30
    Ad, Bd_T, Bd_w = discrete_model(env.bicycle, env.v)
    X = np.column_stack([log[s] for s in STATE])
    predicted = X[:-1] @ Ad.T + np.outer(log["T_delta"][:-1], Bd_T) + np.outer(log["w"][:-1], Bd_w)
    assert_allclose(X[1:], predicted, rtol=0, atol=1e-13)
    meta = log.metadata
    assert meta["rider"] == "random" and meta["seed"] == 21 and meta["episode"] == 0
    assert meta["speed"] == env.v and meta["bicycle"] == "schwab2013"
    assert meta["dt"] == PHYSICS_DT and meta["physics_dt"] == PHYSICS_DT and meta["belt_width"] == 1.0
    assert all(p[0] < n * PHYSICS_DT for p in meta["pulses"])


def test_env_log_restarts_each_episode_and_needs_record():
    env = TreadmillEnv(record=True)
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.zeros(1))
    assert len(env.run_log()) == 10
    env.reset()
    assert len(env.run_log()) == 0 and env.run_log().metadata["episode"] == 1
    plain = TreadmillEnv()
    plain.reset(seed=0)
    with pytest.raises(RuntimeError, match="record=True"):
        plain.run_log()
