"""Render generated/ with Jinja2: the derivation hash, every shipped topology's module and
the package index, one topology file's module, and the staleness check of generated/.

A generated module holds only what depends on the topology: names and sizes, the coefficient
kernel (M, C, K, B, L, Q, T, Pi), the closed-form solve, the output maps and the unrolled
bodies of the register-resident time stepping.  The loops and solvers around them are general
code in ``src/activemount/_kernels/`` (compiled per topology at run time), so nothing here
renders numerics that do not depend on the topology.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import importlib.util
import json
import re
from pathlib import Path

import jinja2

from .emitters import kernel_spec
from .model import SymbolicModel, derive
from .spec import (
    INDEX_TEMPLATE,
    KERNEL_TEMPLATE,
    MACRO_TEMPLATE,
    ROOT,
    RUNTIME_HELPERS,
    TEMPLATE_DIR,
    KernelSpec,
    module_name,
)
from .topology import Topology, TopologyError, load_topology

TOPOLOGY_DIR = ROOT / "derivation" / "topologies"
GENERATED_DIR = ROOT / "generated"
#: the generator the header of every generated file names
GENERATOR = f"derivation/{Path(__file__).name}"
#: the header line naming the SymPy version; ignored by the staleness check (see stale_files)
SYMPY_LINE = re.compile(r"^(# Derived with SymPy ).*$", re.MULTILINE)


def derivation_hash(spec: KernelSpec) -> str:
    """sha256 over what shapes a generated module: the derived code of ``spec`` and the
    templates.

    Not over comments or refactorings of derivation/*.py that change no output, nor the
    SymPy version as such (only the expressions it produced).

    Parameters
    ----------
    spec : KernelSpec
        The spec (its own hash fields are left out).

    Returns
    -------
    str
        The hex digest.
    """
    sections = tuple(dataclasses.replace(sec, constants=tuple(
        dataclasses.replace(c, value="") if c.name == "DERIVATION_HASH" else c
        for c in sec.constants)) for sec in spec.sections)
    content = dataclasses.asdict(dataclasses.replace(spec, sympy_version="", derivation_hash="",
                                                     sections=sections))
    h = hashlib.sha256(json.dumps(content, sort_keys=True).encode())
    for name in (KERNEL_TEMPLATE, MACRO_TEMPLATE):
        h.update((TEMPLATE_DIR / name).read_bytes())
    if spec.helpers:
        h.update(_helpers_source())
    return h.hexdigest()


def _helpers_source() -> bytes:
    """The source of RUNTIME_HELPERS, located without importing the runtime."""
    top, *rest = RUNTIME_HELPERS.split(".")
    spec = importlib.util.find_spec(top)
    return Path(next(iter(spec.submodule_search_locations)), *rest).with_suffix(".py").read_bytes()


def module_spec(model: SymbolicModel, base: KernelSpec | None = None) -> KernelSpec:
    """The spec a generated module renders: :func:`~derivation.emitters.kernel_spec` with
    its derivation hash.

    Parameters
    ----------
    model : SymbolicModel
        The derived model.
    base : KernelSpec, optional
        The spec of the topology's ``base`` (functions with identical code are shared).

    Returns
    -------
    KernelSpec
    """
    spec = kernel_spec(model, base)
    return spec.with_hash(derivation_hash(spec))


def _env() -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATE_DIR)),
                              undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                              autoescape=False, trim_blocks=True, lstrip_blocks=True)


def _render_module(env: jinja2.Environment, spec: KernelSpec) -> str:
    return env.get_template(KERNEL_TEMPLATE).render(spec=spec, generator=GENERATOR)


def render_all() -> dict[str, str]:
    """Render every topology under derivation/topologies/ and the index of generated/.

    Returns
    -------
    dict
        Path relative to the repository -> file text.

    Raises
    ------
    TopologyError
        A shipped file is malformed, or its ``base`` names no other shipped topology.
    """
    env = _env()
    files: dict[str, str] = {}
    entries = []
    topologies: dict[str, Topology] = {}
    for path in sorted(TOPOLOGY_DIR.glob("*.toml")):
        topo = load_topology(path)
        topologies[topo.name] = topo
    specs: dict[str, KernelSpec] = {}

    def spec_of(name, chain=()):
        if name not in specs:
            topo = topologies[name]
            if topo.base and (topo.base not in topologies or topo.base in chain):
                raise TopologyError(f"{topo.path.name}: base {topo.base!r} names no other "
                                    f"topology of {TOPOLOGY_DIR.name}/ (or a cycle); fix base")
            base = spec_of(topo.base, (*chain, name)) if topo.base else None
            specs[name] = module_spec(derive(topo), base)
        return specs[name]

    for name, topo in topologies.items():
        spec = spec_of(name)
        mod = module_name(topo.name)
        files[f"generated/{mod}.py"] = _render_module(env, spec)
        entries.append((topo.name, mod, spec.derivation_hash, spec.topology_file))
    h = hashlib.sha256("".join(e[2] for e in entries).encode()).hexdigest()
    files["generated/__init__.py"] = env.get_template(INDEX_TEMPLATE).render(
        generator=GENERATOR, template=f"derivation/templates/{INDEX_TEMPLATE}", entries=entries,
        hash=h)
    return files


def render_file(path) -> tuple[str, str]:
    """Derive one topology file (anywhere) and render its module.

    Parameters
    ----------
    path : str or Path
        The ``.toml`` file.

    Returns
    -------
    name : str
        The topology's name.
    text : str
        The module.

    Raises
    ------
    TopologyError
        One line naming the file and field, for a bad file.
    """
    topo = load_topology(Path(path))
    return topo.name, _render_module(_env(), module_spec(derive(topo)))


def same_output(old: str, new: str) -> bool:
    """Whether two renderings of a file are equal up to the SymPy version in the header.

    Parameters
    ----------
    old, new : str
        The texts.

    Returns
    -------
    bool
    """
    return SYMPY_LINE.sub(r"\1", old) == SYMPY_LINE.sub(r"\1", new)


def stale_files(files: dict[str, str] | None = None) -> dict[str, str]:
    """Files of generated/ that differ from a fresh render.

    A file rendered by another SymPy version with the same output is not stale.

    Parameters
    ----------
    files : dict, optional
        A fresh :func:`render_all` (default: rendered now).

    Returns
    -------
    dict
        Path -> unified diff (or the reason a file is stale).
    """
    files = render_all() if files is None else files
    stale = {}
    for rel, text in files.items():
        target = ROOT / rel
        old = target.read_text(encoding="utf-8") if target.exists() else ""
        if not same_output(old, text):
            stale[rel] = "".join(difflib.unified_diff(old.splitlines(True), text.splitlines(True),
                                                      f"{rel} (on disk)", f"{rel} (fresh)"))
    known = set(files)
    for f in GENERATED_DIR.glob("*.py"):
        rel = f"generated/{f.name}"
        if rel not in known:
            stale[rel] = f"{rel} is not produced by any topology; delete it\n"
    return stale


def write_generated(files: dict[str, str]) -> tuple[list[str], list[str]]:
    """Write a fresh :func:`render_all` into generated/: the files whose output changed
    (each atomically), and remove the modules no topology produces.

    Parameters
    ----------
    files : dict
        Path relative to the repository -> text.

    Returns
    -------
    written, removed : list of str
        The paths written and removed.
    """
    written, removed = [], []
    GENERATED_DIR.mkdir(exist_ok=True)
    for rel, text in files.items():
        target = ROOT / rel
        if not target.exists() or not same_output(target.read_text(encoding="utf-8"), text):
            tmp = target.with_suffix(".tmp")
            tmp.write_text(text, encoding="utf-8")
            tmp.replace(target)
            written.append(rel)
    for f in GENERATED_DIR.glob("*.py"):
        if f"generated/{f.name}" not in files:
            f.unlink()
            removed.append(f"generated/{f.name}")
    return written, removed
