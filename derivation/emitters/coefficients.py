"""The coefficient kernels: c = (M, C, K, B, L, Q, T, Pi) of a parameter vector p, and
its derivative dc/dp (symbolic, derivation/sensitivity.py), each also for the M, C, K blocks
alone (the dynamics).
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import sympy as sp

from ..model import SymbolicModel
from ..sensitivity import split_repeated_segments
from ..spec import Function, Line, code
from .layout import Layout
from .lines import P_DOC, common_subexpressions, one_line_per_value, straight_line

#: generated helpers filling the M, C and K blocks (the dynamics): a topology with a ``base``
#: imports them from the base's module when their derived code is identical
DYNAMICS_FUNCTIONS = ("coefficients_mck", "coefficient_jacobian_mck")


def coefficient_functions(model: SymbolicModel, layout: Layout) -> tuple[Function, Function]:
    """``coefficients_mck`` (the M, C and K blocks) and ``coefficients`` (all of c): one line
    per distinct value, an entry above the diagonal of a symmetric block with its mirror.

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
    out = []
    cse = common_subexpressions([e for _, e, _ in layout.entries])
    labels = {idx: label for idx, _, label in layout.entries}
    for name, dyn in (("coefficients_mck", True), ("coefficients", False)):
        keep = [layout.dynamic(idx) == dyn and not layout.mirrored(idx)
                for idx, _, _ in layout.entries]
        inputs, terms, kept = straight_line(model, cse, keep)
        entries = []
        for (idx, _, label), e in zip([en for en, k in zip(layout.entries, keep, strict=True)
                                       if k], kept, strict=True):
            mirror = layout.mirror(idx)
            entries.append((idx, [f"c[{idx}]"], e, [label]) if mirror is None else
                           (idx, [f"c[{idx}]", f"c[{mirror}]"], e, [label, labels[mirror]]))
        lines = tuple(line for _, line in one_line_per_value(entries, layout.block))
        if not dyn:
            lines = (Line("c[:]", "0.0", "structural zeros"),
                     Line("", "coefficients_mck(p, c)", "M, C, K")) + lines
        out.append(Function(
            name, ("p", "c"),
            "Fill the M, C and K blocks of c for the parameter vector p." if dyn else
            "Fill c with M, C, K, B, L, Q, T and Pi for the parameter vector p.",
            (P_DOC,
             ("c", "(NCOEF,) float64, filled: blocks at OFF_M, ..., OFF_B; one output line per "
                   "distinct value, naming the matrix entries it fills (an entry of a symmetric "
                   "block with its mirror)")),
            inputs=inputs, intermediates=terms, outputs=lines))
    return tuple(out)


@dataclass(frozen=True)
class _Outer:
    """``dc[row, block] +=`` the upper triangle of u u^T (``u == v``) or of u v^T + v u^T, on
    the DOFs ``cols``: one helper call."""

    row: int
    start: int  # OFF_C or OFF_K
    cols: tuple  # ascending
    u: tuple  # SymPy expressions, one per column
    v: tuple
    comment: str

    def line(self, n: int) -> Line:
        def literal(items):  # one line; floats throughout (a homogeneous tuple)
            items = [repr(float(x)) if x.is_Rational else code(x) for x in items]
            return "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"

        cols = "(" + ", ".join(map(str, self.cols)) + ("," if len(self.cols) == 1 else "") + ")"
        args = literal(self.u) if self.u == self.v else f"{literal(self.u)}, {literal(self.v)}"
        name = "add_square_upper" if self.u == self.v else "add_sym_outer_upper"
        return Line("", f"{name}(dc, {self.row}, {self.start}, {n}, {cols}, {args})",
                    self.comment)


