"""Figures and tables of the report that are not the identification's (Figs. 13 and 14)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.polynomial import polynomial as P

from bikegym.conventions import GAIN_UNITS, TABLE3_GAIN_NAMES, UNITS
from riders.paper import RUN_IDS, RUN_SPEEDS, TABLE3, TABLE4_COLUMNS, TABLE5
from riders.report.core import markdown_table
from riders.schedule import default_schedule


def format_polynomial(coefficients, variable: str = "v", digits: int = 4) -> str:
    """``c0 + c1 v + c2 v^2 ...`` (lowest power first) as text: signs joined, ``v`` for ``v^1``, zeros left out.

    >>> format_polynomial([12.3, -0.9535, 0.0, 2.0])
    '12.3 - 0.9535 v + 2 v^3'
    """
    terms: list[str] = []
    for power, c in enumerate(np.asarray(coefficients, dtype=float)):
        if c == 0.0:
            continue
        mag = f"{abs(c):.{digits}g}"
        body = mag if power == 0 else f"{mag} {variable}" + (f"^{power}" if power > 1 else "")
        if not terms:
            terms.append(("-" if c < 0 else "") + body)
        else:
            terms.append(("- " if c < 0 else "+ ") + body)
    return " ".join(terms) if terms else "0"


def _figure(figsize, nrows: int = 1, ncols: int = 1, **kw):
    """A :class:`matplotlib.figure.Figure` of its own: no pyplot, the global backend left alone."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, ncols, squeeze=False, **kw)


def schedule_table() -> tuple[str, list[str]]:
    """Markdown of the speed schedule's fit (polynomial, RMS residual, R^2) and summary lines."""
    s = default_schedule()
    rows = []
    for name in TABLE3_GAIN_NAMES:
        c = s.coefficients[name]
        poly = format_polynomial(c)
        rows.append((name, GAIN_UNITS[name], poly, s.residual_rms[name], s.r_squared[name]))
    text = (
        "Least-squares polynomial fit of each reduced gain of the 15 runs against the exact run "
        f"speed, valid on {s.speed_range[0]}-{s.speed_range[1]} m/s (`riders.ScheduledRider`):\n\n"
        + markdown_table(["gain", "unit", "fit (v in m/s)", "RMS residual", "R^2"], rows)
    )
    return text, [f"gain schedule: kdelta_i quadratic in speed, R^2 = {s.r_squared['kdelta_i']:.3f}"]


def gain_schedule_figure(lqr_gains: Mapping[int, Mapping[str, float]] | None = None):
    """Fig. 13 equivalent: the reduced gains against speed, the schedule, and LQR gains (stars).

    ``lqr_gains`` (run id -> gains) defaults to Table 5 (red stars); pass the inverse-LQR gains
    computed in the report to plot those (green diamonds) beside Table 5's (hollow grey stars).
    """
    s = default_schedule()
    table5 = {rid: dict(TABLE5[rid].gains) for rid in RUN_IDS}
    v = np.array([RUN_SPEEDS[r] for r in RUN_IDS])
    grid = np.linspace(*s.speed_range, 200)
    fig, axes = _figure((9, 6.8), 2, 2, sharex=True)
    for ax, name in zip(axes.ravel(), TABLE3_GAIN_NAMES):
        ax.plot(v, [TABLE3[r].gains[name] for r in RUN_IDS], "o", color="C0", label="Table 3 (identified)")
        ax.plot(grid, P.polyval(grid, s.coefficients[name]), "-", color="C0", label="speed schedule")
        five = ([RUN_SPEEDS[r] for r in table5], [table5[r].get(name, 0.0) for r in table5])
        if lqr_gains is None:
            ax.plot(*five, "*", color="C3", ms=9, label="LQR (Table 5)")
        else:
            ax.plot(*five, "*", color="0.55", mfc="none", ms=9, label="LQR (Table 5)")
            ax.plot([RUN_SPEEDS[r] for r in lqr_gains], [lqr_gains[r].get(name, 0.0) for r in lqr_gains],
                    "D", color="C2", ms=5, label="inverse LQR (ours)")  # fmt: skip
        ax.set_title(f"{name} [{GAIN_UNITS[name]}]")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("forward speed v [m/s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8)
    fig.suptitle(
        "Fig. 13: the identified gains against speed, the speed schedule and Table 5's LQR gains"
        if lqr_gains is None
        else "Fig. 13 with our inverse-LQR gains (the LQR gains closest to Table 3's) beside Table 5's"
    )
    return fig


def lqr_weights_figure(
    weights: Mapping[int, np.ndarray],
    paper: Mapping[int, tuple] | None = None,
    bounds: tuple[float, float] | None = None,
):
    """Fig. 14 equivalent: log10 of the Bryson weights (max. allowable values) against speed.

    ``weights``: run id -> log10 xhat in Table 4's column order (phi_dot, delta_dot, phi, delta,
    psi), ``tauhat = 1``; ``paper``: the same from Table 4 (drawn hollow); ``bounds``: the
    inverse LQR's search box in log10 xhat, drawn dashed, with the weights on its edge (within
    0.05 decades: a bound of the search, not a value) drawn as triangles pointing out of the box.
    """
    from matplotlib.lines import Line2D

    names = TABLE4_COLUMNS
    fig, axes = _figure((9, 5.4))
    ax = axes[0, 0]
    v = np.array([RUN_SPEEDS[r] for r in weights])
    w = np.array([weights[r] for r in weights])
    lo, hi = bounds if bounds is not None else (-np.inf, np.inf)
    at_hi, at_lo = w >= hi - 0.05, w <= lo + 0.05
    inside = ~(at_hi | at_lo)
    for j, name in enumerate(names):
        ax.plot(
            v[inside[:, j]], w[inside[:, j], j], "o", color=f"C{j}", label=f"log10 {name}-hat [{UNITS[name]}]"
        )
        for mask, marker in ((at_hi, "^"), (at_lo, "v")):
            if mask[:, j].any():
                ax.plot(v[mask[:, j]], w[mask[:, j], j], marker, color=f"C{j}", ms=7)
        if paper is not None:
            ax.plot(v, [paper[r][j] for r in weights], "s", mfc="none", color=f"C{j}", ms=8)
    if bounds is not None:
        for b in bounds:
            ax.axhline(b, color="0.4", lw=0.8, ls="--")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("forward speed v [m/s]")
    ax.set_ylabel("log10 of maximum allowable value")
    fig.suptitle("Inverse LQR weights, normalised to tauhat = 1 (heading in the paper code's convention)")
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], ls="none", marker="o", color="0.3", label="bikegym's inverse LQR (filled)"))
    if bounds is not None:
        handles.append(
            Line2D([], [], ls="--", lw=0.8, color="0.4", label=f"search box ({bounds[0]:g} .. {bounds[1]:g})")
        )
        if at_hi.any() or at_lo.any():
            handles.append(
                Line2D(
                    [],
                    [],
                    ls="none",
                    marker="^",
                    ms=7,
                    color="0.3",
                    label="on the box edge: a bound, not a value",
                )
            )
    if paper is not None:
        handles.append(
            Line2D(
                [], [], ls="none", marker="s", mfc="none", ms=8, color="0.3", label="Table 4 (hollow squares)"
            )
        )
    fig.legend(handles=handles, fontsize=8, loc="outside lower center", ncols=4)
    ax.grid(alpha=0.3)
    return fig
