"""Render the topology-dependent Numba kernels of every topology into generated/ with Jinja2.

A generated module holds only what depends on the topology: names and sizes, the coefficient
kernel (M, C, K, B, L, Q, T, Pi), the closed-form solve, the output maps and the unrolled
bodies of the register-resident time stepping.  The loops and solvers around them are general
code in ``src/activemount/_kernels/`` (compiled per topology at run time), so nothing here
renders numerics that do not depend on the topology.

The template input is a typed :class:`KernelSpec`: constants plus straight-line
:class:`Function` s laid out as inputs, intermediate terms and outputs (like SymForce's
``PrintCodeResult``).
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import hashlib
import importlib.util
import json
import keyword
import math
import random
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import jinja2
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from . import lanes
from .closed_form import closed_form
from .model import CLOSED_FORM_MAX_DOF, SymbolicModel, derive
from .sensitivity import coefficient_sensitivities, split_repeated_segments
from .topology import TopologyError, load_topology

ROOT = Path(__file__).resolve().parent.parent
TOPOLOGY_DIR = ROOT / "derivation" / "topologies"
TEMPLATE_DIR = ROOT / "derivation" / "templates"
GENERATED_DIR = ROOT / "generated"
KERNEL_TEMPLATE = "kernels.py.j2"
MACRO_TEMPLATE = "macros.j2"
INDEX_TEMPLATE = "index.py.j2"
#: runtime module of the small helpers generated code calls (imported by name, and part of
#: the derivation hash: a changed helper rewrites the modules that inline it)
RUNTIME_HELPERS = "activemount._kernels.helpers"
HELPER_NAMES = (*lanes.PAIR_HELPERS, "add_square_upper", "add_sym_outer_upper")
RESERVED = {"p", "c", "u", "x", "adj", "omega", "w2", "det", "inv_det", "out", "np", "njit",
            "prange", "complex", "acc", "y0", "y1", "y2", "params", "s", "w", "i", "j", "k",
            *lanes.PAIR_HELPERS, "add_square_upper", "add_sym_outer_upper"}
RESERVED_PATTERN = re.compile(r"^((kap|mnr|cse)_\d.*|b\d+|OFF_.*|N[A-Z]+)$")
#: the header line naming the SymPy version; ignored by the staleness check (see stale_files)
SYMPY_LINE = re.compile(r"^(# Derived with SymPy ).*$", re.MULTILINE)

NUMPY = 'error_model="numpy"'
# the unrolled stepping pieces are inlined into the general loops (numba IR level), so they
# take the caller's floating-point flags: fast in plain stepping, exact in the adaptive loop
INLINE = 'error_model="numpy", inline="always"'
HOLD_NAMES = {"zoh": "zero-order hold", "quadratic": "quadratic hold"}


class _Printer(PythonCodePrinter):
    def _print_ImaginaryUnit(self, expr):
        return "1j"


_PRINTER = _Printer({"fully_qualified_modules": False, "standard": "python3"})


def code(expr) -> str:
    return _PRINTER.doprint(sp.sympify(expr))


def module_name(topology: str) -> str:
    return topology.replace("-", "_")


# --- the typed template input --------------------------------------------------------------------

@dataclass(frozen=True)
class Line:
    """``target = expr  # comment``: one assignment of a generated function (a call when
    ``target`` is empty)."""

    target: str
    expr: str
    comment: str = ""


@dataclass(frozen=True)
class Function:
    """A straight-line generated function.

    Attributes
    ----------
    name, args : the signature; ``arg_docs`` documents every argument in order.
    summary : first docstring line.
    inputs : values read from the arguments (``m_1 = p[0]``).
    intermediates : derived terms (CSE temporaries, memoised minors, ...).
    outputs : the values the function produces; ``comment`` names the entry each one fills
        (every entry, in order, of a chained assignment of one value).
    result : expression returned, if any.
    options : ``numba.njit`` options besides ``cache=True``.
    """

    name: str
    args: tuple[str, ...]
    summary: str
    arg_docs: tuple[tuple[str, str], ...]
    inputs: tuple[Line, ...] = ()
    intermediates: tuple[Line, ...] = ()
    outputs: tuple[Line, ...] = ()
    result: str = ""
    options: str = NUMPY


@dataclass(frozen=True)
class Constant:
    name: str
    value: str  # a Python literal
    comment: str = ""


@dataclass(frozen=True)
class Section:
    """Constants under one comment heading."""

    title: str
    constants: tuple[Constant, ...]


@dataclass(frozen=True)
class KernelSpec:
    """Everything ``kernels.py.j2`` renders for one topology."""

    topology: str
    topology_file: str
    template: str
    docstring: str
    sympy_version: str
    derivation_hash: str
    sections: tuple[Section, ...]
    functions: tuple[Function, ...]
    #: ``base`` topology and the functions imported from its module (derived code identical)
    base: str = ""
    shared: tuple[Function, ...] = ()
    #: names imported from RUNTIME_HELPERS (those ``functions`` call)
    helpers: tuple[str, ...] = ()

    @property
    def base_module(self) -> str:
        return module_name(self.base)

    @property
    def helper_module(self) -> str:
        return RUNTIME_HELPERS

    @property
    def shared_names(self) -> str:
        """The names imported from the base module, as a (wrapped) parenthesised list."""
        return _tuple([f.name for f in self.shared], indent=4)


def _comment(text: str) -> str:
    """Text safe inside a ``#`` comment (no line breaks, printable ASCII)."""
    return str(text).encode("unicode_escape").decode("ascii")


