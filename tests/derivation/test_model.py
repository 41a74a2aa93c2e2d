"""derivation.model: the derived matrices against the paper's equations (planar) and against an
independent numpy assembly (3-D: seeded random rigid-body systems, free bodies, the shipped
powertrain-3d, frames from an angle parameter), the planar files unchanged since main.

Tolerances: the symbolic and the numpy paths compute the same double-precision quantities in
a different order, so they agree to ~1e-14 relative; 1e-9 (the issue's figure) leaves room
without hiding a wrong term, which would be O(1)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import sympy as sp
from conftest import TOPOLOGY_FILES, S, edit

from derivation.model import CLOSED_FORM_MAX_DOF, derive
from derivation.render import TOPOLOGY_DIR
from derivation.topology import TopologyError, load_topology


def _zero(mat: sp.Matrix) -> bool:
    return mat.applyfunc(sp.expand).is_zero_matrix


def eq4(prefix: str) -> sp.Matrix:
    """Eq. 4 (damping, prefix 'c') or the same pattern for K (prefix 'k'), order
    [eps_1z, eps_2z, eps_ac1z, eps_ac1x, theta_1y, theta_2y]."""
    m1z, m2z, m2x, m2zx, m3z, m3x, m3zx, b1z, b2z = (
        S(f"{prefix}_{s}") for s in ("m1z", "m2z", "m2x", "m2zx", "m3z", "m3x", "m3zx", "b1z", "b2z"))
    l_s1, l_s2, l_s3 = S("l_s1"), S("l_s2"), S("l_s3")
    l_r1, l_r2, l_r3, l_r4, l_r5 = (S(f"l_r{i}") for i in range(1, 6))
    r26 = m1z * l_r3 + m3z * l_r4 - b1z * l_r1 + b2z * l_r2 - m3zx * l_r5
    return sp.Matrix([
        [m1z + m2z, -m1z, -m2z, m2zx, m2z * l_s2 - m1z * l_s1 - m2zx * l_s3, -m1z * l_r3],
        [-m1z, m1z + m3z + b1z + b2z, -m3z, m3zx, m1z * l_s1, r26],
        [-m2z, -m3z, m2z + m3z, -m2zx - m3zx, -m2z * l_s2 + m2zx * l_s3,
         -m3z * l_r4 + m3zx * l_r5],
        [m2zx, m3zx, -m2zx - m3zx, m2x + m3x, -m2x * l_s3 + m2zx * l_s2,
         -m3x * l_r5 + m3zx * l_r4],
        [m2z * l_s2 - m2zx * l_s3 - m1z * l_s1, m1z * l_s1, -m2z * l_s2 + m2zx * l_s3,
         m2zx * l_s2 - m2x * l_s3,
         m1z * l_s1**2 + m2z * l_s2**2 + m2x * l_s3**2 - 2 * m2zx * l_s2 * l_s3, m1z * l_s1 * l_r3],
        [-m1z * l_r3, r26, -m3z * l_r4 + m3zx * l_r5, m3zx * l_r4 - m3x * l_r5, m1z * l_s1 * l_r3,
         m1z * l_r3**2 + m3z * l_r4**2 + m3x * l_r5**2 + b1z * l_r1**2 + b2z * l_r2**2
         - 2 * m3zx * l_r4 * l_r5],
    ])


def drop(mat: sp.Matrix, k: int) -> sp.Matrix:
    keep = [i for i in range(mat.rows) if i != k]
    return mat.extract(keep, keep)


# --- M, C, K, B against Eq. 4-7 ---------------------------------------------------------------

def test_paper_q_order(models):
    assert [str(s) for s in models["paper"].q] == [
        "eps_1z", "eps_2z", "eps_ac1z", "eps_ac1x", "theta_1y", "theta_2y"]
    assert all(s.is_real for s in models["paper"].q)


def test_paper_damping_equals_eq4(models):
    m = models["paper"]
    diff = (m.C - eq4("c")).applyfunc(sp.expand)
    bad = {(i, j): diff[i, j] for i in range(6) for j in range(6) if diff[i, j] != 0}
    assert not bad, f"C differs from Eq. 4 at {bad}"


def test_paper_stiffness_equals_eq4_pattern(models):
    m = models["paper"]
    diff = (m.K - eq4("k")).applyfunc(sp.expand)
    bad = {(i, j): diff[i, j] for i in range(6) for j in range(6) if diff[i, j] != 0}
    assert not bad, f"K differs from the Eq. 4 pattern at {bad}"


@pytest.mark.parametrize("name", list(TOPOLOGY_FILES))
def test_c_k_symmetric(models, name):
    m = models[name]
    assert _zero(m.C - m.C.T)
    assert _zero(m.K - m.K.T)
    assert _zero(m.M - m.M.T)


def test_paper_mass_matrix(models):
    m = models["paper"]
    expected = sp.diag(S("m_1"), S("m_2"), S("m_ac1"), S("m_ac1"), S("I_1"), S("I_2"))
    assert _zero(m.M - expected)


def test_paper_forcing_columns(models):
    m = models["paper"]
    assert m.input_names == ["W", "f_ac1"]
    W = sp.Matrix([1, 0, 0, 0, S("d"), 0])  # Eq. 6
    f_ac1 = sp.Matrix([0, 0, 0, 1, 0, 0])  # Eq. 7: on eps_ac1x
    assert _zero(m.B[:, 0] - W)
    assert _zero(m.B[:, 1] - f_ac1)


def test_paper_5dof_matrices(models):
    m = models["paper-5dof"]
    assert [str(s) for s in m.q] == ["eps_1z", "eps_2z", "eps_ac1z", "theta_1y", "theta_2y"]
    assert _zero(m.C - drop(eq4("c"), 3))
    assert _zero(m.K - drop(eq4("k"), 3))
    assert _zero(m.M - sp.diag(S("m_1"), S("m_2"), S("m_ac1"), S("I_1"), S("I_2")))
    assert _zero(m.B[:, 0] - sp.Matrix([1, 0, 0, S("d"), 0]))
    assert _zero(m.B[:, 1] - sp.Matrix([0, 0, 1, 0, 0]))  # f_ac1 on eps_ac1z (Eq. 19, 26)


def test_both_active_second_actuator(models):
    m = models["both-active"]
    base = models["paper-5dof"]
    assert m.input_names == ["W", "f_ac1", "f_ac2"]
    eps_1z, eps_2z, _, theta_1y, theta_2y = m.q
    deflection = eps_1z - eps_2z - S("l_s1") * theta_1y - S("l_r3") * theta_2y
    grad = sp.Matrix([sp.diff(deflection, qi) for qi in m.q])
    assert _zero(m.B[:, 2] - grad)
    # The rest of the model is paper-5dof's.
    for attr in ("M", "C", "K", "L", "T"):
        assert _zero(getattr(m, attr) - getattr(base, attr)), attr
    assert _zero(m.B[:, :2] - base.B)


# --- Pi against Eq. 9 -------------------------------------------------------------------------

def eq9() -> sp.Matrix:
    l_s1, l_s2, l_r3, l_r4 = S("l_s1"), S("l_s2"), S("l_r3"), S("l_r4")
    s, r = l_s1 + l_s2, l_r3 + l_r4
    return sp.Matrix([
        [l_s2 / s, l_s1 / s, 0, 0, 0],
        [0, 0, 0, l_r4 / r, l_r3 / r],
        [0, 0, 1, 0, 0],
        [-1 / s, 1 / s, 0, 0, 0],
        [0, 0, 0, -1 / r, 1 / r],
    ])


def test_pi_equals_eq9_with_lr3_flipped(models):
    m = models["paper-5dof"]
    assert m.mount_names == ["P1", "P2", "eps_ac1z", "P4", "P5_vert"]
    l_r3 = S("l_r3")
    expected = eq9().xreplace({l_r3: -l_r3})
    assert (m.Pi - expected).applyfunc(sp.simplify).is_zero_matrix


def test_pi_equals_eq9_when_lr3_zero(models):
    m = models["paper-5dof"]
    z = {S("l_r3"): 0}
    assert (m.Pi.xreplace(z) - eq9().xreplace(z)).applyfunc(sp.simplify).is_zero_matrix
    # ... and differs from Eq. 9 as printed for l_r3 != 0 (the documented sign reading).
    assert not (m.Pi - eq9()).applyfunc(sp.simplify).is_zero_matrix


@pytest.mark.parametrize("name", list(TOPOLOGY_FILES))
def test_t_pi_inverse(models, name):
    m = models[name]
    eye = sp.eye(m.n)
    assert (m.T * m.Pi - eye).applyfunc(sp.simplify).is_zero_matrix
    assert (m.Pi * m.T - eye).applyfunc(sp.simplify).is_zero_matrix


# --- outputs ----------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(TOPOLOGY_FILES))
def test_outputs_p3_p5_horiz(models, name):
    m = models[name]
    out = m.output_names
    i2, i3, i5h = out.index("P2"), out.index("P3"), out.index("P5_horiz")
    l_s2, l_s3 = S("l_s2"), S("l_s3")
    assert _zero(m.L[i3, :] - (l_s3 / l_s2) * m.L[i2, :])
    assert not m.Q[i3].is_zero_matrix
    assert m.Q[i2].is_zero_matrix
    assert m.L[i5h, :].is_zero_matrix
    assert not m.Q[i5h].is_zero_matrix
    # The whole of P3 is (theta_1y/2 + l_s3/l_s2) * P2.
    q = sp.Matrix(m.q)
    theta_1y = m.q[[str(s) for s in m.q].index("theta_1y")]
    p2 = (m.L[i2, :] * q)[0]
    p3 = (m.L[i3, :] * q)[0] + (q.T * m.Q[i3] * q)[0]
    assert sp.expand(p3 - (theta_1y / 2 + l_s3 / l_s2) * p2) == 0
    for Qo in m.Q:
        assert _zero(Qo - Qo.T)


SNAPSHOT = Path(__file__).resolve().parents[1] / "data" / "planar_matrices_main.json"
POWERTRAIN = TOPOLOGY_DIR / "powertrain-3d.toml"
AXES = ("x", "y", "z", "roll", "pitch", "yaw")
RTOL = 1e-9


# --- independent numpy assembly -------------------------------------------------------------

def skew(r) -> np.ndarray:
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def point_jacobian(r, body_axes, index, n) -> np.ndarray:
    """3 x n: u = [I, -skew(r)] (eps, theta), keeping the body's DOFs."""
    full = np.hstack([np.eye(3), -skew(r)])
    G = np.zeros((3, n))
    for k, axis in enumerate(AXES):
        if axis in body_axes:
            G[:, index[body_axes[axis]]] = full[:, k]
    return G


