"""The report says what it did: where each number comes from, in sensible formats, without slips.

Each test checks one statement of the report (``riders.report``) against what the code does,
without building the whole report (``tests/test_reproduce.py`` builds the quick one).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from riders.paper import TABLE3


# ------------------------------------------------------------------------------ the preamble
def test_the_preamble_names_the_one_table_read_from_a_file():
    from riders.report import PREAMBLE

    text = " ".join(PREAMBLE.split())
    assert "bikegym-reproduce" in text
    assert "except the human-like rider's identification" in text


def test_the_humanlike_table_says_where_it_comes_from_and_has_run_ids(tmp_path):
    pytest.importorskip("matplotlib")
    from riders.paper import RUN_IDS
    from riders.report.compare_section import humanlike_gains_text
    from riders.report.core import Context

    (tmp_path / "figures").mkdir()
    text, fig = humanlike_gains_text(Context(figure_dir=tmp_path / "figures"))
    flat = " ".join(text.split())
    assert "Not computed in this run: read from `riders/ppo/pretrained/humanlike/identified.json`" in flat
    assert "| run | speed [m/s] |" in text
    for run in RUN_IDS:
        assert re.search(rf"^\| {run} \| \d\.\d\d \|", text, flags=re.M), run
    assert fig is not None and (tmp_path / fig).is_file()


# ------------------------------------------------------------------------- number formats
def test_a_difference_at_the_rounding_level_prints_in_three_significant_digits():
    from riders.report.core import comparison_table, difference_text

    table = comparison_table([("weave speed [m/s]", 4.29238253634110, 4.29238253634111)], digits=15)
    assert re.search(r"\| -[0-9.]{4}e-1[45] \|$", table.splitlines()[-1]), (
        table
    )  # the rounding, not 28 digits
    assert difference_text(-1.33226762955019e-14, 4.29) == "-1.33e-14"
    assert difference_text(7.105427357601e-15, 6.02) == "7.11e-15"
    # a real difference keeps the table's digits (the Table 7 weave speed's against Fig. 4)
    assert difference_text(5.826692 - 5.8, 5.83, 5) == "0.026692"
    assert difference_text(0.0, 1.0) == "0"


def test_the_comparison_table_has_one_name_for_the_linear_range_column():
    from riders.studies.comparison import COLUMNS

    headers = [h for _, h, _, _ in COLUMNS]
    assert "beyond linear" in headers and "nonlin" not in headers


# ----------------------------------------------------------------- no machine paths, real times
def test_where_the_report_computes_names_no_cache_folder(tmp_path):
    from riders.experiments import Runner
    from riders.report.core import where_text

    with Runner("local", workers=2, cache=tmp_path / "cache", progress=False) as runner:
        text = where_text(runner)
    assert str(tmp_path) not in text and "cache" in text and "2 processes" in text
    with Runner("local", workers=1, progress=False) as runner:
        assert where_text(runner) == "this process, no cache"


def test_the_runs_compute_time_counts_cached_runs_by_their_own_times():
    from riders.experiments import Batch
    from riders.report.identification_section import runs_text

    records = [{"time_simulate": 3.0, "time_identify": 7.0}, {"time_simulate": 2.0, "time_identify": 8.0}]
    warm = Batch("identification", n=3, cached=3, computed=0, cost=0.0, total_cost=3.0, eta=0.0, prior=None)
    text = runs_text(records, "local pool of 2 processes, with a result cache", warm)
    assert text.startswith("2 runs, 20 s of computing")  # not the seconds it took to read them back
    assert "3 of the section's 3 cases read from the result cache" in text and "/" not in text
    assert "read from the result cache" not in runs_text(records, "this process, no cache")


# ----------------------------------------------------------------------- the sign of a median
def test_the_median_of_a_removed_gain_keeps_its_sign():
    from riders.report.identification_section import diagnose_failure

    true = dict.fromkeys(
        ("kphi_p", "kphi_i", "kphi_d", "kphi_dd", "kdelta_p", "kdelta_i", "kdelta_d", "kdelta_dd"), 0.0
    )
    true.update(kphi_p=34.19, kphi_d=23.34, kdelta_i=334.8, kdelta_d=-3.52)
    kept = ["kphi_p", "kphi_d", "kdelta_i"]
    rec = {
        "true_gains": true,
        "true_kept": ["kphi_p", "kphi_d", "kdelta_i", "kdelta_d"],
        "reduced": {"kept": kept, "vaf": 95.0, "gains": {**true, "kdelta_d": 0.0}},
        "reduction": [
            {"kept": [*kept, "kdelta_d"], "vaf": 99.0, "removed": None},
            {"kept": kept, "vaf": 95.0, "removed": "kdelta_d"},
        ],
        "relative_errors": {"kphi_p": 0.0, "kphi_d": 0.0, "kdelta_i": 0.0, "kdelta_d": -1.0},
    }
    _, how, _ = diagnose_failure(rec)
    median = float(np.median([row.gains["kdelta_d"] for row in TABLE3.values()]))
    assert median < 0  # every Table 3 kdelta_d is negative
    assert f"removed kdelta_d (true -3.52, against a median {median:.3g} over Table 3's riders)" in how


# ----------------------------------------------------------------- labels of the delay and the reduction
def test_the_reduction_path_marks_a_restarted_step():
    from riders.report.identification_section import mend_text, path_vaf

    assert path_vaf({"vaf": 66.43}) == "66.43"
    assert path_vaf({"vaf": 66.43, "mended_from": -21.8}) == "66.43 (first fit -21.80: failed, restarted)"
    assert "not mended" in path_vaf({"vaf": -21.8, "failed": "..."})
    rec = {
        "case": "table3-256",
        "seed": 2013,
        "reduction": [{"vaf": 98.3}, {"vaf": 66.4, "mended_from": -21.8}],
    }
    assert "table3-256 (seed 2013)" in mend_text([rec, {"case": "x", "seed": 1, "reduction": []}])
    assert mend_text([]).startswith("No reduction had a failed refit")


def test_the_ppo_identification_settings_are_stated():
    from riders.report.compare_section import identify_settings_text
    from riders.studies.comparison import CompareSettings

    assert identify_settings_text(CompareSettings()) == "default settings"
    assert "n_walk = 20" in identify_settings_text(CompareSettings.quick())


# --------------------------------------------------------------------------- the filmstrip
def test_the_filmstrip_has_a_frame_inside_the_pulse_and_a_torque_bar_that_fits():
    from riders.report.filmstrip_section import FILM_MAX_TORQUE, FILM_PULSE, film_force, filmstrip

    frames, times = filmstrip()
    start, duration, peak = FILM_PULSE
    inside = [t for t in times if start < t < start + duration]
    assert inside and max(film_force(t) for t in inside) == pytest.approx(peak)
    assert len(frames) == len(times) and frames[0].shape == (400, 600, 3)
    assert (
        FILM_MAX_TORQUE <= 20.0
    )  # the bar's full width: a few times the rider's torque, not the env's 50 N m
