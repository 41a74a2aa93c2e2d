"""``activemount design``: mount-system design optimisation (issue 24)."""

from __future__ import annotations

import sys

from ..design import METHODS, DesignExtraMissing, DesignSettings, optimize
from ..measured.fit import parse_bounds
from .common import (
    add_command,
    check_output,
    finite_doc,
    finite_float,
    load_model,
    model_args,
    print_written,
    printed_json,
    seed_int,
    text_table,
    write_outputs,
)
from .flags import to_flags

PLOT_SUFFIXES = (".png", ".pdf", ".svg")
#: exit code of a design that breaks a constraint or ends at a bound, and of a missing extra
EXIT_WARNED = 3


def add_parsers(sub) -> None:
    p = add_command(sub, "design", cmd_design)
    model_args(p)
    p.add_argument("--vary", required=True, metavar="NAME,NAME,...",
                   help="parameters to design: names or patterns, e.g. 'k_em*,x_em3'")
    p.add_argument("--bounds", action="append", default=[], metavar="NAME=LO:HI",
                   help="bounds (SI or units, repeatable); default p0/F..p0*F for masses, "
                        "inertias, rates and damping (F = --bound-factor), required for "
                        "lengths and angles")
    p.add_argument("--objective", required=True, metavar="OBJ[,OBJ]",
                   help="one objective (scipy), or two or three for a Pareto front (pymoo): "
                        "decoupling:DOF[+DOF], tra:DOF, frequency:MODE, band:LO:HI[:MODES], "
                        "separation:DF[:MODES], below:F[:MODES], above:F[:MODES], "
                        "rms:OUT[+OUT]:START:STOP:N[:log][@INPUT], "
                        "order:OUT[+OUT]:ORDER:RPM_LO:RPM_HI:N[@INPUT]; max:/min: prefix")
    p.add_argument("--constraint", action="append", default=[], metavar="SPEC",
                   help="a constraint (repeatable): SPEC>=V, SPEC<=V, or a placement term "
                        "as is (band:6:18:1-6)")
    p.add_argument("--starts", type=int, default=4,
                   help="solver starts: the given parameters and seeded random ones (default 4)")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the random starts (0)")
    p.add_argument("--method", default="SLSQP", choices=METHODS,
                   help="scipy.optimize method (default SLSQP)")
    p.add_argument("--bound-factor", type=finite_float("--bound-factor", positive=True),
                   default=4.0, metavar="F", help="default bounds p0/F..p0*F (default 4)")
    p.add_argument("--max-iterations", type=int, default=200, metavar="N",
                   help="iterations per start, or NSGA-II generations (default 200)")
    p.add_argument("--population", type=int, default=40, metavar="N",
                   help="NSGA-II population (default 40)")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="kinetic-energy tables and modes before/after (and the Pareto front)")
    p.add_argument("--out", default=None, metavar="FILE.toml",
                   help="write the designed parameters as a --params file")


def cmd_design(args) -> int:
    """mount-system design: rates, positions, angles for decoupling and mode placement

    Vary parameters within bounds (positive kinds in log space) to meet objectives and
    constraints on decoupling (kinetic-energy fraction of a DOF in its dominant mode),
    mode placement (band, separation, below/above) and receptance RMS over a band, with
    exact gradients from the derivation (eigenvalue and eigenvector derivatives, FRF
    Jacobian). The result is re-checked on a model rebuilt at the returned parameters. A
    constraint not met or a parameter at a bound is a warning and exit 3."""
    check_output(args.out, (".toml",), "--out")
    check_output(args.plot, PLOT_SUFFIXES, "--plot")
    model = load_model(args)
    settings = DesignSettings(vary=args.vary, objectives=args.objective,
                              constraints=tuple(args.constraint),
                              bounds=parse_bounds(args.bounds, model.params),
                              starts=args.starts, seed=args.seed,
                              bound_factor=args.bound_factor, method=args.method,
                              max_iterations=args.max_iterations, population=args.population)
    try:
        r = optimize(model, settings)
    except DesignExtraMissing as exc:
        print(f"activemount: error: {to_flags(str(exc), 'design')}", file=sys.stderr)
        return EXIT_WARNED
    doc = finite_doc(r.to_dict())
    write_outputs((args.plot, lambda p: r.plot(save=p)), (args.out, r.write_params))
    code = EXIT_WARNED if r.warnings else 0
    if printed_json(args, doc):
        return code
    print(_text(r))
    print_written(("parameters", args.out), ("plot", args.plot))
    return code


def _text(r) -> str:
    lines = [f"topology {r.topology}: design of {', '.join(r.values)}; {r.starts} start(s), "
             f"{r.iterations} iterations, {r.evaluations} evaluations"]
    rows = [(v.name, f"{v.initial:.6g}", f"{r.values[v.name]:.6g}", v.unit,
             f"{v.lo:.4g}..{v.hi:.4g}" + (" log" if v.log else ""),
             r.at_bound[v.name] or "") for v in r.variables]
    lines += [text_table(("parameter", "initial", "designed", "unit", "bounds", "at bound"),
                         rows)]
    for g in r.objectives:
        lines.append(f"objective {g.spec} [{g.sense}]: {g.before:.6g} -> {g.after:.6g}")
        lines += _values(g)
    for g in r.constraints:
        state = "met" if g.satisfied else "NOT MET"
        lines.append(f"constraint {g.spec}: {state}")
        lines += _values(g)
    f0, ke0 = r.modes_before
    f1, ke1 = r.modes_after
    rows = []
    for i, (a, b) in enumerate(zip(f0, f1, strict=True)):
        d0, d1 = int(ke0[i].argmax()), int(ke1[i].argmax())
        rows.append((i + 1, f"{a:.4g}", f"{r.dofs[d0]} {ke0[i, d0]:.3f}", f"{b:.4g}",
                     f"{r.dofs[d1]} {ke1[i, d1]:.3f}"))
    lines += ["modes (natural frequency [Hz], dominant DOF and its kinetic-energy fraction)",
              text_table(("mode", "before", "dominant", "after", "dominant"), rows)]
    if r.pareto:
        lines.append(f"Pareto front: {len(r.pareto)} points; the design is its knee")
    return "\n".join(lines)


def _values(g) -> list:
    unit = "" if g.unit == "1" else f" {g.unit}"
    return [f"  {lab}: {a:.6g} -> {b:.6g}{unit}"
            for lab, a, b in zip(g.labels, g.values_before, g.values_after, strict=False)]


COMMANDS = {"design": cmd_design}