def fmt(v: float) -> str:
    return format(float(v), ".17g")


def random_rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def random_tensor(rng, mass) -> np.ndarray:
    """A physical inertia tensor: point masses at random offsets, tensor signs."""
    J = np.zeros((3, 3))
    for m_i in rng.dirichlet(np.ones(6)) * mass:
        r = rng.normal(scale=0.2, size=3)
        J += m_i * (r @ r * np.eye(3) - np.outer(r, r))
    return J + 1e-3 * mass * np.eye(3)


def random_local(rng, scale) -> np.ndarray:
    """Symmetric positive definite element matrix with coupling terms."""
    A = rng.normal(size=(3, 3)) * 0.3
    return scale * (np.diag(rng.uniform(0.2, 1.0, 3)) + A @ A.T)


class RandomSystem:
    """A seeded random 3-D system: the TOML text and the numbers to assemble it directly."""

    def __init__(self, seed: int, free: bool = False, coincident: bool = False):
        rng = np.random.default_rng(seed)
        self.free = free
        nb = 2 if free else 3
        self.bodies = []
        for b in range(nb):
            if b == 0 or free:
                axes = list(AXES)
            else:
                axes = sorted(rng.choice(AXES, size=int(rng.integers(1, 7)), replace=False),
                              key=AXES.index)
            mass = float(rng.uniform(0.5, 50.0))
            J = random_tensor(rng, mass)
            rot = [a for a in axes if a in ("roll", "pitch", "yaw")]
            scalar = len(rot) == 1 and rng.random() < 0.5
            self.bodies.append({"name": f"b{b}", "axes": {a: f"q{b}_{a}" for a in axes},
                                "mass": mass, "J": J, "scalar": scalar,
                                "cg": rng.normal(scale=0.3, size=3)})
        self.dofs = [d for b in self.bodies for d in b["axes"].values()]
        rng.shuffle(self.dofs)
        self.index = {d: i for i, d in enumerate(self.dofs)}
        self.points = {}
        self.elements = []
        pairs = [(i, j) for i in range(nb) for j in range(i + 1, nb)]
        ends = pairs * 3 if free else [(i, None) for i in range(nb)] + pairs * 2
        for e, (i, j) in enumerate(ends):
            g = rng.normal(scale=0.3, size=3)
            pa = f"p{e}a"
            self.points[pa] = (i, g - self.bodies[i]["cg"] if coincident
                               else rng.normal(scale=0.3, size=3))
            pb = "ground"
            if j is not None:
                pb = f"p{e}b"
                self.points[pb] = (j, g - self.bodies[j]["cg"] if coincident
                                   else rng.normal(scale=0.3, size=3))
            R = random_rotation(rng) if rng.random() < 0.8 else None
            self.elements.append({"name": f"e{e}", "a": pa, "b": pb, "R": R,
                                  "k": random_local(rng, 1e5), "c": random_local(rng, 50.0)})
        self.point_params = {p for k, p in enumerate(sorted(self.points)) if k % 2 == 0}
        v = rng.normal(size=3)
        self.exc_vec = v / np.linalg.norm(v)
        w = rng.normal(size=3)
        self.mom_vec = w / np.linalg.norm(w)
        self.out_points = sorted(self.points)[:3]

    def toml(self) -> str:
        lines = ['name = "random-3d"', 'description = "seeded random rigid-body system"']
        if self.free:
            lines.append("free = true")
        lines.append("dof_order = [" + ", ".join(f'"{d}"' for d in self.dofs) + "]")
        lines.append("[parameters]")
        for b in self.bodies:
            n = b["name"]
            lines.append(f'm_{n} = {{ kind = "mass", default = {fmt(b["mass"])} }}')
            J = b["J"]
            for key, (i, j) in zip(("xx", "yy", "zz", "xy", "yz", "zx"),
                                   ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0)), strict=True):
                kind = "inertia" if i == j else "inertia_product"
                lines.append(f'J_{n}{key} = {{ kind = "{kind}", default = {fmt(J[i, j])} }}')
        for e in self.elements:  # stiffness as parameters, damping as number literals
            for key, (i, j) in self._local_keys():
                kind = "stiffness" if i == j else "coupling_stiffness"
                lines.append(f'k_{e["name"]}{key} = {{ kind = "{kind}", '
                             f'default = "{fmt(e["k"][i, j])} N/m" }}')
        for p in sorted(self.point_params):
            for k, c in enumerate("xyz"):
                lines.append(f'{c}_{p} = {{ kind = "length", default = {fmt(self.points[p][1][k])} }}')
        for b in self.bodies:
            n = b["name"]
            lines += ["[[bodies]]", f'name = "{n}"', f'mass = "m_{n}"']
            rot = [a for a in b["axes"] if a in ("roll", "pitch", "yaw")]
            if b["scalar"]:
                k = ("roll", "pitch", "yaw").index(rot[0])
                lines.append(f'inertia = "J_{n}{("xx", "yy", "zz")[k]}"')
            elif rot:
                lines.append("inertia = { " + ", ".join(f'{k} = "J_{n}{k}"' for k in
                                                       ("xx", "yy", "zz", "xy", "yz", "zx")) + " }")
            lines.append("dofs = { " + ", ".join(f'{a} = "{d}"' for a, d in b["axes"].items())
                         + " }")
        lines.append("[points]")
        for p, (bi, r) in sorted(self.points.items()):
            if p in self.point_params:
                coords = ", ".join(f'{c} = "{c}_{p}"' for c in "xyz")
            else:
                coords = ", ".join(f'{c} = "{fmt(r[k])}"' for k, c in enumerate("xyz"))
            lines.append(f'{p} = {{ body = "b{bi}", {coords} }}')
        for e in self.elements:
            lines += ["[[elements]]", f'name = "{e["name"]}"', f'a = "{e["a"]}"',
                      f'b = "{e["b"]}"']
            if e["R"] is not None:
                rows = ", ".join("[" + ", ".join(fmt(v) for v in row) + "]" for row in e["R"])
                lines.append(f"axes = [{rows}]")
            for key, (i, j) in self._local_keys():
                lines.append(f'k{key} = "k_{e["name"]}{key}"')
                lines.append(f'c{key} = {fmt(e["c"][i, j])}')
        body0 = self.bodies[0]
        vec = ", ".join(f'"{fmt(v)}"' for v in self.exc_vec)
        mom = ", ".join(fmt(v) for v in self.mom_vec)
        first = self.elements[0]
        lines += ["[[excitations]]", 'name = "F"', f'point = "{self.out_points[0]}"',
                  f"direction = [{vec}]",
                  "[[excitations]]", 'name = "G"', f'dof = "{self.dofs[0]}"',
                  "[[excitations]]", 'name = "Tm"', f'body = "{body0["name"]}"',
                  f"direction = [{mom}]",
                  "[[actuators]]", 'name = "fa"', f'element = "{first["name"]}"',
                  'direction = "z"',
                  "[[actuators]]", 'name = "fp"', f'a = "{self.out_points[1]}"',
                  f'b = "{self.out_points[2]}"', 'direction = "y"']
        lines.append("[outputs]")
        for p in self.out_points:
            for c in "xyz":
                lines.append(f'u{c}_{p} = "u{c}({p})"')
        p0, p1 = self.out_points[:2]
        lines.append(f'quad = "uz({p0}) * ux({p1}) / 2 + uy({p0})"')
        return "\n".join(lines) + "\n"

    @staticmethod
    def _local_keys():
        return (("x", (0, 0)), ("y", (1, 1)), ("z", (2, 2)), ("xy", (0, 1)), ("yz", (1, 2)),
                ("zx", (2, 0)))

    # the direct assembly
    def G(self, point: str) -> np.ndarray:
        n = len(self.dofs)
        if point == "ground":
            return np.zeros((3, n))
        bi, r = self.points[point]
        return point_jacobian(r, self.bodies[bi]["axes"], self.index, n)

    def matrices(self):
        n = len(self.dofs)
        M = np.zeros((n, n))
        for b in self.bodies:
            idx = [self.index[b["axes"][a]] for a in AXES if a in b["axes"]]
            full = sla.block_diag(b["mass"] * np.eye(3), b["J"])
            keep = [k for k, a in enumerate(AXES) if a in b["axes"]]
            M[np.ix_(idx, idx)] += full[np.ix_(keep, keep)]
        K = np.zeros((n, n))
        C = np.zeros((n, n))
        for e in self.elements:
            D = self.G(e["a"]) - self.G(e["b"])
            R = e["R"] if e["R"] is not None else np.eye(3)
            K += D.T @ R.T @ e["k"] @ R @ D
            C += D.T @ R.T @ e["c"] @ R @ D
        b0 = self.bodies[0]
        first = self.elements[0]
        R0 = first["R"] if first["R"] is not None else np.eye(3)
        mom = np.zeros(n)
        for k, a in enumerate(("roll", "pitch", "yaw")):
            mom[self.index[b0["axes"][a]]] = self.mom_vec[k]
        p0, p1, p2 = self.out_points
        B = np.column_stack([
            self.G(p0).T @ self.exc_vec,
            np.eye(n)[0],
            mom,
            (self.G(first["a"]) - self.G(first["b"])).T @ R0[2],
            (self.G(p1) - self.G(p2)).T @ np.array([0.0, 1.0, 0.0]),
        ])
        L = np.vstack([self.G(p)[k] for p in self.out_points for k in range(3)]
                      + [self.G(p0)[1]])
        a, c = self.G(p0)[2], self.G(p1)[0]
        Qq = 0.25 * (np.outer(a, c) + np.outer(c, a))
        return M, C, K, B, L, Qq