def _outer_segments(model: SymbolicModel, layout: Layout, explicit) -> dict:
    """{(param index, block start): [_Outer, ...]} for the explicit C and K segments of dc/dp
    written as sums of outer products of the elements' deflection maps, checked against the
    derived entries.

    K = sum D^T R^T k R D over the elements (derivation/model.py); with k diagonal and
    w_x = (R D)[x, :] the deflection along the element's axis x per unit DOF,
    K = sum k_x w_x w_x^T.  So dK/dp is sum w_x w_x^T over the (element, axis) pairs whose
    stiffness is p (p entering no geometry), and sum k_x (w_x' w_x^T + w_x w_x'^T), with
    w_x' = dw_x/dp, for a position p (entering no k); the same for C with the dampings.
    That is the assembly itself, so the values are the derived ones (the same polynomials,
    factored, summed in another order: tests/derivation/ compares them with the
    lambdified derivatives); a segment is taken when the products fill exactly its non-zero
    upper-triangle entries (those not zero at a seeded random point), otherwise its entries
    stay explicit.
    """
    n, off, terms = model.n, layout.off, model.element_terms
    segments: dict = {}
    for pi, ci, e in explicit:
        for key in ("C", "K"):
            if off[key] <= ci < off[key] + n * n and not layout.mirrored(ci):
                segments.setdefault((pi, key), []).append((ci, e))
    rng = random.Random(0)
    point = {s: sp.Float(rng.uniform(0.5, 1.5)) for s in model.params}
    names = list(model.topology.parameters)
    out = {}
    for (pi, key), seg in segments.items():
        sym, outers = model.params[pi], []
        for t in terms:
            local = t.k if key == "K" else t.c
            R = t.R if t.R is not None else sp.eye(3)
            in_local = sym in local.free_symbols
            in_geometry = sym in t.D.free_symbols | R.free_symbols
            if not (in_local or in_geometry):
                continue
            if (in_local and in_geometry) or any(local[i, j] != 0 for i in range(3)
                                                 for j in range(3) if i != j):
                outers = None
                break
            for x in range(3):
                w = [sp.expand(sum((R[x, m] * t.D[m, c] for m in range(3)), sp.S.Zero))
                     for c in range(len(t.cols))]
                if in_local:
                    if local[x, x].diff(sym) == 0:
                        continue
                    if local[x, x].diff(sym) != 1:
                        outers = None
                        break
                    keep = [c for c, v in enumerate(w) if v != 0]
                    u = v = tuple(w[c] for c in keep)
                    what = (f"d {key} / d {names[pi]} += w w^T, w the deflection of {t.name} "
                            f"along its {'xyz'[x]} axis per unit DOF")
                else:
                    dw = [sp.expand(v.diff(sym)) for v in w]
                    if local[x, x] == 0 or all(v == 0 for v in dw):
                        continue
                    keep = [c for c in range(len(w)) if w[c] != 0 or dw[c] != 0]
                    u = tuple(sp.expand(local[x, x] * dw[c]) for c in keep)
                    v = tuple(w[c] for c in keep)
                    what = (f"d {key} / d {names[pi]} += k (w' w^T + w w'^T), w the deflection "
                            f"of {t.name} along its {'xyz'[x]} axis per unit DOF, w' = d w / "
                            f"d {names[pi]}, k its {'stiffness' if key == 'K' else 'damping'}")
                outers.append(_Outer(pi, off[key], tuple(t.cols[c] for c in keep), u, v, what))
            if outers is None:
                break
        if not outers:
            continue
        # the entries the products fill, at the random point: those not zero there must be
        # exactly the derived segment's (a product that vanishes identically adds exact zeros)
        filled: dict = {}
        for o in outers:
            u = [float(x.xreplace(point)) for x in o.u]
            v = u if o.u == o.v else [float(x.xreplace(point)) for x in o.v]
            for a, ca in enumerate(o.cols):
                for b in range(a, len(o.cols)):
                    ci = off[key] + ca * n + o.cols[b]
                    val = u[a] * v[b] if o.u == o.v else u[a] * v[b] + v[a] * u[b]
                    filled[ci] = filled.get(ci, 0.0) + val
        scale = max(map(abs, filled.values()), default=0.0)
        if {ci for ci, val in filled.items() if abs(val) > 1e-12 * scale} == {ci for ci, _ in seg}:
            out[pi, off[key]] = outers
    return out


