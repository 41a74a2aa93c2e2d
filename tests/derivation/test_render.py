"""derivation.render: the generated modules, up to date, deterministic, straight-line, their
coefficients equal to the symbolic matrices, staleness that ignores comments and the SymPy
version line."""

from __future__ import annotations

import ast
import importlib
import inspect
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import TOPOLOGY_FILES, _random_values

from derivation import render
from derivation.closed_form import closed_form
from derivation.emitters import DYNAMICS_FUNCTIONS, kernel_spec
from derivation.render import GENERATED_DIR, TOPOLOGY_DIR, render_all, stale_files
from derivation.spec import ROOT, module_name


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


# --- staleness and golden properties ----------------------------------------------------------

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
        # above CLOSED_FORM_MAX_DOF (the 3-D powertrains) or with frequency-dependent axes
        closed = "\nHAS_CLOSED_FORM = True" in f.read_text(encoding="utf-8")
        functions = set(interface.FUNCTIONS) - (set() if closed else
                                                set(interface.CLOSED_FORM_FUNCTIONS))
        assert set(interface.CONSTANTS) | set(interface.OPTIONAL_CONSTANTS) <= defined, f.name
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
