"""The report's figures show the data as it is: no joined runs, no removed gain drawn as a zero,
units on the axes, and no change of Matplotlib's global backend by library code."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from riders import paper  # noqa: E402
from riders.controller import GAIN_UNITS  # noqa: E402
from riders.studies.comparison import (  # noqa: E402
    RIDER_KINDS,
    CompareResult,
    CompareSettings,
    compare_figure,
    gains_figure,
)

RUNS = (249, 250, 184)
GAIN_NAMES_ALL = tuple(GAIN_UNITS)


@pytest.fixture(scope="module")
def result():
    rng = np.random.default_rng(0)
    rows = [
        {"run": r, "speed": paper.RUN_SPEEDS[r], "rider": k, "upright": 100.0, "on_belt": 50.0,
         "rms_phi": 1.0, "rms_delta": 2.0, "rms_y": 30.0 if k == "lqr" else 0.1 * (1 + rng.random()),
         "rms_torque": 1.0, "peak_torque": 5.0, "cost": 2.0, "episodes": 2, "mean_time": 60.0}
        for k in RIDER_KINDS for r in RUNS
    ]  # fmt: skip
    ident = [{"run": 252, "speed": 4.25, "ppo_reduced": {"kphi_d": 20.0, "kdelta_d": -3.0},
              "ppo_full": {g: 1.0 for g in GAIN_NAMES_ALL}, "ppo_reduced_vaf": 95.0}]  # fmt: skip
    return CompareResult(CompareSettings(runs=RUNS), rows, ident, {})


def test_figures_leave_the_backend_alone(result):
    import matplotlib

    before = matplotlib.get_backend()
    compare_figure(result)
    gains_figure(result)
    assert matplotlib.get_backend() == before


def test_compare_figure_has_markers_only_and_a_log_offset_axis(result):
    fig = compare_figure(result)
    for ax in fig.axes:
        for line in ax.lines:
            if len(line.get_xdata()) > 1 and line.get_label() in {"identified (Table 3)", "LQR (Table 5)"}:
                assert line.get_linestyle() == "None"  # runs at nearly equal speeds are not joined
    by_label = {ax.get_ylabel(): ax for ax in fig.axes}
    ax = by_label["RMS lateral offset y_P [m]"]
    assert ax.get_yscale() == "log"
    low, high = ax.get_ylim()
    assert low < 0.1 and high > 30.0  # the drifting riders and the others both in view


def test_gains_figure_draws_only_kept_gains_in_their_units(result):
    fig = gains_figure(result)
    axes = {ax.get_ylabel().split(" [")[0]: ax for ax in fig.axes if ax.get_ylabel()}
    for gain, unit in GAIN_UNITS.items():
        ax = axes[gain]
        assert ax.get_ylabel() == f"{gain} [{unit}]"
        human = [ln for ln in ax.lines if ln.get_label() == "human (Table 3)"][0]
        expected = [paper.table3_gains(r)[gain] for r in paper.RUN_IDS if gain in paper.table3_gains(r)]
        assert list(human.get_ydata()) == expected  # no zeros for the gains Table 3 does not have
        reduced = [ln for ln in ax.lines if ln.get_label() == "PPO (identified, reduced)"][0]
        assert len(reduced.get_ydata()) == (gain in ("kphi_d", "kdelta_d"))


def test_fir_display_smoothing_pads_with_zeros_not_a_reflection():
    """Fig. 7: noisy first taps must not turn into a smooth response at lag 0 (the reflection did)."""
    from types import SimpleNamespace

    from scipy.signal import butter, sosfiltfilt

    from riders.identification.plots import fir_figure, smoothed_fir

    dt, taps = 0.005, 768
    t = dt * np.arange(1, taps + 1)
    true = np.exp(-1.2 * t) * np.sin(4.2 * t) * 0.01  # a response that starts at zero
    g = np.column_stack([true, true]).copy()
    g[0], g[1] = 0.05, -0.06  # the high-frequency noise the pulses cannot excite, at the first taps
    model = SimpleNamespace(coefficients=g * dt, dt=dt, times=t, taps=taps)
    result = SimpleNamespace(
        fir=SimpleNamespace(model=model),
        settings=SimpleNamespace(filter_cutoff=10.0, filter_order=8),
        speed=4.25,
    )
    smooth = smoothed_fir(result)
    reflected = sosfiltfilt(butter(8, 10.0, fs=1 / dt, output="sos"), g, axis=0)
    assert abs(reflected[0, 0]) > 0.01  # the old display: a lag-0 "response" as large as the true peak
    assert abs(smooth[0, 0]) < 0.2 * np.max(np.abs(true))
    assert np.max(np.abs(smooth[50:, 0] - true[50:])) < 0.05 * np.max(np.abs(true))
    fig = fir_figure(result, true=np.column_stack([true, true]))
    assert any(line.get_label().startswith("true") for line in fig.axes[0].lines)


def test_lqr_riders_without_heading_feedback_have_a_free_heading_mode():
    """The report's explanation of the LQR riders' drift: Table 5's kdelta_i = 0 leaves a mode at 0."""
    from riders.report.compare_section import slowest_lqr_mode

    for run in (248, 250):
        assert paper.table5_gains(run)["kdelta_i"] == 0.0
        assert abs(slowest_lqr_mode(None, paper.RUN_SPEEDS[run], paper.table5_gains(run))) < 1e-9
    for run in (184, 252, 256):  # heading fed back: every mode decays faster than exp(-t)
        assert slowest_lqr_mode(None, paper.RUN_SPEEDS[run], paper.table5_gains(run)) < -1.0


