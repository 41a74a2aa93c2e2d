"""Symbolic model: M, C, K, forcing, outputs and Pi assembled from a topology.

Kinematics (small rotations, right-handed x-y-z): a point at offset r from its body's centre
of gravity moves by u = eps + theta x r = G q, where G = [I, -skew(r)] restricted to the
body's DOFs (eps = (x, y, z), theta = (roll, pitch, yaw)).  With the deflection
d = u(a) - u(b) = D q of an element and its axes R (rows), the strain energy is
1/2 (R d)^T k (R d), so K = sum D^T R^T k R D (the same with c for C) and
M = sum blockdiag(m I, J) over the bodies.  Forcing columns come from virtual work.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp
from sympy.polys.rings import sring

from .actuator_models import apply_actuator_models
from .element_terms import FrequencyTerms, axis_force_extra, fluid_terms
from .expr import OUTPUT_FUNCTIONS
from .topology import GROUND, ROTATIONS, TRANSLATIONS, Topology, TopologyError

#: Closed-form (Laplace-expansion) compliance entries are feasible up to this many DOFs; the
#: generated kernels should eliminate numerically above it (see closed_form_feasible).
CLOSED_FORM_MAX_DOF = 8
#: SI unit of every output kind (:data:`derivation.expr.OUTPUT_FUNCTIONS`).
OUTPUT_UNITS = {"displacement": "m", "velocity": "m/s", "acceleration": "m/s^2",
                "force": "N", "deflection": "m"}


@dataclass(frozen=True)
class ElementTerm:
    """One element's contribution in factored form: K_e = D^T R^T k R D on DOFs ``cols``.

    ``D`` (3 x len(cols)) maps the DOFs ``cols`` to the deflection u(a) - u(b) in topology
    axes; ``R`` is the element's axes (None: identity); ``k`` and ``c`` are its local 3 x 3
    matrices.  A code generator for large models can assemble K and C numerically from these
    small factors instead of printing the expanded entries.
    """

    name: str
    cols: tuple
    D: sp.Matrix
    R: sp.Matrix | None
    k: sp.Matrix
    c: sp.Matrix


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
        Mass, damping and stiffness matrices (n x n).
    B : Matrix
        Generalised force per unit input (n x n_inputs), one column per excitation/actuator.
    L : Matrix
        Linear part of every named output (n_out x n): y_lin = L q.
    Q : list of Matrix
        Symmetric quadratic part of every output (n x n each): y_quad = q^T Q q.
    T, Pi : Matrix or None
        Mount-coordinate transform q' = T q and its inverse q = Pi q' (Eq. 9).
    defaults : dict
        SI default of every parameter that has one (``Topology.defaults``).
    dof_body, dof_axis : list of str
        Body and axis (x, y, z, roll, pitch, yaw) of every DOF, in q order.
    inertia_tensors : dict
        Body name -> full 3 x 3 inertia tensor (bodies whose file gives a table).
    element_terms : list of ElementTerm
        K and C in factored form, K = sum D^T R^T k R D (same with c).
    output_labels : dict
        Output or input name -> its ``[labels]`` text.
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
    dof_body: list[str] = field(default_factory=list)
    dof_axis: list[str] = field(default_factory=list)
    inertia_tensors: dict = field(default_factory=dict)
    element_terms: list = field(default_factory=list)
    #: Velocity, acceleration and input (feedthrough) parts of every output:
    #: y = L q + Lv q_dot + La q_ddot + Du u (+ q^T Q q); zero for displacement outputs.
    Lv: sp.Matrix | None = None
    La: sp.Matrix | None = None
    Du: sp.Matrix | None = None
    #: Kind of every output (a key of OUTPUT_UNITS).
    output_kinds: list = field(default_factory=list)
    #: Per element, the force of every input on its b side in topology axes (3 x NINPUT).
    element_loads: list = field(default_factory=list)
    #: The frequency-dependent axes (hysteretic, fractional): what the runtime adds.
    fdep: FrequencyTerms = field(default_factory=lambda: FrequencyTerms())

    @property
    def n(self) -> int:
        return len(self.q)

    @property
    def defaults(self) -> dict[str, float]:
        return dict(self.topology.defaults)

    @property
    def output_labels(self) -> dict[str, str]:
        return dict(self.topology.labels)

    @property
    def input_kinds(self) -> list[str]:
        topo = self.topology
        return ["excitation"] * len(topo.excitations) + ["actuator"] * len(topo.actuators)

    @property
    def closed_form_feasible(self) -> bool:
        """Whether closed-form compliance entries are worth deriving (n <= 8 and no
        frequency-dependent element: the closed forms are rational in omega)."""
        return self.n <= CLOSED_FORM_MAX_DOF and not self.fdep.axes

    @property
    def kinetic(self) -> sp.Expr:
        """Kinetic energy 1/2 qd^T M qd."""
        v = sp.Matrix(self.qd)
        return sp.expand((v.T * self.M * v)[0] / 2)

    @property
    def potential(self) -> sp.Expr:
        """Strain energy 1/2 q^T K q."""
        v = sp.Matrix(self.q)
        return sp.expand((v.T * self.K * v)[0] / 2)

    @property
    def dissipation(self) -> sp.Expr:
        """Rayleigh dissipation function 1/2 qd^T C qd."""
        v = sp.Matrix(self.qd)
        return sp.expand((v.T * self.C * v)[0] / 2)


def _cross_columns(r, zero) -> dict[str, tuple]:
    """Columns of -skew(r): the displacement per unit roll, pitch, yaw (e_i x r)."""
    rx, ry, rz = r
    return {"roll": (zero, -rz, ry), "pitch": (rz, zero, -rx), "yaw": (-ry, rx, zero)}


def _ring(topo: Topology):
    """A polynomial ring holding every scalar of the topology, and expr -> ring element."""
    exprs = []
    for b in topo.bodies:
        exprs.append(b.mass)
        if b.rotational is not None:
            exprs += list(b.rotational)
    for p in topo.points.values():
        exprs += list(p.r)
    for e in topo.elements:
        exprs += list(e.k) + list(e.c) + (list(e.R) if e.R is not None else [])
    for load in topo.inputs:
        exprs += list(load.vector or ())
    unique = list(dict.fromkeys(exprs))
    ring, polys = sring(unique + [sp.Dummy("gen")])
    table = dict(zip(unique, polys, strict=False))
    return ring, table.__getitem__


def _tidy(expr: sp.Expr) -> sp.Expr:
    """Drop the unit Float coefficients a real-field ring leaves (1.0*k -> k)."""
    return expr.xreplace({sp.Float(1.0): sp.S.One, sp.Float(-1.0): sp.S.NegativeOne})


def derive(topo: Topology) -> SymbolicModel:
    """Derive the linear equations of motion of ``topo`` from point kinematics.

    Small rotations, right-handed x-y-z: a point at offset r from its body's centre of
    gravity moves by u = eps + theta x r.  In the planar x-z case (y into the page) this is
    u_z = eps_z - theta_y x, u_x = eps_x + theta_y z.
    """
    n = len(topo.dofs)
    index = {d: i for i, d in enumerate(topo.dofs)}
    q = [topo.dof_symbols[d] for d in topo.dofs]
    qd = [sp.Symbol(d + "_dot", real=True) for d in topo.dofs]
    bodies = {b.name: b for b in topo.bodies}

    # Assemble in a sparse polynomial ring over every parameter (and any non-polynomial atom
    # such as sin(alpha)): an order of magnitude faster than generic SymPy arithmetic, and
    # as_expr() gives the same canonical expanded form as sp.expand.
    ring, conv = _ring(topo)
    zero, one = ring.zero, ring.one

    jac_cache: dict[str, list] = {}

    def jacobian(point: str) -> list:
        """Sparse G of a point: list of (row 0..2, DOF index, ring coefficient)."""
        if point == GROUND:
            return []
        if point not in jac_cache:
            p = topo.points[point]
            body = bodies[p.body]
            cols = _cross_columns(tuple(conv(x) for x in p.r), zero)
            entries = []
            for axis, dof in body.dofs.items():
                j = index[dof]
                if axis in TRANSLATIONS:
                    entries.append((TRANSLATIONS[axis], j, one))
                else:
                    entries += [(i, j, c) for i, c in enumerate(cols[axis]) if c]
            jac_cache[point] = entries
        return jac_cache[point]

    def disp(point: str) -> list:
        """(u_x, u_y, u_z) of a point, linear in q."""
        u = [sp.S.Zero] * 3
        for i, j, c in jacobian(point):
            u[i] += _tidy(c.as_expr()) * q[j]
        return u

    # Mass matrix: blockdiag(m I, J) per body, restricted to its DOFs.
    Mr = [[zero] * n for _ in range(n)]
    for b in topo.bodies:
        for axis, dof in b.dofs.items():
            if axis in TRANSLATIONS:
                Mr[index[dof]][index[dof]] += conv(b.mass)
        rot = [b.dofs[a] for a in ROTATIONS if a in b.dofs]
        for i, di in enumerate(rot):
            for j, dj in enumerate(rot):
                Mr[index[di]][index[dj]] += conv(b.rotational[i, j])

    # Stiffness and damping: K = sum D^T R^T k R D over the elements (only D's columns).
    Kr = [[zero] * n for _ in range(n)]
    Cr = [[zero] * n for _ in range(n)]
    terms = []
    rows = {}  # element -> the rows of R D over all DOFs (its axial deflections per DOF)
    for e in topo.elements:
        D: dict[int, list] = {}
        for point, sign in ((e.a, 1), (e.b, -1)):
            for i, j, c in jacobian(point):
                D.setdefault(j, [zero, zero, zero])[i] += c if sign > 0 else -c
        cols = sorted(j for j, col in D.items() if any(col))
        Dm = sp.Matrix([[_tidy(D[j][i].as_expr()) for j in cols] for i in range(3)])
        terms.append(ElementTerm(e.name, tuple(cols), Dm, e.R, e.k, e.c))
        if e.R is not None:
            R = [[conv(e.R[i, k]) for k in range(3)] for i in range(3)]
            RD = {j: [sum((R[i][k] * D[j][k] for k in range(3)), zero) for i in range(3)]
                  for j in cols}
        else:
            RD = {j: D[j] for j in cols}
        for mat, local in ((Kr, e.k), (Cr, e.c)):
            if local.is_zero_matrix:
                continue
            loc = [[conv(local[i, k]) for k in range(3)] for i in range(3)]
            kRD = {j: [sum((loc[i][k] * RD[j][k] for k in range(3)), zero) for i in range(3)]
                   for j in cols}
            for ja in cols:
                for jb in cols:
                    mat[ja][jb] += sum((RD[ja][i] * kRD[jb][i] for i in range(3)), zero)
        rows[e.name] = [[_tidy(RD[j][i].as_expr()) if j in RD else sp.S.Zero for j in range(n)]
                        for i in range(3)]
    M, C, K = (sp.Matrix(n, n, lambda i, j, m=m: _tidy(m[i][j].as_expr())) for m in (Mr, Cr, Kr))
    fdep = fluid_terms(topo, rows, index, M, C, K)

    # Forcing by virtual work: unit input -> generalised force column.
    cols_b = []
    for load in topo.inputs:
        col = [zero] * n
        if load.kind == "dof":
            col[index[load.dof]] = one
        elif load.kind == "moment":
            body = bodies[load.body]
            for axis, k in ROTATIONS.items():
                if axis in body.dofs:
                    col[index[body.dofs[axis]]] += conv(load.vector[k])
        else:
            for point, sign in ((load.a, 1), (load.b, -1)):
                if point is None:
                    continue
                for i, j, c in jacobian(point):
                    term = c * conv(load.vector[i])
                    col[j] += term if sign > 0 else -term
        cols_b.append([_tidy(x.as_expr()) for x in col])
    B = sp.Matrix(n, len(cols_b), lambda i, j: cols_b[j][i])

    # Outputs: polynomials of degree <= 2 in q with no constant term; outputs that read a
    # velocity, an acceleration or an element force are linear in q, q_dot, q_ddot and u.
    out_names = list(topo.outputs)
    disp_cache = {}
    L_rows, Qs = [], []
    qzero = {qi: 0 for qi in q}
    qdd = [sp.Dummy(d + "_ddot", real=True) for d in topo.dofs]
    us = [sp.Dummy(ld.name, real=True) for ld in topo.inputs]
    rates = qd + qdd + us
    elements = {e.name: e for e in topo.elements}
    terms_by_name = {t.name: t for t in terms}
    element_loads = [_element_loads(e, topo.inputs) for e in topo.elements]
    loads_by_name = dict(zip((e.name for e in topo.elements), element_loads, strict=True))
    n_in = len(topo.inputs)
    Lv_rows, La_rows, Du_rows, kinds = [], [], [], []
    for name, raw in topo.outputs.items():
        where = f"outputs.{name}"
        rep = {}
        for sym, (axis, point) in topo.output_points.items():
            if sym in raw.free_symbols:
                if point not in disp_cache:
                    disp_cache[point] = disp(point)
                rep[sym] = disp_cache[point][axis]
        used = {OUTPUT_FUNCTIONS[fn][0] for sym, (fn, _) in topo.output_terms.items()
                if sym in raw.free_symbols}
        if rep or any(s in raw.free_symbols for s in q):
            used.add("displacement")
        kind_set = {"force" if k == "force_global" else k for k in used}
        if len(kind_set) > 1:
            raise TopologyError(f"{topo.path.name}: {where}: mixes {' and '.join(sorted(kind_set))}"
                                f"; one kind per output (write separate outputs)")
        kinds.append(kind_set.pop() if kind_set else "displacement")
        rated = used - {"displacement"}
        for sym, (fn, arg) in topo.output_terms.items():
            if sym in raw.free_symbols:
                if arg not in disp_cache and fn[0] in "va":
                    disp_cache[arg] = disp(arg)
                rep[sym] = _output_term(fn, arg, disp_cache, elements, terms_by_name,
                                        loads_by_name, q, qd, qdd, us)
                rep[sym] += axis_force_extra(fn, elements[arg], rows, q, fdep.markers) \
                    if arg in elements else 0
        expr = sp.expand(raw.xreplace(rep))
        fdep.output_rows.append([sp.expand(sp.diff(expr, mk)) for mk in fdep.markers.values()])
        expr = expr.xreplace({mk: 0 for mk in fdep.markers.values()})
        if rated:
            if not expr.is_polynomial(*q, *rates) or sp.Poly(expr, *q, *rates).total_degree() > 1:
                raise TopologyError(f"{topo.path.name}: {where}: a velocity, acceleration, force "
                                    f"or deflection output must be linear in them; write a "
                                    f"sum of terms times constants")
            const = sp.expand(expr.subs({s: 0 for s in (*q, *rates)}))
            if const != 0 and sp.simplify(const) != 0:
                raise TopologyError(f"{topo.path.name}: {where}: has a constant term; outputs "
                                    f"must vanish at rest")
            allzero = {s: 0 for s in (*q, *rates)}
            L_rows.append([sp.expand(sp.diff(expr, qi).subs(allzero)) for qi in q])
            Qs.append(sp.zeros(n, n))
            Lv_rows.append([sp.expand(sp.diff(expr, s).subs(allzero)) for s in qd])
            La_rows.append([sp.expand(sp.diff(expr, s).subs(allzero)) for s in qdd])
            Du_rows.append([sp.expand(sp.diff(expr, s).subs(allzero)) for s in us])
            continue
        if not expr.is_polynomial(*q):
            raise TopologyError(f"{topo.path.name}: {where}: not a polynomial in the DOFs; "
                                f"outputs may be at most quadratic in them")
        poly = sp.Poly(expr, *q)
        if poly.total_degree() > 2:
            raise TopologyError(f"{topo.path.name}: {where}: degree {poly.total_degree()} in the "
                                f"DOFs; outputs may be at most quadratic")
        const = sp.expand(expr.subs(qzero))
        if const != 0 and sp.simplify(const) != 0:
            raise TopologyError(f"{topo.path.name}: {where}: has a constant term; outputs are "
                                f"displacements and must vanish at rest")
        L_rows.append([sp.expand(sp.diff(expr, qi).subs(qzero)) for qi in q])
        Qs.append(sp.Matrix(n, n, [sp.expand(sp.diff(expr, q[i], q[j]) / 2)
                                   for i in range(n) for j in range(n)]))
        Lv_rows.append([sp.S.Zero] * n)
        La_rows.append([sp.S.Zero] * n)
        Du_rows.append([sp.S.Zero] * n_in)
    L = sp.Matrix(L_rows)
    n_out = len(out_names)
    Lv = sp.Matrix(n_out, n, lambda i, j: Lv_rows[i][j])
    La = sp.Matrix(n_out, n, lambda i, j: La_rows[i][j])
    Du = sp.Matrix(n_out, n_in, lambda i, j: Du_rows[i][j])

    T = Pi = None
    mount = list(topo.mount_coordinates)
    if mount:
        rows = []
        for m in mount:
            if m in topo.outputs:
                i = out_names.index(m)
                if any(x != 0 for x in Qs[i]) or kinds[i] != "displacement":
                    raise TopologyError(f"{topo.path.name}: mount_coordinates.names: {m!r} is "
                                        f"quadratic or not a displacement; mount coordinates must be linear "
                                        f"displacement outputs")
                rows.append(list(L.row(i)))
            else:
                rows.append([sp.S.One if d == m else sp.S.Zero for d in topo.dofs])
        T = sp.Matrix(rows)
        detT = sp.factor(T.det())
        if detT == 0:
            raise TopologyError(f"{topo.path.name}: mount_coordinates.names do not determine the "
                                f"DOFs (the transform is singular); choose independent positions")
        Pi = T.inv(method="LU").applyfunc(sp.factor)

    dof_body, dof_axis = [""] * n, [""] * n
    for b in topo.bodies:
        for axis, dof in b.dofs.items():
            dof_body[index[dof]], dof_axis[index[dof]] = b.name, axis
    for e in topo.elements:
        for dof in e.hydraulic.dofs if e.hydraulic is not None else ():
            dof_body[index[dof]], dof_axis[index[dof]] = e.name, "fluid"
    tensors = {b.name: b.inertia for b in topo.bodies if b.inertia is not None}
    return apply_actuator_models(SymbolicModel(
        topo, q, qd, [topo.symbols[p] for p in topo.parameters], M, C, K, B,
        [ld.name for ld in topo.inputs], out_names, L, Qs, mount, T, Pi, dof_body, dof_axis,
        tensors, terms, Lv, La, Du, kinds, element_loads, fdep))


def _element_loads(e, inputs) -> list:
    """The force of every input on the b side of element ``e``, topology axes: 3 rows.

    An input declared on the element (``element = ...``) pushes a by +v and b by -v; one whose
    a end is ground was stored with a and b swapped and v negated (sections.read_load).
    """
    cols = []
    for load in inputs:
        if load.element != e.name:
            cols.append([sp.S.Zero] * 3)
            continue
        sign = -1 if load.a == e.a else 1
        cols.append([sign * v for v in load.vector])
    return [[cols[j][i] for j in range(len(inputs))] for i in range(3)]


def _output_term(fn, arg, disp_cache, elements, terms, loads, q, qd, qdd, us) -> sp.Expr:
    """The expression of one output function (OUTPUT_FUNCTIONS) in q, q_dot, q_ddot, u.

    Force ``f`` (own axes) and ``F`` (topology axes): the element's force on its b side,
    k R d + c R d_dot with d = u(a) - u(b), plus the force of the inputs declared on the
    element.  Deflection ``d``: R (u(b) - u(a)), b relative to a, own axes.
    """
    kind, axis, _ = OUTPUT_FUNCTIONS[fn]
    if kind in ("velocity", "acceleration"):
        u = disp_cache[arg]
        target = qd if kind == "velocity" else qdd
        return u[axis].xreplace(dict(zip(q, target, strict=True)))
    t = terms[arg]
    e = elements[arg]
    R = e.R if e.R is not None else sp.eye(3)
    qs = sp.Matrix([q[j] for j in t.cols])
    vs = sp.Matrix([qd[j] for j in t.cols])
    d, dd = (t.D * qs if t.cols else sp.zeros(3, 1)), (t.D * vs if t.cols else sp.zeros(3, 1))
    if kind == "deflection":
        return sp.expand(-(R * d)[axis])
    f_local = e.k * (R * d) + e.c * (R * dd)
    f_topo = sp.Matrix(3, 1, lambda i, _: sum((loads[arg][i][j] * us[j]
                                               for j in range(len(us))), sp.S.Zero))
    if kind == "force":
        return sp.expand((f_local + R * f_topo)[axis])
    return sp.expand((R.T * f_local + f_topo)[axis])
