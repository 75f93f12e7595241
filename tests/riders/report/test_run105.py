"""The measured run 105 shipped with bikegym: its data and attribution, and its identification.

Pinned numbers: ``python eval/identify.py bikegym/data/riderid/run105.csv`` (default settings),
docs/identification.md ("Worked example: the measured run 105"); Table 3 (riders.paper) for runs 184-186.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from bikegym.conventions import TABLE3_GAIN_NAMES
from bikegym.data import RUN105_COLUMNS, run105, run105_path
from riders.paper import TABLE3
from riders.report.run105_section import NEIGHBOURS, identify_run105, run105_section


def test_run105_is_shipped_with_its_attribution():
    run = run105()
    assert list(run) == list(RUN105_COLUMNS) and len(run["t"]) == 11938  # the rows of run105.csv
    assert_allclose(np.diff(run["t"]), 0.005, atol=1e-9)
    readme = (run105_path().parent / "README.md").read_text(encoding="utf-8")
    for needle in ("CC-BY 3.0", "doi:10.6084/m9.figshare.659465", "de Lange", "Moore", "Schwab"):
        assert needle in readme, needle
    assert "shared" not in readme


@pytest.fixture(scope="module")
def identified():
    """Run 105 identified with the default settings (about 5 s: its tests are marked slow)."""
    return identify_run105()


@pytest.mark.slow
def test_run105_identifies_as_the_same_riders_table3_runs(identified):
    r = identified
    assert_allclose(r["speed"], 3.1718, atol=1e-4)  # mean of the measured v
    # the Table 3 structure, at the documented gains (rtol 1 %) and VAF (0.1 percentage point)
    assert r["kept"] == list(TABLE3_GAIN_NAMES)
    assert_allclose([r["gains"][k] for k in TABLE3_GAIN_NAMES], [31.42, 27.28, 75.42, -2.869], rtol=0.01)
    assert_allclose([r["vaf"], r["full_vaf"]], [92.28, 97.35], atol=0.1)
    assert_allclose([r["fir_vaf"]["phi"], r["fir_vaf"]["delta"]], [78.4, 65.7], atol=0.1)
    # beside runs 184-186 (same rider, 3.11-3.19 m/s): kphi_p, kphi_d, kdelta_i within their range,
    # kdelta_d 3 % short of it; a stable loop like theirs
    for k in TABLE3_GAIN_NAMES:
        values = [TABLE3[rid].gains[k] for rid in NEIGHBOURS]
        lo, hi = min(values), max(values)
        slack = 0.03 * abs(hi) if k == "kdelta_d" else 0.0
        assert lo - slack <= r["gains"][k] <= hi + slack, k
    assert np.max(r["eigenvalues"].real) < 0
    assert min(TABLE3[rid].vaf for rid in NEIGHBOURS) - r["vaf"] < 3.0


@pytest.mark.slow
def test_run105_report_section(identified, tmp_path, monkeypatch):
    import riders.report.run105_section as mod

    monkeypatch.setattr(mod, "identify_run105", lambda progress=False: identified)
    from riders.report.core import Context

    section = run105_section(Context(figure_dir=tmp_path))
    assert "| 105 (measured, this run) | 3.17 | 31.42 | 27.28 | 75.42 | -2.87 | 92.3 |" in section.body
    assert all(f"| {rid} (Table 3) |" in section.body for rid in NEIGHBOURS)
    assert "CC-BY 3.0" in section.body and "kphi_p, kphi_d, kdelta_i" in section.body
