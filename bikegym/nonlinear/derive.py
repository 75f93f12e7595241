"""Derive the nonlinear Whipple-Carvallo bicycle with Kane's method and write ``_generated.py``.

Run as a script (needs SymPy; nothing else in bikegym does)::

    python -m bikegym.nonlinear.derive            # rewrite bikegym/nonlinear/_generated.py
    python -m bikegym.nonlinear.derive --check    # exit 1 if the committed module differs

The model follows the coordinates of Moore (2012), "Human control of a bicycle", ch. 2 (also
used by PyDy's and SymPy's bicycle examples), written afresh here:

* frames: N (ground, z down), A (yaw ``q3`` about n3), B (roll ``q4`` about a1),
  C (rear frame: pitch ``q5`` about b2; c3 points down the steer axis), E (front frame: steer
  ``q7`` about c3), D and F (rear and front wheels, spin about c2 and e2);
* speeds ``u3 .. u8`` are the rates of ``q3 .. q8`` (yaw, roll, pitch, rear wheel spin
  relative to the rear frame, steer, front wheel spin relative to the front frame);
* the rear wheel rolls without slip by construction (its centre's velocity is that of a
  point of the wheel above a contact at rest); the front wheel's no-slip and contact
  conditions are three velocity constraints ``A(q) u = 0`` (the third is the time derivative
  of the holonomic contact constraint ``h(q4, q5, q7) = 0`` that fixes the pitch).

Kane's method is applied to the six speeds with the front-wheel constraints left out, which
gives the generalised mass matrix ``M(q)`` (6 x 6) and forcing ``f(q, u, inputs)`` (6) of
``M u' = f + A^T lambda`` (``lambda``: the front contact force). The constrained equations
are reduced numerically (:mod:`bikegym.nonlinear.model`), which keeps the generated
expressions small. Also written: ``A`` (3 x 6), the acceleration bias ``b = A' u`` (so that
``A u' = -b``), ``h`` and ``dh/dq5``, the front contact's position relative to the rear one
in the yaw frame, and the total energy.

Loads: gravity; a roll torque ``T4`` on the rear frame about a1 (reacted by the ground); a
steer torque ``T7`` between rear and front frames about the steer axis; a lateral force
``Fw`` along a2 (horizontal, perpendicular to the heading) at a point of the rear frame at
``s1 c1 + s3 c3`` from the rear wheel centre (the seat post).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: Order of the parameter vector ``p`` of every generated function (Moore 2012 names).
PARAMETER_NAMES = (
    "rf", "rr", "d1", "d2", "d3", "l1", "l2", "l3", "l4",
    "mc", "md", "me", "mf",
    "ic11", "ic22", "ic33", "ic31", "id11", "id22",
    "ie11", "ie22", "ie33", "ie31", "if11", "if22",
    "g", "s1", "s3",
)  # fmt: skip

OUTPUT = Path(__file__).with_name("_generated.py")


def derive():  # noqa: PLR0915 - one derivation, read top to bottom
    """The symbolic model: a dict of name -> (argument names, list of SymPy expressions)."""
    import sympy as sm
    import sympy.physics.mechanics as me

    q3, q4, q5, q6, q7, q8 = me.dynamicsymbols("q3:9")
    u3, u4, u5, u6, u7, u8 = me.dynamicsymbols("u3:9")
    T4, T7, Fw = me.dynamicsymbols("T4 T7 Fw")
    p = sm.symbols(PARAMETER_NAMES, real=True)
    P = dict(zip(PARAMETER_NAMES, p, strict=True))
    rf, rr, d1, d2, d3, l1, l2, l3, l4 = (
        P[k] for k in ("rf", "rr", "d1", "d2", "d3", "l1", "l2", "l3", "l4")
    )
    mc, md, me_, mf, g = P["mc"], P["md"], P["me"], P["mf"], P["g"]

    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", (q3, N.z))
    B = A.orientnew("B", "Axis", (q4, A.x))
    C = B.orientnew("C", "Axis", (q5, B.y))
    D = C.orientnew("D", "Axis", (q6, C.y))
    E = C.orientnew("E", "Axis", (q7, C.z))
    F = E.orientnew("F", "Axis", (q8, E.y))
    A.set_ang_vel(N, u3 * N.z)
    B.set_ang_vel(A, u4 * A.x)
    C.set_ang_vel(B, u5 * B.y)
    D.set_ang_vel(C, u6 * C.y)
    E.set_ang_vel(C, u7 * C.z)
    F.set_ang_vel(E, u8 * E.y)

    dn = me.Point("dn")  # rear contact (of the wheel, at rest: rolling without slip)
    dn.set_vel(N, 0)
    do = dn.locatenew("do", -rr * B.z)  # rear wheel centre
    do.v2pt_theory(dn, N, D)
    co = do.locatenew("co", l1 * C.x + l2 * C.z)  # rear frame (and rider) mass centre
    co.v2pt_theory(do, N, C)
    ce = do.locatenew("ce", d1 * C.x)  # on the steer axis
    ce.v2pt_theory(do, N, C)
    fo = ce.locatenew("fo", d2 * E.z + d3 * E.x)  # front wheel centre
    fo.v2pt_theory(ce, N, E)
    eo = fo.locatenew("eo", l3 * E.x + l4 * E.z)  # front frame mass centre
    eo.v2pt_theory(fo, N, E)
    down = (E.y.cross(A.z)).cross(E.y)  # the downward direction in the front wheel's plane
    fn = fo.locatenew("fn", rf * down.normalize())  # front contact
    fn.v2pt_theory(fo, N, F)
    sp = do.locatenew("sp", P["s1"] * C.x + P["s3"] * C.z)  # seat-post force point
    sp.v2pt_theory(do, N, C)

    Ic = me.inertia(C, P["ic11"], P["ic22"], P["ic33"], 0, 0, P["ic31"])
    Id = me.inertia(C, P["id11"], P["id22"], P["id11"])
    Ie = me.inertia(E, P["ie11"], P["ie22"], P["ie33"], 0, 0, P["ie31"])
    If = me.inertia(E, P["if11"], P["if22"], P["if11"])
    bodies = [
        me.RigidBody("rear_frame", co, C, mc, (Ic, co)),
        me.RigidBody("rear_wheel", do, D, md, (Id, do)),
        me.RigidBody("front_frame", eo, E, me_, (Ie, eo)),
        me.RigidBody("front_wheel", fo, F, mf, (If, fo)),
    ]
    loads = [
        (co, mc * g * A.z),
        (do, md * g * A.z),
        (eo, me_ * g * A.z),
        (fo, mf * g * A.z),
        (C, T4 * A.x - T7 * C.z),
        (E, T7 * C.z),
        (sp, Fw * A.y),
    ]
    q = [q3, q4, q5, q6, q7, q8]
    u = [u3, u4, u5, u6, u7, u8]
    t = me.dynamicsymbols._t
    kane = me.KanesMethod(N, q_ind=q, u_ind=u, kd_eqs=[qi.diff(t) - ui for qi, ui in zip(q, u, strict=True)])
    kane.kanes_equations(bodies, loads)
    kdd = kane.kindiffdict()
    mass = kane.mass_matrix
    forcing = kane.forcing.xreplace(kdd)

    vel = fn.vel(N)
    constraints = sm.Matrix([vel.dot(A.x), vel.dot(A.y), vel.dot(A.z)])
    Acon = constraints.jacobian(u)
    # b = d/dt(A) u with q' = u (A does not depend on u)
    bias = (Acon.diff(t) * sm.Matrix(u)).xreplace(kdd)
    holonomic = fn.pos_from(dn).dot(A.z)
    rel = fn.pos_from(dn)
    energy = sum(body.kinetic_energy(N) for body in bodies) + sum(
        -m * g * pt.pos_from(dn).dot(A.z) for m, pt in ((mc, co), (md, do), (me_, eo), (mf, fo))
    )

    # plain symbols for printing
    names = {q4: "q4", q5: "q5", q7: "q7", u3: "u3", u4: "u4", u5: "u5", u6: "u6", u7: "u7", u8: "u8"}
    names.update({T4: "T4", T7: "T7", Fw: "Fw"})
    plain = {k: sm.Symbol(v, real=True) for k, v in names.items()}

    def flat(expr_list):
        out = [sm.sympify(e).xreplace(plain) for e in expr_list]
        for e in out:
            left = me.find_dynamicsymbols(e)
            if left:
                raise RuntimeError(f"derive: unexpected time-varying symbols {left}")
        return out

    upper = [mass[i, j] for i in range(6) for j in range(i, 6)]
    state_args = ("q4", "q5", "q7", "u3", "u4", "u5", "u6", "u7", "u8")
    return {
        "constraint": (("q4", "q5", "q7"), flat(list(Acon))),
        "dynamics": (state_args + ("T4", "T7", "Fw"), flat(upper + list(forcing) + list(bias))),
        "holonomic": (("q4", "q5", "q7"), flat([holonomic, sm.diff(holonomic.xreplace(plain), plain[q5])])),
        "contact": (("q4", "q5", "q7"), flat([rel.dot(A.x), rel.dot(A.y)])),
        "energy": (state_args, flat([energy])),
    }


#: Speeds solved from the constraints, and the independent ones, by index in u = [u3 .. u8].
DEPENDENT = (0, 2, 5)  # u3 (yaw rate), u5 (pitch rate), u8 (front wheel rate)
INDEPENDENT = (1, 3, 4)  # u4 (roll rate), u6 (rear wheel rate), u7 (steer rate)


def reduction():
    """Straight-line reduction of ``M u' = f + A^T lambda`` to the independent speeds.

    Generic symbols stand for the entries of ``A``, ``M``, ``f``, ``b``, so this is exact linear
    algebra (adjugate inverse and Cramer's rule), left unexpanded for ``cse``.
    """
    import sympy as sm

    a = sm.Matrix(3, 6, sm.symbols("a0:18", real=True))
    Ad = a.extract([0, 1, 2], list(DEPENDENT))
    Ai = a.extract([0, 1, 2], list(INDEPENDENT))
    det = Ad.det(method="berkowitz")
    inv = Ad.adjugate() / det
    Cm = -inv * Ai
    dep = list(Cm) + list(inv)

    csym = sm.Matrix(3, 3, sm.symbols("c0:9", real=True))
    isym = sm.Matrix(3, 3, sm.symbols("i0:9", real=True))
    ui = sm.Matrix(sm.symbols("u4 u6 u7", real=True))
    speeds = list(csym * ui)

    msym = sm.symbols("m0:21", real=True)
    M = sm.zeros(6, 6)
    k = 0
    for i in range(6):
        for j in range(i, 6):
            M[i, j] = M[j, i] = msym[k]
            k += 1
    f = sm.Matrix(sm.symbols("f0:6", real=True))
    b = sm.Matrix(sm.symbols("b0:3", real=True))
    T = sm.zeros(6, 3)
    s = sm.zeros(6, 1)
    sd = -isym * b
    for col, idx in enumerate(INDEPENDENT):
        T[idx, col] = 1
    for row, idx in enumerate(DEPENDENT):
        T[idx, :] = csym[row, :]
        s[idx] = sd[row]
    Mr = T.T * M * T
    r = T.T * (f - M * s)
    # stage 1 assigns the reduced mass matrix and right-hand side; stage 2 solves with them
    R = sm.Matrix(3, 3, lambda i, j: sm.Symbol(f"R{min(i, j)}{max(i, j)}", real=True))
    rr_ = sm.Matrix(sm.symbols("r0:3", real=True))
    stage1 = [(R[i, j], Mr[i, j]) for i in range(3) for j in range(i, 3)] + [(rr_[i], r[i]) for i in range(3)]
    coast = _cramer(sm, R, rr_)
    # speed hold: u6' = 0, the u6 row gives the torque T6 on the rear wheel that holds it
    keep = [0, 2]
    acc = _cramer(sm, R.extract(keep, keep), rr_.extract(keep, [0]))
    torque = R[1, 0] * acc[0] + R[1, 2] * acc[1] - rr_[1]
    args_dep = (("A", [f"a{i}" for i in range(18)]),)
    args_acc = (
        ("D", [f"c{i}" for i in range(9)] + [f"i{i}" for i in range(9)]),
        ("dyn", [f"m{i}" for i in range(21)] + [f"f{i}" for i in range(6)] + [f"b{i}" for i in range(3)]),
    )
    return {
        "dependent": (args_dep, dep),
        "dependent_speeds": ((args_acc[0], "u4", "u6", "u7"), speeds),
        "accelerations_coast": (args_acc, (stage1, coast)),
        "accelerations_hold": (args_acc, (stage1, acc + [torque])),
    }


def _cramer(sm, M, r):
    det = M.det(method="berkowitz")
    out = []
    for j in range(M.shape[0]):
        Mj = M.copy()
        Mj[:, j] = r
        out.append(Mj.det(method="berkowitz") / det)
    return out


HEADER = '''"""GENERATED by ``python -m bikegym.nonlinear.derive`` with SymPy {version}: do not edit.

The nonlinear Whipple-Carvallo bicycle of :mod:`bikegym.nonlinear.derive` (Kane's method),
as plain arithmetic on floats or NumPy arrays (the same code is compiled by numba when it is
installed). ``p`` is the parameter vector in the order of ``PARAMETER_NAMES``.
"""

from numpy import cos, sin, sqrt

PARAMETER_NAMES = {names!r}
'''

DOCS = {
    "constraint": "The front-wheel constraint matrix ``A`` of ``A u = 0`` (3 x 6, row by row: 18 values).",
    "dynamics": (
        "Mass matrix (upper triangle, row by row: 21), forcing (6) and bias b (3) of\n"
        "    ``M u' = f + A^T lambda``, ``A u' = -b`` for ``u = [u3, u4, u5, u6, u7, u8]``: 30 values."
    ),
    "holonomic": "The contact constraint ``h(q4, q5, q7)`` [m] and ``dh/dq5`` [m].",
    "contact": "Front contact minus rear contact [m] along a1 and a2 (yaw frame).",
    "energy": "Kinetic plus potential energy [J] (potential zero with all mass centres on the ground).",
    "dependent": (
        "``C`` (3 x 3) with ``[u3, u5, u8] = C [u4, u6, u7]`` and ``Ad^-1`` (3 x 3) of the\n"
        "    dependent columns of ``A``: 18 values (``D``)."
    ),
    "dependent_speeds": "The dependent speeds ``u3, u5, u8`` [rad/s].",
    "accelerations_coast": "``u4', u6', u7'`` [rad/s^2] with no torque on the rear wheel (free coasting).",
    "accelerations_hold": (
        "``u4', u7'`` [rad/s^2] and the torque ``T6`` [N m] on the rear wheel (from the rear frame,\n"
        "    about c2) that holds ``u6`` constant (``u6' = 0``)."
    ),
}


def generate() -> str:
    """The text of ``_generated.py``."""
    import sympy as sm
    from sympy.printing.pycode import PythonCodePrinter

    printer = PythonCodePrinter({"fully_qualified_modules": False, "standard": "python3"})
    parts = [HEADER.format(version=sm.__version__, names=PARAMETER_NAMES)]
    model = {name: (("p",) + args, exprs) for name, (args, exprs) in derive().items()}
    model.update(reduction())
    for name, (args, exprs) in model.items():
        stages = exprs if isinstance(exprs, tuple) else ([], exprs)
        names = [a if isinstance(a, str) else a[0] for a in args]
        lines = [f"def {name}({', '.join(names)}):", f'    """{DOCS[name]}"""']
        body = []
        prefix = "x"
        if stages[0]:
            repl, reduced = sm.cse(
                [e for _, e in stages[0]], symbols=sm.numbered_symbols("y"), order="canonical"
            )
            body += [(sym, expr) for sym, expr in repl]
            body += [(target, e) for (target, _), e in zip(stages[0], reduced, strict=True)]
        repl, reduced = sm.cse(list(stages[1]), symbols=sm.numbered_symbols(prefix), order="canonical")
        body += repl
        used = set().union(*(e.free_symbols for e in reduced), *(e.free_symbols for _, e in body))
        if "p" in names:
            for i, pname in enumerate(PARAMETER_NAMES):
                if sm.Symbol(pname, real=True) in used:
                    lines.append(f"    {pname} = p[{i}]")
        for a in args:
            if not isinstance(a, str):
                lines.append(f"    ({', '.join(a[1])},) = {a[0]}")
        for sym, expr in body:
            lines.append(f"    {sym} = {printer.doprint(expr)}")
        lines.append("    return (")
        for e in reduced:
            lines.append(f"        {printer.doprint(e)},")
        lines.append("    )")
        parts.append("\n\n" + "\n".join(lines) + "\n")
    return "".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed module differs")
    parser.add_argument("--output", type=Path, default=OUTPUT, help="where to write (default: %(default)s)")
    args = parser.parse_args(argv)
    text = generate()
    if args.check:
        same = args.output.exists() and args.output.read_text() == text
        print(f"{args.output}: {'up to date' if same else 'DIFFERS from the derivation'}")
        return 0 if same else 1
    tmp = args.output.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(args.output)
    print(f"wrote {args.output} ({len(text.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
