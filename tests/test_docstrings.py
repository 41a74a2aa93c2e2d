"""The public API's docstrings (numpydoc): every parameter documented, none invented.

As python-control's ``docstrings_test.py``: the public API is what each package's
``__init__`` names in ``__all__`` (and ``activemount.__all__``); for each function, class and
public method of those, the names of the signature must be the names its docstring documents
(``Parameters`` and ``Other Parameters``; for a class also ``Attributes``, the numpydoc
section of a dataclass's fields).  The docstrings are parsed with numpydoc's own parser.
"""

from __future__ import annotations

import importlib
import inspect

import numpydoc.docscrape as numpydoc
import pytest

PACKAGES = ("activemount", "activemount.topologies", "activemount.model", "activemount.control",
            "activemount.timedomain", "activemount.adaptive", "activemount.orders",
            "activemount.sweep", "activemount.measured", "activemount.plotting")


def _public_api():
    seen, out = set(), []
    for pkg in PACKAGES:
        mod = importlib.import_module(pkg)
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)) or id(obj) in seen:
                continue
            seen.add(id(obj))
            out.append((f"{obj.__module__}.{obj.__qualname__}", obj))
            if inspect.isclass(obj):
                for mname, meth in vars(obj).items():
                    fn = meth.__func__ if isinstance(meth, classmethod | staticmethod) else meth
                    if (not mname.startswith("_") and inspect.isfunction(fn)
                            and fn.__qualname__.startswith(obj.__qualname__ + ".")):
                        out.append((f"{obj.__module__}.{fn.__qualname__}", fn))
    return out


API = _public_api()


def _signature_names(obj) -> list[str]:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    names = []
    for p in sig.parameters.values():
        if p.name in ("self", "cls"):
            continue
        names.append({p.VAR_POSITIONAL: f"*{p.name}", p.VAR_KEYWORD: f"**{p.name}"}.get(
            p.kind, p.name))
    return names


def _documented(obj) -> set[str]:
    doc = numpydoc.FunctionDoc(obj) if not inspect.isclass(obj) else numpydoc.ClassDoc(obj)
    sections = ["Parameters", "Other Parameters"] + (["Attributes"] if inspect.isclass(obj)
                                                     else [])
    names = set()
    for section in sections:
        for item in doc[section]:
            for name in item.name.split(","):
                names.add(name.strip().lstrip("\\"))
    return names


def test_the_public_api_is_found():
    names = {n.rpartition(".")[2] for n, _ in API}
    assert len(API) > 100 and {"Model", "sweep", "fit", "bode_plot"} <= names


@pytest.mark.parametrize("name, obj", API, ids=[n for n, _ in API])
def test_every_parameter_documented(name, obj):
    assert inspect.getdoc(obj), f"{name} has no docstring"
    wanted = [n for n in _signature_names(obj) if not n.startswith("_")]
    documented = _documented(obj)
    missing = [n for n in wanted if n not in documented and n.lstrip("*") not in documented]
    assert not missing, f"{name}: parameters not documented: {', '.join(missing)}"
    if not inspect.isclass(obj):
        plain = {n.lstrip("*") for n in _signature_names(obj)}
        extra = sorted(d for d in documented if d.lstrip("*") not in plain)
        assert not extra, f"{name}: documents parameters it does not take: {', '.join(extra)}"
