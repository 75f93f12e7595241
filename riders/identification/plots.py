"""Figures of the identification like the paper's Figs. 7, 8, 10 and 12, and of the validation.

Every function takes an :class:`~riders.identification.pipeline.IdentificationResult` (or a
validation report) and returns a :class:`matplotlib.figure.Figure`; matplotlib is imported only
inside these functions (``pip install bikegym[plot]``). Save with ``fig.savefig(path)``.

* :func:`fir_figure` -- Fig. 7: the FIR impulse responses to roll and steer, raw and smoothed
* :func:`decomposition_figure` -- Fig. 8: measured steer = FIR output + remnant (eq. 15, 17)
* :func:`graybox_figure` -- Figs. 10/11: the filtered FIR steer output and the gray-box responses
* :func:`reduction_figure` -- Fig. 12: normalised covariance matrices along the reduction
* :func:`validation_figure` -- identified against true gains over a validation report
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from bikegym.conventions import TABLE3_GAIN_NAMES
from riders.controller import GAIN_UNITS
from riders.identification.filtering import lowpass_zero_phase

__all__ = [
    "new_figure",
    "fir_figure",
    "smoothed_fir",
    "decomposition_figure",
    "graybox_figure",
    "reduction_figure",
    "validation_figure",
]

_LABELS = {
    "kphi_p": r"$k_{\phi p}$",
    "kphi_i": r"$k_{\phi i}$",
    "kphi_d": r"$k_{\phi d}$",
    "kphi_dd": r"$k_{\phi dd}$",
    "kdelta_p": r"$k_{\delta p}$",
    "kdelta_i": r"$k_{\delta i}$",
    "kdelta_d": r"$k_{\delta d}$",
    "kdelta_dd": r"$k_{\delta dd}$",
}


def new_figure(figsize: tuple[float, float], nrows: int = 1, ncols: int = 1, **kw: Any):
    """A new matplotlib figure with a grid of axes, as this module's figures are drawn.

    A :class:`matplotlib.figure.Figure` (not pyplot: no global state, nothing shown) with the
    constrained layout.

    Parameters
    ----------
    figsize : (float, float)
        width and height [in]
    nrows, ncols : int
        the grid of axes
    **kw
        further arguments of :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ...)

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, shape (nrows, ncols)
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def smoothed_fir(result: Any, pad: float = 1.0) -> np.ndarray:
    """The FIR coefficients [rad/(N s)] smoothed for display, zero-padded ``pad`` [s] at both ends.

    The zero-phase filter needs values beyond the ends; :func:`scipy.signal.sosfiltfilt` would
    reflect the series about its end points, which turns the noisy first and last taps into a
    smooth-looking response at lag 0. The FIR model itself takes the response as zero outside its
    lags, so the series is padded with zeros instead.
    """
    model, st = result.fir.model, result.settings
    g = model.coefficients / model.dt
    n = int(round(pad / model.dt))
    padded = np.concatenate([np.zeros((n, g.shape[1])), g, np.zeros((n, g.shape[1]))])
    return lowpass_zero_phase(padded, model.dt, st.filter_cutoff, st.filter_order)[n : n + g.shape[0]]


def fir_figure(result: Any, title: str | None = None, true: np.ndarray | None = None,
               true_label: str = "true (the simulated rider's loop)"):  # fmt: skip
    """Fig. 7: FIR coefficients from ``w`` to roll and steer [rad/(N s)], raw and smoothed.

    The coefficients are divided by the sample period so that they read as an impulse response
    per N s; "smoothed" applies the run's smoothing filter (default 8th order, 10 Hz, zero phase)
    to the coefficients for display (:func:`smoothed_fir`). ``true``, shape (taps, 2), is the
    known impulse response at the same lags (a simulated run), drawn for comparison.
    """
    model, st = result.fir.model, result.settings
    t = model.times
    g = model.coefficients / model.dt
    smooth = smoothed_fir(result)
    fig, axes = new_figure((7.0, 5.4), 2, 1, sharex=True)
    for ax, i, name, unit in (
        (axes[0, 0], 0, r"roll $\phi$", "rad/(N s)"),
        (axes[1, 0], 1, r"steer $\delta$", "rad/(N s)"),
    ):
        ax.plot(t, g[:, i], color="0.7", lw=0.8, label="FIR (raw)")
        ax.plot(
            t,
            smooth[:, i],
            color="C0",
            lw=1.5,
            label=f"smoothed ({st.filter_order}th order, {st.filter_cutoff:g} Hz)",
        )
        if true is not None:
            ax.plot(t, np.asarray(true)[:, i], color="C3", lw=1.0, ls="--", label=true_label)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} [{unit}]")
        # the axis shows the response; the few raw taps beyond it (the ends) are clipped
        core = np.abs(np.concatenate([smooth[:, i], np.asarray(true)[:, i] if true is not None else []]))
        lim = 1.3 * float(np.max(core)) if core.size and np.max(core) > 0 else None
        if lim:
            ax.set_ylim(-lim, lim)
        ax.legend(loc="upper right", fontsize=8)
    axes[1, 0].set_xlabel("lag [s]")
    fig.suptitle(title or f"FIR models at {result.speed:.2f} m/s ({model.taps} taps)")
    return fig


