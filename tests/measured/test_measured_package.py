"""activemount.measured as a package: its public API and its modules, one job each."""

import ast
import importlib
import pkgutil
from pathlib import Path

import activemount.measured as measured

MODULES = sorted(m.name for m in pkgutil.iter_modules(measured.__path__))


def test_the_package_names_its_public_api():
    assert sorted(measured.__all__) == sorted(set(measured.__all__))
    for name in measured.__all__:
        obj = getattr(measured, name)
        assert obj.__module__.split(".")[:2] == ["activemount", "measured"], name
        assert obj.__doc__ and obj.__doc__.strip(), name


def test_every_module_says_its_job():
    assert MODULES == ["files", "fit", "frf", "identify", "jacobian", "measurement", "plots",
                       "records", "secondary"]
    for name in MODULES:
        mod = importlib.import_module(f"activemount.measured.{name}")
        assert mod.__doc__ and mod.__doc__.strip().splitlines()[0], name


def test_no_project_import_inside_a_function():
    """Relative and absolute imports of the project sit at the top of every module (only
    optional third-party packages — scipy, pyuff, zarr — are imported where they are used)."""
    lazy = []
    for path in sorted(Path(measured.__file__).parent.glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "")
                                                         .startswith("activemount")):
                    lazy.append(f"{path.name}:{node.lineno} {ast.unparse(node)}")
                elif isinstance(node, ast.Import) and any(
                        a.name.startswith("activemount") for a in node.names):
                    lazy.append(f"{path.name}:{node.lineno} {ast.unparse(node)}")
    assert not lazy, "\n".join(lazy)
