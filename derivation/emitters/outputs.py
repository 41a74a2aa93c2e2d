"""Output kinds and the parts of the output map beyond the displacements, and the element
maps of the static analysis: names as constants, numbers as kernels of p.

Every output is y = L q + Lv q_dot + La q_ddot + Du u (+ q^T Q q): ``L`` and ``Q`` are in
the coefficient vector (``coefficients``); ``output_rates(p, r)`` fills Lv, La and Du, all
zero for displacement outputs, so the kernels that read L and Q alone are exact for them
(``HAS_RATE_OUTPUTS`` says whether any output has a velocity, acceleration or input part).
``element_maps(p, e)`` fills, per element, its deflection map (b relative to a, own axes),
its local stiffness and damping, and the force of every input on its b side (own axes).
"""

from __future__ import annotations

import sympy as sp

from ..model import OUTPUT_UNITS, SymbolicModel
from ..spec import Constant, Function, Line, Section, code, tuple_code
from .lines import P_DOC, parameter_inputs


def output_kernels(model: SymbolicModel) -> tuple[Section, Function, Function]:
    """OUTPUT_KINDS, OUTPUT_UNITS and the sizes; ``output_rates(p, r)``; ``element_maps(p, e)``.

    Parameters
    ----------
    model : SymbolicModel
        The derived model.

    Returns
    -------
    section : Section
        The constants.
    rates : Function
        ``output_rates(p, r)``: Lv (NOUTPUT, NDOF), La (NOUTPUT, NDOF), Du (NOUTPUT, NINPUT).
    maps : Function
        ``element_maps(p, e)``: per element, (3, NDOF) + (3, 3) + (3, 3) + (3, NINPUT).
    """
    n, n_in, n_out = model.n, model.B.shape[1], len(model.output_names)
    kinds = list(model.output_kinds) or ["displacement"] * n_out
    Lv = model.Lv if model.Lv is not None else sp.zeros(n_out, n)
    La = model.La if model.La is not None else sp.zeros(n_out, n)
    Du = model.Du if model.Du is not None else sp.zeros(n_out, n_in)
    has_rates = any(x != 0 for m in (Lv, La, Du) for x in m)
    emap = 3 * n + 18 + 3 * n_in
    consts = (
        Constant("OUTPUT_KINDS", tuple_code([repr(k) for k in kinds], 4),
                 "displacement, velocity, acceleration, force or deflection"),
        Constant("OUTPUT_UNITS", tuple_code([repr(OUTPUT_UNITS[k]) for k in kinds], 4),
                 "SI unit of every output"),
        Constant("HAS_RATE_OUTPUTS", repr(has_rates),
                 "some output reads a velocity, an acceleration or an input (output_rates)"),
        Constant("NRATE", repr(2 * n_out * n + n_out * n_in),
                 "output_rates(p, r): Lv, La (NOUTPUT, NDOF), Du (NOUTPUT, NINPUT)"),
        Constant("NELEMENT_MAP", repr(emap),
                 "element_maps(p, e) per element: deflection (3, NDOF), k, c (3, 3), "
                 "input forces (3, NINPUT)"),
    )
    values = []
    for start, mat in ((0, Lv), (n_out * n, La), (2 * n_out * n, Du)):
        tag = {0: "Lv", n_out * n: "La"}.get(start, "Du")
        cols = mat.shape[1]
        values += [(start + i * cols + j, mat[i, j], f"{tag}[{i}, {j}]")
                   for i in range(mat.shape[0]) for j in range(cols) if mat[i, j] != 0]
    rates = _fill("output_rates", "r", values, model,
                  "Fill r with the velocity, acceleration and input parts Lv, La, Du of every "
                  "output (y = L q + Lv q_dot + La q_ddot + Du u + q^T Q q).",
                  "(NRATE,) float64, filled: Lv (NOUTPUT, NDOF), La (NOUTPUT, NDOF), "
                  "Du (NOUTPUT, NINPUT), row-major")
    values = []
    for i, (e, t, loads) in enumerate(zip(model.topology.elements, model.element_terms,
                                          model.element_loads, strict=True)):
        R = e.R if e.R is not None else sp.eye(3)
        D = sp.zeros(3, n)
        for jj, j in enumerate(t.cols):
            D[:, j] = t.D[:, jj]
        defl = -(R * D).applyfunc(sp.expand)
        force = (R * sp.Matrix(loads)).applyfunc(sp.expand) if n_in else sp.zeros(3, 0)
        base = i * emap
        for off, mat, tag in ((0, defl, "deflection"), (3 * n, e.k, "k"), (3 * n + 9, e.c, "c"),
                              (3 * n + 18, force, "input force")):
            cols = mat.shape[1]
            values += [(base + off + r * cols + j, mat[r, j], f"{e.name} {tag}[{r}, {j}]")
                       for r in range(3) for j in range(cols) if mat[r, j] != 0]
    maps = _fill("element_maps", "e", values, model,
                 "Fill e with every element's deflection map (b relative to a, own axes), its "
                 "local stiffness and damping and the force of each input on its b side (own "
                 "axes): the static analysis and element forces.",
                 "(NELEMENT * NELEMENT_MAP,) float64, filled: per element in ELEMENT_NAMES "
                 "order, deflection (3, NDOF) [m per DOF], k (3, 3) [N/m], c (3, 3) [N s/m], "
                 "input force (3, NINPUT) [N per unit input], row-major")
    return Section("output kinds, rate maps and element maps", consts), rates, maps


def _fill(name, arg, values, model, doc, arg_doc) -> Function:
    values = [(idx, sp.sympify(x), label) for idx, x, label in values]
    outs = [Line(f"{arg}[{idx}]", code(x), label) for idx, x, label in values]
    return Function(name, ("p", arg), doc, (P_DOC, (arg, arg_doc)),
                    inputs=parameter_inputs(model, [x for _, x, _ in values]),
                    outputs=(Line(f"{arg}[:]", "0.0", "structural zeros"), *outs))
