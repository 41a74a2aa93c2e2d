"""The frequency-domain kernels: the closed-form solve (adjugate over determinant), the
output maps (phasors, and instantaneous outputs for time stepping) and the lanes of the
frequency sweep (real arithmetic, derivation/lanes.py).
"""

from __future__ import annotations

import re

from .. import lanes
from ..model import SymbolicModel
from ..spec import INLINE, Function, Line, code, comment_text, tuple_code
from ..topology import TopologyError
from .layout import Layout


def closed_form_functions(model: SymbolicModel, layout: Layout, cf) -> tuple[Function, Function]:
    """``closed_form_det_adj`` (the determinant of kappa and the adjugate columns that some
    input loads) and ``closed_form_solve`` (the DOF phasors).

    Parameters
    ----------
    model : SymbolicModel
        The derived model.
    layout : Layout
        The layout of c.
    cf : ClosedForm
        The memoised Laplace expansion (:func:`derivation.closed_form.closed_form`).

    Returns
    -------
    tuple of Function
    """
    n, off = model.n, layout.off
    n_in = model.B.shape[1]
    kap = []
    for s, (i, j) in cf.entries.items():
        k = f"c[{off['K'] + i * n + j}]" if model.K[i, j] != 0 else "0.0"
        m = f" - w2 * c[{off['M'] + i * n + j}]" if model.M[i, j] != 0 else ""
        cc = f"omega * c[{off['C'] + i * n + j}]" if model.C[i, j] != 0 else "0.0"
        kap.append(Line(str(s), f"complex({k}{m}, {cc})", f"kappa[{i}, {j}]"))
    colpos = {k: idx for idx, k in enumerate(cf.columns)}
    det_adj = Function(
        "closed_form_det_adj", ("omega", "c", "adj"),
        "det(kappa(omega)) and the adjugate columns FORCE_COLUMNS, by memoised Laplace "
        "expansion.",
        (("omega", "float, rad/s"), ("c", "(NCOEF,) float64 from coefficients"),
         ("adj", "(NDOF, NCOLUMN) complex128, filled: adj[i, k] is adjugate entry "
                 "(i, FORCE_COLUMNS[k])")),
        inputs=(Line("w2", "omega * omega"),) + tuple(kap),
        intermediates=tuple(Line(str(s), code(e)) for s, e in cf.steps),
        outputs=tuple(Line(f"adj[{i}, {colpos[k]}]", code(e), f"adjugate[{i}, {k}]")
                      for (i, k), e in cf.adj.items()),
        result=code(cf.det))
    forces = []
    for k in cf.columns:
        terms = [f"c[{off['B'] + k * n_in + j}] * u[{j}]" for j in range(n_in)
                 if model.B[k, j] != 0]
        forces.append(Line(f"b{k}", " + ".join(terms), f"(B u)[{k}]"))
    dofs = model.topology.dofs
    solve = Function(
        "closed_form_solve", ("omega", "c", "u", "adj", "x"),
        "DOF phasors x = kappa(omega)^-1 B u by the closed form (adjugate over determinant).",
        (("omega", "float, rad/s"), ("c", "(NCOEF,) float64 from coefficients"),
         ("u", "(NINPUT,) complex128 input amplitudes [N], INPUT_NAMES order"),
         ("adj", "(NDOF, NCOLUMN) complex128 work array"),
         ("x", "(NDOF,) complex128, filled, DOF_NAMES order")),
        intermediates=(Line("det", "closed_form_det_adj(omega, c, adj)"),
                       Line("inv_det", "1.0 / det")) + tuple(forces),
        outputs=tuple(Line(f"x[{i}]", "(" + " + ".join(f"adj[{i}, {colpos[k]}] * b{k}"
                                                       for k in cf.columns) + ") * inv_det",
                           comment_text(dofs[i])) for i in range(n)))
    return det_adj, solve


