"""Report section 4: the identification method validated on simulated experiments with known riders."""

from __future__ import annotations

from ..identification.figures import (
    decomposition_figure,
    fir_figure,
    graybox_figure,
    reduction_figure,
    validation_figure,
)
from ..identification.pipeline import IdentificationSettings, identify
from ..identification.validation import ValidationCase, paper_cases, simulate_experiment, validate_runs
from ..paper import RUN_SPEEDS, TABLE2
from .core import Context, Section, fmt, markdown_table

#: The run of the paper's Figs. 7, 8, 10, 11, 12.
FIGURE_RUN = 252
_REDUCED = ("kphi_p", "kphi_d", "kdelta_i", "kdelta_d")


def _cases(quick: bool) -> list[ValidationCase]:
    cases = paper_cases(
        table3=True, table2=True, scheduled_speeds=(2.7, 5.1), lqr_runs=(252,), delay_case=True
    )
    if quick:  # two of the Table 2 runs; the delay profile (30 s a run) only in the full report
        cases = [c for c in cases if c.name in ("table3-252", "table3-256")]
    return cases


def _figure_run(job: tuple[int, float, int]):
    """Simulate run ``FIGURE_RUN``'s rider with the paper-like remnant and identify it (whole path)."""
    run_id, duration, seed = job
    case = ValidationCase(f"table3-{run_id}", "table3", RUN_SPEEDS[run_id], run_id)
    log, info = simulate_experiment(case, seed, duration)
    result = identify(log, speed=case.speed, settings=IdentificationSettings(continue_below=True))
    return result, info


def _gain_cell(true: float, found: float, kept: bool) -> str:
    if not kept:
        return "removed" if true else ""
    if true:
        return f"{found:.2f} ({100 * (found - true) / abs(true):+.1f} %)"
    return f"{found:.2f} (spurious)"


def identification_section(ctx: Context) -> Section:
    """Section 4: true against identified gains for the paper's riders, the reduction path, the figures."""
    duration = 90.0  # the paper's longest runs; --quick identifies fewer of them
    seeds = (ctx.seed,) if ctx.quick else (ctx.seed, ctx.seed + 1)
    settings = IdentificationSettings(continue_below=True)
    report = validate_runs(_cases(ctx.quick), seeds=seeds, settings=settings, duration=duration,
                           processes=ctx.workers, progress=ctx.progress)  # fmt: skip
    recs = [r for r in report.records if "error" not in r]
    failed = report.errors()

    # --- Table 3 riders: true vs identified
    t3 = [r for r in recs if r["kind"] == "table3" and not r.get("true_delay")]
    rows = []
    for r in t3:
        kept = set(r["reduced"]["kept"])
        cells = [_gain_cell(r["true_gains"][g], r["reduced"]["gains"][g], g in kept) for g in _REDUCED]
        extra = sorted(kept - set(_REDUCED))
        rows.append((r["case"].split("-")[1], r["seed"], r["speed"], r["fir_vaf"]["delta"], *cells,
                     ", ".join(extra) or "none", r["reduced"]["vaf"], "yes" if r["structure_correct"] and r["within_tolerance"] else "NO"))  # fmt: skip
    n_ok = sum(
        bool(r["structure_correct"] and r["within_tolerance"] and r["reduced"]["vaf"] >= 90) for r in t3
    )
    worst = {g: max((abs(r["relative_errors"][g]) for r in t3), default=float("nan")) for g in _REDUCED}
    fir_range = (
        (min(r["fir_vaf"]["delta"] for r in t3), max(r["fir_vaf"]["delta"] for r in t3)) if t3 else (0, 0)
    )

    # --- reduction path of the Table 2 runs, beside Table 2
    path_text = []
    for rid in (249, 252, 256):  # the runs of Table 2
        rec = next((r for r in t3 if r["case"] == f"table3-{rid}" and r["seed"] == seeds[0]), None)
        if rec is None:
            continue
        steps = rec["reduction"]["steps"] if isinstance(rec["reduction"], dict) else rec["reduction"]
        prow = []
        for i, step in enumerate(steps):
            paper = TABLE2[rid][i] if i < len(TABLE2[rid]) else None
            removed_paper = None
            if paper is not None and i > 0:
                removed_paper = ", ".join(sorted(set(TABLE2[rid][i - 1].gains) - set(paper.gains)))
            prow.append((i, step.get("removed") or "—", fmt(step["vaf"]), removed_paper or "—",
                         fmt(paper.vaf) if paper is not None else "—"))  # fmt: skip
        path_text.append(
            f"Run {rid} ({RUN_SPEEDS[rid]} m/s):\n\n"
            + markdown_table(
                [
                    "step",
                    "removed (simulated)",
                    "VAF [%] (simulated)",
                    "removed (Table 2)",
                    "VAF [%] (Table 2)",
                ],
                prow,
            )
        )

    # --- other riders: Table 2 full models, schedule, LQR, delay
    other_rows = []
    for r in recs:
        if r["kind"] == "table3" and not r.get("true_delay"):
            continue
        kept = r["reduced"]["kept"]
        note = ""
        if "delay" in r:
            note = f"delay {1e3 * r['delay']['estimate']:.0f} ms (true {1e3 * r['true_delay']:.0f} ms)"
        elif r["kind"] in ("table2", "scheduled"):
            note = "structure " + ("kept exactly" if r.get("structure_correct") else "changed")
        other_rows.append((r["case"], r["seed"], r["speed"], r["fir_vaf"]["delta"],
                           ", ".join(f"{g}={r['reduced']['gains'][g]:.3g}" for g in kept), r["reduced"]["vaf"], note))  # fmt: skip
    delay_recs = [r for r in recs if "delay" in r]

    # --- Figs. 7, 8, 10, 11, 12 for run 252
    (result, info), = ctx.map(_figure_run, [(FIGURE_RUN, duration, seeds[0])], "identify run 252")  # fmt: skip
    figs = {
        "fig07": ctx.save_figure(fir_figure(result), "fig07_fir_run252"),
        "fig08": ctx.save_figure(decomposition_figure(result), "fig08_decomposition_run252"),
        "fig10": ctx.save_figure(
            graybox_figure(result, start=0.0, length=float("inf")), "fig10_graybox_run252"
        ),
        "fig11": ctx.save_figure(graybox_figure(result), "fig11_graybox_zoom_run252"),
        "fig12": ctx.save_figure(reduction_figure(result), "fig12_reduction_run252"),
        "valid": ctx.save_figure(validation_figure(report), "identified_vs_true"),
    }
    ctx.cache["validation"] = report

    worst_text = ", ".join(f"{g} {100 * e:.1f} %" for g, e in worst.items())
    body = f"""
**What was computed.** The paper's perturbation experiment was simulated in the treadmill env with
riders whose gains are known, and the paper's identification was re-run on the logs. Each run:
{duration:g} s at 200 Hz, the env's random seat-post pulses (150-280 N, 0.15-0.25 s, every 5-10 s),
off-belt termination off, and a rider remnant (white noise shaped like `G_nm`, 2nd-order low pass
at 2.17 Hz, added to the rider's torque) whose level is calibrated per run so that the FIR VAF on
steer is about 70 % (the paper's data: 60-80 %). Identification (`riders.identification.identify`):
means and force drift removed, 768-tap FIR (exact least squares) from `w` to `phi` and `delta`,
outputs smoothed (8th-order Butterworth, 10 Hz, zero phase), the gray box (the env's sampled-data
bicycle closed with the 8-gain rider with `G_nm`) fitted to the FIR steer output from a random
search over stable gain sets polished by `least_squares`, then backward reduction by the largest
normalised covariance down to VAF < 90 %. Criterion: the FIR-consistent variant of eq. 19 (the
model response passed through the same FIR fit and smoothing; see `docs/identification.md`).
Seeds {list(seeds)}; {len(report.records)} runs in {report.wall_time:.0f} s on {ctx.workers} processes.

### The Table 3 riders: true against identified

Identified reduced gains with their error relative to the true gain; "extra" lists gains the
reduction kept that the true rider does not have. Pass: the reduced model keeps exactly the
true rider's gains, each within 10 % (`kdelta_d` 20 %), with VAF >= 90 %.

{markdown_table(["run", "seed", "v [m/s]", "FIR VAF steer [%]", *_REDUCED, "extra", "VAF [%]", "pass"], rows)}

**{n_ok} of {len(t3)} runs pass.** Steer FIR VAF {fir_range[0]:.0f}-{fir_range[1]:.0f} %. Largest
relative errors: {worst_text}.{f" Failed runs: {[(e['case'], e['seed'], e['error']) for e in failed]}." if failed else ""}

![identified against true]({figs["valid"]})

### The reduction path beside Table 2

Which gain each step removed and the VAF after it, for the simulated Table 3 riders of runs 249,
252 and 256 (whose true rider has the four gains of the reduced model) and, from Table 2, what
the paper's reduction of the real data removed. Removing beyond the true structure collapses the
VAF, as in the paper:

{(chr(10) * 2).join(path_text)}

### Riders not of the reduced form, and the delay

The Table 2 full models (eight gains), the speed-scheduled rider between the paper's speeds, an
LQR rider (full-state feedback, no `G_nm`: its identified gains are *equivalent* gains), and run
256's rider with a 30 ms delay, identified with the delay estimate (profile over 0-150 ms on the
5 ms grid):

{markdown_table(["case", "seed", "v [m/s]", "FIR VAF steer [%]", "reduced model", "VAF [%]", "note"], other_rows) if other_rows else "(left out of the --quick report)"}

### Figures for run {FIGURE_RUN} (one simulated run, seed {seeds[0]})

FIR VAF: roll {result.fir.vaf["phi"]:.1f} %, steer {result.fir.vaf["delta"]:.1f} %; full model VAF
{result.full.vaf:.2f} %, reduced model ({", ".join(result.reduced.free)}) VAF {result.reduced.vaf:.2f} %.

![Fig. 7]({figs["fig07"]})

*Fig. 7 equivalent: FIR impulse responses from `w` to roll and steer, raw and smoothed.*

![Fig. 8]({figs["fig08"]})

*Fig. 8 equivalent: the steer angle decomposed into its input-related part and the remnant.*

![Fig. 10]({figs["fig10"]})

*Fig. 10 equivalent: filtered FIR steer output and the gray-box responses over the run.*

![Fig. 11]({figs["fig11"]})

*Fig. 11 equivalent: the same zoomed on one pulse.*

![Fig. 12]({figs["fig12"]})

*Fig. 12 equivalent: normalised parameter covariance along the reduction (the removed gain
framed).*
"""
    summary = [
        f"identification of the Table 3 riders: {n_ok}/{len(t3)} pass (structure, 10 %/20 %, VAF >= 90 %)"
    ]
    for r in delay_recs:
        summary.append(
            f"delay estimate {1e3 * r['delay']['estimate']:.0f} ms (true {1e3 * r['true_delay']:.0f} ms)"
        )
    return Section(
        title="The identification validated", body=body, figures=list(figs.values()), summary=summary
    )
