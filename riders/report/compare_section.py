"""Report section 5: every rider in the treadmill env, the PPO rider included, with its identified gains."""

from __future__ import annotations

import numpy as np

from ..compare import RIDER_KINDS, RIDER_LABELS, CompareSettings, format_table, run_comparison, write_outputs
from .core import Context, Section, markdown_table


def compare_settings(ctx: Context) -> CompareSettings:
    """The full report's comparison (10 one-minute episodes per run and rider), or the quick one."""
    if ctx.quick:
        return CompareSettings.quick(seed=ctx.seed * 1000)
    return CompareSettings(episodes=10, seed=ctx.seed * 1000, identify_seed=ctx.seed * 1000 + 500_000)


def compare_section(ctx: Context) -> Section:
    """Section 5: survival, ride statistics and cost of every rider on the same perturbations."""
    settings = compare_settings(ctx)
    result = run_comparison(settings, progress=ctx.progress, inverse_lqr=ctx.cache.get("inverse_lqr"))
    files = write_outputs(result, ctx.figure_dir / "compare")
    rel = {k: f"{ctx.figure_dir.name}/compare/{p.name}" for k, p in files.items()}

    overall = []
    for kind in settings.riders:
        rows = [r for r in result.rows if r["rider"] == kind]
        overall.append(
            (RIDER_LABELS[kind], np.mean([r["upright"] for r in rows]), np.mean([r["on_belt"] for r in rows]),
             min(r["on_belt"] for r in rows), np.mean([r["rms_torque"] for r in rows]))
        )  # fmt: skip
    figs = [rel[k] for k in ("png", "gains_png") if k in rel]
    body = f"""
**What was computed.** Every rider ({", ".join(RIDER_LABELS[k] for k in RIDER_KINDS if k in settings.riders)})
rode `bikegym/Treadmill-v0` at the exact speed of each of the runs {list(settings.runs)}, on the
same seeded perturbation schedules ({settings.episodes} episodes of {settings.duration:g} s per run
and rider, the env's default random seat-post pulses, control at {1 / settings.dt:.0f} Hz). The
env does not end an episode when a wheel leaves the belt here, so that riders without position
feedback (the paper's) are measured too: *upright* counts episodes without a fall, *on belt*
those in which both wheel contacts also stayed on the 1 m belt throughout. The cost is
`x'Qx + u'Ru` per second with the run's own Table 4 weights (what the human rider at that speed
appears to minimise). The PPO rider is the shipped one (`riders.PPORider.pretrained()`); it was
then identified like a human: a {settings.identify_duration:g} s perturbation run at 200 Hz,
the paper's FIR + gray-box pipeline and reduction.

Averages over the runs:

{markdown_table(["rider", "upright [%]", "on belt [%]", "on belt, worst run [%]", "RMS torque [N m]"], overall)}

Per run:

{format_table(result)}

Files: [`compare.csv`]({rel["csv"]}), [`compare.json`]({rel["json"]}).
""" + "".join(f"\n![comparison]({f})\n" for f in figs)
    ppo_rows = [r for r in result.rows if r["rider"] == "ppo"]
    summary = [f"{label}: upright {up:.0f} %, on belt {ob:.0f} %" for label, up, ob, *_ in overall]
    if ppo_rows and result.identification:
        summary.append(
            "PPO identified with reduced-model VAF "
            + ", ".join(f"{e['ppo_reduced_vaf']:.0f} %" for e in result.identification)
        )
    return Section(title="Riders compared in the treadmill env", body=body, figures=figs, summary=summary)
