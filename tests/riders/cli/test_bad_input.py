"""The commands' numeric arguments and output paths (found by a fuzz campaign).

Huge numbers gave tracebacks (``--duration 1e308``, ``--episodes 1e23``, ``--seed -1``,
``--impulse 1e308``, ``-s env.num_envs=1e23``), ``validate --duration -1`` ran every case to
fail them all, ``belt --figure FILE/x.png`` failed only after the work, and ``--out`` was
destructive: ``reproduce --out existing.txt`` replaced the file by the report folder and
``bikegym-nonlinear --out FILE`` overwrote any file. Each is now a usage error (exit 2, one
error line) before any work, and no command replaces a file it did not write unless ``--force``.
"""

from __future__ import annotations

import importlib
import json
import time
from pathlib import Path

import pytest

from riders.cli.outputs import (
    check_output_file,
    check_output_folder,
    check_report_folder,
    json_with,
    matplotlib_png,
)

MODULES = {
    "identify": "riders.cli.identify",
    "validate": "riders.cli.validate",
    "compare": "riders.cli.compare",
    "reproduce": "riders.cli.reproduce",
    "nonlinear": "riders.cli.nonlinear",
    "pulses": "riders.cli.pulses",
    "belt": "riders.cli.belt",
    "humanlike": "riders.cli.humanlike_study",
    "evaluate": "riders.cli.evaluate_ppo",
    "export-zoo": "riders.cli.export_zoo",
    "train": "riders.cli.train_ppo",
    "tune": "riders.cli.tune_ppo",
}


def _main(name, argv, capsys):
    main = importlib.import_module(MODULES[name]).main
    t0 = time.perf_counter()
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    return code, err, time.perf_counter() - t0


def _error_lines(err):
    """The lines of an error other than argparse's usage."""
    return [line for line in err.strip().splitlines() if not line.startswith(("usage", " "))]


def _usage_error(name, argv, capsys, needle, seconds=30):
    code, err, took = _main(name, argv, capsys)
    assert code == 2, err
    lines = _error_lines(err)
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in err, err
    assert needle in lines[0], lines[0]
    assert took < seconds, f"{name} {argv} took {took:.0f} s: the check must come before the work"
    return lines[0]


# -- 9. numeric arguments ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "argv", "needle"),
    [
        ("compare", ["--duration", "1e308"], "--duration: expected a number in (0, 3600] s"),
        ("compare", ["--episodes", "1e23"], "--episodes: expected a positive integer, got '1e23' (at most"),
        ("compare", ["--seed", "-1"], "--seed: expected a seed"),
        ("compare", ["--dt", "nan"], "--dt: expected a number"),
        ("evaluate", ["--episodes", str(10**23)], "--episodes"),
        ("evaluate", ["--duration", "inf"], "--duration"),
        ("evaluate", ["--speeds", "4", "1e308"], "--speeds"),
        ("evaluate", ["--seed", "99999999999"], "--seed"),
        ("nonlinear", ["--impulse", "1e308"], "--impulse: expected a number in (0, 1000] N s"),
        ("nonlinear", ["--seconds", "1e308"], "--seconds"),
        ("nonlinear", ["--duration", "0"], "--duration"),
        ("nonlinear", ["--divergence", "-1"], "--divergence"),
        ("nonlinear", ["--bias", str(10**23)], "--bias"),
        ("nonlinear", ["--episode", "-5"], "--episode"),
        ("pulses", ["--seed", "-1"], "--seed: expected a seed, an integer in [0, 4294967295], got '-1'"),
        ("pulses", ["--duration", "1e308"], "--duration"),
        ("pulses", ["--episodes", "1e23"], "--episodes"),
        ("belt", ["--seeds", "1e23"], "--seeds"),
        ("validate", ["--duration", "-1"], "--duration: expected a number in (0, 3600] s, got '-1'"),
        ("validate", ["--seeds", "0", "1e23"], "--seeds"),
        ("validate", ["--monte-carlo", "1e23"], "--monte-carlo"),
        ("validate", ["--mc-seed", "-3"], "--mc-seed"),
        ("reproduce", ["--seed", "-1"], "--seed"),
        ("identify", ["run.csv", "--seed", "-1"], "--seed"),
        ("humanlike", ["--episodes", "1e23", "x"], "--episodes"),
        ("tune", ["--trials", "1e23", "--storage", "s", "--out", "o"], "--trials"),
    ],
)
def test_a_number_out_of_its_range_is_a_usage_error(name, argv, needle, capsys):
    _usage_error(name, argv, capsys, needle)


