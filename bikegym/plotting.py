"""Figures of the bicycle model. Kept apart from the physics; matplotlib is imported on use.

Install with the ``plot`` extra (``pip install bikegym[plot]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .bicycle import Bicycle

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = ["eigenvalue_figure"]

_MODE_STYLE = {"weave": "C0", "capsize": "C1", "caster": "C2"}


def eigenvalue_figure(
    bicycle: Bicycle,
    speeds: np.ndarray | None = None,
    mark_speeds: Sequence[float] = (),
    ax=None,
    ylim: tuple[float, float] = (-10.0, 10.0),
) -> Figure:
    """Real (solid) and imaginary (dashed) parts of the eigenvalues against speed (the paper's Fig. 4).

    Parameters
    ----------
    bicycle : Bicycle
    speeds : ndarray, optional
        speeds [m/s]; default 0-10 m/s in 501 steps
    mark_speeds : sequence of float
        speeds [m/s] to mark with ``*`` on the real axis (the paper marks its run speeds)
    ax : matplotlib Axes, optional
    ylim : (float, float)
        eigenvalue axis range [1/s]

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    speeds = np.linspace(0.0, 10.0, 501) if speeds is None else np.asarray(speeds, dtype=float)
    eig = bicycle.eigenvalues(speeds)
    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 4.5))
    else:
        fig = ax.figure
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
        ax.annotate(f"$v_{{weave}}$ = {vw:.2f} m/s", (vw, ylim[0] * 0.8), xytext=(5, 0),
                    textcoords="offset points")  # fmt: skip
    except ValueError:
        pass
    for v in mark_speeds:
        ax.plot([v], [0.0], "k*", ms=8)
    ax.set_xlim(float(speeds.min()), float(speeds.max()))
    ax.set_ylim(*ylim)
    ax.set_xlabel("forward speed $v$ [m/s]")
    ax.set_ylabel(r"eigenvalue $\lambda$ [1/s]")
    ax.set_title(f"Eigenvalues of the uncontrolled bicycle ({bicycle.name})")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig
