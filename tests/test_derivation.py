"""Symbolic side: the derived matrices against the paper's equations, closed forms, topology
validation, generated-file staleness, and the runtime's independence from sympy/jinja2."""

from __future__ import annotations

import ast
import importlib
import inspect
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from derivation import render
from derivation.closed_form import closed_form, compliance_entry, kappa_values
from derivation.emitters import DYNAMICS_FUNCTIONS, Layout, kernel_spec
from derivation.model import derive
from derivation.render import GENERATED_DIR, TOPOLOGY_DIR, render_all, stale_files
from derivation.spec import ROOT, Function, KernelSpec, module_name
from derivation.topology import TopologyError, load_topology

TOPOLOGY_FILES = {"paper": "paper.toml", "paper-5dof": "paper-5dof.toml",
                  "both-active": "both-active.toml"}


def S(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


@pytest.fixture(scope="module")
def models():
    return {name: derive(load_topology(TOPOLOGY_DIR / f)) for name, f in TOPOLOGY_FILES.items()}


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


# --- 1. M, C, K, B against Eq. 4-7 ---------------------------------------------------------------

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


# --- 2. Pi against Eq. 9 -------------------------------------------------------------------------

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


# --- 3. outputs ----------------------------------------------------------------------------------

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


# --- generated coefficients equal the symbolic matrices -----------------------------------------

def _random_values(model, rng) -> dict:
    ranges = {"mass": (0.05, 5.0), "inertia": (1e-3, 0.1), "stiffness": (1e4, 1e7),
              "damping": (1.0, 500.0), "length": (0.01, 0.3),
              "coupling_stiffness": (1e4, 1e7), "coupling_damping": (1.0, 500.0)}
    vals = {}
    for sym in model.params:
        kind = model.topology.parameters[str(sym)]
        lo, hi = ranges[kind]
        vals[sym] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    for pre in ("k", "c"):
        for mount in ("m2", "m3"):
            z, x = vals[S(f"{pre}_{mount}z")], vals[S(f"{pre}_{mount}x")]
            vals[S(f"{pre}_{mount}zx")] = float(rng.uniform(-0.5, 0.5) * np.sqrt(z * x))
    return vals


@pytest.mark.parametrize("name", list(TOPOLOGY_FILES))
def test_generated_coefficients_match_symbolic(models, name):
    m = models[name]
    kern = importlib.import_module(f"activemount.generated.{module_name(name)}")
    assert tuple(str(s) for s in m.params) == kern.PARAM_NAMES
    rng = np.random.default_rng(1234)
    n, n_in, n_out = m.n, m.B.shape[1], len(m.output_names)
    for _ in range(3):
        vals = _random_values(m, rng)
        p = np.array([vals[s] for s in m.params])
        c = np.empty(kern.NCOEF)
        kern.coefficients(p, c)

        def num(mat, vals=vals):
            return np.array(mat.xreplace(vals).evalf(), dtype=float)

        blocks = [("M", kern.OFF_M, m.M), ("C", kern.OFF_C, m.C), ("K", kern.OFF_K, m.K),
                  ("B", kern.OFF_B, m.B), ("L", kern.OFF_L, m.L), ("T", kern.OFF_T, m.T),
                  ("Pi", kern.OFF_PI, m.Pi)]
        for label, off, mat in blocks:
            ref = num(mat)
            got = c[off:off + ref.size].reshape(ref.shape)
            np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max(),
                                       err_msg=f"{name}: block {label}")
        Q = c[kern.OFF_Q:kern.OFF_Q + n_out * n * n].reshape(n_out, n, n)
        for o in range(n_out):
            np.testing.assert_allclose(Q[o], num(m.Q[o]), rtol=1e-13, atol=1e-15)
    assert (kern.NDOF, kern.NINPUT, kern.NOUTPUT) == (n, n_in, n_out)
    assert kern.FORCE_COLUMNS == tuple(closed_form(m).columns)


# --- 4. closed form ------------------------------------------------------------------------------

def test_closed_form_det_and_compliance(models):
    m = models["paper-5dof"]
    cf = closed_form(m)
    omega = sp.Symbol("omega", positive=True)
    kv = kappa_values(m, cf, omega)
    rng = np.random.default_rng(2024)
    vals = _random_values(m, rng)
    M = np.array(m.M.xreplace(vals).evalf(), dtype=float)
    C = np.array(m.C.xreplace(vals).evalf(), dtype=float)
    K = np.array(m.K.xreplace(vals).evalf(), dtype=float)
    T = np.array(m.T.xreplace(vals).evalf(), dtype=float)
    det_expr = cf.expand(cf.det)
    assert det_expr.free_symbols <= set(cf.entries)
    entries = {(j, k): compliance_entry(m, cf, j, k) for j in range(m.n) for k in cf.columns}
    entries = {key: (cf.expand(num), cf.expand(den)) for key, (num, den) in entries.items()}
    for f_hz in (37.0, 400.0, 2100.0):
        w = 2 * np.pi * f_hz
        kap_num = {s: complex(v.xreplace(vals).xreplace({omega: w}).evalf())
                   for s, v in kv.items()}
        kappa = -w**2 * M + 1j * w * C + K
        det_ref = np.linalg.det(kappa)
        det_cf = complex(det_expr.xreplace(kap_num).evalf())
        assert abs(det_cf - det_ref) < 1e-10 * abs(det_ref), (f_hz, det_cf, det_ref)
        H = T @ np.linalg.inv(kappa)
        scale = np.abs(H[:, cf.columns]).max()
        for (j, k), (num, den) in entries.items():
            # The numerator carries T's parameters as well as kap_i_j symbols.
            h = (complex(num.xreplace(vals).xreplace(kap_num).evalf())
                 / complex(den.xreplace(kap_num).evalf()))
            assert abs(h - H[j, k]) < 1e-10 * scale, (f_hz, j, k, h, H[j, k])


# --- 5. malformed topology files -----------------------------------------------------------------

BASE_TEXT = (TOPOLOGY_DIR / "paper-5dof.toml").read_text(encoding="utf-8")


def _edit(old: str, new: str, text: str = BASE_TEXT) -> str:
    assert text.count(old) == 1, f"edit anchor {old!r} not unique"
    return text.replace(old, new)


DISCONNECTED = _edit(
    '[points]\n',
    '[[bodies]]\nname = "loose"\nmass = "m_1"\ndofs = { z = "eps_loose" }\n\n'
    '[points]\nloose_p = { body = "loose" }\n',
    _edit('dof_order = ["eps_1z", "eps_2z", "eps_ac1z", "theta_1y", "theta_2y"]',
          'dof_order = ["eps_1z", "eps_2z", "eps_ac1z", "theta_1y", "theta_2y", "eps_loose"]',
          _edit('names = ["P1", "P2", "eps_ac1z", "P4", "P5_vert"]',
                'names = ["P1", "P2", "eps_ac1z", "P4", "P5_vert", "eps_loose"]')),
)


MALFORMED = {
    "unknown_body": (_edit('src_m1 = { body = "source", x = "l_s1" }',
                           'src_m1 = { body = "sourse", x = "l_s1" }'), ["sourse", "src_m1"]),
    "unknown_point": (_edit('a = "src_m1"\nb = "rcv_m1"', 'a = "src_m1"\nb = "rcv_mX"'),
                      ["rcv_mX", "mount_1"]),
    "disconnected_body": (DISCONNECTED, ["loose"]),
    "unknown_kind": (_edit('l_r5 = { kind = "length"', 'l_r5 = { kind = "lengths"'),
                     ["l_r5", "lengths"]),
    "undeclared_output_name": (_edit('P1 = "uz(src_m1)"', 'P1 = "uz(src_m1) + foo * theta_1y"'),
                               ["foo", "P1"]),
    "cubic_output": (_edit('P1 = "uz(src_m1)"', 'P1 = "uz(src_m1) * theta_1y**2"'),
                     ["P1", "3"]),
    "base_not_a_name": (_edit('name = "paper-5dof"', 'name = "paper-5dof"\nbase = "a b"'),
                        ["base", "a b"]),
    "base_is_itself": (_edit('name = "paper-5dof"', 'name = "paper-5dof"\nbase = "paper-5dof"'),
                       ["base", "paper-5dof"]),
}