@pytest.mark.parametrize("value", [str(10**23), "1e23", "0", "-4"])
def test_train_ppo_bounds_the_number_of_envs(value, tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    line = _usage_error(
        "train", ["--out", str(tmp_path / "run"), "-s", f"env.num_envs={value}"], capsys, "num_envs"
    )
    assert "[1, 4096]" in line or "integer" in line


def test_train_ppo_bounds_the_seed(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    _usage_error("train", ["--out", str(tmp_path / "run"), "-s", "seed=-1"], capsys, "seed")


# -- 6. output paths ----------------------------------------------------------------------------------
def test_reproduce_never_replaces_a_file_by_its_folder(tmp_path, capsys):
    existing = tmp_path / "existing.txt"
    existing.write_text("keep me")
    _usage_error("reproduce", ["--quick", "--out", str(existing)], capsys, "is not a folder")
    assert existing.read_text() == "keep me"
    _usage_error("reproduce", ["--quick", "--out", str(existing), "--force"], capsys, "is not a folder")
    assert existing.read_text() == "keep me"


def test_reproduce_never_replaces_a_folder_that_is_not_its_report(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    _usage_error("reproduce", ["--quick", "--out", str(tmp_path)], capsys, "not a report this command wrote")
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_reproduce_refuses_an_unwritable_out_before_the_work(capsys):
    _usage_error("reproduce", ["--quick", "--out", "/proc/x/y"], capsys, "not writable")


def test_a_report_folder_of_its_own_may_be_replaced(tmp_path):
    from riders.report import TITLE

    report = tmp_path / "report"
    (report / "figures").mkdir(parents=True)
    (report / "index.md").write_text(f"# {TITLE}\n\ntext\n")
    (report / "figures" / "a.png").write_bytes(b"png")
    assert check_report_folder(report, "--out", TITLE) == report
    assert check_report_folder(tmp_path / "new", "--out", TITLE) == tmp_path / "new"
    (tmp_path / "empty").mkdir()
    check_report_folder(tmp_path / "empty", "--out", TITLE)
    (report / "index.md").write_text("# my notes\n")
    with pytest.raises(ValueError, match="its index.md is not this command's report"):
        check_report_folder(report, "--out", TITLE)
    check_report_folder(report, "--out", TITLE, force=True)


def test_the_report_writer_never_replaces_a_file(tmp_path):
    from riders.report.core import write_report

    existing = tmp_path / "existing.txt"
    existing.write_text("keep me")
    with pytest.raises(ValueError, match="is a file, not a report folder"):
        write_report(existing, [], "t", "p")
    assert existing.read_text() == "keep me"


@pytest.mark.parametrize(
    ("name", "argv"),
    [
        ("nonlinear", ["--out", "{file}"]),
        ("belt", ["--figure", "{png}"]),
        ("identify", ["run.csv", "--json", "{file}"]),
        ("evaluate", ["--json", "{file}"]),
        ("validate", ["--json", "{file}"]),
        ("humanlike", ["--human-fit-delay", "0.1", "--figure", "{png}"]),
        ("export-zoo", ["export", "{tmp}", "--out", "{file}"]),
    ],
)
def test_no_command_overwrites_a_file_it_did_not_write(name, argv, tmp_path, capsys):
    file, png = tmp_path / "system.conf", tmp_path / "photo.png"
    file.write_text("root:x:0:0\n")
    png.write_bytes(b"\x89PNG\r\n\x1a\n not matplotlib's")
    argv = [a.format(file=file, png=png, tmp=tmp_path) for a in argv]
    _usage_error(name, argv, capsys, "is not a")
    assert file.read_text() == "root:x:0:0\n" and png.read_bytes().endswith(b"not matplotlib's")


@pytest.mark.parametrize(
    ("name", "argv", "needle"),
    [
        ("belt", ["--figure", "{file}/x.png"], "is not a folder"),
        ("nonlinear", ["--out", "{file}/x.png"], "is not a folder"),
        ("compare", ["--out", "{file}"], "is not a folder"),
        ("validate", ["--monte-carlo", "2", "--out", "{file}"], "is not a folder"),
        ("humanlike", ["--out", "{file}", "x.npz"], "is not a folder"),
        ("train", ["--out", "{file}"], "is not a folder"),
        ("tune", ["--trials", "1", "--storage", "{tmp}/s.log", "--out", "{file}", "--search-space", "x"], "is not a folder"),
    ],
)  # fmt: skip
def test_an_output_under_a_file_is_refused_before_the_work(name, argv, needle, tmp_path, capsys):
    if name in ("train", "tune"):
        pytest.importorskip("stable_baselines3")
    if name == "tune":
        pytest.importorskip("optuna")
    file = tmp_path / "FILE"
    file.write_text("x")
    _usage_error(name, [a.format(file=file, tmp=tmp_path) for a in argv], capsys, needle)


def test_a_new_training_run_goes_into_a_new_or_empty_folder(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    (tmp_path / "thesis.tex").write_text("mine")
    _usage_error("train", ["--out", str(tmp_path)], capsys, "holds other files (thesis.tex)")


def test_compare_refuses_files_of_its_names_that_it_did_not_write(tmp_path, capsys):
    (tmp_path / "compare.md").write_text("my own table")
    _usage_error("compare", ["--out", str(tmp_path)], capsys, "compare.md")
    # a folder with the command's own JSON is its earlier output
    (tmp_path / "compare.json").write_text(json.dumps({"settings": {}, "rows": []}))
    names = ("compare.md", "compare.json")
    assert check_output_folder(tmp_path, "--out", names, "compare.json", json_with("settings", "rows"))


def test_humanlike_refuses_a_cache_it_did_not_write(tmp_path, capsys):
    (tmp_path / "pretrained.json").write_text('{"a": 1}')
    _usage_error("humanlike", ["--out", str(tmp_path), "riders/ppo/pretrained"], capsys, "pretrained.json")


def test_own_outputs_are_recognised_and_force_overwrites_others(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure()
    fig.savefig(tmp_path / "fig.png")
    plt.close(fig)
    assert matplotlib_png(tmp_path / "fig.png")
    assert (
        check_output_file(tmp_path / "fig.png", "--out", matplotlib_png, "a figure") == tmp_path / "fig.png"
    )
    (tmp_path / "r.json").write_text(json.dumps({"source": "x", "speed": 4.0, "fir": {}, "full": {}}))
    check_output_file(tmp_path / "r.json", "--json", json_with("source", "speed", "fir", "full"), "a result")
    (tmp_path / "conf").write_text("x")
    with pytest.raises(ValueError, match="give --force"):
        check_output_file(tmp_path / "conf", "--out", matplotlib_png, "a figure")
    check_output_file(tmp_path / "conf", "--out", matplotlib_png, "a figure", force=True)
    with pytest.raises(ValueError, match="is a folder"):
        check_output_file(tmp_path, "--out", matplotlib_png, "a figure", force=True)


def test_the_rider_file_test_knows_a_rider_file(tmp_path):
    from riders.cli.outputs import rider_file

    assert rider_file(Path("riders/ppo/pretrained/rider.npz"))
    (tmp_path / "x.npz").write_bytes(b"PK not a zip")
    assert not rider_file(tmp_path / "x.npz")
