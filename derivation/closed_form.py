"""Closed-form compliance entries by memoised Laplace expansion (no symbolic matrix inverse)."""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from .model import SymbolicModel


@dataclass
class ClosedForm:
    """det(kappa) and the adjugate columns needed for the inputs, as a straight-line program.

    kappa(omega) = -omega^2 M + i omega C + K is represented by entry symbols ``kap_i_j``
    (i <= j, symmetric), one per structurally non-zero entry.  Every minor met while expanding
    det(kappa) and the cofactors is a named intermediate, so the program is CSE'd by
    construction: H_ik = adj_ik / det.

    Attributes
    ----------
    kappa : Matrix
        Entry-symbol matrix.
    entries : dict
        ``kap_i_j`` symbol -> (i, j).
    steps : list of (Symbol, Expr)
        Intermediate minors in evaluation order.
    det : Expr
        det(kappa) in terms of ``steps`` symbols and entries.
    adj : dict
        (i, k) -> adjugate entry expression for every needed column k.
    columns : list of int
        CG equations (columns of H) that some input loads.
    """

    kappa: sp.Matrix
    entries: dict
    steps: list = field(default_factory=list)
    det: sp.Expr = sp.S.Zero
    adj: dict = field(default_factory=dict)
    columns: list = field(default_factory=list)

    def expand(self, expr: sp.Expr) -> sp.Expr:
        """Substitute all intermediates back (for display; exponential in size)."""
        for sym, val in reversed(self.steps):
            expr = expr.xreplace({sym: val})
        return expr


def structure(model: SymbolicModel) -> list[tuple[int, int]]:
    n = model.n
    return [(i, j) for i in range(n) for j in range(n)
            if model.M[i, j] != 0 or model.C[i, j] != 0 or model.K[i, j] != 0]


def closed_form(model: SymbolicModel) -> ClosedForm:
    n = model.n
    nz = set(structure(model))
    entries = {}
    kap = sp.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            if (i, j) in nz or (j, i) in nz:
                s = sp.Symbol(f"kap_{i}_{j}")
                entries[s] = (i, j)
                kap[i, j] = kap[j, i] = s
    cf = ClosedForm(kap, entries)
    memo: dict = {}

    def minor(rows: tuple, cols: tuple):
        if not rows:
            return sp.S.One
        key = (rows, cols)
        if key in memo:
            return memo[key]
        r, rest = rows[0], rows[1:]
        terms = []
        for pos, c in enumerate(cols):
            a = kap[r, c]
            if a == 0:
                continue
            sub = minor(rest, cols[:pos] + cols[pos + 1:])
            if sub == 0:
                continue
            terms.append((-1) ** pos * a * sub)
        if not terms:
            val = sp.S.Zero
        elif len(terms) == 1:
            val = terms[0]
        else:
            val = sp.Symbol(f"mnr_{len(cf.steps)}")
            cf.steps.append((val, sp.Add(*terms)))
        memo[key] = val
        return val

    full = tuple(range(n))
    cf.det = minor(full, full)
    cols = sorted({i for i in range(n) for k in range(model.B.shape[1]) if model.B[i, k] != 0})
    cf.columns = cols
    for k in cols:
        for i in range(n):
            # adj_ik = cofactor_ki = (-1)^(k+i) det(kappa without row k and column i)
            rows = tuple(r for r in full if r != k)
            cc = tuple(c for c in full if c != i)
            cf.adj[(i, k)] = (-1) ** (i + k) * minor(rows, cc)
    return cf


def compliance_entry(model: SymbolicModel, cf: ClosedForm, j: int, k: int):
    """Closed-form H'_jk (mount coordinate j, CG equation k) as numerator / denominator.

    Returns
    -------
    (num, den) : tuple of Expr
        In terms of the ``kap_i_j`` symbols and intermediates; substitute
        :func:`kappa_values` and call :meth:`ClosedForm.expand` to see it in parameters.
    """
    T = model.T if model.T is not None else sp.eye(model.n)
    num = sum(T[j, i] * cf.adj[(i, k)] for i in range(model.n) if T[j, i] != 0)
    return sp.sympify(num), cf.det


def kappa_values(model: SymbolicModel, cf: ClosedForm, omega: sp.Symbol) -> dict:
    """``kap_i_j`` -> -omega^2 M_ij + i omega C_ij + K_ij."""
    return {s: -omega**2 * model.M[i, j] + sp.I * omega * model.C[i, j] + model.K[i, j]
            for s, (i, j) in cf.entries.items()}


def transfer_function(model: SymbolicModel, position: str, column: str, omega=None,
                      expand: bool = True):
    """Closed-form H'_jk(omega) = N(omega) / D(omega) in the model's parameters.

    Parameters
    ----------
    model : SymbolicModel
    position : str
        A mount coordinate (``model.mount_names``), e.g. ``"P1"``.
    column : str
        A DOF whose equation the force loads, e.g. ``"eps_1z"`` (the paper's H'_j1),
        ``"theta_1y"`` (H'_j4) or ``"eps_ac1z"`` (H'_j3).
    omega : Symbol, optional
        Frequency symbol [rad/s]; default ``omega`` (positive).
    expand : bool
        Substitute the memoised minors and kappa entries (the full rational function);
        otherwise return it in terms of ``kap_i_j`` symbols.

    Returns
    -------
    (num, den) : tuple of Expr
    """
    omega = omega if omega is not None else sp.Symbol("omega", positive=True)
    names = model.mount_names or [str(q) for q in model.q]
    dofs = [str(q) for q in model.q]
    if position not in names:
        raise KeyError(f"{position!r} is not a mount coordinate; choose from {names}")
    if column not in dofs:
        raise KeyError(f"{column!r} is not a DOF; choose from {dofs}")
    cf = closed_form(model)
    k = dofs.index(column)
    if k not in cf.columns:
        raise KeyError(f"no input loads equation {column!r}; loaded: "
                       f"{[dofs[c] for c in cf.columns]}")
    num, den = compliance_entry(model, cf, names.index(position), k)
    if not expand:
        return num, den
    sub = kappa_values(model, cf, omega)
    return cf.expand(num).xreplace(sub), cf.expand(den).xreplace(sub)
