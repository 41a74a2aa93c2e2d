"""The notebooks in notebooks/ run top to bottom and are committed without outputs.

Every ``notebooks/*.ipynb`` is picked up automatically.  Execution goes through
tools/run_notebooks.py (the `make notebooks` target), which starts each notebook in a fresh
kernel of this interpreter — no registered kernelspec is needed.
"""

import functools
import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


@functools.cache
def _runner():
    """tools/run_notebooks.py as a module (tools/ is not a package)."""
    spec = importlib.util.spec_from_file_location("run_notebooks", ROOT / "tools" / "run_notebooks.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_notebooks_found():
    assert NOTEBOOKS, "no notebooks in notebooks/"
    assert [p.name for p in _runner().notebooks()] == [p.name for p in NOTEBOOKS]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_committed_without_outputs(path):
    """Committed notebooks carry no outputs (`python tools/run_notebooks.py --strip NB`)."""
    nb = json.loads(path.read_text(encoding="utf-8"))
    dirty = [i for i, c in enumerate(nb["cells"]) if c["cell_type"] == "code"
             and (c.get("outputs") or c.get("execution_count") is not None
                  or "execution" in c.get("metadata", {}))]
    assert not dirty, (f"{path.name}: cells {dirty} have outputs, execution counts or "
                       f"timings; run "
                       f"`python tools/run_notebooks.py --strip {path.relative_to(ROOT)}`")
    assert "widgets" not in nb.get("metadata", {}), f"{path.name}: widget state committed"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_listed_in_readme(path):
    """notebooks/README.md links every notebook."""
    readme = (ROOT / "notebooks" / "README.md").read_text(encoding="utf-8")
    assert f"]({path.name})" in readme, f"add a line for {path.name} to notebooks/README.md"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path):
    """Executes the notebook top to bottom (per-cell timeout 300 s); on failure the message
    names the failing cell, shows its source and the error."""
    out = _runner().execute(path, timeout=300)
    if not out.ok:
        pytest.fail(out.message, pytrace=False)