def test_failed_validation_runs_are_diagnosed_from_their_records():
    from riders.report.identification_section import diagnose_failure

    # a record like run 248's (its Table 3 gains, rounded), whose reduction removed kphi_p
    true = {g: 0.0 for g in GAIN_UNITS} | {"kphi_p": 5.17, "kphi_d": 27.2, "kdelta_i": 14.4, "kdelta_d": -1.9}
    true_kept = ["kphi_p", "kphi_d", "kdelta_i", "kdelta_d"]
    steps = [
        {"kept": list(GAIN_UNITS), "vaf": 99.3, "removed": None},
        {"kept": [g for g in GAIN_UNITS if g != "kphi_p"], "vaf": 99.29, "removed": "kphi_p"},
    ]
    rec = {"true_gains": true, "true_kept": true_kept, "reduction": steps, "true_vaf": 98.2,
           "reduced": {"kept": ["kphi_d", "kdelta_i", "kdelta_d"], "vaf": 97.3},
           "relative_errors": {"kphi_p": -1.0, "kphi_d": -0.02, "kdelta_i": -0.22, "kdelta_d": 0.0}}  # fmt: skip
    kind, how, why = diagnose_failure(rec)
    assert kind == "structure" and "removed kphi_p" in how and "kdelta_i -22.0 %" in how
    assert why.startswith("wrong branch") and "0.01 VAF points" in why
    rec |= {"reduced": {"kept": true_kept, "vaf": 99.2},
            "relative_errors": {"kphi_p": -0.117, "kphi_d": 0.0, "kdelta_i": -0.09, "kdelta_d": 0.0}}  # fmt: skip
    kind, how, why = diagnose_failure(rec)
    assert kind == "gains" and how == "kphi_p -11.7 % (tolerance 10 %)"
    assert "at least as well as the true ones" in why  # 99.2 % >= the true gains' 98.2 %


def test_fit_formulas_read_as_polynomials():
    from riders.report.figures import format_polynomial, schedule_table

    assert format_polynomial([32.21, -0.9535]) == "32.21 - 0.9535 v"
    assert format_polynomial([-1.147, 0.0, 13.96]) == "-1.147 + 13.96 v^2"
    assert format_polynomial([0.0, 2.0]) == "2 v" and format_polynomial([0.0]) == "0"
    text = schedule_table()[0]
    assert "+ -" not in text and "v^1" not in text
