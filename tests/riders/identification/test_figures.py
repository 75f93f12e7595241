"""Figures like the paper's Figs. 7, 8, 10 and 12 draw the result's own numbers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from numpy.testing import assert_allclose

import bikegym  # noqa: F401
from riders import paper
from riders.base import rollout
from riders.identification import identify
from riders.identification.plots import (
    decomposition_figure,
    fir_figure,
    graybox_figure,
    reduction_figure,
    validation_figure,
)
from riders.identified import IdentifiedRider
from riders.remnant import RemnantRider, remnant_torque

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def result():
    v = paper.RUN_SPEEDS[252]
    env = gym.make("bikegym/Treadmill-v0", speed=v, terminate_off_belt=False, max_episode_steps=8000)
    rider = RemnantRider(
        IdentifiedRider(dict(paper.TABLE3[252].gains), speed=v), remnant_torque(8000, 0.005, 0.2, 1)
    )
    log = rollout(env, rider, seed=2, duration=40.0)
    return identify(log, speed=v, free=("kphi_p", "kphi_i", "kphi_d", "kdelta_i", "kdelta_d"), n_walk=40)


def test_figures_draw_the_result(result, tmp_path):
    fig = fir_figure(result)
    ax = fig.axes[0]
    assert_allclose(ax.lines[0].get_ydata(), result.fir.model.coefficients[:, 0] / 0.005)
    fig.savefig(tmp_path / "fig7.png")
    fig = decomposition_figure(result)
    y, yd, v = (a.lines[0].get_ydata() for a in fig.axes[:3])
    assert_allclose(np.radians(yd) + np.radians(v), np.radians(y), atol=1e-12)  # eq. 17
    fig = graybox_figure(result)
    labels = [line.get_label() for line in fig.axes[0].lines]
    assert any("reduced" in lab for lab in labels) and any("filtered" in lab for lab in labels)
    fig.savefig(tmp_path / "fig10.png")
    fig = reduction_figure(result)
    n_steps = sum(s.fit is not None for s in result.reduction.steps)
    assert len([a for a in fig.axes if a.get_visible() and a.images]) == n_steps
    assert f"VAF {result.reduction.steps[0].vaf:.2f} %" in fig.axes[0].get_title()
    fig.savefig(tmp_path / "fig12.png")
    assert (tmp_path / "fig12.png").stat().st_size > 1000


def test_validation_figure_plots_true_against_identified():
    rec = {
        "kind": "table3",
        "true_gains": {"kphi_p": 40.0, "kphi_d": 28.0, "kdelta_i": 170.0, "kdelta_d": -3.2},
        "reduced": {"gains": {"kphi_p": 41.0, "kphi_d": 27.0, "kdelta_i": 160.0, "kdelta_d": -3.0}},
        "structure_correct": True,
    }
    fig = validation_figure([rec])
    assert fig.axes[2].lines[0].get_xdata().tolist() == [170.0]
    assert fig.axes[2].lines[0].get_ydata().tolist() == [160.0]