def jacobian_functions(model: SymbolicModel, layout: Layout, entries
                       ) -> tuple[Function, Function]:
    """dc/dp of :func:`coefficient_functions`, differentiated symbolically
    (derivation/sensitivity.py).

    The distinct segments computed (one line per distinct value), the repeated ones copied
    by slices, the columns below the diagonals of symmetric blocks mirrored (those some
    derivative fills).  ``coefficient_jacobian_mck`` fills the columns of M, C and K,
    ``coefficient_jacobian`` all of dc.

    Parameters
    ----------
    model : SymbolicModel
        The derived model.
    layout : Layout
        The layout of c.
    entries : list of (param index, c index, expression)
        The non-zero derivatives (``coefficient_sensitivities``).

    Returns
    -------
    tuple of Function
    """
    labels = {idx: label for idx, _, label in layout.entries}
    names = list(model.topology.parameters)
    out = []
    cse = common_subexpressions([e for _, _, e in entries])
    for name, dyn in (("coefficient_jacobian_mck", True), ("coefficient_jacobian", False)):
        explicit, copies = split_repeated_segments(
            [en for en in entries if layout.dynamic(en[1]) == dyn], layout.blocks)
        outer = _outer_segments(model, layout, explicit) if dyn else {}
        n, starts = model.n, sorted({start for _, start in outer})

        def segment(ci, n=n, starts=starts):
            return next((s for s in starts if s <= ci < s + n * n), None)

        keep = {(pi, ci) for pi, ci, _ in explicit if not layout.mirrored(ci)
                and (pi, segment(ci)) not in outer}
        inputs, terms, kept = straight_line(model, cse, [en[:2] in keep for en in entries],
                                             [v for os in outer.values() for o in os
                                              for v in o.u + o.v])
        # M, C, K row by row (a row's helper calls where its entries stood); the other
        # blocks column by column of dc, in the layout of c (B, the inputs', last)
        order = (lambda key: key) if dyn else (lambda key: key[1::-1])
        computed = sorted(zip([en[:2] for en in entries if en[:2] in keep], kept, strict=True),
                          key=lambda item: order(item[0]))
        placed = [(order(computed[pos][0]), line) for pos, line in one_line_per_value(
            [(ci, [f"dc[{pi}, {ci}]"], e, [f"d {labels[ci]} / d {names[pi]}"])
             for (pi, ci), e in computed], layout.block)]
        placed += [((o.row, o.start, i), o.line(n)) for os in outer.values()
                   for i, o in enumerate(os)]  # a segment's calls where its entries stood
        lines = tuple(line for _, line in sorted(placed, key=lambda item: item[0]))
        filled = {ci for _, ci, _ in entries if layout.dynamic(ci) == dyn}
        lines += layout.mirror_columns(dyn, filled) + tuple(
            Line(f"dc[{cp.row}, {cp.start}:{cp.stop}]",
                 f"dc[{cp.src_row}, {cp.src_start}:{cp.src_start + cp.stop - cp.start}]",
                 f"d {labels[cp.start]}..{labels[cp.stop - 1]} / d {names[cp.row]} = "
                 f"d {labels[cp.src_start]}..{labels[cp.src_start + cp.stop - cp.start - 1]}"
                 f" / d {names[cp.src_row]}")
            for cp in copies)
        if not dyn:
            lines = (Line("dc[:, :]", "0.0", "structural zeros"),
                     Line("", "coefficient_jacobian_mck(p, dc)", "columns of M, C, K")) + lines
        out.append(Function(
            name, ("p", "dc"),
            "Fill the M, C and K columns of dc = dc/dp, dc zeroed by the caller (see "
            "`coefficient_jacobian`)." if dyn
            else "Fill dc with dc/dp, the derivative of the coefficient vector of "
                 "`coefficients`.",
            (P_DOC,
             ("dc", "(NPARAM, NCOEF) float64, filled: row i is dc/dp[i] (dM/dp_i, dC/dp_i, "
                    "dK/dp_i, dB/dp_i, ...); one output line per distinct value, naming the "
                    "entries it fills; a slice the entries it mirrors or repeats "
                    "(derivation/sensitivity.py)")),
            inputs=inputs, intermediates=terms, outputs=lines))
    return tuple(out)
