"""The published numbers of Schwab et al. 2013 (Tables 2, 3, 4 and 5) as plain data.

Values are as printed, except where ``docs/reference.md`` gives better ones from
the paper's original code and results files:

* run speeds: the tables print speeds rounded to 0.1 m/s; :data:`RUN_SPEEDS` holds the exact ones;
* VAFs of Table 3: printed rounded to 1 %; :data:`TABLE3` holds the unrounded ones (they equal the
  reduced-model rows of Table 2);
* Table 2: the extracted text leaves removed gains blank; the columns are placed by the removal
  order of the original parameter file (row 2 drops ``kphi_i``, row 3 ``kdelta_p``, row 4
  ``kphi_dd`` for runs 249 and 252 and ``kdelta_dd`` for run 256, row 5 is the reduced model,
  row 6 keeps ``kphi_d, kdelta_i, kdelta_d``, row 7 ``kphi_d, kdelta_d``, row 8 ``kphi_d`` only);
* Table 4: the extracted column headers are garbled; the columns are ``log10 xhat`` of the LQR
  state ``[phi_dot, delta_dot, phi, delta, int delta]`` (the last as the *heading* weight
  ``log10 psi_hat`` in the code's convention ``psi_hat = xhat_intdelta w / v``), normalised to
  ``tauhat = 1``.

Gains are in SI units by the names of :data:`bikegym.conventions.GAIN_NAMES` (Table 5's ``kdelta_p``
is the LQR's steer-angle gain; the identified reduced riders have none). Eigenvalues [1/s] are
listed with both members of each conjugate pair.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

from bikegym.conventions import GAIN_NAMES, LQR_STATE_NAMES

__all__ = [
    "RUN_IDS",
    "RUN_SPEEDS",
    "PRINTED_SPEEDS",
    "Table2Row",
    "Table3Row",
    "Table4Row",
    "Table5Row",
    "TABLE2",
    "TABLE3",
    "TABLE4",
    "TABLE5",
    "check_run_id",
    "table2_gains",
    "table3_gains",
    "table5_gains",
    "paper_gains",
]

#: The 15 runs of Tables 3-5, in the tables' order.
RUN_IDS = (248, 249, 250, 184, 185, 186, 251, 252, 253, 190, 191, 192, 255, 256, 257)

#: Exact forward speed [m/s] of each run (docs/reference.md, from the original results file).
RUN_SPEEDS: Mapping[int, float] = MappingProxyType({
    248: 2.15, 249: 2.19, 250: 2.19, 184: 3.19, 185: 3.18, 186: 3.11, 251: 4.27, 252: 4.25,
    253: 4.25, 190: 5.98, 191: 6.06, 192: 6.07, 255: 7.32, 256: 7.34, 257: 7.36,
})  # fmt: skip

#: Speed [m/s] as printed in Tables 3-5 (rounded to 0.1 m/s).
PRINTED_SPEEDS: Mapping[int, float] = MappingProxyType({
    248: 2.1, 249: 2.2, 250: 2.2, 184: 3.2, 185: 3.2, 186: 3.1, 251: 4.3, 252: 4.3,
    253: 4.3, 190: 6.0, 191: 6.1, 192: 6.1, 255: 7.3, 256: 7.3, 257: 7.4,
})  # fmt: skip


def check_run_id(run_id: object, allowed: tuple[int, ...] = RUN_IDS) -> int:
    """``run_id`` as an int if it is one of ``allowed``; otherwise ``ValueError`` naming it."""
    if isinstance(run_id, bool) or not isinstance(run_id, int):
        try:
            as_int = int(run_id)  # type: ignore[call-overload]
        except (TypeError, ValueError):
            as_int = None
        if as_int is None or as_int != run_id:
            raise ValueError(f"unknown run id {run_id!r}: expected one of {list(allowed)}")
        run_id = as_int
    if run_id not in allowed:
        raise ValueError(f"unknown run id {run_id!r}: expected one of {list(allowed)}")
    return int(run_id)


def _freeze(d: dict[str, float]) -> Mapping[str, float]:
    return MappingProxyType(dict(d))


# ---------------------------------------------------------------------------------------------
# Table 2: gray-box identification and backward reduction, runs 249, 252, 256
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Table2Row:
    """One row of Table 2: the gains left after ``step`` reduction steps and the VAF [%]."""

    run_id: int
    step: int  # 0 = full model, 4 = reduced model of Table 3, 7 = kphi_d only
    gains: Mapping[str, float]  # gains by name; removed gains are absent
    vaf: float  # [%]

    @property
    def speed(self) -> float:
        """Exact run speed [m/s]."""
        return RUN_SPEEDS[self.run_id]


def _t2(run_id: int, rows: list[tuple[dict[str, float], float]]) -> tuple[Table2Row, ...]:
    return tuple(Table2Row(run_id, i, _freeze(g), vaf) for i, (g, vaf) in enumerate(rows))


def _full(*values: float) -> dict[str, float]:
    return dict(zip(GAIN_NAMES, values, strict=True))


#: Table 2 by run id: eight rows from the full model (step 0) to ``kphi_d`` alone (step 7).
TABLE2: Mapping[int, tuple[Table2Row, ...]] = MappingProxyType({
    249: _t2(249, [
        (_full(288.08, -100.30, 93.86, -5.80, -23.43, 186.05, -9.61, -0.50), 99.26),
        (dict(kphi_p=265.93, kphi_d=96.81, kphi_dd=-6.56, kdelta_p=-23.91, kdelta_i=162.90, kdelta_d=-10.36, kdelta_dd=-0.51), 99.09),
        (dict(kphi_p=59.65, kphi_d=47.50, kphi_dd=-0.27, kdelta_i=56.74, kdelta_d=-3.36, kdelta_dd=-0.11), 98.73),
        (dict(kphi_p=56.15, kphi_d=44.66, kdelta_i=53.20, kdelta_d=-3.05, kdelta_dd=-0.09), 98.72),
        (dict(kphi_p=28.97, kphi_d=32.85, kdelta_i=29.02, kdelta_d=-2.50), 94.89),
        (dict(kphi_d=27.68, kdelta_i=5.45, kdelta_d=-2.39), 80.82),
        (dict(kphi_d=27.73, kdelta_d=-2.60), 79.59),
        (dict(kphi_d=27.98), 0.00),
    ]),
    252: _t2(252, [
        (_full(265.18, -239.20, 108.92, -8.09, -98.47, 957.34, -20.61, -0.79), 99.36),
        (dict(kphi_p=269.35, kphi_d=108.24, kphi_dd=-9.63, kdelta_p=-124.76, kdelta_i=812.04, kdelta_d=-23.90, kdelta_dd=-0.81), 98.92),
        (dict(kphi_p=50.84, kphi_d=38.90, kphi_dd=-0.43, kdelta_i=258.14, kdelta_d=-4.59, kdelta_dd=-0.08), 96.75),
        (dict(kphi_p=51.01, kphi_d=34.23, kdelta_i=231.07, kdelta_d=-3.62, kdelta_dd=-0.08), 96.39),
        (dict(kphi_p=41.51, kphi_d=28.22, kdelta_i=177.45, kdelta_d=-3.19), 95.18),
        (dict(kphi_d=21.47, kdelta_i=22.08, kdelta_d=-3.52), 63.49),
        (dict(kphi_d=21.37, kdelta_d=-3.86), 62.44),
        (dict(kphi_d=20.59), 0.00),
    ]),
    256: _t2(256, [
        (_full(260.06, -240.71, 90.53, -6.67, -303.87, 2272.89, -35.13, -0.59), 96.94),
        (dict(kphi_p=279.86, kphi_d=85.17, kphi_dd=-7.27, kdelta_p=-356.87, kdelta_i=1869.45, kdelta_d=-37.61, kdelta_dd=-0.63), 96.32),
        (dict(kphi_p=54.82, kphi_d=40.80, kphi_dd=-0.35, kdelta_i=791.19, kdelta_d=-10.84, kdelta_dd=-0.03), 90.41),
        (dict(kphi_p=51.84, kphi_d=40.61, kphi_dd=-0.45, kdelta_i=769.67, kdelta_d=-11.20), 90.32),
        (dict(kphi_p=48.65, kphi_d=29.89, kdelta_i=583.43, kdelta_d=-7.05), 90.09),
        (dict(kphi_d=16.90, kdelta_i=26.54, kdelta_d=-6.64), 61.82),
        (dict(kphi_d=16.73, kdelta_d=-6.94), 61.24),
        (dict(kphi_d=16.34), 0.00),
    ]),
})  # fmt: skip
#: Index of the reduced model (the gray row of Table 2, equal to Table 3) in each run's rows.
TABLE2_REDUCED_STEP = 4


# ---------------------------------------------------------------------------------------------
# Table 3: reduced riders and the eigenvalues of their 5-state loop (no G_nm)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Table3Row:
    """One row of Table 3: reduced gains, unrounded VAF [%] and printed eigenvalues [1/s]."""

    run_id: int
    gains: Mapping[str, float]  # kphi_p, kphi_d, kdelta_i, kdelta_d
    vaf: float  # unrounded [%] (docs/reference.md); printed rounded to 1 %
    eigenvalues: tuple[complex, ...]  # lambda_1 .. lambda_5 as printed, conjugates included

    @property
    def speed(self) -> float:
        """Exact run speed [m/s]."""
        return RUN_SPEEDS[self.run_id]


def _t3(run_id, kphi_p, kphi_d, kdelta_i, kdelta_d, vaf, l1, l23, l45) -> Table3Row:
    eig = (complex(l1), complex(*l23), complex(l23[0], -l23[1]), complex(*l45), complex(l45[0], -l45[1]))
    gains = dict(kphi_p=kphi_p, kphi_d=kphi_d, kdelta_i=kdelta_i, kdelta_d=kdelta_d)
    return Table3Row(run_id, _freeze(gains), vaf, eig)


#: Table 3 by run id.
TABLE3: Mapping[int, Table3Row] = MappingProxyType({r.run_id: r for r in (
    _t3(248, 5.17, 27.21, 14.39, -1.92, 85.46, -18.11, (-0.90, 3.26), (-0.67, 1.70)),
    _t3(249, 28.97, 32.85, 29.02, -2.50, 94.89, -21.33, (-1.54, 1.85), (-0.39, 3.33)),
    _t3(250, 24.25, 32.51, 26.44, -2.57, 95.69, -21.82, (-1.41, 1.90), (-0.46, 3.18)),
    _t3(184, 22.72, 26.12, 65.92, -3.00, 95.09, -26.76, (-1.42, 3.13), (-0.66, 3.08)),
    _t3(185, 43.23, 30.45, 94.00, -3.21, 97.05, -27.58, (-2.15, 2.43), (-0.30, 3.92)),
    _t3(186, 31.12, 28.46, 71.26, -2.95, 97.06, -26.05, (-1.50, 2.68), (-0.77, 3.64)),
    _t3(251, 72.83, 32.44, 211.79, -3.81, 90.06, -33.45, (-2.54, 1.83), (-0.73, 5.50)),
    _t3(252, 41.51, 28.22, 177.45, -3.19, 95.18, -29.82, (-1.94, 3.37), (-1.18, 4.18)),
    _t3(253, 45.43, 28.99, 169.47, -3.60, 95.36, -32.49, (-1.75, 2.68), (-1.20, 4.79)),
    _t3(190, 34.19, 23.34, 334.82, -3.52, 96.94, -36.60, (-2.35, 4.65), (-1.17, 3.84)),
    _t3(191, 29.63, 22.83, 322.89, -3.81, 95.74, -38.82, (-2.47, 5.02), (-0.87, 3.46)),
    _t3(192, 28.32, 20.43, 293.30, -3.31, 92.04, -36.00, (-2.16, 4.79), (-1.09, 3.60)),
    _t3(255, 37.19, 26.66, 533.49, -5.37, 92.35, -51.53, (-2.73, 6.55), (-1.08, 2.95)),
    _t3(256, 48.65, 29.89, 583.43, -7.05, 90.09, -61.74, (-2.10, 6.56), (-1.48, 2.71)),
    _t3(257, 45.58, 26.97, 617.10, -4.64, 93.00, -46.73, (-2.56, 5.97), (-1.70, 3.47)),
)})  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Table 4: inverse-LQR weights; Table 5: the LQR gains they give
# ---------------------------------------------------------------------------------------------
#: Order of Table 4's columns: log10 of the maximum allowable value of each LQR state
#: (:data:`bikegym.conventions.LQR_STATE_NAMES`, the last as the heading ``psi``).
TABLE4_COLUMNS = (*LQR_STATE_NAMES[:4], "psi")


@dataclass(frozen=True)
class Table4Row:
    """One row of Table 4: ``log10 xhat`` per :data:`TABLE4_COLUMNS` (``tauhat = 1``) and ``J``."""

    run_id: int
    log10_xhat: tuple[
        float, float, float, float, float
    ]  # phi_dot, delta_dot, phi, delta, psi (code's heading)
    J: float  # [-], sum of squared gain differences

    @property
    def speed(self) -> float:
        """Exact run speed [m/s]."""
        return RUN_SPEEDS[self.run_id]


#: Table 4 by run id.
TABLE4: Mapping[int, Table4Row] = MappingProxyType({r.run_id: r for r in (
    Table4Row(248, (2.3, 3.6, 2.5, 2.5, 3.3), 1939),
    Table4Row(249, (5.6, 6.9, 5.9, 6.8, -0.9), 1520),
    Table4Row(250, (-1.2, 2.1, 1.6, 2.0, 2.2), 1510),
    Table4Row(184, (6.5, 7.1, 5.8, 7.3, -2.0), 2376),
    Table4Row(185, (5.2, 5.4, 3.7, 4.1, -2.3), 2664),
    Table4Row(186, (6.3, 6.7, 5.5, 6.0, -2.1), 2317),
    Table4Row(251, (-1.0, 0.4, -0.7, -0.3, -2.9), 2590),
    Table4Row(252, (5.9, 6.2, 5.3, 5.6, -2.8), 3539),
    Table4Row(253, (3.5, 4.1, 3.7, 3.7, -2.8), 2795),
    Table4Row(190, (5.1, 6.0, 4.9, 5.3, -3.3), 3939),
    Table4Row(191, (-0.6, 0.6, -1.7, -2.0, -3.2), 19153),
    Table4Row(192, (5.6, 6.3, 5.1, 5.5, -3.2), 3316),
    Table4Row(255, (-1.0, -0.3, -2.0, -1.7, -3.5), 16352),
    Table4Row(256, (4.8, 6.0, 4.5, 4.7, -3.6), 3601),
    Table4Row(257, (4.8, 5.6, 4.3, 4.2, -3.6), 4492),
)})  # fmt: skip


@dataclass(frozen=True)
class Table5Row:
    """One row of Table 5: the LQR gains (rider sign convention) and ``J``."""

    run_id: int
    gains: Mapping[str, float]  # kphi_p, kphi_d, kdelta_p, kdelta_i, kdelta_d
    J: float  # [-]

    @property
    def speed(self) -> float:
        """Exact run speed [m/s]."""
        return RUN_SPEEDS[self.run_id]


def _t5(run_id, kphi_p, kphi_d, kdelta_p, kdelta_i, kdelta_d, J) -> Table5Row:
    gains = dict(kphi_p=kphi_p, kphi_d=kphi_d, kdelta_p=kdelta_p, kdelta_i=kdelta_i, kdelta_d=kdelta_d)
    return Table5Row(run_id, _freeze(gains), J)


#: Table 5 by run id.
TABLE5: Mapping[int, Table5Row] = MappingProxyType({r.run_id: r for r in (
    _t5(248, 41.18, 14.50, -16.55, 0.00, -1.79, 1939),
    _t5(249, 47.31, 16.58, -16.34, 3.50, -1.82, 1520),
    _t5(250, 43.31, 21.55, -18.10, 0.00, -2.00, 1510),
    _t5(184, 56.86, 19.54, -17.32, 36.50, -1.86, 2376),
    _t5(185, 81.10, 27.82, -15.60, 62.72, -2.01, 2664),
    _t5(186, 64.74, 22.26, -16.73, 41.81, -1.91, 2317),
    _t5(251, 115.19, 40.56, -16.79, 190.68, -2.44, 2590),
    _t5(252, 93.14, 31.60, -16.73, 153.35, -2.17, 3539),
    _t5(253, 90.82, 30.81, -16.99, 148.48, -2.16, 2795),
    _t5(190, 90.98, 30.35, -22.00, 321.40, -2.30, 3939),
    _t5(191, 125.80, 38.97, -76.44, 261.24, -3.85, 19153),
    _t5(192, 79.20, 26.31, -23.44, 281.37, -2.18, 3316),
    _t5(255, 147.21, 39.55, -52.95, 497.79, -3.58, 16352),
    _t5(256, 102.18, 33.76, -25.26, 575.53, -2.50, 3601),
    _t5(257, 106.61, 35.27, -24.70, 607.93, -2.55, 4492),
)})  # fmt: skip


# ---------------------------------------------------------------------------------------------
# accessors
# ---------------------------------------------------------------------------------------------
def table2_gains(run_id: int, step: int = 0) -> dict[str, float]:
    """Gains of Table 2, run ``run_id`` (249, 252 or 256), after ``step`` reductions (0..7)."""
    rid = check_run_id(run_id, tuple(TABLE2))
    rows = TABLE2[rid]
    if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step < len(rows):
        raise ValueError(f"Table 2 step must be an integer in 0..{len(rows) - 1}, got {step!r}")
    return dict(rows[step].gains)


def table3_gains(run_id: int) -> dict[str, float]:
    """Reduced gains of Table 3 for run ``run_id``."""
    return dict(TABLE3[check_run_id(run_id)].gains)


def table5_gains(run_id: int) -> dict[str, float]:
    """LQR gains of Table 5 for run ``run_id`` (rider sign convention, with ``kdelta_p``)."""
    return dict(TABLE5[check_run_id(run_id)].gains)


def paper_gains(run_id: int, model: str = "reduced") -> dict[str, float]:
    """The paper's gains of a run: ``model`` is ``"reduced"`` (Table 3), ``"full"`` (Table 2,
    step 0), ``"intermediate"`` (Table 2, step 3: the last before the reduced model) or
    ``"lqr"`` (Table 5). ``"full"`` and ``"intermediate"`` exist for runs 249, 252 and 256 only.
    """
    if model == "reduced":
        return table3_gains(run_id)
    if model == "full":
        return table2_gains(run_id, 0)
    if model == "intermediate":
        return table2_gains(run_id, TABLE2_REDUCED_STEP - 1)
    if model == "lqr":
        return table5_gains(run_id)
    raise ValueError(f"unknown model {model!r}: expected 'reduced', 'full', 'intermediate' or 'lqr'")