def _window(result: Any, start: float | None, length: float) -> slice:
    t = result.prepared.t - result.prepared.t[0]
    if start is None:  # a window around the largest pulse
        k = int(np.argmax(np.abs(result.prepared.w)))
        start = max(0.0, t[k] - 1.0)
    i0 = int(np.searchsorted(t, start))
    i1 = int(np.searchsorted(t, start + length))
    return slice(i0, max(i1, i0 + 2))


def decomposition_figure(result: Any, start: float | None = 0.0, length: float | None = None):
    """Fig. 8: the prepared steer angle, its FIR (deterministic) part ``G_hat w`` and the remnant (eq. 17).

    ``start``/``length`` [s] select the time window (default: the whole run).
    """
    t = result.prepared.t - result.prepared.t[0]
    win = _window(result, start, length if length is not None else t[-1] + 1.0)
    y = result.prepared.delta[win]
    yd = result.fir.output[win, 1]
    v = result.fir.remnant[win, 1]
    fig, axes = new_figure((8.0, 5.5), 3, 1, sharex=True)
    for ax, sig, label, color in (
        (axes[0, 0], y, r"measured $y(t)$", "k"),
        (axes[1, 0], yd, r"input related $\hat G(q) w(t)$", "C0"),
        (axes[2, 0], v, r"remnant $\hat v(t)$", "C3"),
    ):
        ax.plot(t[win], np.degrees(sig), color=color, lw=0.8)
        ax.set_ylabel("steer [deg]")
        ax.set_title(label, fontsize=9, loc="left")
    axes[2, 0].set_xlabel("time [s]")
    fig.suptitle(
        f"Steer angle decomposition at {result.speed:.2f} m/s (FIR VAF {result.fir.vaf['delta']:.1f} %)"
    )
    return fig


def graybox_figure(result: Any, start: float | None = None, length: float = 6.0, full: bool = True):
    """Figs. 10/11: filtered FIR steer output and the gray-box responses (reduced, and full).

    ``start``/``length`` [s] select a window (default: 6 s from 1 s before the largest pulse);
    ``start=0, length=inf`` shows the whole run.
    """
    t = result.prepared.t - result.prepared.t[0]
    win = _window(result, start, length)
    fig, axes = new_figure((8.0, 4.0))
    ax = axes[0, 0]
    ax.plot(t[win], np.degrees(result.fir.output[win, 1]), color="0.75", lw=0.8, label="FIR output (raw)")
    ax.plot(t[win], np.degrees(result.fir.smoothed[win, 1]), color="k", lw=1.5, label="FIR output (filtered)")
    red = result.reduced
    ax.plot(
        t[win],
        np.degrees(red.response[win]),
        "--",
        color="C1",
        lw=1.5,
        label=f"gray box, reduced (VAF {red.vaf:.1f} %)",
    )
    if full:
        ax.plot(
            t[win],
            np.degrees(result.full.response[win]),
            ":",
            color="C2",
            lw=1.5,
            label=f"gray box, full (VAF {result.full.vaf:.1f} %)",
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"steer $\delta$ [deg]")
    ax.legend(fontsize=8)
    if win.start == 0 and win.stop >= t.size:
        title = f"Gray box against the FIR model at {result.speed:.2f} m/s, the whole run"
    else:
        t0, t1 = float(t[win][0]), float(t[win][-1])
        which = "the largest pulse" if start is None else "a window"
        title = f"Gray box against the FIR model at {result.speed:.2f} m/s, zoomed on {which} ({t0:.1f}-{t1:.1f} s)"
    fig.suptitle(title)
    return fig