def _docstring(text: str) -> str:
    """Text safe inside a triple-quoted docstring."""
    return str(text).replace("\\", "\\\\").replace('"', '\\"')


def _wrap(items, indent: int, width: int = 100) -> str:
    """``a, b, c`` broken into lines of at most ``width`` columns, continuation at ``indent``."""
    lines, cur = [], ""
    for it in items:
        piece = f"{it},"
        if cur and len(cur) + 1 + len(piece) + indent > width:
            lines.append(cur)
            cur = piece
        else:
            cur = f"{cur} {piece}" if cur else piece
    lines.append(cur)
    return ("\n" + " " * indent).join(lines)


def _tuple(items, indent: int = 8) -> str:
    """A parenthesised tuple of ``items``, one wrapped block at ``indent`` between the brackets
    (a literal, or an unpacking target; ``indent`` 8 in a function body)."""
    items = list(items)
    line = "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"
    if indent - 4 + len(line) <= 72:
        return line
    return "(\n" + " " * indent + _wrap(items, indent) + "\n" + " " * (indent - 4) + ")"


# --- building the spec ---------------------------------------------------------------------------

def _check_names(model: SymbolicModel) -> None:
    topo = model.topology
    for name in list(topo.parameters) + list(topo.dofs):
        if (not name.isidentifier() or keyword.iskeyword(name) or name in RESERVED
                or RESERVED_PATTERN.match(name)):
            raise TopologyError(f"{topo.path.name}: name {name!r} is reserved or not an "
                                f"identifier in generated code; rename it")


@dataclass(frozen=True)
class _Layout:
    """Offsets of the blocks of the coefficient vector and a label for every entry."""

    off: dict
    entries: list  # (index in c, sympy expression, label like "K[1, 2]")
    #: (start, name, matrix) of the (NDOF, NDOF) blocks that are symmetric: M, C, K, Q[o]
    symmetric: tuple = ()
    n: int = 0

    def mirrored(self, idx: int) -> bool:
        """Whether c[idx] lies below the diagonal of a symmetric block (it equals its mirror)."""
        n = self.n
        return any(0 <= idx - start < n * n and (idx - start) // n > (idx - start) % n
                   for start, _, _ in self.symmetric)

    def mirror(self, idx: int) -> int | None:
        """The index of c[idx]'s mirror below the diagonal when c[idx] lies above the diagonal
        of a symmetric block, else None."""
        n = self.n
        for start, _, _ in self.symmetric:
            k = idx - start
            if 0 <= k < n * n and k // n < k % n:
                return start + (k % n) * n + k // n
        return None

    def mirror_columns(self, dynamics: bool, columns) -> tuple[Line, ...]:
        """``dc[:, lower column i] = dc[:, upper row i]`` for every symmetric block of M, C, K
        (``dynamics``) or of Q: the columns of dc/dp below the diagonal filled from those
        above it, for all parameters at once (the rows filled by the outer-product helpers
        hold only the upper triangle); only the ``columns`` that some derivative fills."""
        n, out = self.n, []
        for start, name, mat in self.symmetric:
            if self.dynamic(start) != dynamics:
                continue
            for i in range(n - 1):
                rows = [r for r in range(i + 1, n)
                        if mat[r, i] != 0 and start + i * n + r in columns]
                if not rows:
                    continue
                a, b = rows[0], rows[-1] + 1
                if b == a + 1:  # one entry: the mirror of K[i, a]
                    out.append(Line(f"dc[:, {start + a * n + i}]", f"dc[:, {start + i * n + a}]",
                                    f"{name}[{a}, {i}]"))
                    continue
                out.append(Line(f"dc[:, {start + a * n + i}:{start + (b - 1) * n + i + 1}:{n}]",
                                f"dc[:, {start + i * n + a}:{start + i * n + b}]",
                                f"{name}[{a}:{b}, {i}] = {name}[{i}, {a}:{b}] (symmetric)"))
        return tuple(out)

    def dynamic(self, idx: int) -> bool:
        """Whether c[idx] lies in M, C or K (the dynamics, ``coefficients_mck``)."""
        return any(0 <= idx - self.off[key] < self.n * self.n for key in ("M", "C", "K"))

    def block(self, idx: int) -> int:
        """The start of the block (BLOCK_ORDER) that c[idx] lies in."""
        return max(start for start, _ in self.blocks if start <= idx)

    @property
    def blocks(self) -> list[tuple[int, int]]:
        """(start, size) of the blocks in BLOCK_ORDER (Q: all outputs)."""
        keys = (*BLOCK_ORDER, "end")
        return [(self.off[a], self.off[b] - self.off[a]) for a, b in zip(keys, keys[1:],
                                                                          strict=False)]


#: the blocks of c in the order they are laid out: those sized by the DOFs and outputs
#: first, B (NDOF, NINPUT) last, so the offsets every kernel but ``coefficients`` and the
#: force vector reads do not depend on the number of inputs (a topology that adds an input
#: to its ``base`` keeps the base's output maps and sweep kernels, imported)
BLOCK_ORDER = ("M", "C", "K", "L", "Q", "T", "Pi", "B")