def test_disconnected_fixture_is_valid_toml():
    import tomllib

    raw = tomllib.loads(DISCONNECTED)
    assert [b["name"] for b in raw["bodies"]][-1] == "loose"
    assert raw["dof_order"][-1] == "eps_loose"


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_topology(tmp_path, case):
    text, names = MALFORMED[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(TopologyError) as info:
        derive(load_topology(path))
    msg = str(info.value)
    assert "\n" not in msg, msg
    assert path.name in msg, msg
    for n in names:
        assert n in msg, f"{n!r} not in {msg!r}"


def test_base_topology_shares_identical_kernels(models):
    """both-active (base = paper-5dof) imports exactly the kernels whose derived code equals
    paper-5dof's, and renders the others; on its own (a topology file) it renders all."""
    own = kernel_spec(models["both-active"])
    base = kernel_spec(models["paper-5dof"])
    shared = kernel_spec(models["both-active"], base)
    assert {f.name for f in shared.shared} == {f.name for f in own.functions
                                               if f in set(base.functions)}
    assert {"coefficients_mck", "coefficient_jacobian_mck"} <= {f.name for f in shared.shared}
    assert shared.functions + shared.shared != own.functions  # split, not dropped
    assert sorted(f.name for f in shared.functions + shared.shared) == \
        sorted(f.name for f in own.functions)
    ba = importlib.import_module("activemount.generated.both_active")
    p5 = importlib.import_module("activemount.generated.paper_5dof")
    for f in shared.shared:
        assert getattr(ba, f.name) is getattr(p5, f.name), f.name


def test_jacobian_segments_and_mirrors_are_exact(models, monkeypatch):
    """The generated dc/dp (distinct segments computed, repeats copied by slices, entries
    below the diagonals mirrored) equals every symbolic derivative, lambdified, at seeded
    random parameters: the copies and mirrors put each value where the derivation says.
    Run as plain Python (``py_func``: the 12-DOF Jacobian takes minutes to compile).
    Tolerance 1e-12 relative to the row's scale: the same expressions, evaluated in another
    order by lambdify."""
    from derivation.sensitivity import coefficient_sensitivities, split_repeated_segments

    rng = np.random.default_rng(11)
    for name in ("paper", "both-active", "powertrain-3d"):
        m = models.get(name) or derive(load_topology(TOPOLOGY_DIR / f"{name}.toml"))
        kern = importlib.import_module(f"activemount.generated.{module_name(name)}")
        monkeypatch.setattr(kern, "coefficient_jacobian_mck",
                            kern.coefficient_jacobian_mck.py_func)
        layout = Layout.of(m)
        entries = coefficient_sensitivities(m, [(i, e) for i, e, _ in layout.entries])
        explicit, copies = split_repeated_segments(entries, layout.blocks)
        assert copies and len(explicit) < len(entries)
        p = np.array([v if v == v and v != 0 else 0.05 for v in kern.PARAM_DEFAULTS])
        p *= rng.uniform(0.5, 1.5, p.size)
        dc = np.full((kern.NPARAM, kern.NCOEF), np.nan)
        kern.coefficient_jacobian.py_func(p, dc)
        ref = np.zeros_like(dc)
        f = sp.lambdify(m.params, [e for _, _, e in entries], "math")
        for (pi, ci, _), v in zip(entries, f(*p), strict=True):
            ref[pi, ci] = v
        scale = np.abs(ref).max(axis=1, keepdims=True) + 1e-300
        assert np.all(np.abs(dc - ref) <= 1e-12 * scale), name


def test_unmodified_copy_loads(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(BASE_TEXT, encoding="utf-8")
    assert derive(load_topology(path)).n == 5


# --- 6. staleness and golden properties ----------------------------------------------------------

@pytest.fixture(scope="module")
def rendered():
    return render_all()


def test_generated_up_to_date(rendered):
    stale = stale_files(rendered)
    assert stale == {}, ("generated/ is stale; run `make derive` and commit generated/:\n"
                         + "".join(stale.values())[:4000])


def test_render_deterministic(rendered):
    assert render_all() == rendered


def test_generated_headers(rendered):
    files = sorted(GENERATED_DIR.glob("*.py"))
    assert {f"generated/{f.name}" for f in files} == set(rendered)
    for f in files:
        head = "".join(f.read_text(encoding="utf-8").splitlines(True)[:6])
        assert "Do not edit by hand" in head, f.name
        template = "index.py.j2" if f.name == "__init__.py" else "kernels.py.j2"
        assert f"derivation/templates/{template}" in head, f.name
        assert "sha256" in head, f.name
        assert re.search(r"\b[0-9a-f]{64}\b", head), f.name
        if template == "kernels.py.j2":
            assert re.search(r"^# Derived with SymPy \d+\.\d+", head, re.MULTILINE), f.name


def _generated_modules():
    return [f for f in sorted(GENERATED_DIR.glob("*.py")) if f.name != "__init__.py"]


def test_generated_code_is_straight_line():
    """generated/ holds only topology-dependent code: no loop, comprehension or class in any
    generated module (the loops and solvers live in activemount._kernels), and every module
    provides the names the runtime binds to (activemount._kernels.interface)."""
    from activemount._kernels import interface

    files = _generated_modules()
    assert len(files) == len(list(TOPOLOGY_DIR.glob("*.toml")))
    loops = (ast.For, ast.While, ast.ListComp, ast.SetComp, ast.DictComp, ast.GeneratorExp,
             ast.ClassDef, ast.Lambda)
    for f in files:
        tree = ast.parse(f.read_text(encoding="utf-8"))
        bad = [type(n).__name__ for n in ast.walk(tree) if isinstance(n, loops)]
        assert bad == [], (f.name, bad)
        defined = {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets
                   if isinstance(t, ast.Name)}
        defined |= {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        closed = f.name != "powertrain_3d.py"  # 12 DOF: above CLOSED_FORM_MAX_DOF
        functions = set(interface.FUNCTIONS) - (set() if closed else
                                                set(interface.CLOSED_FORM_FUNCTIONS))
        assert set(interface.CONSTANTS) <= defined, f.name
        # functions defined here or imported from the base topology's generated module
        # (identical derived code): the required ones, the interface's optional ones and
        # the dynamics helpers, nothing else; only generated modules are imported from
        imported = {a.asname or a.name for n in tree.body if isinstance(n, ast.ImportFrom)
                    and n.level == 1 for a in n.names}
        assert all(n.module in {m.stem for m in files} for n in tree.body
                   if isinstance(n, ast.ImportFrom) and n.level == 1), f.name
        found = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)} | imported
        allowed = functions | set(interface.OPTIONAL_FUNCTIONS) | set(DYNAMICS_FUNCTIONS)
        assert functions <= found <= allowed, f.name
        assert f"HAS_CLOSED_FORM = {closed}" in f.read_text(encoding="utf-8"), f.name


LABEL = re.compile(r"^    ((?:(?:c|adj|y1|y0|y2|x)\[\d+(?:, \d+)?\] = )+).*  # (.+)$")
TARGET = re.compile(r"(c|adj|y1|y0|y2|x)\[(\d+)(?:, (\d+))?\] = ")


@pytest.mark.parametrize("name", list(TOPOLOGY_FILES))
def test_output_comments_name_the_entries_they_fill(name):
    """Each generated output assignment says which entry it fills; the comment must agree
    with the index (c[idx] = ...  # K[i, j] means idx = OFF_K + i NDOF + j).  A chained
    assignment of one value (c[a] = c[b] = ...  # K[i, j], K[j, i]) names every target, in
    order."""
    kern = importlib.import_module(f"activemount.generated.{module_name(name)}")
    n, ni = kern.NDOF, kern.NINPUT
    cols = {"M": n, "C": n, "K": n, "B": ni, "L": n, "T": n, "Pi": n}
    seen = {"c": 0, "adj": 0, "y1": 0, "x": 0}
    lines = (GENERATED_DIR / f"{module_name(name)}.py").read_text().splitlines()
    phasors = kern.output_phasors.py_func
    if phasors.__module__ != kern.__name__:  # imported from the base topology's module
        lines += inspect.getsource(phasors).splitlines()
    filled = []  # (array, index, second index, label, line)
    for line in lines:
        m = LABEL.match(line)
        if not m:
            continue
        targets = TARGET.findall(m.group(1))
        labels = re.split(r", (?=[A-Za-z])", m.group(2)) if len(targets) > 1 else [m.group(2)]
        assert len(labels) == len(targets), line
        filled += [(arr, int(i), j, label, line)
                   for (arr, i, j), label in zip(targets, labels, strict=True)]
    for arr, i, j, label, line in filled:
        seen[arr] = seen.get(arr, 0) + 1
        if arr == "c":
            q = re.fullmatch(r"Q\[(\d+)\]\[(\d+), (\d+)\]", label)
            if q:
                o, a, b = map(int, q.groups())
                assert i == kern.OFF_Q + o * n * n + a * n + b, line
                continue
            blk = re.fullmatch(r"(M|C|K|B|L|T|Pi)\[(\d+), (\d+)\]", label)
            assert blk, line
            off = getattr(kern, f"OFF_{blk.group(1).upper()}")
            assert i == off + int(blk.group(2)) * cols[blk.group(1)] + int(blk.group(3)), line
        elif arr == "adj":
            a, col = map(int, re.fullmatch(r"adjugate\[(\d+), (\d+)\]", label).groups())
            assert (a, col) == (i, kern.FORCE_COLUMNS[int(j)]), line
        elif arr == "x":
            assert label == kern.DOF_NAMES[i], line
        else:
            assert label.split(":")[0] == kern.OUTPUT_NAMES[i], line
    assert seen["c"] > 3 * n and seen["adj"] == n * kern.NCOLUMN and seen["x"] == n
    assert seen["y1"] == kern.NOUTPUT
    written = [i for arr, i, *_ in filled if arr == "c"]
    assert len(written) == len(set(written)), "an entry of c written twice"


def test_kernel_spec_is_typed_and_hashes_what_it_renders(models, tmp_path, monkeypatch):
    """The template input is a KernelSpec of Functions (inputs / intermediates / outputs);
    the derivation hash is a function of the derived code and the templates only."""
    import dataclasses

    spec = render.module_spec(models["paper-5dof"])
    assert isinstance(spec, KernelSpec)
    assert all(isinstance(f, Function) for f in spec.functions)
    coef = next(f for f in spec.functions if f.name == "coefficients_mck")
    # the parameters it reads, unpacked in PARAM_NAMES order from one slice of p
    assert len(coef.inputs) == 1 and coef.inputs[0].expr == "p[0:31]"
    assert re.findall(r"\w+", coef.inputs[0].target) == list(models["paper-5dof"].topology
                                                           .parameters)[:31]
    assert all(ln.comment for ln in coef.outputs)
    kern = importlib.import_module("activemount.generated.paper_5dof")
    assert spec.derivation_hash == kern.DERIVATION_HASH
    assert render.derivation_hash(spec) == spec.derivation_hash  # the hash field is excluded
    # another SymPy version alone changes nothing; another expression does
    assert render.derivation_hash(dataclasses.replace(spec, sympy_version="0.0")) == \
        spec.derivation_hash
    line = coef.outputs[5]
    other = dataclasses.replace(coef, outputs=coef.outputs[:5] + (
        dataclasses.replace(line, expr=line.expr + " + 1"),) + coef.outputs[6:])
    changed = dataclasses.replace(spec, functions=(other,) + spec.functions[1:])
    assert render.derivation_hash(changed) != spec.derivation_hash
    # ... and so does a template
    for f in render.TEMPLATE_DIR.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / render.MACRO_TEMPLATE).write_text(
        (tmp_path / render.MACRO_TEMPLATE).read_text() + "{# edited #}\n")
    monkeypatch.setattr(render, "TEMPLATE_DIR", tmp_path)
    assert render.derivation_hash(spec) != spec.derivation_hash


