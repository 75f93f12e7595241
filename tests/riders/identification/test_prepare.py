"""Identification step 1: reading runs (RunLog CSV/npz, plain CSV) and the paper's preparation."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from bikegym.logs import COLUMNS, RunLog
from riders.identification.prepare import as_run, check_perturbed, load_run, prepare, run_from_arrays


def _columns(n: int = 400, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    cols = {c: rng.standard_normal(n) for c in COLUMNS}
    cols["t"] = np.arange(n) * 0.005
    cols["v"] = np.full(n, 4.25)
    return cols


def test_runlog_csv_and_npz_round_trip(tmp_path):
    cols = _columns()
    log = RunLog(cols, {"speed": 4.25})
    for path in (log.to_csv(tmp_path / "run.csv"), log.save_npz(tmp_path / "run.npz")):
        run = load_run(path)
        for c in ("t", "phi", "delta", "w"):
            assert_allclose(getattr(run, c), cols[c], rtol=0, atol=0)  # %.17g round-trips exactly
        assert run.logged_speed == pytest.approx(4.25, rel=1e-15)
        assert run.dt == pytest.approx(0.005, rel=1e-12)
    assert as_run(log).n == 400  # a RunLog object directly


def test_plain_csv_with_only_required_columns_and_extra_ones(tmp_path):
    path = tmp_path / "plain.csv"
    t = np.arange(50) * 0.01
    rows = "\n".join(f"{ti},{0.1 * i},{-0.1 * i},{i % 3},7" for i, ti in enumerate(t))
    path.write_text("# a comment\nt,phi,delta,w,other\n" + rows + "\n")
    run = load_run(path)
    assert run.v is None and run.logged_speed is None
    assert_allclose(run.delta, -0.1 * np.arange(50))
    assert run.dt == pytest.approx(0.01)


def test_nan_in_optional_speed_is_ignored():
    cols = _columns(10)
    cols["v"][3] = np.nan
    run = run_from_arrays(cols["t"], cols["phi"], cols["delta"], cols["w"], v=cols["v"])
    assert run.logged_speed == pytest.approx(4.25)


@pytest.mark.parametrize("column", ["t", "phi", "delta", "w"])
def test_nan_in_required_column_names_column_and_row(column):
    cols = _columns(10)
    cols[column][6] = np.nan
    with pytest.raises(ValueError, match=rf"column '{column}'.*row 6"):
        run_from_arrays(cols["t"], cols["phi"], cols["delta"], cols["w"])


def test_nan_in_required_column_of_a_csv_file(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t,phi,delta,w\n0,0,0,0\n0.005,nan,0,0\n0.01,0,0,0\n")
    with pytest.raises(ValueError, match=r"column 'phi'.*row 1"):
        load_run(path)


def test_malformed_files(tmp_path):
    missing = tmp_path / "missing.csv"
    missing.write_text("t,phi,w\n0,0,0\n")
    with pytest.raises(ValueError, match=r"missing required column\(s\) \['delta'\]"):
        load_run(missing)
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("t,phi,delta,w\n0,0,0,0\n0.005,0,0\n")
    with pytest.raises(ValueError, match="line 3: expected 4 fields, got 3"):
        load_run(ragged)
    text = tmp_path / "text.csv"
    text.write_text("t,phi,delta,w\n0,0,zero,0\n")
    with pytest.raises(ValueError, match="column 'delta' holds 'zero', not a number"):
        load_run(text)
    with pytest.raises(FileNotFoundError):
        load_run(tmp_path / "nope.csv")
    with pytest.raises(ValueError, match="not a readable .npz"):
        (tmp_path / "junk.npz").write_bytes(b"junk")
        load_run(tmp_path / "junk.npz")


def test_non_uniform_sampling_names_the_step():
    t = np.arange(20) * 0.005
    t[12:] += 0.001
    with pytest.raises(ValueError, match=r"not uniformly sampled: t\[12\] - t\[11\]"):
        run_from_arrays(t, np.zeros(20), np.zeros(20), np.zeros(20))
    with pytest.raises(ValueError, match="must increase"):
        run_from_arrays(-np.arange(5.0), np.zeros(5), np.zeros(5), np.zeros(5))


def test_length_mismatch_and_unperturbed():
    with pytest.raises(ValueError, match="column 'w' has 4 samples but 't' has 5"):
        run_from_arrays(np.arange(5.0), np.zeros(5), np.zeros(5), np.zeros(4))
    with pytest.raises(ValueError, match="unperturbed.*0 N"):
        check_perturbed(np.zeros(100))
    check_perturbed(np.r_[np.zeros(10), 150.0])  # does not raise


def test_prepare_removes_means_and_the_force_drift_exactly():
    n, dt = 2000, 0.005
    t = 3.0 + np.arange(n) * dt
    rng = np.random.default_rng(1)
    pulses = np.zeros(n)
    pulses[500:540] = 200 * np.sin(np.pi * np.arange(40) / 40)
    pulses -= np.polyval(np.polyfit(t - t[0], pulses, 1), t - t[0])  # a force without any drift
    w = pulses + 4.0 - 0.3 * (t - t[0])  # plus a known drift
    phi, delta = 0.02 + rng.standard_normal(n) * 1e-3, -0.01 + rng.standard_normal(n) * 1e-3
    prep = prepare(run_from_arrays(t, phi, delta, w))
    assert_allclose(prep.w, pulses, atol=1e-10)
    assert_allclose(prep.force_drift, (4.0, -0.3), rtol=1e-10)
    assert abs(prep.phi.mean()) < 1e-15 and abs(prep.delta.mean()) < 1e-15
    assert prep.phi_mean == pytest.approx(phi.mean(), rel=1e-14)
    off = prepare(run_from_arrays(t, phi, delta, w), subtract_mean=False, detrend_force=False)
    assert_allclose(off.w, w, rtol=0, atol=0)
    assert_allclose(off.phi, phi, rtol=0, atol=0)
