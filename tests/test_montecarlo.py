"""The Monte Carlo of the identification method: its draws, its operating curve, the command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bikegym import Bicycle
from riders.identification.graybox import SampledLoop
from riders.identification.montecarlo import (
    GAIN_SPREAD,
    MIN_DECAY,
    REDUCED,
    VAF_RANGE,
    monte_carlo_cases,
    operating_curve,
    operating_curve_table,
)
from riders.loop import closed_loop_eigenvalues
from riders.schedule import SPEED_RANGE, default_schedule


def test_draws_are_reproducible_stable_and_independent_of_n():
    few, more = monte_carlo_cases(4, seed=3), monte_carlo_cases(9, seed=3)
    assert more[:4] == few  # case i does not depend on how many are drawn: the cache reuses them
    assert monte_carlo_cases(4, seed=4) != few
    schedule = default_schedule()
    for d in more:
        case = d.case
        assert SPEED_RANGE[0] <= case.speed <= SPEED_RANGE[1]
        assert VAF_RANGE[0] <= d.target <= VAF_RANGE[1]
        assert closed_loop_eigenvalues(None, case.gains, case.speed)[0].real < -MIN_DECAY
        sampled = SampledLoop(Bicycle.schwab2013(), case.speed, 0.005).spectral_radius(case.gains)
        assert sampled < math.exp(-MIN_DECAY * 0.005)
        base = schedule(case.speed)
        for k in REDUCED:  # a log-normal factor about the schedule, within 4 standard deviations
            assert abs(math.log(case.gains[k] / base[k])) < 4 * GAIN_SPREAD
        assert all(case.gains[k] == 0.0 for k in case.gains if k not in REDUCED)
    assert len({d.case.name for d in more}) == 9
    with pytest.raises(ValueError, match="positive integer"):
        monte_carlo_cases(0)


def _record(fir, ok, err):
    return {"case": "x", "kind": "gains", "seed": 0, "fir_vaf": {"phi": 90.0, "delta": fir},
            "structure_correct": ok, "within_tolerance": ok and abs(err) <= 0.1,
            "relative_errors": {k: err for k in REDUCED}}  # fmt: skip


def test_operating_curve_bins_by_fir_vaf():
    recs = [_record(55, True, 0.05), _record(57, False, -1.0), _record(72, True, 0.02),
            _record(74, True, -0.2), {"case": "bad", "kind": "gains", "seed": 1, "error": "fell"}]  # fmt: skip
    curve = operating_curve(recs, edges=(50, 60, 70, 80))
    assert [c["fir_vaf"] for c in curve] == [[50.0, 60.0], [70.0, 80.0]]  # empty bins left out
    low, high = curve
    assert (low["n"], low["structure_correct"], low["within_tolerance"]) == (2, 50.0, 50.0)
    assert (high["n"], high["structure_correct"], high["within_tolerance"]) == (2, 100.0, 50.0)
    assert high["max_error_median"] == pytest.approx(11.0)
    assert 0 <= low["structure_correct_ci"][0] < 50 < low["structure_correct_ci"][1] <= 100
    table = operating_curve_table(curve)
    assert "| 50-60 | 2 | 50.0 |" in table and "| 70-80 | 2 | 100.0 |" in table


def test_monte_carlo_command_writes_table_figure_and_records(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from riders.cli.validate import main

    out = tmp_path / "mc"
    args = ["--monte-carlo", "2", "--duration", "12", "--workers", "1", "--cache", str(tmp_path / "c"),
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    text = (out / "montecarlo.md").read_text()
    assert "2 simulated riders" in text and "structure correct" in text
    assert (out / "montecarlo.png").stat().st_size > 10_000
    data = json.loads((out / "montecarlo.json").read_text())
    assert len(data["records"]) == 2 and data["config"]["monte_carlo"] == 2
    assert all(np.isfinite(r["fir_vaf"]["delta"]) for r in data["records"])
    capsys.readouterr()
    assert main(args) == 0  # again: both read back from the cache
    assert "2 read from the cache, 0 computed" in capsys.readouterr().out
