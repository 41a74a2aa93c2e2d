"""The house rules, checked on the sources (issue 22): data flows one way, no import loops,
modules of one job, narrow entry points.

The import graph is read from the sources with ``ast`` and counts imports inside functions
too (a lazy import hides a loop, it does not break it) and the parent packages an import
executes (``import a.b.c`` runs ``a/__init__`` and ``a/b/__init__`` first).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from derivation.render import GENERATED_DIR

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "activemount"
DERIVATION = ROOT / "derivation"
OWN = ("activemount", "derivation")
#: third-party packages that may be imported inside a function (heavy or optional)
LAZY_OK = {"numba", "llvmlite", "scipy", "matplotlib", "mpl_toolkits", "xarray", "pandas",
           "pint", "dask", "distributed", "sympy", "jinja2", "pyuff", "control", "h5py",
           "h5netcdf", "zarr", "numcodecs", "pyarrow", "tqdm", "platformdirs", "yaml",
           "xxhash", "pymoo"}
#: the most lines a hand-written module may have, and the most parameters of a public function
MAX_LINES = 800
MAX_PARAMS = 8


def _modules() -> dict[str, Path]:
    mods = {}
    for base, name in ((SRC, "activemount"), (DERIVATION, "derivation")):
        for p in sorted(base.rglob("*.py")):
            parts = [name, *p.relative_to(base).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = p
    return mods


MODULES = _modules()


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _targets(mod: str, path: Path, node) -> list[str]:
    """The project modules an import statement runs (the module itself, a submodule named in
    ``from pkg import sub``, and every parent package on the way)."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        if node.level:
            base = mod.split(".") if _is_package(path) else mod.split(".")[:-1]
            base = base[: len(base) - node.level + 1]
            target = ".".join(base + ([node.module] if node.module else []))
        else:
            target = node.module or ""
        subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in MODULES]
        names = subs or [target]
    out = []
    for name in names:
        parts = name.split(".")
        for i in range(1, len(parts) + 1):
            prefix = ".".join(parts[:i])
            if prefix in MODULES and prefix != mod and not mod.startswith(prefix + "."):
                out.append(prefix)
    return out


def _in_function(tree) -> set[int]:
    return {id(n) for f in ast.walk(tree) if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef)
            for n in ast.walk(f)}


def _graph():
    edges, lazy = {m: {} for m in MODULES}, []
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        inside = _in_function(tree)
        for node in ast.walk(tree):
            if not isinstance(node, ast.Import | ast.ImportFrom):
                continue
            where = f"{path.relative_to(ROOT)}:{node.lineno}"
            if id(node) in inside:
                relative = isinstance(node, ast.ImportFrom) and node.level > 0
                top = (node.names[0].name if isinstance(node, ast.Import) else
                       node.module or "").split(".")[0]
                if relative or top in OWN:
                    lazy.append(f"{where} imports {ast.unparse(node)} inside a function")
            for t in _targets(mod, path, node):
                edges[mod].setdefault(t, where)
    return edges, lazy


EDGES, LAZY = _graph()


def _cycles(edges) -> list[list[str]]:
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_no_project_import_inside_a_function():
    """Imports of activemount or derivation sit at the top of a module (third-party packages
    that are heavy or optional may be imported where they are used)."""
    assert not LAZY, "\n".join(LAZY)


def test_no_import_cycle():
    cycles = _cycles(EDGES)
    lines = []
    for comp in cycles:
        lines.append(f"cycle of {len(comp)}: {', '.join(comp)}")
        lines += [f"  {a} -> {b} ({EDGES[a][b]})" for a in comp for b in EDGES[a] if b in comp]
    assert not cycles, "\n".join(lines)


def _edges_between(src_prefix: str, dst_prefixes: tuple[str, ...]) -> list[str]:
    return [f"{a} -> {b} ({w})" for a, out in EDGES.items() if a.startswith(src_prefix)
            for b, w in out.items() if b.startswith(dst_prefixes)]


def test_derivation_imports_nothing_from_the_runtime():
    assert not _edges_between("derivation", ("activemount",))


def test_runtime_imports_neither_studies_nor_cli():
    """The runtime sits below the study and the command line: neither is imported from it
    (a study registers what it adds through activemount.extensions)."""
    runtime = [m for m in MODULES if m.startswith("activemount")
               and not m.startswith(("activemount.studies", "activemount.cli"))
               and m not in ("activemount.__main__",)]
    bad = [f"{a} -> {b} ({EDGES[a][b]})" for a in runtime for b in EDGES[a]
           if b.startswith(("activemount.studies", "activemount.cli"))]
    assert not bad, "\n".join(bad)


def test_runtime_imports_only_the_quantities_of_derivation():
    """The runtime derives a user's topology file in a child process
    (``python -m derivation render``); of the symbolic side it imports only the parameter
    kinds and units (no SymPy)."""
    bad = [e for e in _edges_between("activemount", ("derivation",))
           if not e.split(" -> ")[1].startswith(("derivation.quantities ", "derivation "))]
    assert not bad, "\n".join(bad)


HAND_WRITTEN = [p for p in sorted(SRC.rglob("*.py")) + sorted(DERIVATION.rglob("*.py"))]


@pytest.mark.parametrize("path", HAND_WRITTEN, ids=lambda p: str(p.relative_to(ROOT)))
def test_module_does_one_job_in_at_most_800_lines(path):
    n = len(path.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"{path.relative_to(ROOT)} has {n} lines; split it by role"


def _is_kernel(fn) -> bool:
    """A Numba kernel (jitted, or a plain function compiled per topology by _kernels)."""
    text = " ".join(ast.unparse(d) for d in fn.decorator_list)
    return "njit" in text or "jit" in text or "kernel" in text


def _wide_functions() -> list[str]:
    out = []
    for path in HAND_WRITTEN:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef) or node.name.startswith("_"):
                continue
            a = node.args
            names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
            n = len(names) - (1 if names[:1] in (["self"], ["cls"]) else 0)
            if n > MAX_PARAMS and not _is_kernel(node):
                out.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} takes {n}")
    return out


