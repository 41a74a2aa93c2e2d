"""User topology files: a ``.toml`` given as ``topology`` is derived on first use and cached.

``Model("my-powertrain.toml")`` (and ``--topology my-powertrain.toml``) derives the file with
the ``derive`` extra (SymPy, Jinja2: ``pip install activemount[derive]``) into a generated
module in the user cache directory, and loads that module by path from then on, so a second
use (in any process) imports no SymPy.  The cache is

- ``$ACTIVEMOUNT_CACHE`` if set, else
- ``platformdirs.user_cache_dir("activemount")`` when platformdirs is installed, else
- ``$XDG_CACHE_HOME/activemount`` (default ``~/.cache/activemount``),

holding ``topologies/<module>.py``, one per file content: the module name carries a sha256
over the file's bytes and over the code generator (``derivation/*.py`` and its templates), so
editing the file, or upgrading the generator, derives anew; the module records its own
derivation hash (``DERIVATION_HASH``).  Modules are written atomically
(:mod:`activemount.atomic`): an interrupted derivation leaves no module a later run could load.
Nothing in a topology file can execute code: the derivation parses its expressions with a
restricted grammar and escapes every string it renders.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

from ..atomic import write_text
from ..errors import ActivemountError

#: environment variable overriding the cache directory
CACHE_ENV = "ACTIVEMOUNT_CACHE"
#: prefix of every derived module's name (also its key in sys.modules)
MODULE_PREFIX = "activemount_topology_"
DERIVE_EXTRA = "pip install activemount[derive]"
#: the symbolic side's package, run as ``python -m derivation render FILE``
DERIVATION = "derivation"
#: its exit codes: a bad topology file (one line naming file and field), the extra missing
RENDER_BAD_FILE, RENDER_NEEDS_EXTRA = 2, 3


class TopologyFileError(ActivemountError):
    """A topology file cannot be read, derived or loaded (one line, exit 2 on the CLI)."""


def is_topology_file(topology) -> bool:
    """Whether ``topology`` names a file (ends in .toml or contains a path separator)
    rather than a shipped topology.

    Only the text is looked at; the file need not exist.

    Parameters
    ----------
    topology : str or path
        A topology name or file path.

    Returns
    -------
    bool
    """
    text = os.fspath(topology)
    return text.lower().endswith(".toml") or "/" in text or os.sep in text


def cache_dir() -> Path:
    """The user cache directory of derived topologies (see the module docstring)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    try:
        import platformdirs
    except ImportError:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        return Path(base) / "activemount"
    return Path(platformdirs.user_cache_dir("activemount"))


def _generator_token() -> str:
    """sha256 over the code generator's sources and templates and the runtime helpers its
    code calls ('' if the generator is not installed)."""
    # ask the finders directly: locates the package without importing it, and whether or not
    # sys.modules holds (or blocks) it
    spec = None
    for finder in sys.meta_path:
        find = getattr(finder, "find_spec", None)
        spec = find("derivation", None) if find is not None else None
        if spec is not None:
            break
    if spec is None or not spec.submodule_search_locations:
        return ""
    root = Path(next(iter(spec.submodule_search_locations)))
    h = hashlib.sha256()
    # with the runtime helpers the generated code calls (derivation.spec.RUNTIME_HELPERS)
    helpers = Path(__file__).parent.parent / "_kernels" / "helpers.py"
    for f in sorted(root.rglob("*.py")) + sorted((root / "templates").glob("*.j2")) + [helpers]:
        h.update(str(f.relative_to(root) if f.is_relative_to(root) else f.name).encode()
                 + b"\0" + f.read_bytes())
    return h.hexdigest()


def _read(path: Path) -> bytes:
    if not path.is_file():
        raise TopologyFileError(f"topology: no topology file {str(path)!r}; give a shipped "
                                f"topology name or the path of an existing .toml file")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise TopologyFileError(f"topology: cannot read {str(path)!r}: "
                                f"{exc.strerror or exc}") from None


def module_name(path, data: bytes | None = None, token: str | None = None) -> str:
    """The derived module's name for a file: prefix, file stem, content and generator hashes.

    Parameters
    ----------
    path : str or path
        The topology file.
    data : bytes, optional
        Its content (default: read from ``path``).
    token : str, optional
        The hash of the code generator (default: computed from the installed
        ``derivation`` package; ``"none"`` is used in the name when it is not installed).

    Returns
    -------
    str
        ``activemount_topology_<stem>_<content hash>_<generator hash>``.

    Raises
    ------
    TopologyFileError
        ``data`` not given and the file missing or unreadable.
    """
    path = Path(path)
    data = _read(path) if data is None else data
    token = _generator_token() if token is None else token
    stem = re.sub(r"\W", "_", path.stem)[:40] or "topology"
    content = hashlib.sha256(data).hexdigest()[:16]
    return f"{MODULE_PREFIX}{stem}_{content}_{(token or 'none')[:8]}"