def output_functions(model: SymbolicModel, layout: Layout) -> tuple[Function, Function]:
    """``output_phasors`` (frequency domain) and ``output_values`` (instantaneous outputs of
    time stepping).

    Parameters
    ----------
    model : SymbolicModel
        The derived model.
    layout : Layout
        The layout of c.

    Returns
    -------
    tuple of Function
    """
    n, off = model.n, layout.off
    names = [comment_text(o) for o in model.output_names]
    y1, y02, yr = [], [], []
    for o, Q in enumerate(model.Q):
        lin = [f"c[{off['L'] + o * n + i}] * x[{i}]" for i in range(n) if model.L[o, i] != 0]
        y1.append(Line(f"y1[{o}]", " + ".join(lin) if lin else "0j", names[o]))
        qterms = [(i, j) for i in range(n) for j in range(n) if Q[i, j] != 0]
        qc = [f"c[{off['Q'] + o * n * n + i * n + j}]" for i, j in qterms]
        if qterms:
            r0 = " + ".join(f"{cq} * (x[{i}].conjugate() * x[{j}]).real"
                            for cq, (i, j) in zip(qc, qterms, strict=True))
            r2 = " + ".join(f"{cq} * x[{i}] * x[{j}]" for cq, (i, j) in zip(qc, qterms, strict=True))
            y02 += [Line(f"y0[{o}]", f"0.5 * ({r0})", f"{names[o]}: mean"),
                    Line(f"y2[{o}]", f"0.5 * ({r2})", f"{names[o]}: 2nd harmonic")]
        else:
            y02 += [Line(f"y0[{o}]", "0.0", names[o]), Line(f"y2[{o}]", "0j", names[o])]
        terms = [f"c[{off['L'] + o * n + i}] * q{i}" for i in range(n) if model.L[o, i] != 0]
        terms += [f"{cq} * q{i} * q{j}" for cq, (i, j) in zip(qc, qterms, strict=True)]
        yr.append(Line(f"y[k, {o}]", " + ".join(terms) if terms else "0.0", names[o]))
    phasors = Function(
        "output_phasors", ("c", "x", "y1", "y0", "y2"),
        "Named outputs from DOF phasors x: fundamental y1, mean y0 and 2nd harmonic y2.",
        (("c", "(NCOEF,) float64 from coefficients"), ("x", "(NDOF,) complex128 DOF phasors"),
         ("y1", "(NOUTPUT,) complex128, filled"), ("y0", "(NOUTPUT,) float64, filled"),
         ("y2", "(NOUTPUT,) complex128, filled")),
        outputs=tuple(y1 + y02))
    # one instantaneous output map for every stepping loop: q as a tuple of scalars, inlined
    # into the caller (registers in the block stepping, the caller's floating-point flags)
    values = Function(
        "output_values", ("c", "q", "y", "k"),
        "Named outputs (real, instantaneous) from displacements q, y = L q + q^T Q q.",
        (("c", "(NCOEF,) float64 from coefficients"),
         ("q", "tuple of NDOF floats, the displacements in DOF_NAMES order"),
         ("y", "(NT, NOUTPUT) float64: row k filled"), ("k", "int, the row")),
        inputs=(Line(tuple_code([f"q{i}" for i in range(n)]), "q"),),
        outputs=tuple(yr), options=INLINE)
    return phasors, values


_SWEEP_NAME = re.compile(r"(?:([MCKL])_(\d+)_(\d+)|Q_(\d+)_(\d+)_(\d+)|b([ri])_(\d+))")


def _sweep_read(name: str, layout: Layout) -> str:
    """What ``sweep_constants`` reads for the lane name ``name``, by the rule its docstring
    states (K_i_j = K[i, j], ..., br_i = Re (B u)[i]); "" for a name outside the rule."""
    m, n, off = _SWEEP_NAME.fullmatch(name), layout.n, layout.off
    if m is None:
        return ""
    block, i, j, o, qi, qj, part, b = m.groups()
    if block:
        return f"c[{off[block] + int(i) * n + int(j)}]"
    if o is not None:
        return f"c[{off['Q'] + int(o) * n * n + int(qi) * n + int(qj)}]"
    return f"b0[{b}].{'real' if part == 'r' else 'imag'}"


