"""Geometry for sketches: the names of points, elements and loads as constants, their
numbers (point offsets, element axes, load directions) as a kernel of p; and every element's
own stiffness and damping matrices as a kernel of p (its dynamic stiffness).
"""

from __future__ import annotations

import sympy as sp

from ..model import SymbolicModel
from ..spec import Constant, Function, Line, Section, code, tuple_code
from .lines import P_DOC, parameter_inputs


def geometry_kernel(model: SymbolicModel) -> tuple[Section, Function]:
    """Points, elements and loads for drawing (plots.topology_sketch): names as constants,
    the numbers (point offsets, element axes, load directions) as a function of p.

    Parameters
    ----------
    model : SymbolicModel
        The derived model.

    Returns
    -------
    section : Section
        The names.
    function : Function
        ``geometry(p, g)``.
    """
    topo = model.topology
    points = list(topo.points.values())
    inputs = topo.inputs

    def axes(e):
        return "".join(a for i, a in enumerate("xyz") if e.k[i, i] != 0 or e.c[i, i] != 0)

    def at(load, key):
        return getattr(load, key) or ""

    used = [sorted({pt for sym, (_, pt) in topo.output_points.items()
                    if sym in topo.outputs[name].free_symbols}) for name in model.output_names]
    consts = (
        Constant("BODY_NAMES", tuple_code([repr(b.name) for b in topo.bodies], 4)),
        Constant("POINT_NAMES", tuple_code([repr(pt.name) for pt in points], 4)),
        Constant("POINT_BODY", tuple_code([repr(pt.body) for pt in points], 4)),
        Constant("ELEMENT_NAMES", tuple_code([repr(e.name) for e in topo.elements], 4)),
        Constant("ELEMENT_POINTS", tuple_code([repr((e.a, e.b)) for e in topo.elements], 4),
                 "(a, b) of every element, 'ground' for the ground"),
        Constant("ELEMENT_AXES", tuple_code([repr(axes(e)) for e in topo.elements], 4),
                 "own axes with stiffness or damping"),
        Constant("INPUT_AT", tuple_code([repr((ld.kind, at(ld, "a"), at(ld, "b"), at(ld, "dof"),
                                           at(ld, "body"))) for ld in inputs], 4),
                 "(kind, point a, point b, dof, body) of every input"),
        Constant("OUTPUT_POINTS", tuple_code([repr(tuple(u)) for u in used], 4),
                 "points every output reads"),
        Constant("NGEOMETRY", repr(3 * len(points) + 9 * len(topo.elements) + 3 * len(inputs)),
                 "geometry(p, g): offsets (NPOINT, 3), axes (NELEMENT, 3, 3), loads (NINPUT, 3)"),
    )
    values = []  # (index in g, expression, label)
    for i, pt in enumerate(points):
        values += [(3 * i + j, x, f"{pt.name}.{'xyz'[j]}") for j, x in enumerate(pt.r)]
    base = 3 * len(points)
    for i, e in enumerate(topo.elements):
        R = e.R if e.R is not None else sp.eye(3)
        values += [(base + 9 * i + 3 * r + j, R[r, j], f"{e.name} axes[{r}, {j}]")
                   for r in range(3) for j in range(3)]
    base += 9 * len(topo.elements)
    for i, ld in enumerate(inputs):
        values += [(base + 3 * i + j, x, f"{ld.name} direction[{j}]")
                   for j, x in enumerate(ld.vector or (0, 0, 0))]
    values = [(idx, sp.sympify(x), label) for idx, x, label in values]
    values = [v for v in values if v[1] != 0]  # g[:] = 0.0 has written the zeros
    outs = [Line(f"g[{idx}]", code(x), label) for idx, x, label in values]
    fn = Function(
        "geometry", ("p", "g"),
        "Fill g with the point offsets from their bodies' centres of gravity, the element "
        "axes and the load directions (for sketches).",
        (P_DOC,
         ("g", "(NGEOMETRY,) float64, filled: POINT_NAMES offsets [m], ELEMENT_NAMES axes "
               "(rows x, y, z), INPUT_NAMES directions (0 for a generalised force)")),
        inputs=parameter_inputs(model, [x for _, x, _ in values]),
        outputs=(Line("g[:]", "0.0", "structural zeros"), *outs))
    return Section("geometry for sketches (plots.topology_sketch)", consts), fn


def element_rates_kernel(model: SymbolicModel) -> Function:
    """Every element's local stiffness and damping (its own axes) as a function of p: what
    an element's dynamic stiffness k + i omega c is made of, which the assembled K and C
    cannot give back (springs between the same two bodies share their matrices).

    Parameters
    ----------
    model : SymbolicModel
        The derived model.

    Returns
    -------
    Function
        ``element_rates(p, r)``: r (18 NELEMENT,) row-major, per element its stiffness
        (3, 3) [N/m] then its damping (3, 3) [N s/m].
    """
    values = []  # (index in r, expression, label)
    for i, e in enumerate(model.topology.elements):
        for m, (mat, what) in enumerate(((e.k, "k"), (e.c, "c"))):
            values += [(18 * i + 9 * m + 3 * r + j, sp.sympify(mat[r, j]),
                        f"{e.name} {what}[{r}, {j}]") for r in range(3) for j in range(3)]
    values = [v for v in values if v[1] != 0]  # r[:] = 0.0 has written the zeros
    outs = [Line(f"r[{idx}]", code(x), label) for idx, x, label in values]
    return Function(
        "element_rates", ("p", "r"),
        "Fill r with every element's stiffness and damping matrices in its own axes.",
        (P_DOC,
         ("r", "(18 len(ELEMENT_NAMES),) float64, filled: per element of ELEMENT_NAMES its "
               "stiffness (3, 3) [N/m] then its damping (3, 3) [N s/m], rows and columns its "
               "own x, y, z axes, row-major")),
        inputs=parameter_inputs(model, [x for _, x, _ in values]),
        outputs=(Line("r[:]", "0.0", "structural zeros"), *outs))
