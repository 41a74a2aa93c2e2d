"""3-D topologies: the derived M, C, K, B, L, Q against an independent numpy assembly on seeded
random rigid-body systems, free bodies, the shipped powertrain-3d, the planar files unchanged
since main, parameter defaults, and hostile or malformed files.

Tolerances: the symbolic and the numpy paths compute the same double-precision quantities in
a different order, so they agree to ~1e-14 relative; 1e-9 (the issue's figure) leaves room
without hiding a wrong term, which would be O(1).
"""

from __future__ import annotations

import ast
import copy
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import sympy as sp

from derivation.expr import ExpressionError, parse_expression
from derivation.model import CLOSED_FORM_MAX_DOF, derive
from derivation.topology import TopologyError, load_topology

ROOT = Path(__file__).resolve().parent.parent
TOPOLOGY_DIR = ROOT / "derivation" / "topologies"
SNAPSHOT = Path(__file__).parent / "data" / "planar_matrices_main.json"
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


def _table1() -> dict:
    """Table 1 with units, wherever the runtime keeps it (moving to a studies package)."""
    try:
        from activemount.studies.hong2024 import table1
    except ImportError:
        from activemount.params import table1
    return table1()


@pytest.mark.parametrize("name", PLANAR)
def test_planar_defaults_equal_table1(name):
    from activemount.params import to_si

    topo = load_topology(TOPOLOGY_DIR / f"{name}.toml")
    raw = _table1()
    assert set(topo.defaults) == set(topo.parameters)
    for p, kind in topo.parameters.items():
        assert topo.defaults[p] == to_si(raw[p], kind, p), p
    assert topo.defaults["I_1"] == pytest.approx(0.033402, rel=1e-15)
    assert topo.defaults["k_m1z"] == pytest.approx(5.46e6, rel=1e-15)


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


# --- hostile and malformed files -------------------------------------------------------------

BASE = """
name = "base"
description = "one rotated mount"
[parameters]
m = { kind = "mass", default = 10.0 }
J = { kind = "inertia", default = 0.2 }
k = { kind = "stiffness", default = "100 N/mm" }
[[bodies]]
name = "body"
mass = "m"
inertia = { xx = "J", yy = "J", zz = "J" }
dofs = { x = "ex", y = "ey", z = "ez", roll = "rx", pitch = "ry", yaw = "rz" }
[points]
p = { body = "body", x = 0.1, y = 0.0, z = 0.2 }
[[elements]]
name = "mount"
a = "p"
b = "ground"
axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
kx = "k"
ky = "k"
kz = "k"
[[excitations]]
name = "F"
point = "p"
direction = "z"
[outputs]
P = "uz(p)"
"""


def edit(old: str, new: str, text: str = BASE) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def test_base_fixture_loads(tmp_path):
    m = derive(load_topology(write(tmp_path, BASE)))
    assert m.n == 6 and m.input_names == ["F"]