def reduction_figure(result: Any):
    """Fig. 12: normalised covariance ``|cov_ij| / |theta_i theta_j|`` (log scale) at each step.

    Darker is larger (less sensitive); the gain removed next is marked. Each panel's title is the
    step's VAF.
    """
    steps = [s for s in result.reduction.steps if s.fit is not None]
    n = len(steps)
    ncols = min(n, 4)
    nrows = math.ceil(n / ncols)
    fig, axes = new_figure((2.6 * ncols, 2.6 * nrows + 0.4), nrows, ncols)
    mats = []
    for s in steps:
        cov, th = s.fit.covariance, s.fit.theta
        with np.errstate(divide="ignore", invalid="ignore"):
            m = np.log10(np.abs(cov) / np.abs(np.outer(th, th)))
        mats.append(np.where(np.isfinite(m), m, np.nan))
    finite = np.concatenate([m[np.isfinite(m)] for m in mats]) if mats else np.array([0.0])
    vmin, vmax = (
        (float(np.percentile(finite, 2)), float(np.percentile(finite, 98))) if finite.size else (0, 1)
    )
    image = None
    for k, (s, m) in enumerate(zip(steps, mats, strict=True)):
        ax = axes[k // ncols, k % ncols]
        image = ax.imshow(m, cmap="Greys", vmin=vmin, vmax=vmax)
        labels = [_LABELS[g] for g in s.free]
        ax.set_xticks(range(len(labels)), labels, fontsize=7, rotation=90)
        ax.set_yticks(range(len(labels)), labels, fontsize=7)
        nxt = (
            result.reduction.steps[result.reduction.steps.index(s) + 1]
            if s is not result.reduction.steps[-1]
            else None
        )
        if nxt is not None and nxt.removed in s.free:
            j = s.free.index(nxt.removed)
            ax.add_patch(_square(j))
        ax.set_title(f"G{k + 1}: VAF {s.vaf:.2f} %", fontsize=9)
    for k in range(n, nrows * ncols):
        axes[k // ncols, k % ncols].set_visible(False)
    if image is not None:
        fig.colorbar(image, ax=axes, shrink=0.8, label=r"$\log_{10} |cov_{ij} / (\theta_i \theta_j)|$")
    fig.suptitle(f"Covariance along the reduction at {result.speed:.2f} m/s (red: removed next)")
    return fig


def _square(j: int):
    from matplotlib.patches import Rectangle

    return Rectangle((j - 0.5, j - 0.5), 1, 1, fill=False, edgecolor="red", lw=2)


def validation_figure(
    records: Sequence[Mapping[str, Any]] | Any,
    gains: Sequence[str] = TABLE3_GAIN_NAMES,
):
    """Identified (reduced model) against true gains, one panel per gain, over validation records.

    ``records`` is a :class:`~riders.studies.validation.ValidationReport` or its
    ``records``; only the riders of the reduced model's form are drawn (every non-zero true gain
    one of ``gains``: the Table 3 and speed-scheduled riders), for which a structure other than
    the true one is wrong. The Table 2 full models (eight gains), the LQR and the PPO riders are
    left out: their reduced models keep other gains by design. A removed gain is drawn at 0.
    """
    recs = getattr(records, "records", records)
    recs = [
        r for r in recs
        if "true_gains" in r and r.get("kind") not in ("lqr", "ppo")
        and all(k in gains for k, v in r["true_gains"].items() if v)
    ]  # fmt: skip
    fig, axes = new_figure((3.2 * len(gains), 3.4), 1, len(gains))
    for ax, g in zip(axes[0], gains, strict=True):
        true = np.array([r["true_gains"][g] for r in recs])
        found = np.array([r["reduced"]["gains"][g] for r in recs])
        ok = np.array([bool(r.get("structure_correct")) for r in recs], dtype=bool)
        ax.plot(true[ok], found[ok], "o", ms=4, color="C0", label="structure right")
        ax.plot(true[~ok], found[~ok], "x", ms=6, color="C3", label="structure wrong (removed: at 0)")
        if true.size:
            span = np.concatenate([true, found[ok]])  # the axes fit the riders with the right structure
            lo, hi = float(span.min()), float(span.max())
            pad = 0.15 * (hi - lo or abs(hi) or 1.0)
            lo, hi = lo - pad, hi + pad
            xs = np.linspace(lo, hi, 2)
            tol = 0.2 if g == "kdelta_d" else 0.1
            ax.fill_between(xs, xs * (1 - tol), xs * (1 + tol), color="0.9", zorder=0)
            ax.plot(xs, xs, color="k", lw=0.7)
            ax.set_xlim(lo, hi)
            ax.set_ylim(min(lo, float(found.min()) - pad), max(hi, float(found.max()) + pad))
        unit = GAIN_UNITS.get(g, "")
        ax.set_title(_LABELS.get(g, g))
        ax.set_xlabel(f"true [{unit}]")
        ax.set_ylabel(f"identified [{unit}]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(
        "Identified against true gains of the riders of the reduced form (Table 3, speed-scheduled; "
        "grey: the tolerance band)"
    )
    return fig
