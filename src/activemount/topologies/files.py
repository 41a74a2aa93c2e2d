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
(:mod:`activemount.atomic`) with a record of their sha256, and nothing in the cache is
executed before it is verified (:mod:`.cache`: folders owned by the user and writable by no
one else, the module's bytes, name, derivation hash and structure as recorded); a module
that fails is removed and derived again, one warning line saying why.  Nothing in a topology
file can execute code: the derivation parses its expressions with a restricted grammar and
escapes every string it renders.  A file may not take a shipped topology's name.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import os
import re
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

from ..errors import ActivemountError
from . import cache

#: environment variable overriding the cache directory
CACHE_ENV = "ACTIVEMOUNT_CACHE"
#: prefix of every derived module's name (also its key in sys.modules)
MODULE_PREFIX = "activemount_topology_"
DERIVE_EXTRA = "pip install activemount[derive]"
#: the symbolic side's package, run as ``python -m derivation render FILE``
DERIVATION = "derivation"
#: its exit codes: a bad topology file (one line naming file and field), the extra missing
RENDER_BAD_FILE, RENDER_NEEDS_EXTRA = 2, 3
#: names of the shipped topologies (``activemount.generated``), which a file may not take
SHIPPED = frozenset(importlib.import_module(
    f"{__package__.rpartition('.')[0]}.generated").TOPOLOGIES)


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


def declared_name(data: bytes) -> str | None:
    """The ``name`` a topology file's content declares, read with :mod:`tomllib` (no
    derivation); None when it does not parse or has no string ``name`` (the derivation then
    says what is wrong).

    Parameters
    ----------
    data : bytes
        The file's content.

    Returns
    -------
    str or None
    """
    try:
        name = tomllib.loads(data.decode("utf-8")).get("name")
    except (UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    return name if isinstance(name, str) else None


def check_name(path, name) -> None:
    """Refuse a topology file that takes a shipped topology's name (results name their
    topology: a file may not pass for a shipped one).

    Parameters
    ----------
    path : str or path
        The topology file (named in the message).
    name : str or None
        The name it declares (:func:`declared_name`) or its module defines.

    Raises
    ------
    TopologyFileError
        ``name`` is one of :data:`SHIPPED`.
    """
    if name in SHIPPED:
        raise TopologyFileError(f"topology: {str(path)!r} is named {name!r}, the name of a "
                                f"shipped topology; give the file a name of its own (the "
                                f"shipped {name} is used by its name alone)")


def _warn(path: Path, reason: str) -> None:
    warnings.warn(f"topology: the cached module of {path.name!r} was not used ({reason}); "
                  f"it was removed and derived again", UserWarning, stacklevel=3)


def _derive_into(entry: cache.Entry, path: Path, data: bytes, name: str | None):
    """Derive ``path`` into ``entry`` (:func:`render`, :func:`.cache.store`): (code, text)."""
    text = render(path, data)
    try:
        entry.folder.mkdir(mode=cache.DIR_MODE, parents=True, exist_ok=True)
        with cache.locked(entry.folder):
            if os.path.lexists(entry.module):  # written meanwhile by another process?
                with contextlib.suppress(cache.Rejected):
                    return cache.verified(entry, topology=name)
            return cache.store(entry, text, source=path, source_bytes=data,
                               generator=_generator_token(), topology=name)
    except cache.Rejected as exc:
        raise TopologyFileError(f"topology: the module derived from {path.name!r} is not "
                                f"shaped as a generated module ({exc}); report this") from None
    except OSError as exc:
        raise TopologyFileError(f"topology: cannot write the derived module to "
                                f"{str(entry.folder)!r}: {exc.strerror or exc}; set "
                                f"{CACHE_ENV} to a writable folder") from None


def _cached(entry: cache.Entry, path: Path, name: str | None):
    """(code, text) of ``entry`` when it exists and verifies; a failing entry is removed with
    a one-line warning (None)."""
    if not os.path.lexists(entry.module):
        return None
    with cache.locked(entry.folder):
        if not os.path.lexists(entry.module):  # removed meanwhile by another process's check
            return None
        try:
            return cache.verified(entry, topology=name)
        except cache.Rejected as exc:
            reason = str(exc)
        except OSError as exc:
            reason = f"unreadable: {exc.strerror or exc}"
        cache.remove(entry)
    _warn(path, reason)
    return None


def _trusted_cache() -> Path:
    """The cache's ``topologies/`` folder, or (with a one-line warning) a private folder for
    this process when the cache is not trusted (:func:`.cache.check_folder`)."""
    root = cache_dir()
    try:
        return cache.check_folder(root)
    except cache.Rejected as exc:
        reason = str(exc)
    if reason not in _REFUSED:
        _REFUSED.add(reason)
        warnings.warn(f"topology: the cache is not used: {reason}; deriving into a private "
                      f"folder for this run (make the folder yours and private, e.g. chmod "
                      f"go-w, or set {CACHE_ENV})", UserWarning, stacklevel=3)
    return cache.private_folder()


_REFUSED: set = set()


def derive_file(path, out_dir=None) -> Path:
    """Derive a topology file into ``out_dir`` (default: the cache) and return the module
    path; an up-to-date module there that verifies (:mod:`.cache`) is kept as it is, one
    that does not is removed and derived again (a warning says so).

    Parameters
    ----------
    path : str or path
        The topology file.
    out_dir : str or path, optional
        Folder of the module (default ``topologies/`` in :func:`cache_dir`, which must be
        trusted: owned by the user and writable by no one else).

    Returns
    -------
    Path
        The module file, named by :func:`module_name`, with its record beside it.

    Raises
    ------
    TopologyFileError
        As :func:`render`; the file takes a shipped topology's name; the cache is not
        trusted; or the folder is not writable.
    """
    path = Path(path)
    data = _read(path)
    name = declared_name(data)
    check_name(path, name)
    if out_dir is not None:
        folder = Path(out_dir)
    else:
        try:
            folder = cache.check_folder(cache_dir())
        except cache.Rejected as exc:
            raise TopologyFileError(f"topology: the cache is not trusted: {exc}; make the "
                                    f"folder yours and private (e.g. chmod go-w) or set "
                                    f"{CACHE_ENV}") from None
    entry = cache.Entry(folder, module_name(path, data))
    if _cached(entry, path, name) is None:
        _derive_into(entry, path, data, name)
    return entry.module


def _run(entry: cache.Entry, found: tuple, path: Path, fresh: bool = False):
    """Execute a verified module (:func:`.cache.execute`); one that raises is removed: None
    for a cached one (derived again), an error for a fresh one."""
    for p in cache.untrusted_numba_files(entry):
        p.unlink(missing_ok=True)  # Numba unpickles them: compiled again instead
    try:
        return cache.execute(entry, *found)
    except Exception as exc:
        cache.remove(entry)
        if fresh:
            raise TopologyFileError(f"topology: the module derived from {path.name!r} did "
                                    f"not load ({type(exc).__name__}: {str(exc)[:120]}); "
                                    f"check that activemount is installed completely") from None
        _warn(path, f"it did not load: {type(exc).__name__}")
        return None


def load_file(path):
    """The generated module of a topology file: derived on first use, then verified and
    loaded from the cache (:mod:`.cache`) and registered in ``sys.modules`` (Numba's
    on-disk cache finds it there).

    Nothing cached is executed before it is verified: a cache folder that is not trusted is
    not used (a warning; the module is derived into a private folder for the process), a
    module that fails a check is removed and derived again (a warning).  Without the code
    generator installed, the newest module derived from the same file content that verifies
    is loaded.

    Parameters
    ----------
    path : str or path
        The topology ``.toml`` file.

    Returns
    -------
    module
        The generated module (cached per process); ``TOPOLOGY_FILE_SHA256`` is the sha256
        of the file's content as loaded.

    Raises
    ------
    TopologyFileError
        The file is missing or unreadable, takes a shipped topology's name, its derivation
        fails (:func:`render`), or its module does not load (it is removed, so the next
        run derives it anew).
    """
    path = Path(path)
    data = _read(path)
    declared = declared_name(data)
    check_name(path, declared)
    name = module_name(path, data)
    if name in sys.modules:
        return sys.modules[name]
    folder = _trusted_cache()
    entries = [cache.Entry(folder, name)]
    if name.endswith("_none"):  # no generator here: any copy derived from this content
        found = sorted(folder.glob(f"{name[:-len('none')]}*.py"),
                       key=lambda f: f.stat().st_mtime, reverse=True)
        entries += [cache.Entry(folder, f.stem) for f in found if f.stem != name]
    for entry in entries:
        if entry.name in sys.modules:
            return sys.modules[entry.name]
        found = _cached(entry, path, declared)
        if found is not None:
            module = _run(entry, found, path)
            if module is not None:
                break
    else:
        entry = entries[0]
        module = _run(entry, _derive_into(entry, path, data, declared), path, fresh=True)
    module.TOPOLOGY_FILE_SHA256 = hashlib.sha256(data).hexdigest()
    check_name(path, module.TOPOLOGY)
    return module


def loaded_files() -> list:
    """The generated modules of the topology files loaded in this process (:func:`load_file`).

    Returns
    -------
    list of module
        In load order.
    """
    return [m for n, m in list(sys.modules.items())
            if n.startswith(MODULE_PREFIX) and m is not None and hasattr(m, "OUTPUT_NAMES")]


__all__ = ["CACHE_ENV", "SHIPPED", "TopologyFileError", "cache_dir", "check_name",
           "declared_name", "derive_file", "is_topology_file", "load_file", "loaded_files",
           "module_name"]