def numeric(model, values: dict | None = None):
    """The model's matrices evaluated at the topology defaults (optionally overridden)."""
    vals = dict(model.topology.defaults)
    vals.update(values or {})
    args = [vals[str(s)] for s in model.params]
    f = sp.lambdify(model.params, [model.M, model.C, model.K, model.B, model.L] + model.Q,
                    modules="numpy")
    out = [np.array(x, dtype=float) for x in f(*args)]
    return out[:5] + [out[5:]]


def close(a, b, rtol=RTOL) -> bool:
    scale = max(np.abs(b).max(), 1e-300)
    return np.abs(a - b).max() <= rtol * scale


def write(tmp_path: Path, text: str, name: str = "t.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module", params=[11, 12, 13])
def random_case(request, tmp_path_factory):
    sysm = RandomSystem(request.param)
    path = write(tmp_path_factory.mktemp("rand"), sysm.toml())
    return sysm, derive(load_topology(path))


def test_random_system_matrices(random_case):
    sysm, model = random_case
    assert [str(q) for q in model.q] == sysm.dofs
    M, C, K, B, L, Q = numeric(model)
    Mr, Cr, Kr, Br, Lr, Qr = sysm.matrices()
    for label, got, ref in (("M", M, Mr), ("C", C, Cr), ("K", K, Kr), ("B", B, Br), ("L", L, Lr)):
        assert got.shape == ref.shape, label
        assert close(got, ref), (label, np.abs(got - ref).max(), np.abs(ref).max())
    assert close(Q[-1], Qr)
    assert all(not Qo.any() for Qo in Q[:-1])