def render(path: Path, data: bytes) -> str:
    """Derive ``path`` and render its module text: ``python -m derivation render FILE`` in a
    child process (the runtime never imports the symbolic side; needs the derive extra).

    Parameters
    ----------
    path : Path
        The topology file.
    data : bytes
        Its content as read before: the file must still hold it when the derivation ends.

    Returns
    -------
    str
        The generated module's source text.

    Raises
    ------
    TopologyFileError
        A bad topology file (the derivation's one line naming file and field), the derive
        extra missing, any other failure of the child, or the file changed meanwhile.
    """
    proc = subprocess.run([sys.executable, "-P", "-m", DERIVATION, "render", str(path)],
                          capture_output=True, text=True, encoding="utf-8", errors="replace",
                          check=False)
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines()
        line = lines[-1] if lines else f"exit code {proc.returncode}"
        if proc.returncode == RENDER_NEEDS_EXTRA:
            raise TopologyFileError(f"topology: deriving {path.name!r}: {line}")
        if proc.returncode == RENDER_BAD_FILE:
            raise TopologyFileError(" ".join(line.split()))
        raise TopologyFileError(f"topology: deriving {path.name!r} failed ({line[:200]}); "
                                f"check that the derive extra is installed: {DERIVE_EXTRA}")
    if path.read_bytes() != data:
        raise TopologyFileError(f"topology: {path.name!r} changed while it was derived; "
                                f"run again")
    return proc.stdout


def derive_file(path, out_dir=None) -> Path:
    """Derive a topology file into ``out_dir`` (default: the cache) and return the module
    path; an up-to-date module there is kept as it is.

    Parameters
    ----------
    path : str or path
        The topology file.
    out_dir : str or path, optional
        Folder of the module (default ``topologies/`` in :func:`cache_dir`).

    Returns
    -------
    Path
        The module file, named by :func:`module_name`.

    Raises
    ------
    TopologyFileError
        As :func:`render`, or the folder is not writable.
    """
    path = Path(path)
    data = _read(path)
    name = module_name(path, data)
    folder = Path(out_dir) if out_dir is not None else cache_dir() / "topologies"
    target = folder / f"{name}.py"
    if not target.is_file():
        text = render(path, data)
        try:
            folder.mkdir(parents=True, exist_ok=True)
            write_text(target, text)
        except OSError as exc:
            raise TopologyFileError(f"topology: cannot write the derived module to "
                                    f"{str(folder)!r}: {exc.strerror or exc}; set "
                                    f"{CACHE_ENV} to a writable folder") from None
    return target


def load_file(path):
    """The generated module of a topology file: derived on first use, then loaded by path
    and registered in ``sys.modules`` (Numba's on-disk cache finds it there).

    Without the code generator installed, the newest module derived from the same file
    content is loaded.

    Parameters
    ----------
    path : str or path
        The topology ``.toml`` file.

    Returns
    -------
    module
        The generated module (cached per process).

    Raises
    ------
    TopologyFileError
        The file is missing or unreadable, its derivation fails (:func:`derive_file`), or
        the cached module does not load (it is removed, so the next run derives it anew).
    """
    path = Path(path)
    data = _read(path)
    name = module_name(path, data)
    folder = cache_dir() / "topologies"
    target = folder / f"{name}.py"
    if not target.is_file() and name.endswith("_none"):  # no generator here: any derived copy
        found = sorted(folder.glob(f"{name[:-len('none')]}*.py"), key=lambda f: f.stat().st_mtime)
        target = found[-1] if found else target
        name = target.stem
    if name in sys.modules:
        return sys.modules[name]
    if not target.is_file():
        target = derive_file(path)
    spec = importlib.util.spec_from_file_location(name, target)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a corrupted cache entry: derive it again once
        del sys.modules[name]
        target.unlink(missing_ok=True)
        raise TopologyFileError(f"topology: the cached module of {path.name!r} did not load "
                                f"({type(exc).__name__}); it was removed, run again") from None
    return module


__all__ = ["CACHE_ENV", "TopologyFileError", "cache_dir", "derive_file", "is_topology_file",
           "load_file", "module_name"]