def test_public_functions_take_at_most_8_parameters():
    """Settings dataclasses instead of loose arguments (Numba kernels excepted)."""
    wide = _wide_functions()
    assert not wide, "\n".join(wide)


# --- the runtime does not need the symbolic side ----------------------------------------------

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
            "simulate.simulate(m, {'W': signals.sine(10.0, 400.0)}, duration=0.01)\n"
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
    (tests/topologies/test_files.py checks a derived file then loads without sympy)."""
    files = sorted((ROOT / "src" / "activemount").rglob("*.py")) + sorted(GENERATED_DIR.glob("*.py"))
    assert len(files) >= 5
    bad = {str(f.relative_to(ROOT)): b for f in files if (b := _forbidden_imports(f))}
    assert bad == {}


# --- tests mirror modules -----------------------------------------------------------------------
TESTS = ROOT / "tests"
#: tests of a rule across the code, not of one module (they stay at tests/ top level)
CROSS_CUTTING = ("test_layout.py", "test_docstrings.py", "test_errors.py", "test_paper_names.py",
                 "test_packaging.py", "test_notebooks.py")
#: issue-shaped regressions, one file per theme
REGRESSIONS = TESTS / "regressions"


def mirrored(path: Path, base: Path, tests: Path = TESTS) -> Path:
    """The test module of the module ``path`` (below ``base``): ``test_<name>.py`` in the same
    folders below ``tests`` (``src/activemount/sweep/store.py`` -> ``tests/sweep/
    test_store.py``, a private module without its underscore: ``_version.py`` ->
    ``test_version.py``); a package's ``__init__.py`` (its public API) -> ``test_package.py``."""
    rel = path.relative_to(base)
    name = "package" if path.name == "__init__.py" else path.stem.lstrip("_")
    return tests.joinpath(*rel.parent.parts, f"test_{name}.py")


def _runtime_modules() -> list[Path]:
    """Every hand-written runtime module (``__init__`` and ``__main__`` are entry points; the
    generated modules live in generated/)."""
    return [p for p in sorted(SRC.rglob("*.py")) if p.name not in ("__init__.py", "__main__.py")]


def test_the_mirror_of_a_module_is_its_test_module():
    assert mirrored(SRC / "sweep" / "store.py", SRC) == TESTS / "sweep" / "test_store.py"
    assert mirrored(SRC / "validation.py", SRC) == TESTS / "test_validation.py"
    assert mirrored(SRC / "_kernels" / "binding.py", SRC) == TESTS / "_kernels" / "test_binding.py"
    assert mirrored(SRC / "_version.py", SRC) == TESTS / "test_version.py"
    assert mirrored(SRC / "cli" / "__init__.py", SRC) == TESTS / "cli" / "test_package.py"
    assert mirrored(DERIVATION / "render.py", DERIVATION, TESTS / "derivation") == \
        TESTS / "derivation" / "test_render.py"
    assert len(_runtime_modules()) > 50 and SRC / "sweep" / "store.py" in _runtime_modules()


def test_every_runtime_module_has_its_test_module():
    """``src/activemount/<package>/<module>.py`` is tested in ``tests/<package>/
    test_<module>.py`` (a flat module in ``tests/test_<module>.py``)."""
    missing = [f"{p.relative_to(ROOT)}: write {mirrored(p, SRC).relative_to(ROOT)}"
               for p in _runtime_modules() if not mirrored(p, SRC).is_file()]
    assert not missing, "runtime modules without tests:\n" + "\n".join(missing)


def test_every_test_module_mirrors_a_module():
    """A test module is the mirror of a runtime or derivation module (or of a package's
    ``__init__``), a regression under tests/regressions/, or one of the cross-cutting rule
    tests at the top level: nothing organised another way."""
    mirrors = {mirrored(p, SRC) for p in SRC.rglob("*.py")}
    mirrors |= {mirrored(p, DERIVATION, TESTS / "derivation") for p in DERIVATION.rglob("*.py")}
    stray = [str(p.relative_to(ROOT)) for p in sorted(TESTS.rglob("test_*.py"))
             if p not in mirrors and REGRESSIONS not in p.parents
             and p.relative_to(TESTS).as_posix() not in CROSS_CUTTING]
    assert not stray, "test modules that mirror no module (move them, or name the module):\n" \
        + "\n".join(stray)


def test_no_test_package_takes_the_name_of_an_importable_module(tmp_path):
    """tests/ is on sys.path while the suite runs (its conftest.py is a top-level module), so a
    test folder with an ``__init__.py`` is importable by its name and would shadow a module
    of that name: tests/derivation/ and tests/control/ stay plain folders (derivation,
    python-control), and their test modules keep basenames unique among the plain folders."""
    packages = sorted(d.relative_to(TESTS).parts[0] for d in TESTS.rglob("__init__.py"))
    assert {"sweep", "plotting", "regressions"} <= set(packages)
    code = ("import importlib.util, json, sys\n"
            "print(json.dumps([n for n in sys.argv[1:] if importlib.util.find_spec(n)]))")
    proc = subprocess.run([sys.executable, "-c", code, *sorted(set(packages))], cwd=tmp_path,
                          capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]", f"test packages named like a module: {proc.stdout}"
    plain = [p for p in TESTS.rglob("test_*.py") if not (p.parent / "__init__.py").is_file()]
    names = [p.name for p in plain]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