def test_random_system_element_terms_reassemble_k_and_c(random_case):
    """The factored form a code generator may use: sum of embedded D^T R^T k R D is K."""
    sysm, model = random_case
    _, C, K, *_ = numeric(model)
    vals = [model.topology.defaults[str(s)] for s in model.params]
    Ks, Cs = np.zeros_like(K), np.zeros_like(C)
    assert [t.name for t in model.element_terms] == [e["name"] for e in sysm.elements]
    for t in model.element_terms:
        R = t.R if t.R is not None else sp.eye(3)
        f = sp.lambdify(model.params, [t.D, R, t.k, t.c], modules="numpy")
        D, Rn, k, c = (np.array(x, dtype=float) for x in f(*vals))
        idx = np.ix_(t.cols, t.cols)
        Ks[idx] += D.T @ Rn.T @ k @ Rn @ D
        Cs[idx] += D.T @ Rn.T @ c @ Rn @ D
    assert close(Ks, K) and close(Cs, C)


def test_random_system_modes_and_response(random_case):
    sysm, model = random_case
    M, C, K, B, L, _ = numeric(model)
    Mr, Cr, Kr, Br, Lr, _ = sysm.matrices()
    lam = sla.eigh(K, M, eigvals_only=True)
    lam_ref = sla.eigh(Kr, Mr, eigvals_only=True)
    assert lam_ref[0] > 0  # grounded: no rigid-body mode
    np.testing.assert_allclose(lam, lam_ref, rtol=RTOL, atol=RTOL * lam_ref.max())
    for f_hz in (3.0, 47.0, 800.0):
        w = 2 * np.pi * f_hz
        H = L @ np.linalg.solve(K - w**2 * M + 1j * w * C, B)
        Hr = Lr @ np.linalg.solve(Kr - w**2 * Mr + 1j * w * Cr, Br)
        assert close(H, Hr), f_hz


