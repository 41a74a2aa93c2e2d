"""Symbolic model: M, C, K, forcing, outputs and Pi derived by energy from a topology."""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .topology import GROUND, Topology, TopologyError


@dataclass
class SymbolicModel:
    """Everything the code generator needs, as SymPy objects.

    Attributes
    ----------
    q : list of Symbol
        Generalised (centre-of-gravity) coordinates.
    params : list of Symbol
        Parameters in topology order (SI units).
    M, C, K : Matrix
        Mass, damping and stiffness matrices (n x n) from the Lagrangian, Rayleigh dissipation
        function and strain energy.
    B : Matrix
        Generalised force per unit input (n x n_inputs), one column per excitation/actuator.
    L : Matrix
        Linear part of every named output (n_out x n): y_lin = L q.
    Q : list of Matrix
        Symmetric quadratic part of every output (n x n each): y_quad = q^T Q q.
    T, Pi : Matrix or None
        Mount-coordinate transform q' = T q and its inverse q = Pi q' (Eq. 9).
    """

    topology: Topology
    q: list
    qd: list
    params: list
    M: sp.Matrix
    C: sp.Matrix
    K: sp.Matrix
    B: sp.Matrix
    input_names: list[str]
    output_names: list[str]
    L: sp.Matrix
    Q: list
    mount_names: list[str]
    T: sp.Matrix | None
    Pi: sp.Matrix | None
    kinetic: sp.Expr
    potential: sp.Expr
    dissipation: sp.Expr

    @property
    def n(self) -> int:
        return len(self.q)


def _parse(expr: str, names: dict, where: str, topo: Topology) -> sp.Expr:
    try:
        value = sp.sympify(expr, locals=names)
    except (sp.SympifyError, SyntaxError, TypeError, ValueError):
        raise TopologyError(f"{topo.path.name}: {where}: cannot parse {expr!r}; write a SymPy "
                            f"expression of the declared parameters") from None
    unknown = sorted(str(s) for s in value.free_symbols if str(s) not in names)
    if unknown:
        raise TopologyError(
            f"{topo.path.name}: {where}: {', '.join(unknown)} not declared; "
            f"add it to [parameters]"
        )
    return value


