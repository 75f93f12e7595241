"""Bad input to the identification and its command: each class of bad file or value is one clear error.

Files (folders, empty, truncated, corrupt, binary, latin-1, a byte-order mark, upper-case
``.NPZ``, a header declaring more data than the file holds, object arrays), values that used
to give a silently wrong result with exit status 0 (a constant or ramp force, a constant angle,
complex or boolean columns, absurd speeds), bounds of ``--taps`` / ``--delay`` by the record,
and the exit status of a fit below the VAF threshold.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest

from bikegym.files import check_writable, read_npz
from bikegym.logs import COLUMNS, RunLog
from riders.cli.identify import main
from riders.identification import identify
from riders.identification.prepare import load_run
from tests.helpers import run_main

N, DT = 2000, 0.005


def _columns(seed: int = 0) -> dict[str, np.ndarray]:
    """A short run with one force pulse and a response (not a physical one: nothing here is fitted)."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) * DT
    w = np.zeros(N)
    w[200:240] = 150 * np.sin(np.pi * np.arange(40) / 40)
    return {"t": t, "phi": 1e-3 * rng.standard_normal(N), "delta": 1e-3 * rng.standard_normal(N), "w": w}


def _csv(path, cols, header=None) -> str:
    names = list(cols)
    rows = np.column_stack([cols[c] for c in names])
    buf = io.StringIO()
    np.savetxt(buf, rows, fmt="%.17g", delimiter=",", header=header or ",".join(names), comments="")
    path.write_text(buf.getvalue())
    return str(path)


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    return run_main(main, capsys, *argv, "--no-progress")


def _one_line_error(capsys, *argv: str) -> str:
    code, out, err = _run(capsys, *argv)
    assert code == 2, (out, err)
    assert err.startswith("identify.py: error: ") or "error:" in err.splitlines()[0]
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    return err


# ------------------------------------------------------------------------------------------ files
def test_a_folder_as_log(tmp_path, capsys):
    assert "is a folder" in _one_line_error(capsys, str(tmp_path), "--speed", "4")


@pytest.mark.parametrize("suffix", [".npz", ".NPZ", ".Npz"])
def test_npz_in_any_case_is_an_npz(tmp_path, suffix):
    cols = _columns()
    path = tmp_path / f"run{suffix}"
    with open(path, "wb") as f:
        np.savez(f, **cols)
    run = load_run(path)
    np.testing.assert_array_equal(run.w, cols["w"])


def test_empty_and_truncated_npz(tmp_path, capsys):
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    assert "empty (0 bytes)" in _one_line_error(capsys, str(empty), "--speed", "4")
    good = io.BytesIO()
    np.savez(good, **_columns())
    data = good.getvalue()
    for n in (10, len(data) // 3, len(data) - 30):
        cut = tmp_path / f"cut{n}.npz"
        cut.write_bytes(data[:n])
        assert "cut" in _one_line_error(capsys, str(cut), "--speed", "4")


def test_byte_flips_of_an_npz_never_escape_as_anything_but_a_clear_error(tmp_path):
    """Every single-byte flip either reads the same arrays or is a ValueError naming the file."""
    buf = io.BytesIO()
    np.savez(buf, t=np.arange(20.0), w=np.linspace(0, 1, 20))
    data = buf.getvalue()
    path = tmp_path / "flip.npz"
    failures = 0
    for i in range(len(data)):
        flipped = bytearray(data)
        flipped[i] ^= 0xFF
        path.write_bytes(bytes(flipped))
        try:
            arrays = read_npz(path)
        except ValueError as exc:
            assert str(path) in str(exc)
            failures += 1
        else:  # a flip in a field nothing reads (a date, a comment): the data are intact (CRC)
            np.testing.assert_array_equal(arrays["t"], np.arange(20.0))
    assert failures > len(data) // 2


def test_an_npz_header_declaring_2_to_the_40_floats_is_refused_before_allocation(tmp_path, capsys):
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"shape": (2**40,), "fortran_order": False, "descr": "<f8"})
    path = tmp_path / "huge.npz"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("w.npy", header.getvalue() + b"\0" * 64)
    err = _one_line_error(capsys, str(path), "--speed", "4")
    assert "declares shape (1099511627776,)" in err


def test_an_npz_with_an_object_array_is_refused_without_unpickling(tmp_path, capsys):
    path = tmp_path / "obj.npz"
    cols = _columns()
    np.savez(path, **{**cols, "w": np.array(list(cols["w"]), dtype=object)})
    assert "only pickle can load" in _one_line_error(capsys, str(path), "--speed", "4")