def test_random_system_energy_is_the_quadratic_form(random_case):
    """K, C and M are the Hessians of energies that are sums of squares: symmetric, PSD."""
    _, model = random_case
    M, C, K, *_ = numeric(model)
    for mat in (M, C, K):
        assert np.abs(mat - mat.T).max() <= 1e-12 * np.abs(mat).max()
        assert np.linalg.eigvalsh(mat).min() >= -1e-9 * np.abs(mat).max()


# --- free bodies ------------------------------------------------------------------------------

FREE_BODY = """
name = "free-body"
free = true
[parameters]
m = { kind = "mass", default = "150 kg" }
[[bodies]]
name = "block"
mass = "m"
inertia = { xx = 2.5, yy = 4.4, zz = 4.1, xy = -0.17, yz = -0.09, zx = 0.54 }
dofs = { x = "ex", y = "ey", z = "ez", roll = "rx", pitch = "ry", yaw = "rz" }
[points]
p = { body = "block", x = 0.1, y = -0.2, z = 0.05 }
[[excitations]]
name = "F"
point = "p"
direction = "z"
[outputs]
uz_p = "uz(p)"
"""

def test_free_body_has_six_zero_modes(tmp_path):
    model = derive(load_topology(write(tmp_path, FREE_BODY)))
    M, _, K, B, *_ = numeric(model)
    assert model.n == 6 and not K.any()
    lam = sla.eigh(K, M, eigvals_only=True)
    assert np.all(np.abs(lam) == 0.0)
    # a z force at r = (0.1, -0.2, 0.05) does virtual work on (e_z, r x e_z) = (0,0,1, -0.2,-0.1,0)
    np.testing.assert_allclose(B[:, 0], [0, 0, 1, -0.2, -0.1, 0], atol=1e-15)


