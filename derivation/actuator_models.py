"""Actuator models derived by energy as extra coordinates (``[[actuators]] model``).

An ideal actuator (the default) is a force ``f`` on its pair of points: the column ``b`` of
B (generalised force per unit force, from virtual work), ``x = b^T q`` the actuator's
extension along its direction.

**piezo** — a stack across the actuator's points along its direction, driven through its
amplifier; the stack's charge ``Q`` is one extra coordinate (``Q_<name>``, C) and the input
becomes the amplifier's command voltage ``V`` [V].  The stack (linear piezoelectric,
short-circuit stiffness ``k_E``, blocked force per volt ``beta`` [N/V], capacitance
``C_p``) stores

    U = 1/2 k_D x^2 - (beta / C_p) x Q + Q^2 / (2 C_p),   k_D = k_E + beta^2 / C_p

(``k_D`` the open-circuit stiffness); the amplifier is its output inductance ``L_a`` and
resistance ``R_a`` in series with the stack, a second-order Butterworth low-pass of
``bandwidth`` f_a on the stack capacitance: ``L_a = 1 / (w_a^2 C_p)``,
``R_a = sqrt(2) / (w_a C_p)``, w_a = 2 pi f_a (kinetic energy 1/2 L_a Q_dot^2, dissipation
1/2 R_a Q_dot^2); ``V`` does the work ``V dQ``.  Lagrange's equations give symmetric
M, C, K with

    M[Q, Q] = L_a,  C[Q, Q] = R_a,  K[Q, Q] = 1 / C_p,  K[q, Q] = K[Q, q] = -(beta / C_p) b,
    K[q, q] += k_D b b^T,  B[:, V] = e_Q,

so frequency and time domain are exact with no runtime path of their own.  Static checks
(closed forms): blocked (x = 0) the stack pushes with ``beta V``; free (no load) it extends
by ``beta V / k_E``.  The stack acts in parallel with the element it is declared on (a
stack in series with the rubber needs a massless junction coordinate, which the runtime's
M^-1 cannot take).  An output that reads the element's force reads the stack's push
``(beta / C_p) Q - k_D x`` where it read the ideal actuator's force.
"""

from __future__ import annotations

import dataclasses

import sympy as sp

#: the amplifier's damping ratio (second-order Butterworth)
AMPLIFIER_DAMPING = 1 / sp.sqrt(2)


def charge_name(actuator: str) -> str:
    """The extra coordinate of a piezo actuator: its stack's charge ``Q_<name>``."""
    return f"Q_{actuator}"


def piezo_constants(load, symbols: dict) -> dict:
    """k_E, beta, C_p, w_a of a piezo actuator as SymPy symbols and expressions.

    Parameters
    ----------
    load : Load
        A ``model = "piezo"`` actuator (its ``constants`` name parameters).
    symbols : dict
        Parameter name -> symbol.

    Returns
    -------
    dict
        ``k_E``, ``beta``, ``C_p``, ``w_a``, ``k_D``, ``L_a``, ``R_a``.
    """
    c = {key: symbols[name] for key, name in load.constants}
    k_e, beta, cap = c["stiffness"], c["blocked_force_per_volt"], c["capacitance"]
    w_a = 2 * sp.pi * c["bandwidth"]
    return {"k_E": k_e, "beta": beta, "C_p": cap, "w_a": w_a, "k_D": k_e + beta**2 / cap,
            "L_a": 1 / (w_a**2 * cap), "R_a": 2 * AMPLIFIER_DAMPING / (w_a * cap)}


def _grow(mat: sp.Matrix, rows: int, cols: int) -> sp.Matrix:
    """``mat`` padded with zero rows and columns to (rows, cols)."""
    out = sp.zeros(rows, cols)
    out[:mat.rows, :mat.cols] = mat
    return out


def apply_actuator_models(model):
    """The :class:`~derivation.model.SymbolicModel` ``model`` with every piezo actuator's
    charge coordinate added (module docstring); returned as it is without one.

    Parameters
    ----------
    model : SymbolicModel

    Returns
    -------
    SymbolicModel
    """
    topo = model.topology
    piezos = [(j, ld) for j, ld in enumerate(topo.inputs) if ld.model == "piezo"]
    if not piezos:
        return model
    n0 = model.n
    n = n0 + len(piezos)
    M, C, K = (_grow(m, n, n) for m in (model.M, model.C, model.K))
    B = _grow(model.B, n, model.B.cols)
    L, Lv, La = (_grow(m, m.rows, n) for m in (model.L, model.Lv, model.La))
    Du = model.Du.copy()
    names = [charge_name(ld.name) for _, ld in piezos]
    charges = [sp.Symbol(x, real=True) for x in names]
    for r, (j, ld) in enumerate(piezos):
        i = n0 + r
        p = piezo_constants(ld, topo.symbols)
        b = model.B[:, j]
        x_row = b.T  # the extension x = b^T q (1 x n0)
        M[i, i], C[i, i], K[i, i] = p["L_a"], p["R_a"], 1 / p["C_p"]
        couple = -p["beta"] / p["C_p"]
        for a in range(n0):
            if b[a] != 0:
                K[a, i] = K[i, a] = sp.expand(couple * b[a])
            for c in range(n0):
                if b[a] != 0 and b[c] != 0:
                    K[a, c] = sp.expand(K[a, c] + p["k_D"] * b[a] * b[c])
        B[:n0, j] = sp.zeros(n0, 1)
        B[i, j] = sp.S.One
        # outputs that read the actuator's force (element forces): the stack's push
        # (beta / C_p) Q - k_D x in place of the ideal force
        for o in range(Du.rows):
            g = Du[o, j]
            if g == 0:
                continue
            for a in range(n0):
                L[o, a] = sp.expand(L[o, a] - g * p["k_D"] * x_row[a])
            L[o, i] = sp.expand(g * p["beta"] / p["C_p"])
            Du[o, j] = sp.S.Zero
    # the element maps' input forces: a command voltage is no force on the element
    loads = [[[sp.S.Zero if ld_.model == "piezo" else v for v, ld_ in
               zip(row, topo.inputs, strict=True)] for row in el] for el in model.element_loads]
    Q = [_grow(m, n, n) for m in model.Q]
    T = Pi = None
    mount = list(model.mount_names)
    if model.T is not None:
        T = sp.diag(model.T, sp.eye(len(piezos)))
        Pi = sp.diag(model.Pi, sp.eye(len(piezos)))
        mount += names
    new_topo = dataclasses.replace(
        topo, dofs=[*topo.dofs, *names],
        dof_symbols={**topo.dof_symbols, **dict(zip(names, charges, strict=True))})
    return dataclasses.replace(
        model, topology=new_topo, q=[*model.q, *charges],
        qd=[*model.qd, *(sp.Symbol(x + "_dot", real=True) for x in names)],
        M=M, C=C, K=K, B=B, L=L, Q=Q, T=T, Pi=Pi, mount_names=mount, Lv=Lv, La=La, Du=Du,
        element_loads=loads, fdep=_grown_fdep(getattr(model, "fdep", None), len(piezos)),
        dof_body=[*model.dof_body, *(ld.name for _, ld in piezos)],
        dof_axis=[*model.dof_axis, *(["charge"] * len(piezos))])


def _grown_fdep(fdep, extra: int):
    """The frequency-dependent axes with their deflection per DOF over the added charge
    coordinates too (zero: a stack's charge deflects no element)."""
    if fdep is None or not fdep.axes:
        return fdep
    return dataclasses.replace(fdep, g=[list(g) + [sp.S.Zero] * extra for g in fdep.g])