BAD = {
    "axes_not_orthonormal": (edit("[0, 1, 0], [0, 0, 1]]", "[0, 1, 0.001], [0, 0, 1]]"),
                             ["elements.mount.axes", "orthonormal"]),
    "axes_not_3x3": (edit("[0, 1, 0], [0, 0, 1]]", "[0, 1, 0]]"), ["elements.mount.axes"]),
    "axes_with_length": (edit('k = { kind = "stiffness", default = "100 N/mm" }',
                              'k = { kind = "stiffness", default = "100 N/mm" }\n'
                              'a = { kind = "length", default = 1.0 }',
                              edit("[[1, 0, 0],", '[["a", 0, 0],')),
                         ["elements.mount.axes", "'a'", "angle"]),
    "impossible_inertia_triangle": (edit('zz = "J" }', 'zz = "3*J" }'),
                                    ["bodies.body.inertia", "J_xx + J_yy", "J_zz"]),
    "inertia_not_positive_definite": (edit('zz = "J" }', 'zz = "J", xy = "2*J" }'),
                                      ["bodies.body.inertia", "positive definite"]),
    "impossible_inertia_symbolic": (
        edit('J = { kind = "inertia", default = 0.2 }', 'J = "inertia"',
             edit('zz = "J" }', 'zz = "3*J" }')),
        ["bodies.body.inertia", "every value"]),
    "negative_mass_default": (edit("default = 10.0", "default = -10.0"),
                              ["parameters.m.default", "> 0"]),
    "scalar_inertia_three_rotations": (edit('inertia = { xx = "J", yy = "J", zz = "J" }',
                                            'inertia = "J"'),
                                       ["bodies.body", "scalar inertia", "3"]),
    "unknown_dof_axis": (edit('roll = "rx"', 'twist = "rx"'), ["bodies.body.dofs", "twist"]),
    "unknown_dof_in_load": (edit('point = "p"\ndirection = "z"', 'dof = "e_x"'),
                            ["excitations.F.dof", "e_x", "ex"]),
    "unknown_dof_in_order": (edit('[parameters]', 'dof_order = ["ex", "ey", "ez", "rx", "ry", '
                                                  '"rzz"]\n[parameters]'),
                             ["dof_order", "rzz"]),
    "direction_not_unit": (edit('direction = "z"', "direction = [0, 0.5, 0.5]"),
                           ["excitations.F.direction", "unit"]),
    "direction_word": (edit('direction = "z"', 'direction = "up"'), ["excitations.F.direction"]),
    "attribute_access": (edit('mass = "m"', 'mass = "m.__class__"'),
                         ["bodies.body.mass", "attribute access"]),
    "dunder_name": (edit('mass = "m"', 'mass = "__builtins__"'),
                    ["bodies.body.mass", "underscore"]),
    "undeclared": (edit('mass = "m"', 'mass = "m2"'), ["bodies.body.mass", "m2", "[parameters]"]),
    "unknown_output_point": (edit('P = "uz(p)"', 'P = "uz(q)"'), ["outputs.P", "'q'"]),
    "uz_outside_outputs": (edit('mass = "m"', 'mass = "uz(p)"'), ["bodies.body.mass", "outputs"]),
    "reserved_parameter_name": (edit('k = { kind', 'pi = { kind', edit('kx = "k"', 'kx = "pi"')),
                                ["parameters", "'pi'", "reserved"]),
    "point_name_not_identifier": (edit('p = { body', '"p q" = { body'), ["points", "identifier"]),
    "output_name_quote": (edit('P = "uz(p)"', '"P\\"x" = "uz(p)"'), ["outputs", "identifier"]),
    "description_quote": (edit('description = "one rotated mount"',
                               'description = "say \\"hi\\""'), ["description", "quotes"]),
    "description_newline": (edit('description = "one rotated mount"',
                                 'description = "a\\nimport os"'), ["description", "control"]),
    "description_triple_quote": (edit('description = "one rotated mount"',
                                      "description = '''x\"\"\"; import os; \"\"\"'''"),
                                 ["description", "quotes"]),
    "label_newline": (BASE + '[labels]\nP = "a\\nb"\n', ["labels.P"]),
    "label_unknown": (BASE + '[labels]\nQ = "a"\n', ["labels", "Q"]),
    "default_pint_bomb": (edit('default = "100 N/mm"', 'default = "9**9**9 N/mm"'),
                          ["parameters.k.default", "cannot read"]),
    "default_not_number": (edit('default = "100 N/mm"', 'default = [1, 2]'),
                           ["parameters.k.default"]),
    "default_wrong_unit": (edit('default = "100 N/mm"', 'default = "100 kg"'),
                           ["parameters.k.default"]),
    "unknown_kind": (edit('kind = "stiffness"', 'kind = "stiffnes"'), ["parameters.k", "stiffnes"]),
    "topology_name": (edit('name = "base"', 'name = "a b\\nc"'), ["name"]),
    "no_excitation": (edit('[[excitations]]\nname = "F"\npoint = "p"\ndirection = "z"\n', ""),
                      ["excitations"]),
    "load_two_kinds": (edit('point = "p"\ndirection = "z"', 'point = "p"\ndof = "ex"'),
                       ["excitations.F", "exactly one"]),
    "element_same_point": (edit('b = "ground"', 'b = "p"'), ["elements.mount", "same point"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_file_one_line_error(tmp_path, case):
    text, needles = BAD[case]
    path = write(tmp_path, text, f"{case}.toml")
    with pytest.raises(TopologyError) as info:
        derive(load_topology(path))
    msg = str(info.value)
    assert "\n" not in msg and len(msg) < 400, msg
    assert msg.startswith(f"{path.name}: "), msg
    for needle in needles:
        assert needle in msg, f"{needle!r} not in {msg!r}"


# --- nothing in a file can execute code ------------------------------------------------------

def _marker_variants(marker: Path) -> list[str]:
    m = str(marker)
    return [
        f"__import__('os').system('touch {m}') + m",
        f"m + __import__('os').system('touch {m}')",
        f"().__class__.__base__.__subclasses__()[0]('touch {m}')",
        f"(lambda: __import__('os').system('touch {m}'))()",
        f"f'{{__import__(\"os\").system(\"touch {m}\")}}'",
        f"eval(\"__import__('os').system('touch {m}')\")",
        f"exec('open(\"{m}\", \"w\")')",
        f"open('{m}', 'w')",
        f"[__import__('os').system('touch {m}') for _ in (1,)]",
        f"m if __import__('os').system('touch {m}') else m",
        f"sqrt.__globals__['__builtins__']['__import__']('os').system('touch {m}')",
        f"Symbol('x').__class__.__init__.__globals__['os'].system('touch {m}')",
        f"S('__import__(\"os\").system(\"touch {m}\")')",
    ]


@pytest.mark.parametrize("field", ["mass", "offset", "stiffness", "axes", "direction", "output",
                                   "inertia"])
def test_no_expression_executes_code(tmp_path, field):
    marker = tmp_path / "pwned"
    for k, evil in enumerate(_marker_variants(marker)):
        q = json.dumps(evil)  # a TOML basic string is a JSON string
        anchors = {"mass": ('mass = "m"', f"mass = {q}"),
                   "offset": ("x = 0.1, y = 0.0", f"x = {q}, y = 0.0"),
                   "stiffness": ('kz = "k"', f"kz = {q}"),
                   "axes": ("[[1, 0, 0],", f"[[{q}, 0, 0],"),
                   "direction": ('direction = "z"', f"direction = [0, 0, {q}]"),
                   "output": ('P = "uz(p)"', f"P = {q}"),
                   "inertia": ('xx = "J"', f"xx = {q}")}
        path = write(tmp_path, edit(*anchors[field]), f"evil{k}.toml")
        with pytest.raises(TopologyError) as info:
            derive(load_topology(path))
        msg = str(info.value)
        assert "\n" not in msg and msg.startswith(f"{path.name}: "), msg
        assert len(msg) < 400, msg
        assert not marker.exists(), f"{evil!r} ran"


def test_random_token_soup_only_raises_expression_error():
    """Seeded random expressions over a hostile token set: a SymPy expression or an
    ExpressionError, never another exception, and never more than the size limits."""
    rng = np.random.default_rng(7)
    tokens = ["m", "k", "1", "2.5", "1e308", "0", "(", ")", "+", "-", "*", "/", "**", "9", "pi",
              "sqrt(", "sin(", "atan2(", ",", ".", "__", "_", "'", '"', "[", "]", "lambda",
              ":", "import", "os", "{", "}", "f'", "=", "<", "if", "else", "^", "%", "@", "\\",
              "\n", "\x00", "é", "uz(", "p", ";", "#", " "]
    names = {"m": sp.Symbol("m", real=True), "k": sp.Symbol("k", real=True)}
    seen_ok = 0
    for _ in range(3000):
        text = "".join(rng.choice(tokens, size=int(rng.integers(1, 25))))
        try:
            expr = parse_expression(text, names)
        except ExpressionError as exc:
            assert "\n" not in str(exc)
            continue
        assert isinstance(expr, sp.Expr) and expr.free_symbols <= set(names.values())
        seen_ok += 1
    assert seen_ok > 10  # the soup does produce some valid arithmetic


def test_long_and_deep_expressions_refused_quickly():
    names = {"m": sp.Symbol("m", real=True)}
    for text in ("m+" * 1500 + "m", "(" * 500 + "m" + ")" * 500, "m**16**16",
                 "((m+1)**16)**16", "9**9**9**9", "10.0**300*10", "exp(1000)"):
        with pytest.raises(ExpressionError):
            parse_expression(text, names)


def test_topology_path_with_newline_is_one_line(tmp_path):
    path = write(tmp_path, BASE, "a\nb.toml")
    with pytest.raises(TopologyError) as info:
        load_topology(path)
    assert "\n" not in str(info.value)


OWN_FILES = ("topology/structure.py", "topology/reader.py", "topology/sections.py",
             "topology/loader.py", "model.py", "expr.py", "quantities.py")
FORBIDDEN_CALLS = {"sympify", "eval", "exec", "parse_expr", "S", "__import__"}


@pytest.mark.parametrize("name", OWN_FILES)
def test_derivation_reads_no_text_with_eval_or_sympify(name):
    """The file-facing modules never call sympify/eval/exec/parse_expr (SymPy's S(...) on a
    string is sympify too)."""
    tree = ast.parse((ROOT / "derivation" / name).read_text(encoding="utf-8"))
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            fn = node.func
            fname = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", "")
            if fname in FORBIDDEN_CALLS or (fname == "compile" and isinstance(fn, ast.Name)):
                bad.append((fname, node.lineno))
    assert bad == []


def test_shipped_files_parse_as_toml():
    files = sorted(TOPOLOGY_DIR.glob("*.toml"))
    assert POWERTRAIN in files and len(files) >= 4
    for f in files:
        raw = tomllib.loads(f.read_text(encoding="utf-8"))
        load_topology(f)
        assert raw["name"] == f.stem


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"


def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, path + (i,))
    yield path


HOSTILE_VALUES = [[1], {}, {"x": 1}, True, 5, -1.5, "", "x", "ground", "__class__", [[]],
                  "1/0", "nan", float("inf")]


FUZZ_BASE = edit("[points]\n", '[points]\np2 = { body = "body", x = -0.1, y = 0.3 }\n',
                 edit("[parameters]", 'dof_order = ["ex", "ey", "ez", "rx", "ry", "rz"]\n'
                                      "[parameters]")) + """
[[excitations]]
name = "T"
body = "body"
direction = [0.6, 0, "0.8"]
[[actuators]]
name = "fa"
element = "mount"
direction = "x"
[[actuators]]
name = "fb"
a = "p"
b = "p2"
direction = "y"
[labels]
P = "vertical at p"
[mount_coordinates]
names = ["ex", "ey", "P", "rx", "ry", "rz"]
"""


def test_fuzz_base_loads(tmp_path):
    m = derive(load_topology(write(tmp_path, FUZZ_BASE)))
    assert m.input_names == ["F", "T", "fa", "fb"] and m.T is not None


def test_every_field_with_a_wrong_type_is_a_one_line_error(tmp_path):
    """Replace every node of a valid file by hostile values of other types: the loader and
    derive either accept the file or raise a one-line TopologyError, nothing else."""
    base = tomllib.loads(FUZZ_BASE)
    outcomes = {"ok": 0, "error": 0}
    for k, path in enumerate(_leaves(base)):
        if not path:
            continue
        for j, bad in enumerate(HOSTILE_VALUES):
            raw = copy.deepcopy(base)
            node = raw
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = bad
            text = "\n".join(f"{json.dumps(key)} = {_toml_value(v)}" for key, v in raw.items())
            f = write(tmp_path, text, f"h{k}_{j}.toml")
            try:
                derive(load_topology(f))
                outcomes["ok"] += 1
            except TopologyError as exc:
                assert "\n" not in str(exc) and str(exc).startswith(f"{f.name}: "), str(exc)
                outcomes["error"] += 1
    assert outcomes["error"] > 200 and outcomes["ok"] > 5, outcomes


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