def test_free_body_refused_without_free_flag(tmp_path):
    text = FREE_BODY.replace("free = true\n", "")
    with pytest.raises(TopologyError, match=r"block.*disconnected.*free = true"):
        load_topology(write(tmp_path, text))


@pytest.mark.parametrize("seed", [21, 22])
def test_free_pair_on_zero_length_springs_has_six_rigid_modes(tmp_path, seed):
    """Two 6-DOF bodies joined by rotated springs whose ends coincide: exactly six zero modes,
    and every rigid motion (t + theta x c per body) is in the null space of K."""
    sysm = RandomSystem(seed, free=True, coincident=True)
    model = derive(load_topology(write(tmp_path, sysm.toml())))
    M, C, K, *_ = numeric(model)
    lam = sla.eigh(K, M, eigvals_only=True)
    scale = lam.max()
    assert np.sum(np.abs(lam) < 1e-9 * scale) == 6, lam
    assert lam[6] > 1e-6 * scale
    n = model.n
    for k in range(6):
        t, th = np.eye(6)[k][:3], np.eye(6)[k][3:]
        v = np.zeros(n)
        for b in sysm.bodies:
            motion = np.concatenate([t + np.cross(th, b["cg"]), th])
            for j, a in enumerate(AXES):
                v[sysm.index[b["axes"][a]]] = motion[j]
        assert np.abs(K @ v).max() <= 1e-9 * np.abs(K).max() * np.abs(v).max()
        assert np.abs(C @ v).max() <= 1e-9 * np.abs(C).max() * np.abs(v).max()


