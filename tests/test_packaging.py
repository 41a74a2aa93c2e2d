"""The wheel holds every package: a folder of src/activemount with an __init__.py that
pyproject.toml does not list would be missing from a non-editable install (`pip install .`),
which the editable install of the tests and `make run` never shows."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _listed() -> set[str]:
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    return set(conf["packages"]), conf["package-dir"]


def test_every_package_folder_is_listed_in_pyproject():
    packages, dirs = _listed()
    found = {".".join(p.parent.relative_to(ROOT / "src").parts)
             for p in (ROOT / "src" / "activemount").rglob("__init__.py")
             if "__pycache__" not in p.parts}
    found |= {".".join(p.parent.relative_to(ROOT).parts)
              for p in (ROOT / "derivation").rglob("__init__.py") if "__pycache__" not in p.parts}
    found |= {"activemount.generated"}
    assert found - packages == set(), "add these to [tool.setuptools] packages"
    for name in packages:  # and each listed one exists where package-dir puts it
        top = next((k for k in sorted(dirs, key=len, reverse=True)
                    if k and (name == k or name.startswith(k + "."))), "")
        rel = name[len(top):].lstrip(".").split(".") if top else name.split(".")
        base = ROOT / dirs[top]
        assert (base.joinpath(*[r for r in rel if r]) / "__init__.py").is_file(), name