def test_csv_with_a_byte_order_mark_is_read(tmp_path):
    path = tmp_path / "bom.csv"
    _csv(path, _columns())
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert load_run(path).n == N


def test_binary_and_latin1_csv_name_the_file(tmp_path, capsys):
    latin = tmp_path / "latin.csv"
    latin.write_bytes("t,phi,delta,w,temp\u00e9rature\n0,0,0,0,1\n".encode("latin-1"))
    assert "latin.csv: not a UTF-8 text CSV file (byte 0xe9" in _one_line_error(capsys, str(latin))
    binary = tmp_path / "binary.csv"
    binary.write_bytes(bytes(range(256)) * 4)
    assert "binary.csv" in _one_line_error(capsys, str(binary))
    nul = tmp_path / "nul.csv"
    nul.write_bytes(b"t,phi,delta,w\n0,0\x00,0,0\n")
    assert "nul.csv: holds NUL bytes" in _one_line_error(capsys, str(nul))


def test_missing_column_message_lists_the_real_header(tmp_path, capsys):
    cols = _columns()
    path = _csv(tmp_path / "renamed.csv", cols, header="time,roll,steer,force")
    err = _one_line_error(capsys, path, "--speed", "4")
    assert "missing required column(s) ['t', 'phi', 'delta', 'w']" in err
    assert "the file has ['time', 'roll', 'steer', 'force']" in err
    npz = tmp_path / "renamed.npz"
    np.savez(npz, time=cols["t"], phi=cols["phi"])
    assert "the file has ['phi', 'time']" in _one_line_error(capsys, str(npz), "--speed", "4")


def test_nan_values_are_printed_as_numbers(tmp_path, capsys):
    cols = _columns()
    cols["delta"][17] = np.nan
    err = _one_line_error(capsys, _csv(tmp_path / "nan.csv", cols), "--speed", "4")
    assert "non-finite value nan at row 17" in err and "np.float64" not in err
    with pytest.raises(ValueError, match=r"row 3 is inf$"):
        bad = {c: np.zeros(5) for c in COLUMNS}
        bad["t"] = np.arange(5.0)
        bad["w"][3] = np.inf
        RunLog(bad)


def test_runlog_files_fail_clearly(tmp_path):
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        RunLog.load(tmp_path / "d.csv")
    (tmp_path / "e.npz").write_bytes(b"")
    with pytest.raises(ValueError, match="empty"):
        RunLog.load(tmp_path / "e.npz")
    (tmp_path / "l.csv").write_bytes(b"# bikegym-runlog 1 {}\nt,\xe9\n")
    with pytest.raises(ValueError, match="l.csv: not a UTF-8"):
        RunLog.load(tmp_path / "l.csv")
    cols = {c: np.zeros(3) for c in COLUMNS}
    cols["t"] = np.arange(3.0)
    log = RunLog(cols, {"speed": 4.0})
    assert RunLog.load(log.save_npz(tmp_path / "UP.NPZ")) == log
    path = log.to_csv(tmp_path / "bom.csv")
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert RunLog.load(path) == log


# ------------------------------------------------------------------ silently wrong -> an error
@pytest.mark.parametrize(
    "force, message",
    [
        (lambda t: np.full(t.size, 25.0), "constant or a ramp"),
        (lambda t: 5.0 + 40.0 * t, "constant or a ramp"),
        (lambda t: np.zeros(t.size), "peak lateral force |w| is 0 N"),
    ],
    ids=["constant", "ramp", "zero"],
)
def test_a_constant_or_ramp_force_is_unperturbed(force, message):
    cols = _columns()
    cols["w"] = force(cols["t"])
    with pytest.raises(ValueError, match="unperturbed") as exc:
        identify(cols, speed=4.0)
    assert message in str(exc.value)


@pytest.mark.parametrize("column", ["phi", "delta"])
@pytest.mark.parametrize("value", [0.0, 0.05])
def test_a_constant_angle_has_nothing_to_identify(column, value):
    cols = _columns()
    cols[column] = np.full(N, value)
    with pytest.raises(ValueError, match=rf"column '{column}' is constant"):
        identify(cols, speed=4.0)


def test_complex_and_boolean_columns_are_refused(tmp_path, capsys):
    cols = _columns()
    path = tmp_path / "complex.npz"
    np.savez(path, **{**cols, "phi": cols["phi"] + 1j * cols["phi"]})
    assert "column 'phi' holds complex numbers" in _one_line_error(capsys, str(path), "--speed", "4")
    path = tmp_path / "bool.npz"
    np.savez(path, **{**cols, "w": cols["w"] > 0})
    assert "column 'w' holds booleans" in _one_line_error(capsys, str(path), "--speed", "4")
    with pytest.raises(ValueError, match="holds booleans"):
        identify({**cols, "w": cols["w"] > 0}, speed=4.0)


