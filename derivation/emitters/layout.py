"""The layout of the coefficient vector c: its blocks, their offsets, a label per entry.

c holds M, C, K, L, Q, T, Pi, B and the element models' F, H, Y as dense row-major blocks
(:data:`BLOCK_ORDER`); the emitters read and write it through a :class:`Layout`.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..model import SymbolicModel
from ..spec import Line

#: the blocks of c in the order they are laid out: those sized by the DOFs and outputs
#: first, B (NDOF, NINPUT) last, so the offsets every kernel but ``coefficients`` and the
#: force vector reads do not depend on the number of inputs (a topology that adds an input
#: to its ``base`` keeps the base's output maps and sweep kernels, imported)
BLOCK_ORDER = ("M", "C", "K", "L", "Q", "T", "Pi", "B", "F", "H", "Y")


@dataclass(frozen=True)
class Layout:
    """Offsets of the blocks of the coefficient vector and a label for every entry."""

    off: dict
    entries: list  # (index in c, sympy expression, label like "K[1, 2]")
    #: (start, name, matrix) of the (NDOF, NDOF) blocks that are symmetric: M, C, K, Q[o]
    symmetric: tuple = ()
    n: int = 0

    @classmethod
    def of(cls, model: SymbolicModel) -> Layout:
        """The layout of the coefficient vector of ``model`` (blocks in BLOCK_ORDER).

        Parameters
        ----------
        model : SymbolicModel
            The derived model.

        Returns
        -------
        Layout
        """
        n = model.n
        T = model.T if model.T is not None else sp.eye(n)
        Pi = model.Pi if model.Pi is not None else sp.eye(n)
        Q = sp.Matrix.vstack(*model.Q) if model.Q else sp.zeros(0, n)  # Q[o] rows o n ... o n + n
        mats = {"M": model.M, "C": model.C, "K": model.K, "B": model.B, "L": model.L, "Q": Q,
                "T": T, "Pi": Pi, **frequency_blocks(model)}
        off, pos = {}, 0
        for key in BLOCK_ORDER:
            off[key] = pos
            pos += mats[key].shape[0] * mats[key].shape[1]
        off["end"] = pos
        entries = []  # in derivation order M, C, K, B, L, Q, T, Pi (that of the CSE over c)
        for key in ("M", "C", "K", "B", "L", "Q", "T", "Pi", "F", "H", "Y"):
            mat, cols = mats[key], mats[key].shape[1]
            entries += [(off[key] + i * cols + j, mat[i, j],
                         f"Q[{i // n}][{i % n}, {j}]" if key == "Q" else f"{key}[{i}, {j}]")
                        for i in range(mat.shape[0]) for j in range(cols) if mat[i, j] != 0]
        symmetric = [(off[key], key, mat) for key, mat in (("M", model.M), ("C", model.C),
                                                           ("K", model.K)) if mat == mat.T]
        symmetric += [(off["Q"] + o * n * n, f"Q[{o}]", Qo) for o, Qo in enumerate(model.Q)
                      if Qo == Qo.T]
        return cls(off, entries, tuple(symmetric), n)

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


def frequency_blocks(model: SymbolicModel) -> dict:
    """The blocks of the element models (all empty without them).

    F (NFDEP, 4 + NDOF): per frequency-dependent axis its model code (1 hysteretic, 2
    fractional), its k, its second and third parameters (hysteretic: eta, 0; fractional: c,
    alpha) and its deflection per DOF g; H (NOUTPUT, NFDEP): the coefficient of each axis's
    extra force in every output; Y (NHYDRAULIC, 5): per hydraulic axis A_p, C1, C2, A_t, A_d
    (0 without a decoupler).

    Parameters
    ----------
    model : SymbolicModel
        The derived model.

    Returns
    -------
    dict
        ``{"F": Matrix, "H": Matrix, "Y": Matrix}``.
    """
    fd, n = model.fdep, model.n
    F = sp.Matrix([[code, k, second, third, *g] for (_, _, code, k, second, third), g
                   in zip(fd.axes, fd.g, strict=True)]) if fd.axes else sp.zeros(0, 4 + n)
    H = sp.Matrix(fd.output_rows) if fd.axes else sp.zeros(len(model.output_names), 0)
    hyd = [e.hydraulic for e in model.topology.elements if e.hydraulic is not None]
    Y = sp.Matrix([[h.pumping_area, h.upper_compliance, h.lower_compliance, h.track_area,
                    h.decoupler_area] for h in hyd]) if hyd else sp.zeros(0, 5)
    return {"F": F, "H": H, "Y": Y}


def force_columns(model: SymbolicModel) -> list[int]:
    """CG equations some input loads (the columns of the compliance matrix), ascending.

    Parameters
    ----------
    model : SymbolicModel
        The derived model.

    Returns
    -------
    list of int
    """
    return sorted({i for i in range(model.n) for k in range(model.B.shape[1])
                   if model.B[i, k] != 0})

