"""The report's figures draw what their captions say (each checked on its matplotlib artists)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("matplotlib")


def _labels(fig) -> list[str]:
    out = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None:
            out += [t.get_text() for t in legend.get_texts()]
    return out


def test_the_humanlike_gains_draw_no_line_to_a_removed_gain(tmp_path):
    from riders.ppo import PRETRAINED_DIR
    from riders.studies.humanlike import figure, gains_figure

    data = json.loads((PRETRAINED_DIR / "humanlike" / "identified.json").read_text())
    fig = gains_figure({"PPO human-like": data})
    removed = 0
    for ax in fig.axes:
        for line in ax.get_lines():
            if line.get_label().endswith("(identified, reduced)"):
                assert np.all(np.asarray(line.get_ydata(), dtype=float) != 0.0)  # no zig-zag to 0
            if line.get_label().endswith("removed by the reduction"):
                removed += len(line.get_xdata())
        assert ax.get_yscale() in ("linear", "log")  # tick labels on every panel (no bare symlog)
    # every gain the reduction removed is marked (on the panel's bottom edge)
    gains = ("kphi_p", "kphi_d", "kdelta_i", "kdelta_d")
    assert (
        removed == sum(g not in e["reduced"] for e in data["identified"] if e["reduced"] for g in gains) > 0
    )
    assert figure({"PPO human-like": data}, tmp_path / "g.png") == tmp_path / "g.png"


def test_identified_against_true_leaves_out_the_full_models():
    from riders.identification.plots import validation_figure

    names = ("kphi_p", "kphi_i", "kphi_d", "kphi_dd", "kdelta_p", "kdelta_i", "kdelta_d", "kdelta_dd")
    reduced = dict.fromkeys(names, 0.0) | {
        "kphi_p": 40.0,
        "kphi_d": 28.0,
        "kdelta_i": 170.0,
        "kdelta_d": -3.2,
    }
    full = dict.fromkeys(names, 1.0) | {"kphi_p": 260.0, "kdelta_d": -35.0}
    recs = [
        {"kind": "table3", "true_gains": reduced, "reduced": {"gains": reduced}, "structure_correct": True},
        {"kind": "table2", "true_gains": full, "reduced": {"gains": reduced}, "structure_correct": False},
    ]
    fig = validation_figure(recs)
    xs = np.concatenate([line.get_xdata() for line in fig.axes[0].get_lines()[:2]])
    assert 260.0 not in xs and 40.0 in xs
    assert (
        fig.axes[0].get_xlabel() == "true [N m/rad]" and fig.axes[3].get_ylabel() == "identified [N m s/rad]"
    )


def test_fig13b_is_told_apart_from_fig13():
    from riders.report.figures import gain_schedule_figure

    fig13 = gain_schedule_figure()
    fig13b = gain_schedule_figure({250: {"kphi_p": 43.3, "kphi_d": 21.6, "kdelta_i": 0.0, "kdelta_d": -2.0}})
    assert "inverse LQR (ours)" in _labels(fig13b) and "inverse LQR (ours)" not in _labels(fig13)
    assert "LQR (Table 5)" in _labels(fig13)
    assert fig13._suptitle.get_text() != fig13b._suptitle.get_text()


def test_fig14_marks_the_weights_on_the_search_box_edge():
    from riders.paper import TABLE4
    from riders.report.figures import lqr_weights_figure

    weights = {248: np.array([8.0, 5.2, 4.0, 5.2, 7.7]), 184: np.array([4.8, 5.4, 5.4, 6.5, -2.0])}
    fig = lqr_weights_figure(weights, {r: TABLE4[r].log10_xhat for r in weights}, bounds=(-4.0, 8.0))
    ax = fig.axes[0]
    edge = [line for line in ax.get_lines() if line.get_marker() == "^"]
    assert edge and all(np.all(np.asarray(line.get_ydata()) == 8.0) for line in edge)
    assert sorted(line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == "--") == [
        -4.0,
        8.0,
    ]
    assert any("box edge" in t for t in _labels(fig))


def test_fig10_and_fig11_have_their_own_titles():
    from riders.identification.plots import graybox_figure

    class Result:  # the fields graybox_figure reads
        speed = 4.25

    n = 2000
    t = np.arange(n) * 0.005
    w = np.zeros(n)
    w[800:840] = 200.0
    r = Result()
    r.prepared = type("P", (), {"t": t, "w": w})()
    r.fir = type("F", (), {"output": np.zeros((n, 2)), "smoothed": np.zeros((n, 2))})()
    fit = type("G", (), {"response": np.zeros(n), "vaf": 99.0})()
    r.reduced = r.full = fit
    whole = graybox_figure(r, start=0.0, length=float("inf"))._suptitle.get_text()
    zoom = graybox_figure(r)._suptitle.get_text()
    assert "whole run" in whole and "zoomed on the largest pulse" in zoom


def test_the_comparison_figure_draws_the_belt_edge():
    from riders.studies.comparison import CompareResult, CompareSettings, compare_figure

    settings = CompareSettings(runs=(250,), riders=("identified",), identify=False)
    row = {"run": 250, "speed": 2.19, "rider": "identified", "on_belt": 50.0, "rms_phi": 0.7, "rms_delta": 4.6,
           "rms_y": 0.17, "rms_torque": 1.2, "cost": 2.0}  # fmt: skip
    fig = compare_figure(CompareResult(settings, [row], [], {}))
    ax = next(a for a in fig.axes if a.get_ylabel().startswith("RMS lateral offset"))
    assert any(np.all(np.asarray(line.get_ydata()) == 0.5) for line in ax.get_lines())
    assert any("belt edge" in t.get_text() for t in ax.texts)