def derive(topo: Topology) -> SymbolicModel:
    """Derive the linear equations of motion of ``topo`` from point kinematics.

    Small rotations, right-handed x-y-z with y into the page: a point at offset (x, z) from
    its body's centre of gravity moves by u_z = eps_z - theta_y x, u_x = eps_x + theta_y z.
    """
    params = {p: sp.Symbol(p, real=True) for p in topo.parameters}
    qs = {d: sp.Symbol(d, real=True) for d in topo.dofs}
    qds = {d: sp.Symbol(d + "_dot", real=True) for d in topo.dofs}
    for clash in set(params) & set(qs):
        raise TopologyError(f"{topo.path.name}: {clash!r} is both a parameter and a DOF; rename one")
    q = [qs[d] for d in topo.dofs]
    qd = [qds[d] for d in topo.dofs]
    bodies = {b.name: b for b in topo.bodies}

    def body_motion(body, vel=False):
        s = qds if vel else qs
        z = s[body.dofs["z"]] if "z" in body.dofs else sp.S.Zero
        x = s[body.dofs["x"]] if "x" in body.dofs else sp.S.Zero
        th = s[body.dofs["pitch"]] if "pitch" in body.dofs else sp.S.Zero
        return z, x, th

    offsets = {}
    for p in topo.points.values():
        ox = _parse(p.x, params, f"points.{p.name}.x", topo)
        oz = _parse(p.z, params, f"points.{p.name}.z", topo)
        offsets[p.name] = (ox, oz)

    def disp(point, vel=False):
        """(u_z, u_x) of a point, linear in q (or q_dot)."""
        if point == GROUND:
            return sp.S.Zero, sp.S.Zero
        p = topo.points[point]
        z, x, th = body_motion(bodies[p.body], vel)
        ox, oz = offsets[p.name]
        return z - th * ox, x + th * oz

    # Energies.
    T_kin = sp.S.Zero
    for b in topo.bodies:
        m = _parse(b.mass, params, f"bodies.{b.name}.mass", topo)
        z, x, th = body_motion(b, vel=True)
        T_kin += m * (z**2 + x**2) / 2
        if "pitch" in b.dofs:
            inertia = _parse(b.inertia, params, f"bodies.{b.name}.inertia", topo)
            T_kin += inertia * th**2 / 2
    V = sp.S.Zero
    D = sp.S.Zero
    for e in topo.elements:
        w = f"elements.{e.name}"
        kz, kx, kzx = (_parse(getattr(e, k), params, f"{w}.{k}", topo) for k in ("kz", "kx", "kzx"))
        cz, cx, czx = (_parse(getattr(e, k), params, f"{w}.{k}", topo) for k in ("cz", "cx", "czx"))
        az, ax = disp(e.a)
        bz, bx = disp(e.b)
        dz, dx = az - bz, ax - bx
        V += (kz * dz**2 + 2 * kzx * dz * dx + kx * dx**2) / 2
        az, ax = disp(e.a, vel=True)
        bz, bx = disp(e.b, vel=True)
        dz, dx = az - bz, ax - bx
        D += (cz * dz**2 + 2 * czx * dz * dx + cx * dx**2) / 2

    M = sp.hessian(sp.expand(T_kin), qd)
    C = sp.hessian(sp.expand(D), qd)
    K = sp.hessian(sp.expand(V), q)
    M, C, K = (mat.applyfunc(sp.expand) for mat in (M, C, K))

    # Forcing by virtual work: unit input -> generalised force column.
    cols = []
    for load in topo.inputs:
        if load.dof is not None:
            col = [sp.S.One if d == load.dof else sp.S.Zero for d in topo.dofs]
        else:
            k = 0 if load.direction == "z" else 1
            work = disp(load.a)[k] - (disp(load.b)[k] if load.b is not None else 0)
            col = [sp.expand(sp.diff(work, qi)) for qi in q]
        cols.append(col)
    B = sp.Matrix(len(q), len(cols), lambda i, j: cols[j][i])

    # Outputs: polynomials of degree <= 2 in q with no constant term.
    out_names = list(topo.outputs)
    loc = dict(params)
    loc.update(qs)
    loc["uz"] = lambda p: _point_fn(p, 0, disp, topo)
    loc["ux"] = lambda p: _point_fn(p, 1, disp, topo)
    L_rows, Qs = [], []
    zero = {qi: 0 for qi in q}
    for name, text in topo.outputs.items():
        where = f"outputs.{name}"
        try:
            expr = sp.expand(sp.sympify(text, locals=loc))
        except TopologyError:
            raise
        except (sp.SympifyError, SyntaxError, TypeError, KeyError, ValueError):
            raise TopologyError(f"{topo.path.name}: {where}: cannot parse {text!r}; write an "
                                f"expression of uz(point), ux(point), DOFs and parameters") from None
        extra = sorted(str(s) for s in expr.free_symbols if str(s) not in loc)
        if extra:
            raise TopologyError(f"{topo.path.name}: {where}: unknown name(s) {', '.join(extra)}")
        poly = sp.Poly(expr, *q)
        if poly.total_degree() > 2:
            raise TopologyError(f"{topo.path.name}: {where}: degree {poly.total_degree()} in the "
                                f"DOFs; outputs may be at most quadratic")
        if sp.simplify(expr.subs(zero)) != 0:
            raise TopologyError(f"{topo.path.name}: {where}: has a constant term; outputs are "
                                f"displacements and must vanish at rest")
        L_rows.append([sp.expand(sp.diff(expr, qi).subs(zero)) for qi in q])
        n = len(q)
        Qs.append(sp.Matrix(n, n, [sp.expand(sp.diff(expr, q[i], q[j]) / 2)
                                   for i in range(n) for j in range(n)]))
    L = sp.Matrix(L_rows)

    T = Pi = None
    mount = list(topo.mount_coordinates)
    if mount:
        rows = []
        for m in mount:
            if m in topo.outputs:
                i = out_names.index(m)
                if any(x != 0 for x in Qs[i]):
                    raise TopologyError(f"{topo.path.name}: mount_coordinates.names: {m!r} is "
                                        f"quadratic; mount coordinates must be linear outputs")
                rows.append(list(L.row(i)))
            else:
                rows.append([sp.S.One if d == m else sp.S.Zero for d in topo.dofs])
        T = sp.Matrix(rows)
        detT = sp.factor(T.det())
        if detT == 0:
            raise TopologyError(f"{topo.path.name}: mount_coordinates.names do not determine the "
                                f"DOFs (the transform is singular); choose independent positions")
        Pi = T.inv(method="LU").applyfunc(sp.factor)

    return SymbolicModel(topo, q, qd, list(params.values()), M, C, K, B,
                         [ld.name for ld in topo.inputs], out_names, L, Qs, mount, T, Pi,
                         T_kin, V, D)


def _point_fn(point, k, disp, topo):
    name = str(point)
    if name not in topo.points:
        raise TopologyError(f"{topo.path.name}: outputs: unknown point {name!r}")
    return disp(name)[k]
