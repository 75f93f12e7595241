"""Figures and tables of the report that are not the identification's (Figs. 13 and 14)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.polynomial import polynomial as P

from ..paper import RUN_IDS, RUN_SPEEDS, TABLE3, TABLE5
from ..schedule import default_schedule
from .core import markdown_table

_REDUCED = ("kphi_p", "kphi_d", "kdelta_i", "kdelta_d")
_UNITS = {"kphi_p": "N m/rad", "kphi_d": "N m s/rad", "kdelta_i": "N m/(rad s)", "kdelta_d": "N m s/rad"}


def schedule_table() -> tuple[str, list[str]]:
    """Markdown of the speed schedule's fit (polynomial, RMS residual, R^2) and summary lines."""
    s = default_schedule()
    rows = []
    for name in _REDUCED:
        c = s.coefficients[name]
        poly = " + ".join(f"{x:.4g} v^{i}" if i else f"{x:.4g}" for i, x in enumerate(c))
        rows.append((name, _UNITS[name], poly, s.residual_rms[name], s.r_squared[name]))
    text = (
        "Least-squares polynomial fit of each reduced gain of the 15 runs against the exact run "
        f"speed, valid on {s.speed_range[0]}-{s.speed_range[1]} m/s (`riders.ScheduledRider`):\n\n"
        + markdown_table(["gain", "unit", "fit (v in m/s)", "RMS residual", "R^2"], rows)
    )
    return text, [f"gain schedule: kdelta_i quadratic in speed, R^2 = {s.r_squared['kdelta_i']:.3f}"]


def gain_schedule_figure(lqr_gains: Mapping[int, Mapping[str, float]] | None = None):
    """Fig. 13 equivalent: the reduced gains against speed, the schedule, and LQR gains (stars).

    ``lqr_gains`` (run id -> gains) defaults to Table 5; pass the inverse-LQR gains computed in
    the report to plot those instead.
    """
    import matplotlib.pyplot as plt

    s = default_schedule()
    lqr = {rid: dict(TABLE5[rid].gains) for rid in RUN_IDS} if lqr_gains is None else lqr_gains
    v = np.array([RUN_SPEEDS[r] for r in RUN_IDS])
    grid = np.linspace(*s.speed_range, 200)
    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5), sharex=True)
    for ax, name in zip(axes.ravel(), _REDUCED):
        ax.plot(v, [TABLE3[r].gains[name] for r in RUN_IDS], "o", color="C0", label="Table 3 (identified)")
        ax.plot(grid, P.polyval(grid, s.coefficients[name]), "-", color="C0", label="speed schedule")
        ax.plot(
            [RUN_SPEEDS[r] for r in lqr],
            [lqr[r].get(name, 0.0) for r in lqr],
            "*",
            color="C3",
            ms=9,
            label="LQR",
        )
        ax.set_title(f"{name} [{_UNITS[name]}]")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("forward speed v [m/s]")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def lqr_weights_figure(weights: Mapping[int, np.ndarray], paper: Mapping[int, tuple] | None = None):
    """Fig. 14 equivalent: log10 of the Bryson weights (max. allowable values) against speed.

    ``weights``: run id -> log10 xhat in Table 4's column order (phi_dot, delta_dot, phi, delta,
    psi), ``tauhat = 1``; ``paper``: the same from Table 4 (drawn hollow).
    """
    import matplotlib.pyplot as plt

    names = ("phi_dot", "delta_dot", "phi", "delta", "psi")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    v = np.array([RUN_SPEEDS[r] for r in weights])
    w = np.array([weights[r] for r in weights])
    for j, name in enumerate(names):
        ax.plot(v, w[:, j], "o", color=f"C{j}", label=f"log10 {name}-hat (bikegym)")
        if paper is not None:
            ax.plot(v, [paper[r][j] for r in weights], "s", mfc="none", color=f"C{j}", ms=8)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("forward speed v [m/s]")
    ax.set_ylabel("log10 of maximum allowable value")
    ax.set_title("Inverse LQR weights (filled: bikegym; hollow squares: Table 4)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
