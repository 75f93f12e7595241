"""Report section 1: the bicycle (Tables 6 and 7, Fig. 4, the Meijaard benchmark check)."""

from __future__ import annotations

import numpy as np

from bikegym import Bicycle, BicycleParameters, canonical_matrices
from bikegym.literature import MEIJAARD2007, SCHWAB2013_TABLE6_MATRICES, SCHWAB2013_WEAVE_SPEED_FIG4
from bikegym.plotting import eigenvalue_figure
from riders.report.core import Context, Section, comparison_table, markdown_table

#: Exact run speeds of the paper's 15 runs (docs/reference.md), marked on Fig. 4.
_RUN_SPEEDS = (2.15, 2.19, 3.19, 3.18, 3.11, 4.27, 4.25, 5.98, 6.06, 6.07, 7.32, 7.34, 7.36)


def _matrix_rows(prefix: str, ours: np.ndarray, ref) -> list[tuple[str, float, float]]:
    ref = np.asarray(ref, dtype=float)
    return [
        (f"{prefix}[{i},{j}]", float(ours[i, j]), float(ref[i, j]))
        for i in range(2)
        for j in range(2)
        if ref[i, j] != 0.0
    ]


def bicycle_section(ctx: Context) -> Section:
    """Section 1: both of the paper's bicycle models, Fig. 4 and the benchmark check."""
    table7 = Bicycle.schwab2013()
    p6 = BicycleParameters.schwab2013()
    mats6 = canonical_matrices(p6)
    bench = Bicycle.benchmark()
    mb = canonical_matrices(BicycleParameters.benchmark())

    fig = eigenvalue_figure(table7, mark_speeds=_RUN_SPEEDS)
    fig4 = ctx.save_figure(fig, "fig04_eigenvalues_vs_speed")
    fig_b = eigenvalue_figure(bench)
    fig4b = ctx.save_figure(fig_b, "fig04b_benchmark_eigenvalues")

    vw = table7.weave_speed()
    # Meijaard Table 2 check
    worst = 0.0
    for v, (re, im, cap, cas) in MEIJAARD2007["table2"].items():
        want = np.array([re + 1j * im, re - 1j * im, cap, cas])
        worst = max(worst, float(np.max(np.abs(bench.eigenvalues(float(v)) - want))))
    worst = max(
        worst, float(np.max(np.abs(bench.eigenvalues(0.0) - np.array(MEIJAARD2007["eigenvalues_v0"]))))
    )
    mat_err = max(
        float(np.max(np.abs(np.asarray(m) - np.asarray(MEIJAARD2007[k]))))
        for m, k in zip(mb, ("M", "C1", "K0", "K2"))
    )
    rel6 = max(
        float(np.max(np.abs((m - np.asarray(ref)) / np.where(np.asarray(ref) == 0, 1, np.asarray(ref)))))
        for m, ref in zip(mats6, (SCHWAB2013_TABLE6_MATRICES[k] for k in ("M", "C1", "K0", "K2")))
    )

    speeds = [2.15, 3.19, 4.27, 5.98, 7.32]
    eig_rows = [(v, *table7.eigenvalues(v)) for v in speeds]

    body = f"""
**What was computed.** The paper's bicycle as the paper used it (Table 7 matrices, with
`Hfw = [0.91, 0.014408]`), the same bicycle from its Table 6 parameters through the Meijaard et
al. (2007) formulas, and the Meijaard benchmark bicycle as a check of those formulas.

### Table 7 model (the one the identification uses)

```
{table7.summary()}
```

{comparison_table([("weave speed [m/s]", vw, SCHWAB2013_WEAVE_SPEED_FIG4)], digits=5)}

The paper reads the weave speed off its Fig. 4 ("about 5.8 m/s"); root finding on the Table 7
model gives {vw:.4f} m/s. The capsize mode of this bicycle stays stable up to
{table7.capsize_speed():.3f} m/s.

Eigenvalues [1/s] at the paper's run speeds (columns: weave pair, capsize, caster):

{markdown_table(["v [m/s]", "weave", "weave", "capsize", "caster"], eig_rows)}

![Fig. 4: eigenvalues against speed]({fig4})

*Fig. 4 equivalent: real (solid) and imaginary (dashed) parts of the eigenvalues of the
uncontrolled Table 7 bicycle, 0-10 m/s; stars mark the paper's run speeds.*

### Table 6 parameters through the Meijaard formulas

The paper's Table 6 parameters do not give its Table 7 matrices (`docs/reference.md`). Against the
matrices that the paper's original code lists for Table 6:

{
        comparison_table(
            sum(
                (
                    _matrix_rows(k, m, SCHWAB2013_TABLE6_MATRICES[k])
                    for m, k in zip(mats6, ("M", "C1", "K0", "K2"))
                ),
                [],
            ),
            digits=6,
            relative=True,
        )
    }

Largest relative difference {100 * rel6:.2f} %: the printed Table 6 values are rounded, and the
same formulas reproduce the benchmark exactly (below), so the difference lies in that rounding.

### Benchmark check (Meijaard et al. 2007)

{
        comparison_table(
            [
                ("weave speed [m/s]", bench.weave_speed(), MEIJAARD2007["weave_speed"]),
                ("capsize speed [m/s]", bench.capsize_speed(), MEIJAARD2007["capsize_speed"]),
            ],
            digits=15,
        )
    }

Largest difference of the canonical matrices from the published 14-digit values:
{mat_err:.1e}; largest difference of the Table 2 eigenvalues at v = 0, 1, ..., 10 m/s:
{worst:.1e} 1/s.

![Benchmark eigenvalues]({fig4b})
"""
    return Section(
        title="The bicycle",
        body=body,
        figures=[fig4, fig4b],
        summary=[
            f"Table 7 bicycle: weave speed {vw:.4f} m/s (paper: about {SCHWAB2013_WEAVE_SPEED_FIG4})",
            f"Meijaard benchmark: Table 2 eigenvalues within {worst:.1e}, weave {bench.weave_speed():.11f} m/s",
        ],
    )