def _layout(model: SymbolicModel) -> _Layout:
    n = model.n
    T = model.T if model.T is not None else sp.eye(n)
    Pi = model.Pi if model.Pi is not None else sp.eye(n)
    Q = sp.Matrix.vstack(*model.Q) if model.Q else sp.zeros(0, n)  # Q[o] rows o n ... o n + n
    mats = {"M": model.M, "C": model.C, "K": model.K, "B": model.B, "L": model.L, "Q": Q,
            "T": T, "Pi": Pi}
    off, pos = {}, 0
    for key in BLOCK_ORDER:
        off[key] = pos
        pos += mats[key].shape[0] * mats[key].shape[1]
    off["end"] = pos
    entries = []  # in derivation order M, C, K, B, L, Q, T, Pi (that of the CSE over c)
    for key in ("M", "C", "K", "B", "L", "Q", "T", "Pi"):
        mat, cols = mats[key], mats[key].shape[1]
        entries += [(off[key] + i * cols + j, mat[i, j],
                     f"Q[{i // n}][{i % n}, {j}]" if key == "Q" else f"{key}[{i}, {j}]")
                    for i in range(mat.shape[0]) for j in range(cols) if mat[i, j] != 0]
    symmetric = [(off[key], key, mat) for key, mat in (("M", model.M), ("C", model.C),
                                                       ("K", model.K)) if mat == mat.T]
    symmetric += [(off["Q"] + o * n * n, f"Q[{o}]", Qo) for o, Qo in enumerate(model.Q)
                  if Qo == Qo.T]
    return _Layout(off, entries, tuple(symmetric), n)


def force_columns(model: SymbolicModel) -> list[int]:
    """CG equations some input loads (the columns of the compliance matrix), ascending."""
    return sorted({i for i in range(model.n) for k in range(model.B.shape[1])
                   if model.B[i, k] != 0})


def _sections(model: SymbolicModel, layout: _Layout, columns, nnz: int) -> tuple[Section, ...]:
    topo = model.topology
    names = list(topo.parameters)
    defaults = getattr(topo, "defaults", {}) or {}
    default_values = tuple(float(defaults[p]) if p in defaults else math.nan for p in names)
    n_in = model.B.shape[1]
    off = layout.off
    quadratic = tuple(any(x != 0 for x in Q) for Q in model.Q)
    for number, (target, _, _) in enumerate(topo.cases, 1):
        if quadratic[model.output_names.index(target)]:
            raise TopologyError(f"{topo.path.name}: cases[{number - 1}].target: {target} is "
                                f"quadratic in the motion, so no force at the fundamental "
                                f"zeroes it; choose a linear output")

    def lit(v) -> str:
        if isinstance(v, tuple):
            return _tuple(["nan" if isinstance(x, float) and math.isnan(x) else repr(x)
                           for x in v], indent=4) if v else "()"
        return repr(v)

    def const(name, value, comment=""):
        return Constant(name, lit(value), _comment(comment))

    return (
        Section("identity", (const("TOPOLOGY", topo.name), const("DESCRIPTION", topo.description),
                             const("DERIVATION_HASH", ""))),
        Section("parameters p, in this order (SI); defaults from the topology file, nan where "
                "it gives none", (
                    const("PARAM_NAMES", tuple(names)),
                    const("PARAM_KINDS", tuple(topo.parameters.values())),
                    const("PARAM_DEFAULTS", default_values))),
        Section("coordinates, inputs u (excitations, then actuators) and named outputs y", (
            const("DOF_NAMES", tuple(topo.dofs)),
            const("INPUT_NAMES", tuple(ld.name for ld in topo.inputs)),
            const("INPUT_KINDS", tuple(["excitation"] * len(topo.excitations)
                                       + ["actuator"] * len(topo.actuators))),
            const("OUTPUT_NAMES", tuple(model.output_names)),
            const("OUTPUT_IS_QUADRATIC", quadratic),
            const("OUTPUT_LABELS", tuple(topo.labels.get(o, o) for o in model.output_names),
                  "display label of every output ([labels], else its name)"),
            const("INPUT_LABELS", tuple(topo.labels.get(ld.name, ld.name) for ld in topo.inputs),
                  "display label of every input ([labels], else its name)"),
            const("CASES", tuple(topo.cases),
                  "[[cases]]: (target, actuator or '' for the run's, label), case 1..N"),
            const("TRANSMISSIBILITY_PAIRS", tuple(topo.transmissibility),
                  "[[transmissibility]]: (source, receiver) outputs"),
            const("MOUNT_NAMES", tuple(model.mount_names) if model.mount_names
                  else tuple(topo.dofs)),
            const("DOF_BODY", tuple(model.dof_body), "body of every DOF"),
            const("DOF_AXIS", tuple(model.dof_axis), "axis of every DOF (rotations about x, y, z)"),
            const("FORCE_COLUMNS", tuple(columns),
                  "CG equations (columns of the compliance matrix) that some input loads"),
            const("HAS_CLOSED_FORM", model.closed_form_feasible,
                  f"closed forms rendered (NDOF <= {CLOSED_FORM_MAX_DOF}); else the runtime "
                  f"eliminates numerically"))),
        Section("sizes", (
            const("NPARAM", len(names)), const("NDOF", model.n), const("NINPUT", n_in),
            const("NOUTPUT", len(model.output_names)), const("NCOLUMN", len(columns)),
            const("NSTATE", 2 * model.n, "x = [q, q_dot]"),
            const("SENSITIVITY_NNZ", nnz, "non-zero entries of dc/dp (coefficient_jacobian)"))),
        Section("layout of the coefficient vector c (dense row-major blocks)", (
            *(const(f"OFF_{key.upper()}", off[key], "Q[o] is (NDOF, NDOF)" if key == "Q" else
                    "last: no other offset depends on NINPUT" if key == "B" else "")
              for key in BLOCK_ORDER), const("NCOEF", off["end"]))),
    )


