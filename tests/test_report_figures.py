"""The report's figures show the data as it is: no joined runs, no removed gain drawn as a zero,
units on the axes, and no change of Matplotlib's global backend by library code."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from riders import paper  # noqa: E402
from riders.compare import RIDER_KINDS, CompareResult, CompareSettings, compare_figure, gains_figure  # noqa: E402
from riders.controller import GAIN_UNITS  # noqa: E402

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
