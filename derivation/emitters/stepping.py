"""The time-stepping kernels: register-resident stepping in real modal block form, the
unrolled pieces that depend on the topology (state and coefficients as tuples of scalars).
"""

from __future__ import annotations

from ..model import SymbolicModel
from ..spec import INLINE, Function, Line, tuple_code

HOLD_NAMES = {"zoh": "zero-order hold", "quadratic": "quadratic hold"}


def block_functions(model: SymbolicModel) -> list[Function]:
    """Register-resident stepping in real modal block form: the unrolled, topology-dependent
    pieces (state and coefficients as tuples of scalars).

    Parameters
    ----------
    model : SymbolicModel
        The derived model.

    Returns
    -------
    list of Function
        The modes, shapes and positions, then for each hold its taps and its step.
    """
    n, n_in, ns = model.n, model.B.shape[1], 2 * model.n
    a_names = [f"a{b}_{i}{j}" for b in range(n) for i in range(2) for j in range(2)]
    v_names = [f"v{i}_{r}" for i in range(n) for r in range(ns)]
    s_names = [f"s{r}" for r in range(ns)]
    s_doc = ("s", "tuple of NSTATE floats: the modal state s = W^-1 x at step k")
    out = [
        Function("blocks_modes", ("Ab",), "The 2x2 modal blocks as a tuple (a{b}_{ij} = "
                 "Ab[b, i, j]).", (("Ab", "(NDOF, 2, 2) float64"),),
                 result=tuple_code([f"Ab[{b}, {i}, {j}]" for b in range(n) for i in range(2)
                                for j in range(2)]), options=INLINE),
        Function("blocks_shapes", ("Vb",), "The mode shapes as a tuple (v{i}_{r} = Vb[i, r]).",
                 (("Vb", "(NDOF, NSTATE) float64, q = Vb s"),),
                 result=tuple_code([f"Vb[{i}, {r}]" for i in range(n) for r in range(ns)]),
                 options=INLINE),
        Function("blocks_positions", ("v", "s"),
                 "The displacements q = Vb s as a tuple (those no output reads are dropped by "
                 "the compiler).",
                 (("v", "tuple from blocks_shapes"), s_doc),
                 inputs=(Line(tuple_code(v_names), "v"), Line(tuple_code(s_names), "s")),
                 intermediates=tuple(Line(f"q{i}", " + ".join(f"v{i}_{r} * s{r}"
                                                              for r in range(ns)))
                                     for i in range(n)),
                 result=tuple_code([f"q{i}" for i in range(n)]), options=INLINE),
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
                     result=tuple_code([f"Gb[{t}, {r}, {m}]" for t in range(ntap)
                                    for r in range(ns) for m in range(n_in)]), options=INLINE),
            Function(f"blocks_step_{hold}", ("a", "g", "s", "u", "k"),
                     f"The modal state at step k + 1 ({HOLD_NAMES[hold]}: input rows "
                     f"{rows}).",
                     (("a", "tuple from blocks_modes"), ("g", f"tuple from blocks_taps_{hold}"),
                      s_doc, ("u", "(rows, NINPUT) float64 held inputs [N]"),
                      ("k", "int, the step")),
                     inputs=(Line(tuple_code(a_names), "a"), Line(tuple_code(g_names), "g"),
                             Line(tuple_code(s_names), "s"))
                     + tuple(Line(f"u{t}_{m}", f"u[{stride} * k + {t}, {m}]")
                             for t in range(ntap) for m in range(n_in)),
                     outputs=tuple(updates),
                     result=tuple_code([f"n{r}" for r in range(ns)]), options=INLINE),
        ]
    return out