def _parameter_inputs(model: SymbolicModel, exprs) -> tuple[Line, ...]:
    """The parameters a kernel reads, unpacked from p under their names: one line for every
    run of consecutive parameters (PARAM_NAMES order) that ``exprs`` use."""
    used = set().union(*(sp.sympify(e).free_symbols for e in exprs))
    names = list(model.topology.parameters)
    idx = [i for i, sym in enumerate(model.params) if sym in used]
    runs: list[list[int]] = []
    for i in idx:
        if runs and runs[-1][-1] == i - 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    return tuple(Line(names[r[0]], f"p[{r[0]}]") if len(r) == 1 else
                 Line(_tuple(names[r[0]:r[-1] + 1]), f"p[{r[0]}:{r[-1] + 1}]") for r in runs)


_P_DOC = ("p", "(NPARAM,) float64, SI: the parameters in PARAM_NAMES order (PARAM_KINDS gives "
               "their kinds); those this kernel uses are read under their names below")


def _needed(repl, exprs) -> list:
    """The CSE terms ``repl`` (in order) that ``exprs`` depend on, directly or through others."""
    need = set().union(*(e.free_symbols for e in exprs))
    out = []
    for sym, val in reversed(repl):
        if sym in need:
            need |= val.free_symbols
            out.append((sym, val))
    return out[::-1]


def _straight_line(model, cse, keep, extra=()) -> tuple[tuple[Line, ...], tuple[Line, ...], list]:
    """Inputs, CSE terms and reduced expressions of the entries where ``keep``.

    ``cse`` is ``sympy.cse`` over all entries of c (or dc/dp), so every kernel evaluates an
    entry with the same floating-point operations; each emits only the terms its kept
    entries need.  The inputs cover ``extra`` expressions too (printed by the caller).
    """
    repl, reduced = cse
    kept = [e for e, k in zip(reduced, keep, strict=True) if k]
    repl = _needed(repl, kept)
    return (_parameter_inputs(model, [v for _, v in repl] + kept + list(extra)),
            tuple(Line(str(s), code(v)) for s, v in repl), kept)


def _cse(exprs):
    """``sympy.cse(exprs, optimizations="basic")`` with the per-expression pre- and
    post-processing done once per distinct expression (c and dc/dp repeat many: mirrored and
    copied entries); the same steps in the same order, hence the same result."""
    try:
        from sympy.simplify.cse_main import (
            basic_optimizations,
            opt_cse,
            postprocess_for_cse,
            preprocess_for_cse,
            tree_cse,
        )
    except ImportError:  # another SymPy layout: the plain call
        return sp.cse(exprs, symbols=sp.numbered_symbols("cse_"), optimizations="basic")

    def memo(fn):
        done: dict = {}
        return lambda e: done[e] if e in done else done.setdefault(e, fn(e, basic_optimizations))

    pre, post = memo(preprocess_for_cse), memo(postprocess_for_cse)
    reduced = [pre(e) for e in exprs]
    repl, reduced = tree_cse(reduced, sp.numbered_symbols("cse_"), opt_cse(reduced, "canonical"),
                             "canonical", ())
    return [(sym, post(sub)) for sym, sub in repl], [post(e) for e in reduced]


#: generated helpers filling the M, C and K blocks (the dynamics): a topology with a ``base``
#: imports them from the base's module when their derived code is identical
DYNAMICS_FUNCTIONS = ("coefficients_mck", "coefficient_jacobian_mck")


def _one_line_per_value(entries, block) -> list[tuple[int, Line]]:
    """One chained assignment per distinct value of a block: ``c[152] = c[174] = cse_33  #
    C[0, 8], C[2, 6]``.

    ``entries`` are ``(index, targets, value, labels)`` in output order: ``index`` the
    entry's place in c (``block(index)`` its block), ``targets`` its place and, in a
    symmetric block, its mirror.  Entries of one block whose reduced expressions are equal
    (after the CSE these are names and numbers) share the line of the first of them, which
    evaluates the value once and states the equality; the comment names every target, in
    order.  Returns ``(position of the first entry, line)`` in output order.
    """
    groups: dict = {}
    for pos, (index, targets, value, labels) in enumerate(entries):
        group = groups.setdefault((block(index), value), (pos, [], []))
        group[1].extend(targets)
        group[2].extend(labels)
    return [(pos, Line(" = ".join(targets), code(value), ", ".join(labels)))
            for (_, value), (pos, targets, labels) in groups.items()]


