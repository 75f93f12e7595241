"""Bad logs and settings for the identification and ``eval/identify.py`` (found by a fuzz campaign).

The roll column used to be ignored (noise, degrees, x1e8 or a copy of ``delta`` gave exit 0 and
the same gains), a ``v`` column alternating between -20 and 28.5 m/s was averaged, a huge
``--filter-order`` exhausted memory, a delay at 10 kHz never finished, and a CSV field over
131,072 characters escaped as ``_csv.Error``.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import bikegym  # noqa: F401
from riders import paper
from riders.base import rollout
from riders.cli.identify import main
from riders.identification import IdentificationSettings, identify
from riders.identification.prepare import RollColumnWarning, check_logged_speed, run_from_arrays
from tests.helpers import run_main

FAST = dict(n_walk=20, n_score=5, n_polish=1, refit_walk=10, max_nfev=20)


@pytest.fixture(scope="module")
def columns():
    v = paper.RUN_SPEEDS[252]
    env = gym.make("bikegym/Treadmill-v0", speed=v, terminate_off_belt=False, max_episode_steps=4000)
    from riders.identified import IdentifiedRider

    log = rollout(env, IdentifiedRider(dict(paper.TABLE3[252].gains), speed=v), seed=5, duration=20.0)
    return {k: np.array(log[k]) for k in ("t", "phi", "delta", "w", "v")}


def _write(path, cols):
    names = list(cols)
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        np.savetxt(f, np.column_stack([cols[n] for n in names]), fmt="%.17g", delimiter=",")
    return str(path)


def _cli(capsys, *argv):
    return run_main(main, capsys, *argv, "--no-progress")


def _one_line_error(code, err, *needles):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], lines[0]


# -- the roll column ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (lambda c: {"phi": np.degrees(c["phi"])}, "is it in degrees"),
        (lambda c: {"phi": 1e8 * c["phi"]}, "within +-pi/2"),
        (lambda c: {"phi": c["delta"].copy()}, "copy of the steer column"),
        (lambda c: {"phi": -c["delta"]}, "(negated)"),
        (lambda c: {"phi": 1e-5 * c["phi"]}, "factor"),
        (lambda c: {"delta": 1e-4 * c["delta"]}, "factor"),
    ],
    ids=["degrees", "x1e8", "copy", "negated copy", "roll x1e-5", "steer x1e-4"],
)
def test_an_implausible_roll_column_is_refused(columns, tmp_path, capsys, change, needle):
    cols = dict(columns, **change(columns))
    code, out, err = _cli(capsys, _write(tmp_path / "run.csv", cols))
    _one_line_error(code, err, "'phi'", needle)


def test_a_roll_column_of_noise_warns_and_the_gains_are_those_of_the_steer(columns, tmp_path, capsys):
    rng = np.random.default_rng(0)
    noisy = dict(columns, phi=0.02 * rng.standard_normal(len(columns["t"])))
    with pytest.warns(RollColumnWarning, match="hardly responds"):
        bad = identify(noisy, **FAST)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RollColumnWarning)
        good = identify(columns, **FAST)
    assert bad.reduced.gains == good.reduced.gains  # the method does not use the roll (documented)
    code, out, err = _cli(capsys, _write(tmp_path / "noise.csv", noisy), *[f"--seed={0}"])
    assert code in (0, 1) and "warning:" in err and "hardly responds" in err and "Traceback" not in err


# -- the speed column -------------------------------------------------------------------------------------
def test_a_speed_column_that_is_not_nearly_constant_is_refused(columns, tmp_path, capsys):
    v = np.where(np.arange(len(columns["t"])) % 2 == 0, -20.0, 28.5)
    code, _, err = _cli(capsys, _write(tmp_path / "v.csv", dict(columns, v=v)))
    _one_line_error(code, err, "not nearly constant", "-20")
    ramp = np.linspace(2.0, 6.0, len(columns["t"]))
    code, _, err = _cli(capsys, _write(tmp_path / "ramp.csv", dict(columns, v=ramp)))
    _one_line_error(code, err, "not nearly constant", "--speed")
    # with --speed the column is not used
    code, _, err = _cli(
        capsys, _write(tmp_path / "v2.csv", dict(columns, v=v)), "--speed", "4.25", "--taps", "300"
    )
    assert code in (0, 1) and "error" not in err


def test_a_measured_like_speed_is_nearly_constant():
    rng = np.random.default_rng(1)
    n = 1000
    v = 3.17 + 0.05 * rng.standard_normal(n)
    v[500] = 4.5  # a spike, as in run 105
    run = run_from_arrays(np.arange(n) * 0.005, np.zeros(n), np.zeros(n), np.zeros(n), v)
    assert check_logged_speed(run) == pytest.approx(float(np.mean(v)), rel=0, abs=0)


# -- bounds of the work -------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--filter-order", "1000000000"], "filter_order must be a Butterworth order in 1-20"),
        (["--filter-order", "0"], "filter_order"),
        (["--filter-order", "21"], "filter_order"),
        (["--taps", "100000"], "taps must be at most 8192"),
    ],
)
def test_settings_that_would_exhaust_memory_are_refused(columns, tmp_path, capsys, argv, needle):
    code, _, err = _cli(capsys, _write(tmp_path / "run.csv", columns), *argv)
    _one_line_error(code, err, needle)


def _fast_run(tmp_path, rate=10_000.0, seconds=0.5):
    n = int(rate * seconds)
    t = np.arange(n) / rate
    rng = np.random.default_rng(0)
    w = 100 * np.sin(np.pi * np.clip(t - 0.1, 0, 0.2) / 0.2)
    cols = {"t": t, "phi": 1e-3 * rng.standard_normal(n), "delta": 2e-3 * rng.standard_normal(n), "w": w}
    return _write(tmp_path / "fast.csv", cols)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [(["--delay", "0.05"], "500 samples"), (["--estimate-delay"], "1500 samples")],
)
def test_a_delay_at_10_khz_is_refused_at_once(tmp_path, capsys, argv, needle):
    import time

    t0 = time.perf_counter()
    code, _, err = _cli(capsys, _fast_run(tmp_path), "--speed", "4", "--taps", "100", *argv)
    assert time.perf_counter() - t0 < 30
    _one_line_error(code, err, needle, "resample")


def test_the_delay_bound_is_in_samples():
    with pytest.raises(ValueError, match="at most 100 samples"):
        identify({"t": np.arange(4000) * 1e-3, "phi": np.ones(4000), "delta": np.ones(4000), "w": np.ones(4000)},
                 speed=4.0, delay=0.101, taps=100)  # fmt: skip
    with pytest.raises(ValueError, match="filter_order"):
        IdentificationSettings(filter_order=True)


def test_a_csv_field_beyond_the_csv_modules_limit_is_a_clear_error(tmp_path, capsys):
    path = tmp_path / "big.csv"
    path.write_text("t,phi,delta,w\n0,0,0,0\n" + "1" * 200_000 + ",0,0,0\n")
    code, _, err = _cli(capsys, str(path), "--speed", "4")
    _one_line_error(code, err, "line 3", "field larger than field limit")
