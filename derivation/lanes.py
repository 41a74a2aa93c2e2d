"""Straight-line symmetric elimination of kappa(omega) for one frequency, in real arithmetic.

The frequency sweep (``solve_sym_block`` in ``src/activemount/_kernels/frequency.py``) runs
the generated body for a block of frequencies in one loop over the lane t; every value of it
is a real scalar (real and imaginary parts apart), the body has no branch and no call, so
LLVM vectorises the loop over t (the lanes are the frequencies) with the whole elimination in
vector registers.

This module works on the structural non-zero pattern only (which entries of K, M, C, B are
symbolically zero, with the fill-in of the elimination), and returns the lines as
``(target, expression, comment)`` triples; :mod:`.emitters.frequency` wraps them into
functions.  Every value is assigned once: an entry of kappa (or of b) is written when its row
becomes the pivot row, as one expression holding all its updates, so an entry costs one line
for its real and one for its imaginary part, however many pivots update it.  A reciprocal or
product whose operands have both parts is one line, a call of a helper of
``activemount._kernels.helpers`` (``cinv``, ``cmul``: inlined, the same real operations); with
a structurally zero part it is written out in real arithmetic, its zero terms dropped.

Algorithm (the same as the runtime's former loop version): kappa = K - w^2 M + i w C is
complex symmetric, so Gaussian elimination without pivoting works on its upper triangle only.
For pivot k, d_k = 1 / a_kk; for every row i > k with a_ki != 0 the multiplier
l = a_ki d_k updates a_ij -= l a_kj (j >= i) and b_i -= l b_k.  Back substitution gives
x_i = (b_i - sum_j>i a_ij x_j) d_i.  The growth g = max |l|^2 tells the caller when to re-solve
with partial pivoting; g is made nan when the solution is not finite (an exact zero pivot).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

#: frequencies per block of the sweep (its vector lanes): a constant trip count of at least 16
#: (LLVM does not vectorise loops of fewer known iterations that need runtime alias checks),
#: 2 AVX-512 or 4 AVX2 vectors of float64
WBLOCK = 16
#: rows of the block array before the outputs' rows: the frequencies, the growth
BLOCK_HEAD = 2
#: rows of the block array per output: Re y1, Im y1, y0, Re y2, Im y2 (rows BLOCK_HEAD +
#: BLOCK_STRIDE o ... + 4 of output o); a generated module exports both, with WBLOCK
BLOCK_STRIDE = 5
#: the helpers of ``activemount._kernels.helpers`` the emitted lines may call
PAIR_HELPERS = ("cinv", "cmul")


@dataclass
class _C:
    """A complex value as the names of its real and imaginary parts (None: structural 0).

    ``pending`` holds the (re, im) expressions of a value updated but not yet written: the
    updates of an entry accumulate into one expression, written once, when a later step
    first reads the entry (see :func:`solve_lines`).
    """

    re: str | None
    im: str | None
    pending: tuple | None = None

    @property
    def zero(self) -> bool:
        return self.re is None and self.im is None

    @property
    def full(self) -> bool:
        """Both parts structurally non-zero."""
        return self.re is not None and self.im is not None

    @property
    def parts(self) -> str:
        return f"{self.re}, {self.im}"


def _sum(terms) -> str | None:
    """``a * b - c * d`` from [(sign, a, b), ...]; None for no terms."""
    out = ""
    for sign, a, b in terms:
        prod = f"{a} * {b}"
        if not out:
            out = prod if sign > 0 else f"-{prod}"
        else:
            out += f" + {prod}" if sign > 0 else f" - {prod}"
    return out or None


def _product(a: _C, b: _C) -> tuple[str | None, str | None]:
    """Real and imaginary part of a b (expressions, None when structurally zero)."""
    re = [(s, x, y) for s, x, y in ((1, a.re, b.re), (-1, a.im, b.im)) if x and y]
    im = [(1, x, y) for x, y in ((a.re, b.im), (a.im, b.re)) if x and y]
    return _sum(re), _sum(im)


def _minus(acc: str | None, expr: str | None) -> str | None:
    """``acc - (expr)``."""
    if expr is None:
        return acc
    if acc is None:
        return f"-({expr})"
    return f"{acc} - ({expr})"


class Constants:
    """The coefficients the lanes read, named (``K_0_1 = c[73]``): gathered into one tuple by
    ``sweep_constants`` before the loop over the lanes, so the loop body reads no memory but
    the block array (no runtime alias checks for LLVM, the values stay in registers)."""

    def __init__(self):
        self.lines = []  # (name, expr, comment)
        self.names = {}

    def get(self, name: str, expr: str, comment: str = "") -> str:
        if name not in self.names:
            self.names[name] = expr
            self.lines.append((name, expr, comment))
        return name


@dataclass(frozen=True)
class Pattern:
    """One of K, M, C as the solve reads it from the coefficient vector c.

    Attributes
    ----------
    nonzero : callable (i, j) -> bool
        Whether entry [i, j] (i <= j) is structurally non-zero.
    offset : int
        Offset of the dense row-major block in c.
    """

    nonzero: Callable[[int, int], bool]
    offset: int


def solve_lines(n, stiffness: Pattern, mass: Pattern, damping: Pattern, force_rows, consts):
    """Lines of the per-lane solve: inputs, intermediates and the returned tuple.

    Parameters
    ----------
    n : int
        Degrees of freedom.
    stiffness, mass, damping : Pattern
        K, M and C: their structural non-zeros and offsets in the coefficient vector c.
    force_rows : sequence of int
        Rows of b0 = B u that some input loads (FORCE_COLUMNS).
    consts : Constants
        Collects the coefficients read (K_i_j, M_i_j, C_i_j, br_i, bi_i).

    Returns
    -------
    inputs, intermediates : list of (target, expr, comment)
    result : str
        ``(g, xr_0, xi_0, ..., xr_{n-1}, xi_{n-1})``: the growth and the solution.
    x : list of _C
        The solution's pattern (structurally zero DOFs have None parts).
    """
    k_nz, m_nz, c_nz = stiffness.nonzero, mass.nonzero, damping.nonzero
    off_k, off_m, off_c = stiffness.offset, mass.offset, damping.offset
    inputs = [("w2", "w * w", "")]
    a = {}
    for i in range(n):
        for j in range(i, n):
            re = None
            kk = k_nz(i, j) and consts.get(f"K_{i}_{j}", f"c[{off_k + i * n + j}]")
            mm = m_nz(i, j) and consts.get(f"M_{i}_{j}", f"c[{off_m + i * n + j}]")
            if kk and mm:
                re = f"{kk} - w2 * {mm}"
            elif kk:
                re = kk
            elif mm:
                re = f"-w2 * {mm}"
            im = c_nz(i, j) and f"w * {consts.get(f'C_{i}_{j}', f'c[{off_c + i * n + j}]')}"
            if re == kk:  # Re kappa[i, j] is K[i, j] itself
                a[i, j] = _C(kk, f"ai_{i}_{j}" if im else None)
            else:
                a[i, j] = _C(f"ar_{i}_{j}" if re else None, f"ai_{i}_{j}" if im else None)
            if re and re != kk:
                inputs.append((f"ar_{i}_{j}", re, f"Re kappa[{i}, {j}]"))
            if im:
                inputs.append((f"ai_{i}_{j}", im, f"Im kappa[{i}, {j}]"))
    b = {}
    for i in range(n):
        if i in force_rows:
            b[i] = _C(consts.get(f"br_{i}", f"b0[{i}].real", f"Re (B u)[{i}]"),
                      consts.get(f"bi_{i}", f"b0[{i}].imag", f"Im (B u)[{i}]"))
        else:
            b[i] = _C(None, None)
    lines = []
    growth = None

    def update(target: _C, name: str, f: _C, v: _C, comment: str) -> _C:
        """target - f v, pending (written by :func:`ready`) into the variables ``{name}``
        (re) and the imaginary twin; f and v must be ready."""
        pr, pi = _product(f, v)
        re, im = target.pending[:2] if target.pending else (target.re, target.im)
        re, im = _minus(re, pr), _minus(im, pi)
        return _C(name.replace("#", "r") if re else None, name.replace("#", "i") if im else None,
                  (re, im, comment))

    def ready(v: _C) -> _C:
        """``v`` with its pending expressions written: one line for each part."""
        if v.pending is None:
            return v
        re, im, comment = v.pending
        if re:
            lines.append((v.re, re, comment))
        if im:
            lines.append((v.im, im, "" if re else comment))
        return _C(v.re, v.im)

    def product(u: _C, v: _C, name: str, comment: str, into: list | None = None) -> _C:
        """u v into the variables ``{name}`` (re) and the imaginary twin; its lines are
        appended to ``into`` (default: the body)."""
        out = lines if into is None else into
        if u.full and v.full:
            new = _C(name.replace("#", "r"), name.replace("#", "i"))
            out.append((new.parts, f"cmul({u.parts}, {v.parts})", comment))
            return new
        pr, pi = _product(u, v)
        new = _C(name.replace("#", "r") if pr else None, name.replace("#", "i") if pi else None)
        if pr:
            out.append((new.re, pr, comment))
        if pi:
            out.append((new.im, pi, "" if pr else comment))
        return new

    d = {}
    # row by row ("left-looking"): the multipliers of row i are written when row i is formed,
    # not at their pivot, so each is live only while its row is formed (fewer values held
    # across the body, fewer register spills); the operations per entry are unchanged
    deferred = {i: [] for i in range(n)}
    for k in range(n):
        for item in deferred.pop(k):
            if item[0] == "g":  # a multiplier's growth: the first one starts the maximum
                growth = item[1] if growth is None else f"max(g, {item[1]})"
                lines.append(("g", growth, ""))
            else:
                lines.append(item)
        # row k is final: its entries (and b[k]) are written now, each once, with every
        # update of the earlier pivots in one expression (the same operations in the same
        # order as updating in place after each pivot)
        for j in range(k, n):
            a[k, j] = ready(a[k, j])
        p = a[k, k]
        if p.re is None:
            raise ValueError(f"kappa[{k}, {k}] has no real part: M[{k}, {k}] is zero")
        if p.im is None:
            lines.append((f"dr_{k}", f"1.0 / {p.re}", f"1 / pivot {k} (real)"))
            d[k] = _C(f"dr_{k}", None)
        else:
            d[k] = _C(f"dr_{k}", f"di_{k}")
            lines.append((d[k].parts, f"cinv({p.parts})", f"1 / pivot {k}"))
        if not b[k].zero and any(not a[k, i].zero for i in range(k + 1, n)):
            b[k] = ready(b[k])  # read by the rows below
        for i in range(k + 1, n):
            if a[k, i].zero:
                continue
            f = product(a[k, i], d[k], f"l#_{k}_{i}", f"multiplier of row {i} by row {k}",
                        into=deferred[i])
            deferred[i].append(("g", _sum([(1, x, x) for x in (f.re, f.im) if x])))
            for j in range(i, n):
                if not a[k, j].zero:
                    a[i, j] = update(a[i, j], f"a#_{i}_{j}", f, a[k, j], f"kappa[{i}, {j}]")
            if not b[k].zero:
                b[i] = update(b[i], f"b#_{i}", f, b[k], f"b[{i}]")
    x = [None] * n
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            if not a[i, j].zero and not x[j].zero:
                s = update(s, f"s#_{i}", a[i, j], x[j], f"b[{i}] - kappa[{i}, {i + 1}:] x[{i + 1}:]")
        s = ready(s)
        if s.zero:
            x[i] = _C(None, None)
            continue
        x[i] = product(s, d[i], f"x#_{i}", f"x[{i}]")
    if growth is None:
        lines.append(("g", "0.0", "no multipliers"))
    parts = [v for xi in x for v in (xi.re, xi.im) if v]
    if parts:
        # fin - fin is 0 for a finite solution and nan otherwise: a non-finite solution (an
        # exact zero pivot) is flagged like a large multiplier
        lines.append(("fin", " + ".join(parts), "finite unless the elimination broke down"))
        lines.append(("g", "g + (fin - fin)", ""))
    result = ", ".join(["g"] + [v or "0.0" for xi in x for v in (xi.re, xi.im)])
    return inputs, lines, f"({result})", x


def output_lines(x, linear, quadratic, names, consts):
    """Lines of the per-lane output map, the same formulas as ``output_phasors`` in real
    arithmetic: y1 = L x, y0 = 1/2 Re(x^H Q x), y2 = 1/2 x^T Q x for every output.

    Parameters
    ----------
    x : list of _C
        The solution's pattern from :func:`solve_lines`.
    linear : list (one per output) of [(c index, DOF i), ...]
        The non-zero entries of the output's row of L.
    quadratic : list (one per output) of [(c index, DOF i, DOF j), ...]
        The non-zero entries of the output's Q.
    names : list of str
        The outputs' names (comments).
    consts : Constants
        Collects the coefficients read (L_o_i, Q_o_i_j).

    Returns
    -------
    list of (target, expr, comment)
        Writing lane t of the flat block array blk (rows of WBLOCK lanes, at constant
        offsets, so that LLVM sees the rows apart): rows BLOCK_HEAD + 5 o ... + 4 are
        Re y1, Im y1, y0, Re y2, Im y2 of output o.  Rows that are structurally zero
        (y0 and y2 of a linear output) are not written: fewer stores, and LLVM's loop
        vectoriser gives up on loops with very many of them.
    """
    out = []
    for o, (lin, quad) in enumerate(zip(linear, quadratic, strict=True)):
        row = BLOCK_HEAD + BLOCK_STRIDE * o
        exprs = []
        lin = [(consts.get(f"L_{o}_{i}", f"c[{ci}]"), i) for ci, i in lin]
        quad = [(consts.get(f"Q_{o}_{i}_{j}", f"c[{ci}]"), i, j) for ci, i, j in quad]
        for part in ("re", "im"):
            terms = [f"{ci} * {getattr(x[i], part)}" for ci, i in lin
                     if getattr(x[i], part)]
            exprs.append((" + ".join(terms) or "0.0", f"{part} of the fundamental"))
        r0, r2, i2 = [], [], []
        for ci, i, j in quad:
            a, b = x[i], x[j]
            r0.append(_sum([(1, p, q) for p, q in ((a.re, b.re), (a.im, b.im)) if p and q]))
            r2.append(_sum([(s, f"{ci} * {p}", q)
                            for s, p, q in ((1, a.re, b.re), (-1, a.im, b.im)) if p and q]))
            i2.append(_sum([(1, f"{ci} * {p}", q)
                            for p, q in ((a.re, b.im), (a.im, b.re)) if p and q]))
            r0[-1] = r0[-1] and f"{ci} * ({r0[-1]})"
        for terms, what in ((r0, "mean"), (r2, "re of the 2nd harmonic"),
                            (i2, "im of the 2nd harmonic")):
            terms = [f"({e})" if " + " in e or " - " in e else e for e in terms if e]
            exprs.append((f"0.5 * ({' + '.join(terms)})" if terms else "0.0", what))
        assert len(exprs) == BLOCK_STRIDE
        for expr, what in exprs:
            if expr != "0.0":  # structural zeros: the caller zeroes these rows once
                out.append((f"blk[{row * WBLOCK} + t]", expr,
                            f"{names[o]}: {what} (row {row})"))
            row += 1
    return out