def test_comments_in_derivation_sources_do_not_change_the_output(tmp_path):
    """A copy of derivation/ with a comment added to model.py and a docstring changed in
    render.py renders byte-identical generated/ files (same derivation hashes)."""
    import shutil

    root = tmp_path / "root"
    shutil.copytree(ROOT / "derivation", root / "derivation",
                    ignore=shutil.ignore_patterns("__pycache__"))
    model = root / "derivation" / "model.py"
    model.write_text("# a comment that derives nothing\n" + model.read_text())
    rd = root / "derivation" / "render.py"
    text = rd.read_text()
    assert text.startswith('"""Render generated/')
    rd.write_text(text.replace('"""Render generated/', '"""Renders generated/', 1))
    code = ("import json, sys\n"
            "from derivation import render\n"
            "assert render.ROOT.resolve() == __import__('pathlib').Path.cwd().resolve()\n"
            "print(json.dumps(render.render_all()))\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    import json

    assert json.loads(proc.stdout) == render_all()


def test_sympy_version_line_is_not_staleness(rendered):
    text = rendered["generated/paper.py"]
    other = re.sub(r"^# Derived with SymPy .*$", "# Derived with SymPy 0.0.1", text,
                   flags=re.MULTILINE)
    assert other != text and render.same_output(other, text)
    assert not render.same_output(text.replace("c[0] = ", "c[0] = 2 * ", 1), text)


# --- 7. the runtime does not need the symbolic side ----------------------------------------------

def test_runtime_does_not_import_sympy(tmp_path):
    """The runtime works with sympy and jinja2 made unimportable, and of derivation/ it
    imports the dependency-free quantities module only.

    (Blocking is the precise test: pint imports dask when it is installed, and dask's widgets
    import jinja2 — a third-party optional path, not ours.)"""
    code = ("import sys\n"
            "for name in ('sympy', 'jinja2'):\n"
            "    sys.modules[name] = None  # any import of them now raises ImportError\n"
            "import activemount\n"
            "from activemount import Model\n"
            "from activemount.timedomain import signals, simulate\n"
            "m = Model('paper-5dof')\n"
            "m.frequency_response(freq=[400.0]); m.modes()\n"
            "simulate.simulate(m, {'W': signals.sine()}, duration=0.01)\n"
            "from activemount.studies.hong2024.cases import run_cases; run_cases(m)\n"
            "bad = [k for k in sys.modules if sys.modules[k] is not None and (\n"
            "       k.split('.')[0] == 'sympy' or k.split('.')[0] == 'derivation'\n"
            "       and k not in ('derivation', 'derivation.quantities'))]\n"
            "print(bad)\n"
            "sys.exit(1 if bad else 0)\n")
    assert Path(tmp_path).resolve() != ROOT
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


FORBIDDEN = ("sympy", "jinja2", "derivation")
#: the one module of derivation/ the runtime imports (no SymPy)
ALLOWED = "derivation.quantities"


def _forbidden_imports(path: Path) -> list[str]:
    """The modules of ``FORBIDDEN`` that ``path`` imports (statements or import_module calls),
    ``ALLOWED`` left out."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            # ``from derivation import quantities`` imports derivation.quantities
            found += [f"{node.module}.{a.name}" if node.module == "derivation" else node.module
                      for a in node.names]
        elif isinstance(node, ast.Call):
            fn = node.func
            fname = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", "")
            if fname in ("import_module", "__import__") and node.args:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    found.append(arg.value)
    return sorted({name for name in found if name.split(".")[0] in FORBIDDEN
                   and name != ALLOWED and not name.startswith(ALLOWED + ".")})


def test_runtime_sources_have_no_symbolic_imports():
    """Of the symbolic side the runtime (and generated/) imports derivation.quantities only:
    a user topology file is derived by ``python -m derivation render`` in a child process
    (tests/test_topology_files.py checks a derived file then loads without sympy)."""
    files = sorted((ROOT / "src" / "activemount").rglob("*.py")) + sorted(GENERATED_DIR.glob("*.py"))
    assert len(files) >= 5
    bad = {str(f.relative_to(ROOT)): b for f in files if (b := _forbidden_imports(f))}
    assert bad == {}