def _coefficients(model: SymbolicModel, layout: _Layout) -> tuple[Function, Function]:
    """``coefficients_mck`` (the M, C and K blocks) and ``coefficients`` (all of c): one line
    per distinct value, an entry above the diagonal of a symmetric block with its mirror."""
    out = []
    cse = _cse([e for _, e, _ in layout.entries])
    labels = {idx: label for idx, _, label in layout.entries}
    for name, dyn in (("coefficients_mck", True), ("coefficients", False)):
        keep = [layout.dynamic(idx) == dyn and not layout.mirrored(idx)
                for idx, _, _ in layout.entries]
        inputs, terms, kept = _straight_line(model, cse, keep)
        entries = []
        for (idx, _, label), e in zip([en for en, k in zip(layout.entries, keep, strict=True)
                                       if k], kept, strict=True):
            mirror = layout.mirror(idx)
            entries.append((idx, [f"c[{idx}]"], e, [label]) if mirror is None else
                           (idx, [f"c[{idx}]", f"c[{mirror}]"], e, [label, labels[mirror]]))
        lines = tuple(line for _, line in _one_line_per_value(entries, layout.block))
        if not dyn:
            lines = (Line("c[:]", "0.0", "structural zeros"),
                     Line("", "coefficients_mck(p, c)", "M, C, K")) + lines
        out.append(Function(
            name, ("p", "c"),
            "Fill the M, C and K blocks of c for the parameter vector p." if dyn else
            "Fill c with M, C, K, B, L, Q, T and Pi for the parameter vector p.",
            (_P_DOC,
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


def _outer_segments(model: SymbolicModel, layout: _Layout, explicit) -> dict:
    """{(param index, block start): [_Outer, ...]} for the explicit C and K segments of dc/dp
    written as sums of outer products of the elements' deflection maps, checked against the
    derived entries.

    K = sum D^T R^T k R D over the elements (derivation/model.py); with k diagonal and
    w_x = (R D)[x, :] the deflection along the element's axis x per unit DOF,
    K = sum k_x w_x w_x^T.  So dK/dp is sum w_x w_x^T over the (element, axis) pairs whose
    stiffness is p (p entering no geometry), and sum k_x (w_x' w_x^T + w_x w_x'^T), with
    w_x' = dw_x/dp, for a position p (entering no k); the same for C with the dampings.
    That is the assembly itself, so the values are the derived ones (the same polynomials,
    factored, summed in another order: tests/test_derivation.py compares them with the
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


def _coefficient_jacobian(model: SymbolicModel, layout: _Layout, entries
                          ) -> tuple[Function, Function]:
    """dc/dp of :func:`_coefficients`, differentiated symbolically (derivation/sensitivity.py):
    the distinct segments computed (one line per distinct value), the repeated ones copied
    by slices, the columns below the diagonals of symmetric blocks mirrored (those some
    derivative fills).  ``coefficient_jacobian_mck`` fills the
    columns of M, C and K, ``coefficient_jacobian`` all of dc."""
    labels = {idx: label for idx, _, label in layout.entries}
    names = list(model.topology.parameters)
    out = []
    cse = _cse([e for _, _, e in entries])
    for name, dyn in (("coefficient_jacobian_mck", True), ("coefficient_jacobian", False)):
        explicit, copies = split_repeated_segments(
            [en for en in entries if layout.dynamic(en[1]) == dyn], layout.blocks)
        outer = _outer_segments(model, layout, explicit) if dyn else {}
        n, starts = model.n, sorted({start for _, start in outer})

        def segment(ci, n=n, starts=starts):
            return next((s for s in starts if s <= ci < s + n * n), None)

        keep = {(pi, ci) for pi, ci, _ in explicit if not layout.mirrored(ci)
                and (pi, segment(ci)) not in outer}
        inputs, terms, kept = _straight_line(model, cse, [en[:2] in keep for en in entries],
                                             [v for os in outer.values() for o in os
                                              for v in o.u + o.v])
        # M, C, K row by row (a row's helper calls where its entries stood); the other
        # blocks column by column of dc, in the layout of c (B, the inputs', last)
        order = (lambda key: key) if dyn else (lambda key: key[1::-1])
        computed = sorted(zip([en[:2] for en in entries if en[:2] in keep], kept, strict=True),
                          key=lambda item: order(item[0]))
        placed = [(order(computed[pos][0]), line) for pos, line in _one_line_per_value(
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
            (_P_DOC,
             ("dc", "(NPARAM, NCOEF) float64, filled: row i is dc/dp[i] (dM/dp_i, dC/dp_i, "
                    "dK/dp_i, dB/dp_i, ...); one output line per distinct value, naming the "
                    "entries it fills; a slice the entries it mirrors or repeats "
                    "(derivation/sensitivity.py)")),
            inputs=inputs, intermediates=terms, outputs=lines))
    return tuple(out)


def _geometry(model: SymbolicModel) -> tuple[Section, Function]:
    """Points, elements and loads for drawing (plots.topology_sketch): names as constants,
    the numbers (point offsets, element axes, load directions) as a function of p."""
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
        Constant("BODY_NAMES", _tuple([repr(b.name) for b in topo.bodies], 4)),
        Constant("POINT_NAMES", _tuple([repr(pt.name) for pt in points], 4)),
        Constant("POINT_BODY", _tuple([repr(pt.body) for pt in points], 4)),
        Constant("ELEMENT_NAMES", _tuple([repr(e.name) for e in topo.elements], 4)),
        Constant("ELEMENT_POINTS", _tuple([repr((e.a, e.b)) for e in topo.elements], 4),
                 "(a, b) of every element, 'ground' for the ground"),
        Constant("ELEMENT_AXES", _tuple([repr(axes(e)) for e in topo.elements], 4),
                 "own axes with stiffness or damping"),
        Constant("INPUT_AT", _tuple([repr((ld.kind, at(ld, "a"), at(ld, "b"), at(ld, "dof"),
                                           at(ld, "body"))) for ld in inputs], 4),
                 "(kind, point a, point b, dof, body) of every input"),
        Constant("OUTPUT_POINTS", _tuple([repr(tuple(u)) for u in used], 4),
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
        (_P_DOC,
         ("g", "(NGEOMETRY,) float64, filled: POINT_NAMES offsets [m], ELEMENT_NAMES axes "
               "(rows x, y, z), INPUT_NAMES directions (0 for a generalised force)")),
        inputs=_parameter_inputs(model, [x for _, x, _ in values]),
        outputs=(Line("g[:]", "0.0", "structural zeros"), *outs))
    return Section("geometry for sketches (plots.topology_sketch)", consts), fn


def _closed_forms(model: SymbolicModel, layout: _Layout, cf) -> tuple[Function, Function]:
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
                           _comment(dofs[i])) for i in range(n)))
    return det_adj, solve


def _output_maps(model: SymbolicModel, layout: _Layout) -> tuple[Function, Function]:
    """Output phasors (frequency domain) and instantaneous outputs (time stepping)."""
    n, off = model.n, layout.off
    names = [_comment(o) for o in model.output_names]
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
        inputs=(Line(_tuple([f"q{i}" for i in range(n)]), "q"),),
        outputs=tuple(yr), options=INLINE)
    return phasors, values


_SWEEP_NAME = re.compile(r"(?:([MCKL])_(\d+)_(\d+)|Q_(\d+)_(\d+)_(\d+)|b([ri])_(\d+))")


def _sweep_read(name: str, layout: _Layout) -> str:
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


def _sweep_lanes(model: SymbolicModel, layout: _Layout, columns) -> tuple[Function, ...]:
    """One frequency (lane t of a block) of the frequency sweep in real arithmetic: the
    symmetric elimination of kappa and the output map (see derivation/lanes.py)."""
    n, off = model.n, layout.off

    def nz(mat):
        def test(i, j):
            if (mat[i, j] != 0) != (mat[j, i] != 0):
                raise TopologyError(f"{model.topology.path.name}: M, C and K must be "
                                    f"symmetric (entry [{i}, {j}])")
            return mat[i, j] != 0
        return test

    consts = lanes.Constants()
    inputs, steps, result, x = lanes.solve_lines(n, nz(model.K), nz(model.M), nz(model.C),
                                                 columns, off["K"], off["M"], off["C"], consts)
    linear = [[(off["L"] + o * n + i, i) for i in range(n) if model.L[o, i] != 0]
              for o in range(len(model.Q))]
    quadratic = [[(off["Q"] + o * n * n + i * n + j, i, j) for i in range(n) for j in range(n)
                  if Q[i, j] != 0] for o, Q in enumerate(model.Q)]
    outs = lanes.output_lines(x, linear, quadratic, [_comment(o) for o in model.output_names],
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
        result=_tuple([expr for _, expr, _ in consts.lines]), options=INLINE)
    unpack = Line(_tuple(names), "k")
    k_doc = ("k", "tuple from sweep_constants")
    solve = Function(
        "sweep_solve_lane", ("k", "w"),
        "x = kappa(w)^-1 b0 by symmetric elimination without pivoting, real arithmetic.",
        (k_doc, ("w", "float, rad/s")),
        inputs=(unpack,) + tuple(Line(tg, e, _comment(cm)) for tg, e, cm in inputs),
        intermediates=tuple(Line(tg, e, _comment(cm)) for tg, e, cm in steps),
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
        inputs=(unpack, Line(_tuple(xnames), "x")),
        outputs=tuple(Line(tg, e, _comment(cm)) for tg, e, cm in outs), options=INLINE)
    return constants, solve, lane_outputs


def _blocks(model: SymbolicModel) -> list[Function]:
    """Register-resident stepping in real modal block form: the unrolled, topology-dependent
    pieces (state and coefficients as tuples of scalars)."""
    n, n_in, ns = model.n, model.B.shape[1], 2 * model.n
    a_names = [f"a{b}_{i}{j}" for b in range(n) for i in range(2) for j in range(2)]
    v_names = [f"v{i}_{r}" for i in range(n) for r in range(ns)]
    s_names = [f"s{r}" for r in range(ns)]
    s_doc = ("s", "tuple of NSTATE floats: the modal state s = W^-1 x at step k")
    out = [
        Function("blocks_modes", ("Ab",), "The 2x2 modal blocks as a tuple (a{b}_{ij} = "
                 "Ab[b, i, j]).", (("Ab", "(NDOF, 2, 2) float64"),),
                 result=_tuple([f"Ab[{b}, {i}, {j}]" for b in range(n) for i in range(2)
                                for j in range(2)]), options=INLINE),
        Function("blocks_shapes", ("Vb",), "The mode shapes as a tuple (v{i}_{r} = Vb[i, r]).",
                 (("Vb", "(NDOF, NSTATE) float64, q = Vb s"),),
                 result=_tuple([f"Vb[{i}, {r}]" for i in range(n) for r in range(ns)]),
                 options=INLINE),
        Function("blocks_positions", ("v", "s"),
                 "The displacements q = Vb s as a tuple (those no output reads are dropped by "
                 "the compiler).",
                 (("v", "tuple from blocks_shapes"), s_doc),
                 inputs=(Line(_tuple(v_names), "v"), Line(_tuple(s_names), "s")),
                 intermediates=tuple(Line(f"q{i}", " + ".join(f"v{i}_{r} * s{r}"
                                                              for r in range(ns)))
                                     for i in range(n)),
                 result=_tuple([f"q{i}" for i in range(n)]), options=INLINE),
    ]
    for hold, ntap, stride in (("zoh", 1, 1), ("quadratic", 3, 2)):
        g_names = [f"g{t}_{r}_{m}" for t in range(ntap) for r in range(ns) for m in range(n_in)]
        rows = ", ".join(f"{stride}k + {t}" if stride > 1 else f"k + {t}" for t in range(ntap))
        updates = []
        for b in range(n):
            for i in range(2):
                r = 2 * b + i
                terms = [f"a{b}_{i}{j} * s{2 * b + j}" for j in range(2)]
                terms += [f"g{t}_{r}_{m} * u{t}_{m}" for t in range(ntap) for m in range(n_in)]
                updates.append(Line(f"n{r}", " + ".join(terms), f"s[{r}] at step k + 1"))
        out += [
            Function(f"blocks_taps_{hold}", ("Gb",),
                     f"The {HOLD_NAMES[hold]}'s input taps as a tuple (g{{t}}_{{r}}_{{m}} = "
                     f"Gb[t, r, m]).", (("Gb", f"({ntap}, NSTATE, NINPUT) float64 = W^-1 G"),),
                     result=_tuple([f"Gb[{t}, {r}, {m}]" for t in range(ntap)
                                    for r in range(ns) for m in range(n_in)]), options=INLINE),
            Function(f"blocks_step_{hold}", ("a", "g", "s", "u", "k"),
                     f"The modal state at step k + 1 ({HOLD_NAMES[hold]}: input rows "
                     f"{rows}).",
                     (("a", "tuple from blocks_modes"), ("g", f"tuple from blocks_taps_{hold}"),
                      s_doc, ("u", "(rows, NINPUT) float64 held inputs [N]"),
                      ("k", "int, the step")),
                     inputs=(Line(_tuple(a_names), "a"), Line(_tuple(g_names), "g"),
                             Line(_tuple(s_names), "s"))
                     + tuple(Line(f"u{t}_{m}", f"u[{stride} * k + {t}, {m}]")
                             for t in range(ntap) for m in range(n_in)),
                     outputs=tuple(updates),
                     result=_tuple([f"n{r}" for r in range(ns)]), options=INLINE),
        ]
    return out


def kernel_spec(model: SymbolicModel, base: KernelSpec | None = None) -> KernelSpec:
    """The typed template input for one topology (derivation hash filled in).

    With the spec of the topology's ``base``, every function whose derived code equals the
    base's goes to ``shared`` (imported from the base module) instead of ``functions``.
    """
    topo = model.topology
    _check_names(model)
    layout = _layout(model)
    columns = force_columns(model)
    closed = ()
    if model.closed_form_feasible:  # Laplace expansion grows exponentially with NDOF
        cf = closed_form(model)
        assert cf.columns == columns
        closed = _closed_forms(model, layout, cf)
    phasors, values = _output_maps(model, layout)
    geo_section, geo_fn = _geometry(model)
    sens = coefficient_sensitivities(model, [(idx, e) for idx, e, _ in layout.entries])
    functions = (*_coefficients(model, layout), *_coefficient_jacobian(model, layout, sens),
                 *closed, phasors, values, *_sweep_lanes(model, layout, columns),
                 *_blocks(model), geo_fn)
    spec = KernelSpec(
        topology=topo.name,
        topology_file=(str(topo.path.relative_to(ROOT)) if topo.path.is_relative_to(ROOT)
                       else topo.path.name),
        template=f"derivation/templates/{KERNEL_TEMPLATE}",
        docstring=_docstring(f"Topology-dependent Numba kernels of `{topo.name}`: "
                             f"{topo.description}."),
        sympy_version=sp.__version__, derivation_hash="",
        sections=(*_sections(model, layout, columns, len(sens)), Section(
            "frequency sweep: the block array of sweep_solve_lane / output_phasors_lane, "
            "blk[r WBLOCK + t] is row r of lane t", (
                Constant("WBLOCK", repr(lanes.WBLOCK), "lanes (frequencies) per block"),
                Constant("BLOCK_HEAD", repr(lanes.BLOCK_HEAD),
                         "rows before the outputs': 0 the frequencies, 1 the growth"),
                Constant("BLOCK_STRIDE", repr(lanes.BLOCK_STRIDE),
                         "rows per output o from row BLOCK_HEAD + BLOCK_STRIDE o: Re y1, "
                         "Im y1, y0, Re y2, Im y2"),
                Constant("NBLOCK", repr((lanes.BLOCK_HEAD + lanes.BLOCK_STRIDE
                                         * len(model.output_names)) * lanes.WBLOCK),
                         "length of the block array"))), geo_section),
        functions=functions)
    if base is not None:
        theirs = set(base.functions)
        spec = dataclasses.replace(
            spec, base=base.topology, functions=tuple(f for f in functions if f not in theirs),
            shared=tuple(f for f in functions if f in theirs))
    spec = dataclasses.replace(spec, helpers=_helpers_called(spec.functions))
    h = derivation_hash(spec)
    ident = spec.sections[0]
    sections = (Section(ident.title, ident.constants[:2] + (Constant("DERIVATION_HASH",
                                                                     repr(h)),)),
                *spec.sections[1:])
    return dataclasses.replace(spec, derivation_hash=h, sections=sections)


def _helpers_called(functions) -> tuple[str, ...]:
    """The RUNTIME_HELPERS names that the lines of ``functions`` call, sorted."""
    text = "\n".join(ln.expr for fn in functions
                     for ln in fn.inputs + fn.intermediates + fn.outputs)
    return tuple(sorted(h for h in HELPER_NAMES if re.search(rf"\b{h}\(", text)))


def derivation_hash(spec: KernelSpec) -> str:
    """sha256 over what shapes a generated module: the derived code of ``spec`` and the
    templates.  Not over comments or refactorings of derivation/*.py that change no output,
    nor the SymPy version as such (only the expressions it produced)."""
    sections = tuple(dataclasses.replace(sec, constants=tuple(
        dataclasses.replace(c, value="") if c.name == "DERIVATION_HASH" else c
        for c in sec.constants)) for sec in spec.sections)
    content = dataclasses.asdict(dataclasses.replace(spec, sympy_version="", derivation_hash="",
                                                     sections=sections))
    h = hashlib.sha256(json.dumps(content, sort_keys=True).encode())
    for name in (KERNEL_TEMPLATE, MACRO_TEMPLATE):
        h.update((TEMPLATE_DIR / name).read_bytes())
    if spec.helpers:
        h.update(Path(importlib.util.find_spec(RUNTIME_HELPERS).origin).read_bytes())
    return h.hexdigest()


# --- rendering -----------------------------------------------------------------------------------

def _env() -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)),
                              undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                              autoescape=False, trim_blocks=True, lstrip_blocks=True)


def render_all() -> dict[str, str]:
    """Render every topology under derivation/topologies/: {relative path: text}."""
    env = _env()
    files: dict[str, str] = {}
    entries = []
    topologies = {}
    for path in sorted(TOPOLOGY_DIR.glob("*.toml")):
        topo = load_topology(path)
        topologies[topo.name] = topo
    specs: dict[str, KernelSpec] = {}

    def spec_of(name, chain=()):
        if name not in specs:
            topo = topologies[name]
            if topo.base and (topo.base not in topologies or topo.base in chain):
                raise TopologyError(f"{topo.path.name}: base {topo.base!r} names no other "
                                    f"topology of {TOPOLOGY_DIR.name}/ (or a cycle); fix base")
            base = spec_of(topo.base, (*chain, name)) if topo.base else None
            specs[name] = kernel_spec(derive(topo), base)
        return specs[name]

    for name, topo in topologies.items():
        spec = spec_of(name)
        mod = module_name(topo.name)
        files[f"generated/{mod}.py"] = env.get_template(KERNEL_TEMPLATE).render(spec=spec)
        entries.append((topo.name, mod, spec.derivation_hash, spec.topology_file))
    h = hashlib.sha256("".join(e[2] for e in entries).encode()).hexdigest()
    files["generated/__init__.py"] = env.get_template(INDEX_TEMPLATE).render(
        template=f"derivation/templates/{INDEX_TEMPLATE}", entries=entries, hash=h)
    return files


def render_file(path) -> tuple[str, str]:
    """Derive one topology file (anywhere) and render its module: (topology name, text).

    Raises :class:`TopologyError` (one line naming the file and field) for a bad file.
    """
    topo = load_topology(Path(path))
    spec = kernel_spec(derive(topo))
    return topo.name, _env().get_template(KERNEL_TEMPLATE).render(spec=spec)


def _same_output(old: str, new: str) -> bool:
    """Equal up to the SymPy version recorded in the header."""
    return SYMPY_LINE.sub(r"\1", old) == SYMPY_LINE.sub(r"\1", new)


def stale_files(files: dict[str, str] | None = None) -> dict[str, str]:
    """Files of generated/ that differ from a fresh render: {path: unified diff}.

    A file rendered by another SymPy version with the same output is not stale.
    """
    files = render_all() if files is None else files
    stale = {}
    for rel, text in files.items():
        target = ROOT / rel
        old = target.read_text(encoding="utf-8") if target.exists() else ""
        if not _same_output(old, text):
            stale[rel] = "".join(difflib.unified_diff(old.splitlines(True), text.splitlines(True),
                                                      f"{rel} (on disk)", f"{rel} (fresh)"))
    known = set(files)
    for f in GENERATED_DIR.glob("*.py"):
        rel = f"generated/{f.name}"
        if rel not in known:
            stale[rel] = f"{rel} is not produced by any topology; delete it\n"
    return stale


def render_main(argv) -> int:
    """``python -m derivation render FILE``: the generated module of one topology file on
    standard output (exit 0), or one line on standard error naming the file and field
    (exit 2).  The runtime derives a user's topology file this way, in a child process."""
    ap = argparse.ArgumentParser(prog="python -m derivation render",
                                 description="Derive one topology file and print its module.")
    ap.add_argument("file", help="the topology .toml file")
    args = ap.parse_args(argv)
    try:
        _, text = render_file(args.file)
    except TopologyError as exc:
        print(" ".join(str(exc).split()), file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["render"]:
        return render_main(argv[1:])
    ap = argparse.ArgumentParser(prog="python -m derivation",
                                 description="Derive every topology and render generated/ "
                                             "(`render FILE`: one file's module on stdout).")
    ap.add_argument("--check", action="store_true",
                    help="do not write; exit 1 and print a diff if generated/ is stale")
    args = ap.parse_args(argv)
    try:
        files = render_all()
    except TopologyError as exc:
        print(f"derive: error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        stale = stale_files(files)
        for diff in stale.values():
            sys.stdout.write(diff)
        if stale:
            print(f"generated/ is stale ({', '.join(sorted(stale))}); run `make derive`",
                  file=sys.stderr)
            return 1
        print("generated/ is up to date")
        return 0
    GENERATED_DIR.mkdir(exist_ok=True)
    for rel, text in files.items():
        target = ROOT / rel
        if not target.exists() or not _same_output(target.read_text(encoding="utf-8"), text):
            tmp = target.with_suffix(".tmp")
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(target)
            print(f"wrote {rel}")
    for f in GENERATED_DIR.glob("*.py"):
        if f"generated/{f.name}" not in files:
            f.unlink()
            print(f"removed generated/{f.name}")
    return 0