@pytest.mark.parametrize("speed", ["1e35", "31", "0", "-4", "nan", "inf"])
def test_speeds_outside_a_bicycles_range_are_refused(tmp_path, capsys, speed):
    path = _csv(tmp_path / "run.csv", _columns())
    assert "(0, 30] m/s" in _one_line_error(capsys, path, "--speed", speed)


def test_a_logged_speed_outside_the_range_is_refused(tmp_path, capsys):
    cols = _columns()
    cols["v"] = np.full(N, 1e35)
    err = _one_line_error(capsys, _csv(tmp_path / "fast.csv", cols))
    assert "the mean of the logged speed 'v' must be a forward speed in (0, 30] m/s" in err


# ------------------------------------------------------------------------------------------ bounds
def test_taps_and_first_lag_are_bounded_by_the_record(tmp_path, capsys):
    path = _csv(tmp_path / "run.csv", _columns())
    err = _one_line_error(capsys, path, "--speed", "4", "--taps", "1999")
    assert "Allowed here: 1 <= taps <= 999" in err
    err = _one_line_error(capsys, path, "--speed", "4", "--taps", "768", "--first-lag", "-256")
    assert "Allowed here: 1 <= taps <= 744" in err
    with pytest.raises(ValueError, match="1 <= taps <= 999"):
        identify(_columns(), speed=4.0, taps=1000)


@pytest.mark.parametrize("delay", ["10", "0.505"])
def test_delay_is_bounded(tmp_path, capsys, delay):
    path = _csv(tmp_path / "run.csv", _columns())
    assert "delay must be in [0, 0.5] s" in _one_line_error(capsys, path, "--speed", "4", "--delay", delay)
    with pytest.raises(ValueError, match=r"max_delay must be in \[0, 0.5\] s"):
        identify(_columns(), speed=4.0, taps=200, estimate_delay=True, max_delay=float(delay))


# --------------------------------------------------------------------------- the --json output path
def test_json_path_that_is_a_folder_or_unwritable_is_refused_before_the_work(tmp_path, capsys):
    path = _csv(tmp_path / "run.csv", _columns())
    code, out, err = _run(capsys, path, "--speed", "4", "--json", str(tmp_path))
    assert code == 2 and out == "" and "is a folder" in err  # refused before the summary
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, out, err = _run(capsys, path, "--speed", "4", "--json", str(blocker / "out.json"))
    assert code == 2 and out == "" and "is not a folder" in err
    readonly = tmp_path / "ro"
    readonly.mkdir(mode=0o500)
    try:
        target = readonly / "out.json"
        try:
            check_writable(target)
        except ValueError:
            pass
        else:  # root may write a read-only folder; /proc it may not
            if not Path("/proc").is_dir():
                pytest.skip("no folder this user may not write")
            target = Path("/proc/out.json")
        code, out, err = _run(capsys, path, "--speed", "4", "--json", str(target))
        assert code == 2 and out == "" and "is not writable" in err
    finally:
        readonly.chmod(0o700)


def test_check_writable_accepts_new_folders(tmp_path):
    assert check_writable(tmp_path / "a" / "b" / "out.json") == tmp_path / "a" / "b" / "out.json"
    assert not (tmp_path / "a").exists()  # nothing is created by the check


# ------------------------------------------------------------------- a fit below the VAF threshold
def test_a_fit_below_the_threshold_exits_1_and_says_so(tmp_path, capsys):
    """A threshold of 100 % is above any real fit's VAF: the full model is 'below the threshold'."""
    import gymnasium as gym

    from riders import paper
    from riders.base import rollout
    from riders.identified import IdentifiedRider

    v = paper.RUN_SPEEDS[252]
    env = gym.make("bikegym/Treadmill-v0", speed=v, terminate_off_belt=False, max_episode_steps=2400)
    log = rollout(env, IdentifiedRider(dict(paper.TABLE3[252].gains), speed=v), seed=5, duration=12.0)
    path = log.to_csv(tmp_path / "run.csv")
    code, out, err = _run(capsys, str(path), "--taps", "300", "--threshold", "100")
    assert code == 1, err
    assert "the full model is already below the threshold" in out
    last = out.strip().splitlines()[-1]
    # a noise-free log: the full model fits it to 99.9x % (as the noise-free run 252 of
    # tests/riders/identification/test_pipeline.py, > 99.9 %)
    assert "the full model's VAF 99.9" in last and "below the threshold 100 %" in last
    assert "these gains are no identification (exit status 1)" in last