# --- the planar paper files ------------------------------------------------------------------

PLANAR = ("paper", "paper-5dof", "both-active")


@pytest.mark.parametrize("name", PLANAR)
def test_planar_matrices_identical_to_main(name):
    """srepr (structure, symbols with assumptions, exact coefficients) equals the snapshot
    taken from branch main before the 3-D format (commit 0157375)."""
    ref = json.loads(SNAPSHOT.read_text(encoding="utf-8"))[name]
    m = derive(load_topology(TOPOLOGY_DIR / f"{name}.toml"))
    for key in ("M", "C", "K", "B", "L", "T", "Pi"):
        assert sp.srepr(getattr(m, key)) == ref[key], key
    assert [sp.srepr(x) for x in m.Q] == ref["Q"]
    assert [str(s) for s in m.q] == ref["q"]
    assert [str(s) for s in m.params] == ref["params"]
    assert (m.input_names, m.output_names, m.mount_names) == (ref["inputs"], ref["outputs"],
                                                              ref["mount"])


# --- powertrain-3d ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def powertrain():
    topo = load_topology(POWERTRAIN)
    return topo, derive(topo)


def _rot_y(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def test_powertrain_shape(powertrain):
    topo, m = powertrain
    assert m.n == 12 and not m.closed_form_feasible and CLOSED_FORM_MAX_DOF == 8
    assert set(topo.defaults) == set(topo.parameters)
    assert m.input_names == ["F_unb", "T_eng", "f_em1", "f_em2"]
    assert m.input_kinds == ["excitation", "excitation", "actuator", "actuator"]
    assert m.dof_body == ["engine"] * 6 + ["subframe"] * 6
    assert m.dof_axis == list(AXES) * 2
    for em in ("em1", "em2", "em3"):
        for side in ("engine", "subframe"):
            for c in "xyz":
                assert f"{em}_{side}_{c}" in m.output_names
    for b in range(1, 5):
        assert f"b{b}_subframe_z" in m.output_names
    assert set(m.inertia_tensors) == {"engine", "subframe"}
    assert m.T is None and m.Pi is None


def test_powertrain_against_direct_assembly(powertrain):
    """The shipped file, rebuilt by hand from its documented geometry and defaults."""
    topo, m = powertrain
    d = topo.defaults
    M, C, K, B, L, _ = numeric(m)
    axes = {a: f"e_{a}" for a in AXES}
    s_axes = {a: f"s_{a}" for a in AXES}
    index = {q: i for i, q in enumerate(topo.dofs)}

    def G(body, r):
        return point_jacobian(r, axes if body == "engine" else s_axes, index, 12)

    sf = np.array([d["x_sf"], d["y_sf"], d["z_sf"]])
    frames = {"em1": _rot_y(20.0), "em2": _rot_y(-25.0)}
    c10, s10 = np.cos(np.radians(10)), np.sin(np.radians(10))
    frames["em3"] = np.array([[1, 0, 0], [0, s10, -c10], [0, c10, s10]])
    Kr = np.zeros((12, 12))
    Cr = np.zeros((12, 12))
    Dm = {}
    for em in ("em1", "em2", "em3"):
        g = np.array([d[f"{c}_{em}"] for c in "xyz"])
        D = G("engine", g) - G("subframe", g - sf)
        Dm[em] = D
        R = frames[em]
        Kr += D.T @ R.T @ np.diag([d[f"k_{em}{c}"] for c in "xyz"]) @ R @ D
        Cr += D.T @ R.T @ np.diag([d[f"c_{em}{c}"] for c in "xyz"]) @ R @ D
    for b in range(1, 5):
        D = G("subframe", np.array([d[f"{c}_b{b}"] for c in "xyz"]))
        Kr += D.T @ np.diag([d[f"k_b{c}"] for c in "xyz"]) @ D
        Cr += D.T @ np.diag([d[f"c_b{c}"] for c in "xyz"]) @ D
    Je = np.array([[d["J_exx"], d["J_exy"], d["J_ezx"]], [d["J_exy"], d["J_eyy"], d["J_eyz"]],
                   [d["J_ezx"], d["J_eyz"], d["J_ezz"]]])
    Js = np.array([[d["J_sxx"], d["J_sxy"], d["J_szx"]], [d["J_sxy"], d["J_syy"], d["J_syz"]],
                   [d["J_szx"], d["J_syz"], d["J_szz"]]])
    Mr = sla.block_diag(d["m_e"] * np.eye(3), Je, d["m_s"] * np.eye(3), Js)
    assert close(M, Mr) and close(K, Kr) and close(C, Cr)
    unb = np.array([d["x_unb"], d["y_unb"], d["z_unb"]])
    Br = np.column_stack([G("engine", unb)[2], np.eye(12)[3],
                          Dm["em1"].T @ frames["em1"][2], Dm["em2"].T @ frames["em2"][2]])
    assert close(B, Br)
    i = m.output_names.index("em2_subframe_z")
    g2 = np.array([d[f"{c}_em2"] for c in "xyz"])
    assert close(L[i], G("subframe", g2 - sf)[2])
    # plausible rigid-body modes: powertrain 3-25 Hz, subframe above 30 Hz
    f = np.sqrt(sla.eigh(K, M, eigvals_only=True)) / (2 * np.pi)
    assert 3.0 < f[0] and f[5] < 25.0 < 30.0 < f[6] and f[-1] < 200.0
    # torque roll axis of the engine (J^-1 e_x, normalised), as the file header states
    tra = np.linalg.solve(Je, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(tra / np.linalg.norm(tra), [0.9921, 0.0348, -0.1204], atol=1e-4)


def test_powertrain_mounts_unstrained_by_a_common_rigid_motion(powertrain):
    """Engine-side and subframe-side mount points coincide: with the bushings removed, the
    engine and subframe moving as one rigid body strain no mount -> six zero modes."""
    topo, m = powertrain
    off = {f"k_b{c}": 0.0 for c in "xyz"}
    M, _, K, *_ = numeric(m, off)
    lam = sla.eigh(K, M, eigvals_only=True)
    assert np.sum(np.abs(lam) < 1e-9 * lam.max()) == 6


# --- closed-form rule --------------------------------------------------------------------------

def test_closed_form_rule_on_planar():
    m = derive(load_topology(TOPOLOGY_DIR / "paper.toml"))
    assert m.n == 6 and m.closed_form_feasible


ANGLE_AXES = edit('k = { kind = "stiffness", default = "100 N/mm" }',
                  'k = { kind = "stiffness", default = "100 N/mm" }\n'
                  'tilt = { kind = "angle", default = "20 deg" }',
                  edit("axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]",
                       'axes = [["cos(tilt)", 0, "sin(tilt)"], [0, 1, 0], '
                       '["-sin(tilt)", 0, "cos(tilt)"]]'))


def test_axes_from_an_angle_parameter(tmp_path):
    topo = load_topology(write(tmp_path, ANGLE_AXES))
    assert topo.parameters["tilt"] == "angle"
    assert topo.defaults["tilt"] == pytest.approx(np.radians(20.0), rel=1e-15)
    m = derive(topo)
    _, _, K, *_ = numeric(m)
    R = _rot_y(20.0)
    D = point_jacobian([0.1, 0.0, 0.2], {a: q for a, q in zip(AXES, topo.dofs, strict=True)},
                       {q: i for i, q in enumerate(topo.dofs)}, 6)
    assert close(K, D.T @ R.T @ (1e5 * np.eye(3)) @ R @ D)
    # the same frame at another angle, set by the user
    _, _, K2, *_ = numeric(m, {"tilt": 0.7, "k": 2e5})
    R2 = np.array([[np.cos(0.7), 0, np.sin(0.7)], [0, 1, 0], [-np.sin(0.7), 0, np.cos(0.7)]])
    assert close(K2, D.T @ R2.T @ (2e5 * np.eye(3)) @ R2 @ D)


def test_axes_orthonormal_only_at_the_default_angle_are_refused(tmp_path):
    """A frame with sin(2*tilt) is orthonormal at the default tilt = 0 only; the seeded
    random-angle samples catch it."""
    text = edit('["-sin(tilt)", 0, "cos(tilt)"]', '["-sin(2*tilt)", 0, "cos(tilt)"]', ANGLE_AXES)
    text = edit('default = "20 deg"', "default = 0", text)
    with pytest.raises(TopologyError, match=r"elements\.mount\.axes.*orthonormal"):
        load_topology(write(tmp_path, text))
