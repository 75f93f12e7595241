"""Figures of the bicycle model. Kept apart from the physics; matplotlib is imported on use.

Install with the ``plot`` extra (``pip install bikegym[plot]``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from bikegym.bicycle import Bicycle

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["eigenvalue_figure"]

_MODE_STYLE = {"weave": "C0", "capsize": "C1", "caster": "C2"}


def eigenvalue_figure(
    bicycle: Bicycle,
    speeds: np.ndarray | None = None,
    mark_speeds: Sequence[float] = (),
    ax=None,
    ylim: tuple[float, float] | None = None,
) -> Figure:
    """Real (solid) and imaginary (dashed) parts of the eigenvalues against speed (the paper's Fig. 4).

    The figure is a :class:`matplotlib.figure.Figure` of its own (no pyplot, Matplotlib's global
    backend is left alone); save it with ``fig.savefig(path)``.

    Parameters
    ----------
    bicycle : Bicycle
    speeds : ndarray, optional
        speeds [m/s]; default 0-10 m/s in 501 steps
    mark_speeds : sequence of float
        speeds [m/s] to mark with ``*`` on the real axis (the paper marks its run speeds)
    ax : matplotlib Axes, optional
        draw into this axes instead of a new figure
    ylim : (float, float), optional
        eigenvalue axis range [1/s]; default: every curve in view, the fast caster mode included
        (from a multiple of 5 below its lowest value up to at least 10)

    Returns
    -------
    matplotlib.figure.Figure
    """
    speeds = np.linspace(0.0, 10.0, 501) if speeds is None else np.asarray(speeds, dtype=float)
    eig = bicycle.eigenvalues(speeds)
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7, 5.5), layout="constrained")
        ax = fig.subplots()
    else:
        fig = ax.figure
    if ylim is None:
        finite = np.concatenate([eig.real.ravel(), np.abs(eig.imag).ravel()])
        finite = finite[np.isfinite(finite)]
        ylim = (5.0 * math.floor(finite.min() / 5.0 - 0.1), max(10.0, 5.0 * math.ceil(finite.max() / 5.0)))
    # Both weave columns: below the birth of the weave pair they are two distinct real roots.
    ax.plot(speeds, eig[:, 0].real, "-", color=_MODE_STYLE["weave"], label="weave (real)")
    ax.plot(speeds, eig[:, 1].real, "-", color=_MODE_STYLE["weave"])
    imag = np.where(np.abs(eig[:, 0].imag) > 0, np.abs(eig[:, 0].imag), np.nan)
    ax.plot(speeds, imag, "--", color=_MODE_STYLE["weave"], label="weave (imaginary)")
    ax.plot(speeds, eig[:, 2].real, "-", color=_MODE_STYLE["capsize"], label="capsize")
    ax.plot(speeds, eig[:, 3].real, "-", color=_MODE_STYLE["caster"], label="caster")
    ax.axhline(0.0, color="k", lw=0.8)
    try:
        vw = bicycle.weave_speed(v_min=float(speeds.min()), v_max=float(speeds.max()))
        ax.axvline(vw, color="grey", ls=":", lw=1)
        ax.annotate(f"$v_{{weave}}$ = {vw:.2f} m/s", (vw, 0.5 * ylim[1]), xytext=(5, 0),
                    textcoords="offset points")  # fmt: skip
    except ValueError:
        pass
    if len(mark_speeds):
        ax.plot(list(mark_speeds), [0.0] * len(mark_speeds), "k*", ms=8, label="run speeds")
    ax.set_xlim(float(speeds.min()), float(speeds.max()))
    ax.set_ylim(*ylim)
    ax.set_xlabel("forward speed $v$ [m/s]")
    ax.set_ylabel(r"eigenvalue $\lambda$ [1/s]")
    ax.set_title(f"Eigenvalues of the uncontrolled bicycle ({bicycle.name})")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    return fig
