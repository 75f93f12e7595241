"""The identify and validate commands (riders.cli.identify, riders.cli.validate; eval/identify.py, eval/validate.py)."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import bikegym  # noqa: F401
from riders import paper
from riders.base import rollout
from riders.identified import IdentifiedRider
from tests.helpers import ROOT


@pytest.fixture
def _run(capsys):
    """Run a command's main() in this process: ``_run("identify.py", *argv)`` -> returncode, stdout, stderr."""

    def run(script: str, *args: str) -> SimpleNamespace:
        main = importlib.import_module(f"riders.cli.{script.removesuffix('.py')}").main
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse's own errors and --help
            code = exc.code
        out = capsys.readouterr()
        return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)

    return run


@pytest.fixture(scope="module")
def logfile(tmp_path_factory):
    v = paper.RUN_SPEEDS[252]
    env = gym.make("bikegym/Treadmill-v0", speed=v, terminate_off_belt=False, max_episode_steps=6000)
    log = rollout(env, IdentifiedRider(dict(paper.TABLE3[252].gains), speed=v), seed=5, duration=30.0)
    return log.to_csv(tmp_path_factory.mktemp("runs") / "run252.csv")


def test_help(_run):
    for script in ("identify.py", "validate.py"):
        out = _run(script, "--help")
        assert out.returncode == 0 and "usage" in out.stdout


def test_the_scripts_run_as_a_user_runs_them():
    """eval/identify.py is a thin wrapper: run by path it is the same command."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "eval" / "identify.py"), "missing.csv"],
        capture_output=True, text=True, timeout=120, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )  # fmt: skip
    assert proc.returncode == 2 and "no such run file" in proc.stderr


def test_identify_a_runlog_csv(logfile, tmp_path, _run):
    out_json = tmp_path / "out" / "result.json"
    proc = _run("identify.py", str(logfile), "--json", str(out_json), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert "reduced model (*): kphi_p, kphi_d, kdelta_i, kdelta_d" in proc.stdout
    res = json.loads(out_json.read_text())
    assert res["speed"] == pytest.approx(4.25)  # from the log's v column
    assert set(res) >= {"speed", "fir", "full", "reduction", "reduced"}
    g = res["reduced"]["gains"]
    assert g["kdelta_i"] == pytest.approx(177.45, rel=1e-3)  # the simulated rider's: Table 3, run 252
    assert not list(out_json.parent.glob(".*.tmp"))  # written atomically


def test_identify_bad_inputs_fail_clearly(tmp_path, _run):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,phi,delta,w\n0,0,0,0\n0.005,0,nan,0\n0.01,0,0,0\n0.015,0,0,0\n")
    proc = _run("identify.py", str(bad), "--speed", "4")
    assert proc.returncode == 2 and "column 'delta'" in proc.stderr and "row 1" in proc.stderr
    short = tmp_path / "short.csv"
    rows = "\n".join(f"{0.005 * k},0,0,{100.0 if k == 5 else 0.0}" for k in range(100))
    short.write_text("t,phi,delta,w\n" + rows + "\n")
    proc = _run("identify.py", str(short), "--speed", "4")
    assert proc.returncode == 2 and "FIR length" in proc.stderr
    flat = tmp_path / "flat.csv"
    rows = "\n".join(f"{0.005 * k},0,0,0" for k in range(1000))
    flat.write_text("t,phi,delta,w\n" + rows + "\n")
    proc = _run("identify.py", str(flat), "--speed", "4", "--taps", "100")
    assert proc.returncode == 2 and "unperturbed" in proc.stderr
    proc = _run("identify.py", str(tmp_path / "missing.csv"))
    assert proc.returncode == 2 and "no such run file" in proc.stderr
    proc = _run("validate.py", "--cases", "nonsense")
    assert proc.returncode == 2 and "unknown case" in proc.stderr


def test_validate_one_case_noise_free(tmp_path, _run):
    out_json = tmp_path / "val.json"
    proc = _run(
        "validate.py", "--cases", "table3-256", "--seeds", "1", "--noise-free", "--workers", "1",
        "--duration", "40", "--json", str(out_json), "--no-progress",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(out_json.read_text())
    (rec,) = rep["records"]
    assert rec["structure_correct"] and max(abs(e) for e in rec["relative_errors"].values()) < 1e-3
    assert np.isclose(rec["remnant_rms"], 0.0)


def test_validate_fir_vaf_is_a_percentage(_run):
    proc = _run("validate.py", "--fir-vaf", "0.7", "--cases", "table3-256")
    assert proc.returncode == 2 and "--fir-vaf must be a VAF in (1, 100] %, got 0.7" in proc.stderr
    assert "give 70 for 0.7" in proc.stderr
