"""The Fig. 4 equivalent draws the modes and marks the weave speed."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from bikegym import Bicycle  # noqa: E402
from bikegym.plotting import eigenvalue_figure  # noqa: E402


def test_eigenvalue_figure_lines_and_weave_marker(tmp_path):
    bike = Bicycle.schwab2013()
    fig = eigenvalue_figure(bike, mark_speeds=[2.15, 4.27])
    ax = fig.axes[0]
    vertical = [ln for ln in ax.lines if np.ptp(ln.get_xdata()) == 0 and len(ln.get_xdata()) == 2]
    assert any(abs(ln.get_xdata()[0] - bike.weave_speed()) < 1e-9 for ln in vertical)
    weave = [ln for ln in ax.lines if ln.get_label() == "weave (real)"][0]
    speeds, real = weave.get_xdata(), weave.get_ydata()
    assert np.interp(bike.weave_speed(), speeds, real) == pytest.approx(0.0, abs=0.05)
    out = tmp_path / "fig4.png"
    fig.savefig(out)
    assert out.stat().st_size > 10_000


def test_eigenvalue_figure_keeps_every_mode_in_view_and_the_backend_alone():
    import matplotlib

    backend = matplotlib.get_backend()
    bike = Bicycle.schwab2013()
    fig = eigenvalue_figure(bike)
    assert matplotlib.get_backend() == backend
    ax = fig.axes[0]
    low, high = ax.get_ylim()
    caster = [ln for ln in ax.lines if ln.get_label() == "caster"][0].get_ydata()
    assert low <= caster.min() and high >= 10.0  # the caster mode reaches -30 1/s at 10 m/s