def sweep_functions(model: SymbolicModel, layout: Layout, columns) -> tuple[Function, ...]:
    """One frequency (lane t of a block) of the frequency sweep in real arithmetic: the
    symmetric elimination of kappa and the output map (see derivation/lanes.py).

    Parameters
    ----------
    model : SymbolicModel
        The derived model.
    layout : Layout
        The layout of c.
    columns : list of int
        FORCE_COLUMNS, the rows of B u that some input loads.

    Returns
    -------
    tuple of Function
        ``sweep_constants``, ``sweep_solve_lane``, ``output_phasors_lane``.

    Raises
    ------
    TopologyError
        M, C or K is not structurally symmetric.
    """
    n, off = model.n, layout.off

    def nz(mat):
        def test(i, j):
            if (mat[i, j] != 0) != (mat[j, i] != 0):
                raise TopologyError(f"{model.topology.path.name}: M, C and K must be "
                                    f"symmetric (entry [{i}, {j}])")
            return mat[i, j] != 0
        return test

    consts = lanes.Constants()
    inputs, steps, result, x = lanes.solve_lines(
        n, lanes.Pattern(nz(model.K), off["K"]), lanes.Pattern(nz(model.M), off["M"]),
        lanes.Pattern(nz(model.C), off["C"]), columns, consts)
    linear = [[(off["L"] + o * n + i, i) for i in range(n) if model.L[o, i] != 0]
              for o in range(len(model.Q))]
    quadratic = [[(off["Q"] + o * n * n + i * n + j, i, j) for i in range(n) for j in range(n)
                  if Q[i, j] != 0] for o, Q in enumerate(model.Q)]
    outs = lanes.output_lines(x, linear, quadratic, [comment_text(o) for o in model.output_names],
                              consts)
    names = [name for name, _, _ in consts.lines]
    for name, expr, _ in consts.lines:
        if expr != _sweep_read(name, layout):
            raise AssertionError(f"lanes.Constants reads {name} = {expr}, not what "
                                 f"sweep_constants documents ({_sweep_read(name, layout)})")
    constants = Function(
        "sweep_constants", ("c", "b0"),
        "The coefficients sweep_solve_lane and output_phasors_lane read, as one tuple in the "
        "order they unpack it under the names K_i_j = K[i, j] (likewise M_i_j, C_i_j), "
        "L_o_i = L[o, i], Q_o_i_j = Q[o][i, j], br_i and bi_i = Re and Im (B u)[i].",
        (("c", "(NCOEF,) float64 from coefficients"),
         ("b0", "(NDOF,) complex128 generalised force B u")),
        result=tuple_code([expr for _, expr, _ in consts.lines]), options=INLINE)
    unpack = Line(tuple_code(names), "k")
    k_doc = ("k", "tuple from sweep_constants")
    solve = Function(
        "sweep_solve_lane", ("k", "w"),
        "x = kappa(w)^-1 b0 by symmetric elimination without pivoting, real arithmetic.",
        (k_doc, ("w", "float, rad/s")),
        inputs=(unpack,) + tuple(Line(tg, e, comment_text(cm)) for tg, e, cm in inputs),
        intermediates=tuple(Line(tg, e, comment_text(cm)) for tg, e, cm in steps),
        result=result, options=INLINE)
    xnames = ["g"] + [f"x{p}_{i}" for i in range(n) for p in "ri"]
    lane_outputs = Function(
        "output_phasors_lane", ("k", "x", "blk", "t"),
        "Named outputs from sweep_solve_lane's solution into lane t of the block, real "
        "arithmetic.",
        (k_doc,
         ("x", "tuple from sweep_solve_lane: growth, then Re and Im of every DOF phasor"),
         ("blk", "(NBLOCK,) float64 block: blk[r WBLOCK + t] is row r of lane t; rows "
                 "BLOCK_HEAD + BLOCK_STRIDE o ... + 4 filled with Re y1, Im y1, y0, Re y2, Im y2 of "
                 "output o (rows that are structurally zero are left alone)"),
         ("t", "int, the lane")),
        inputs=(unpack, Line(tuple_code(xnames), "x")),
        outputs=tuple(Line(tg, e, comment_text(cm)) for tg, e, cm in outs), options=INLINE)
    return constants, solve, lane_outputs
