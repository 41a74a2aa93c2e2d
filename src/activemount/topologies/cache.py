"""The derived-module cache: trusted folders, a record per module, nothing run unverified.

A derived module is Python, executed when it is loaded, so nothing in the cache is loaded
before it is verified.

**Folders.**  The cache folder, its ``topologies/`` and Numba's ``topologies/__pycache__/``
must be directories owned by the user and writable by no one else (group or others), and
every folder above them owned by the user or root and writable by no one else unless it is
sticky (``/tmp``), as ssh's ``StrictModes`` and pip's cache check.  A folder that fails is
not used: a one-line warning, and the module is derived into a private temporary folder for
this process (:func:`cache_folder`).  Folders are created ``0o700``, files ``0o644``.

**Entries.**  A module ``NAME.py`` is written with its record ``NAME.json`` and its compiled
code ``NAME.<cache tag>.marshal`` (the bytecode of this Python, so a warm load does not
compile the module again: 0.1 s for 240 kB), each atomically (:mod:`activemount.atomic`),
the record last.  The record holds the module's name, sha256 and size, its ``TOPOLOGY`` and
``DERIVATION_HASH``, the topology file it was derived from (path, sha256), the generator
token, the sha256 of each interpreter's code file, and a sha256 over the record itself.

**Concurrency.**  Entries are verified, removed and written under the folder's lock
(:func:`locked`), the slow derivation outside it; a writer that finds a verified entry
written meanwhile by another keeps that one.  A writer killed mid-way leaves at most a
module without its record (refused: "it has no record") and temporaries
(``.activemount-tmp-PID-...``) that the next :func:`remove` of the entry deletes once their
process is gone.

**Before anything runs** (:func:`verified`): module and record are regular files (no
symlink), owned by the user, writable by no one else; the record is well formed, names this
module and matches its own sha256; the module's bytes, read once, have the recorded size and
sha256; the code file matches its recorded sha256 and was compiled from that source (else it
is compiled again from the verified bytes); and the code's structure is that of a generated
module (:func:`check_structure`): ``TOPOLOGY`` and ``DERIVATION_HASH`` are the recorded ones
(and ``TOPOLOGY`` the file's ``name``), every name the kernels need is defined, the module
level only imports ``math``, ``numba``'s ``njit`` and the runtime helpers, defines constants
and njit-decorated functions, and no code names a private name (``_x``, ``__x__``) or a builtin
outside
:data:`SAFE_BUILTINS`.  An entry that fails is removed (with the Numba cache files of its
module) and the caller derives it again, saying so in one line.  The verified bytes are
what is executed (:func:`execute`; no ``__pycache__`` bytecode is read) and what
:mod:`linecache` serves for the module.

What this protects against: anyone but the user (and root) writing the cache, and any change
to a module after it was written (an edit, an appended line, truncation, a module planted
without its record).  It is not a sandbox against the user's own account, which can as well
edit activemount itself.
"""

from __future__ import annotations

import atexit
import builtins
import contextlib
import dis
import errno
import fcntl
import hashlib
import importlib.util
import json
import linecache
import marshal
import os
import shutil
import stat
import sys
import tempfile
import types
from dataclasses import dataclass
from pathlib import Path

from .._kernels import helpers, interface
from ..atomic import TEMP_PREFIX, atomic_path

#: the record's format tag (a record of another format is not trusted)
RECORD_FORMAT = "activemount-derived-module/1"
RECORD_SUFFIX = ".json"
#: the compiled code of this interpreter: ``NAME.<cache tag>.marshal``
CODE_SUFFIX = f".{sys.implementation.cache_tag}.marshal"
#: the interpreter's bytecode magic: a code file of another magic is compiled again
MAGIC = importlib.util.MAGIC_NUMBER.hex()
#: modes of what the cache creates
DIR_MODE, FILE_MODE = 0o700, 0o644
#: the largest record read
MAX_RECORD_BYTES = 1 << 16
#: the folder's lock file, held (``fcntl.flock``) while an entry is verified or written
LOCK_NAME = ".activemount-cache.lock"
#: what a derived module's top level may import: module -> the names it may take from it
#: (None: any); from the runtime helpers, their njit functions
ALLOWED_IMPORTS = {"math": None, "numba": frozenset({"njit"}),
                   helpers.__name__: frozenset(n for n, v in vars(helpers).items()
                                               if hasattr(v, "py_func"))}
#: the builtins its code may name (anything else builtin, e.g. open, exec, getattr, is refused)
SAFE_BUILTINS = frozenset({"abs", "bool", "complex", "divmod", "float", "int", "len", "max",
                           "min", "pow", "range", "round", "sum", "tuple", "enumerate", "zip"})
#: module-level instructions that reach outside the module (attributes, classes, *-imports,
#: globals of other modules, deletions)
_REFUSED_OPS = frozenset({"LOAD_ATTR", "LOAD_METHOD", "STORE_ATTR", "DELETE_ATTR",
                          "LOAD_BUILD_CLASS", "IMPORT_STAR", "STORE_GLOBAL", "DELETE_GLOBAL",
                          "DELETE_NAME", "STORE_SUBSCR", "DELETE_SUBSCR", "LOAD_SUPER_ATTR",
                          "SETUP_ANNOTATIONS"})
_BUILTINS = frozenset(dir(builtins))
_HEX = frozenset("0123456789abcdef")


class Rejected(Exception):  # noqa: N818 (a verdict, not a failure of the program)
    """A cache entry or folder that is not trusted; the message says why (one phrase)."""


@dataclass(frozen=True)
class Entry:
    """The files of one derived module in a cache folder.

    Parameters
    ----------
    folder : Path
        The folder holding the module.
    name : str
        The module's name (its file stem and key in ``sys.modules``).
    """

    folder: Path
    name: str

    @property
    def module(self) -> Path:
        """The module's source, ``NAME.py``."""
        return self.folder / f"{self.name}.py"

    @property
    def record(self) -> Path:
        """Its record, ``NAME.json``."""
        return self.folder / f"{self.name}{RECORD_SUFFIX}"

    @property
    def code(self) -> Path:
        """Its compiled code for this interpreter, ``NAME.<cache tag>.marshal``."""
        return self.folder / f"{self.name}{CODE_SUFFIX}"


# --- folders ------------------------------------------------------------------------------
def _posix() -> bool:
    return hasattr(os, "geteuid")


def _mode(st) -> str:
    return f"mode {stat.S_IMODE(st.st_mode):04o}"


def untrusted_file(path: Path) -> str | None:
    """Why a cache file is not trusted (a symlink, not a regular file, another owner,
    writable by group or others), or None.

    Parameters
    ----------
    path : Path
        The file (it must exist).

    Returns
    -------
    str or None
    """
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        return "it is a symbolic link"
    if not stat.S_ISREG(st.st_mode):
        return "it is not a regular file"
    if _posix() and st.st_uid != os.geteuid():
        return f"it is owned by uid {st.st_uid}, not by you (uid {os.geteuid()})"
    if _posix() and st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"it is writable by others ({_mode(st)})"
    return None


def untrusted_folder(path: Path, *, own: bool = True) -> str | None:
    """Why a folder is not trusted, or None: not a directory; owned by another user (root
    too when ``own``); writable by group or others (unless sticky, for a folder above the
    cache, ``own=False``).

    Parameters
    ----------
    path : Path
        An existing folder (symbolic links are followed: their target is what is checked).
    own : bool
        A folder of the cache itself (owned by the user) rather than one above it (the user
        or root).

    Returns
    -------
    str or None
    """
    st = os.stat(path)
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a directory"
    if not _posix():
        return None
    uid = os.geteuid()
    if st.st_uid != uid and (own or st.st_uid != 0):
        return f"it is owned by uid {st.st_uid}, not by you (uid {uid})"
    writable = st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    if writable and (own or not st.st_mode & stat.S_ISVTX):
        return f"it is writable by others ({_mode(st)})"
    return None


def check_folder(root: Path) -> Path:
    """The ``topologies/`` folder of cache folder ``root``, checked and created (``0o700``,
    with Numba's ``__pycache__`` in it).

    Parameters
    ----------
    root : Path
        The cache folder (:func:`activemount.topologies.files.cache_dir`).

    Returns
    -------
    Path
        ``root / "topologies"``.

    Raises
    ------
    Rejected
        A folder that is not trusted (message: the folder and why), or one that cannot be
        created.
    """
    root = Path(os.path.abspath(root))
    folder = root / "topologies"
    for above in reversed(root.parents):
        if above.exists():
            reason = untrusted_folder(above, own=False)
            if reason:
                raise Rejected(f"{str(above)!r}, a folder above the cache, is not trusted: "
                               f"{reason}")
    for f in (root, folder, folder / "__pycache__"):
        if not f.exists():
            try:
                f.mkdir(mode=DIR_MODE)
            except FileExistsError:
                pass
            except OSError as exc:
                raise Rejected(f"cannot create {str(f)!r}: {exc.strerror or exc}") from None
        reason = untrusted_folder(f)
        if reason:
            raise Rejected(f"{str(f)!r} is not trusted: {reason}")
    return folder


_PRIVATE: list[Path] = []


def private_folder() -> Path:
    """A folder private to this process (``0o700``, removed at exit) for modules that may not
    go to an untrusted cache.

    Returns
    -------
    Path
    """
    if not _PRIVATE:
        folder = Path(tempfile.mkdtemp(prefix="activemount-topologies-"))
        (folder / "__pycache__").mkdir(mode=DIR_MODE)
        atexit.register(shutil.rmtree, folder, True)
        _PRIVATE.append(folder)
    return _PRIVATE[0]


@contextlib.contextmanager
def locked(folder: Path):
    """Hold the cache folder's lock (:data:`LOCK_NAME`, exclusive ``fcntl.flock``) while an
    entry is verified, removed or written, so no reader sees a writer's entry half-written
    and two writers never mix their files.  Deriving happens outside it; the kernel releases
    the lock of a process that dies.

    Parameters
    ----------
    folder : Path
        The cache's ``topologies/`` folder (trusted: :func:`check_folder`); in a folder the
        user cannot write (a read-only cache) nothing is held.
    """
    try:
        fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o600)
    except OSError as exc:
        if exc.errno not in (errno.EACCES, errno.EPERM, errno.EROFS):
            raise
        yield  # a read-only cache: no one writes it, nothing to hold off
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


# --- records --------------------------------------------------------------------------------
def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _record_digest(doc: dict) -> str:
    body = {k: v for k, v in doc.items() if k != "record_sha256"}
    return _digest(json.dumps(body, sort_keys=True, separators=(",", ":")).encode())


def _is_hex(text, n: int = 64) -> bool:
    return isinstance(text, str) and len(text) == n and set(text) <= _HEX


def read_record(entry: Entry) -> dict:
    """The verified record of ``entry``.

    Parameters
    ----------
    entry : Entry

    Returns
    -------
    dict

    Raises
    ------
    Rejected
        No record, a record that is not trusted (:func:`untrusted_file`), malformed, of
        another format or module, or whose own sha256 does not match.
    """
    if not os.path.lexists(entry.record):
        raise Rejected("it has no record")
    reason = untrusted_file(entry.record)
    if reason:
        raise Rejected(f"its record is not trusted: {reason}")
    data = entry.record.read_bytes()
    try:
        doc = json.loads(data) if len(data) <= MAX_RECORD_BYTES else None
    except (ValueError, UnicodeDecodeError):
        doc = None
    if not isinstance(doc, dict) or doc.get("format") != RECORD_FORMAT:
        raise Rejected("its record is damaged")
    if doc.get("record_sha256") != _record_digest(doc):
        raise Rejected("its record does not match its own sha256")
    if doc.get("module") != entry.name:
        raise Rejected(f"its record is that of another module ({str(doc.get('module'))[:80]!r})")
    if not (_is_hex(doc.get("sha256")) and isinstance(doc.get("bytes"), int)
            and isinstance(doc.get("topology"), str) and _is_hex(doc.get("derivation_hash"))
            and isinstance(doc.get("code"), dict)):
        raise Rejected("its record lacks a field")
    return doc


def _write(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
        os.chmod(tmp, FILE_MODE)


def _write_record(entry: Entry, doc: dict) -> None:
    doc = {**doc, "record_sha256": _record_digest(doc)}
    _write(entry.record, (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode())


# --- the code -------------------------------------------------------------------------------
def _constants(code: types.CodeType) -> dict:
    """Module-level ``NAME = <constant>`` assignments of ``code`` (a ``LOAD_CONST`` directly
    followed by a ``STORE_NAME``)."""
    out, last = {}, None
    for ins in dis.get_instructions(code):
        if ins.opname == "STORE_NAME" and last is not None and last.opname == "LOAD_CONST":
            out[ins.argval] = last.argval
        if ins.opname not in ("CACHE", "EXTENDED_ARG", "NOP"):
            last = ins
    return out


def _nested(code: types.CodeType):
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield c
            yield from _nested(c)


def check_structure(code: types.CodeType, *, topology: str | None, derivation_hash: str | None,
                    ) -> dict:
    """Check that ``code`` (a module's compiled code, not run) is shaped as a generated module.

    Parameters
    ----------
    code : code object
        The module's code.
    topology : str or None
        The ``TOPOLOGY`` it must define (None: any string).
    derivation_hash : str or None
        The ``DERIVATION_HASH`` it must define (None: any 64 hex digits).

    Returns
    -------
    dict
        Its module-level constants (``TOPOLOGY``, ``DERIVATION_HASH``, ...).

    Raises
    ------
    Rejected
        An import other than :data:`ALLOWED_IMPORTS`; a module-level instruction that reaches
        outside the module (:data:`_REFUSED_OPS`) or a name loaded there that it did not
        import or define; a private name (``_x``, ``__x__``; ``__doc__`` excepted) or a
        builtin outside :data:`SAFE_BUILTINS` anywhere in its code; a name the kernels need
        (:mod:`activemount._kernels.interface`) not defined; ``TOPOLOGY`` or
        ``DERIVATION_HASH`` not the expected one.
    """
    defined, names = set(), None
    for ins in dis.get_instructions(code):
        op, arg = ins.opname, ins.argval
        if op in _REFUSED_OPS:
            raise Rejected(f"its module level does what a generated module does not ({op})")
        if op == "IMPORT_NAME":
            if arg not in ALLOWED_IMPORTS:
                raise Rejected(f"it imports {str(arg)[:60]!r}")
            names = ALLOWED_IMPORTS[arg]
        if op == "IMPORT_FROM" and names is not None and arg not in names:
            raise Rejected(f"it imports {str(arg)[:60]!r}")
        if op in ("IMPORT_FROM", "STORE_NAME"):
            defined.add(arg)
        if op in ("LOAD_NAME", "LOAD_GLOBAL") and arg not in defined:
            raise Rejected(f"its module level uses {str(arg)[:60]!r}")
    for c in (code, *_nested(code)):
        for n in c.co_names:
            if n.startswith("_") and not (c is code and n == "__doc__"):
                raise Rejected(f"its code names {n[:60]!r}")
            if n in _BUILTINS and n not in SAFE_BUILTINS and n not in defined:
                raise Rejected(f"its code calls {n[:60]!r}")
    consts = _constants(code)
    closed = consts.get("HAS_CLOSED_FORM", False)
    needed = interface.CONSTANTS + tuple(n for n in interface.FUNCTIONS
                                         if closed or n not in interface.CLOSED_FORM_FUNCTIONS)
    missing = [n for n in needed if n not in defined]
    if missing:
        raise Rejected(f"it lacks {', '.join(missing[:4])}{', ...' if len(missing) > 4 else ''}")
    name, digest = consts.get("TOPOLOGY"), consts.get("DERIVATION_HASH")
    if not isinstance(name, str) or (topology is not None and name != topology):
        raise Rejected(f"its TOPOLOGY {str(name)[:60]!r} is not {topology!r}")
    if not _is_hex(digest) or (derivation_hash is not None and digest != derivation_hash):
        raise Rejected("its DERIVATION_HASH is not the recorded one")
    return consts


def _compile(text: str, path: Path) -> types.CodeType:
    try:
        return compile(text, str(path), "exec", dont_inherit=True)
    except (SyntaxError, ValueError) as exc:
        raise Rejected(f"it is not valid Python ({type(exc).__name__})") from None


# --- entries --------------------------------------------------------------------------------
def store(entry: Entry, text: str, *, source: Path, source_bytes: bytes, generator: str,
          topology: str | None = None) -> tuple[types.CodeType, str]:
    """Write a freshly derived module with its code and record (record last).

    Parameters
    ----------
    entry : Entry
        Where (folder and name).
    text : str
        The module's source, as rendered.
    source : Path
        The topology file it was derived from.
    source_bytes : bytes
        That file's content as derived.
    generator : str
        The code generator's token (:func:`activemount.topologies.files.module_name`).
    topology : str, optional
        The ``TOPOLOGY`` the module must define (the file's ``name``).

    Returns
    -------
    (code, text)
        The compiled code (checked, :func:`check_structure`) and the source.

    Raises
    ------
    Rejected
        The rendered module is not shaped as a generated module (nothing is written).
    OSError
        The folder is not writable.
    """
    data = text.encode("utf-8")
    code = _compile(text, entry.module)
    consts = check_structure(code, topology=topology, derivation_hash=None)
    remove(entry)  # a stale module, record or Numba cache of this name
    _write(entry.module, data)
    code_bytes = marshal.dumps(code)
    _write(entry.code, code_bytes)
    _write_record(entry, {
        "format": RECORD_FORMAT, "module": entry.name, "sha256": _digest(data),
        "bytes": len(data), "topology": consts["TOPOLOGY"],
        "derivation_hash": consts["DERIVATION_HASH"], "source": os.path.abspath(source),
        "source_sha256": _digest(source_bytes), "generator": generator,
        "code": {sys.implementation.cache_tag: {"magic": MAGIC,
                                                "sha256": _digest(code_bytes)}}})
    return code, text


def verified(entry: Entry, *, topology: str | None) -> tuple[types.CodeType, str]:
    """The code and source of a cached module, every check passed (module docstring); its
    code file is compiled again from the verified source when missing, stale or damaged.

    Parameters
    ----------
    entry : Entry
        The cached module (it must exist).
    topology : str or None
        The ``TOPOLOGY`` the module must define (the topology file's ``name``; None: the
        recorded one only).

    Returns
    -------
    (code, text)

    Raises
    ------
    Rejected
        The first check that failed.
    """
    reason = untrusted_file(entry.module)
    if reason:
        raise Rejected(reason)
    doc = read_record(entry)
    if topology is not None and doc["topology"] != topology:
        raise Rejected(f"it was derived for topology {doc['topology']!r}, not {topology!r}")
    data = entry.module.read_bytes()
    if len(data) != doc["bytes"]:
        what = "it is truncated" if len(data) < doc["bytes"] else "its size differs from its record"
        raise Rejected(f"{what} ({len(data)} bytes, recorded {doc['bytes']})")
    if _digest(data) != doc["sha256"]:
        raise Rejected("its sha256 differs from its record")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise Rejected("it is not UTF-8") from None
    code = _cached_code(entry, doc, text)
    check_structure(code, topology=doc["topology"], derivation_hash=doc["derivation_hash"])
    return code, text


def _cached_code(entry: Entry, doc: dict, text: str) -> types.CodeType:
    """The module's code from its code file when that is recorded for this interpreter,
    trusted, and compiled from this very file; else compiled from ``text`` (verified) and
    the code file and record rewritten."""
    mine = doc["code"].get(sys.implementation.cache_tag)
    if (isinstance(mine, dict) and mine.get("magic") == MAGIC
            and os.path.lexists(entry.code) and untrusted_file(entry.code) is None):
        data = entry.code.read_bytes()
        if _digest(data) == mine.get("sha256"):
            with contextlib.suppress(EOFError, ValueError, TypeError):
                code = marshal.loads(data)
                if isinstance(code, types.CodeType) and code.co_filename == str(entry.module):
                    return code
    code = _compile(text, entry.module)
    code_bytes = marshal.dumps(code)
    with contextlib.suppress(OSError):  # a read-only cache still loads, compiling each time
        _write(entry.code, code_bytes)
        record = {k: v for k, v in doc.items() if k != "record_sha256"}
        record["code"] = {**doc["code"], sys.implementation.cache_tag: {
            "magic": MAGIC, "sha256": _digest(code_bytes)}}
        _write_record(entry, record)
    return code


def remove(entry: Entry) -> None:
    """Remove a module, its record, its code files, its Numba (and bytecode) cache files and
    the temporaries of its writers that died (:func:`stale_temporaries`).

    Parameters
    ----------
    entry : Entry
    """
    for p in (entry.record, entry.module, *entry.folder.glob(f"{entry.name}.*.marshal"),
              *(entry.folder / "__pycache__").glob(f"{entry.name}.*"),
              *stale_temporaries(entry)):
        with contextlib.suppress(FileNotFoundError):
            p.unlink()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def stale_temporaries(entry: Entry) -> list[Path]:
    """Temporary files (:data:`activemount.atomic.TEMP_PREFIX`) of the entry's files left by
    a writer that was killed (its process is gone); never read, only removed.

    Parameters
    ----------
    entry : Entry

    Returns
    -------
    list of Path
    """
    out = []
    for p in entry.folder.glob(f"{TEMP_PREFIX}*-{entry.name}.*"):
        pid = p.name[len(TEMP_PREFIX):].split("-", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            out.append(p)
    return out


def untrusted_numba_files(entry: Entry) -> list[Path]:
    """Numba's cache files of the module (``__pycache__/NAME.*``) that are not trusted
    (:func:`untrusted_file`): Numba unpickles them when it loads a kernel.

    Parameters
    ----------
    entry : Entry

    Returns
    -------
    list of Path
    """
    return [p for p in (entry.folder / "__pycache__").glob(f"{entry.name}.*")
            if untrusted_file(p) is not None]


def execute(entry: Entry, code: types.CodeType, text: str) -> types.ModuleType:
    """Run verified ``code`` as module ``entry.name`` (registered in ``sys.modules``, where
    Numba's cache finds it), with :mod:`linecache` serving ``text`` for its file.

    Parameters
    ----------
    entry : Entry
    code : code object
        From :func:`verified` or :func:`store`.
    text : str
        Its verified source.

    Returns
    -------
    module

    Raises
    ------
    Exception
        Whatever the module raises (it is removed from ``sys.modules`` first).
    """
    spec = importlib.util.spec_from_file_location(entry.name, entry.module)
    module = importlib.util.module_from_spec(spec)
    filename = str(entry.module)
    linecache.cache[filename] = (len(text), None, text.splitlines(True), filename)
    sys.modules[entry.name] = module
    try:
        exec(code, module.__dict__)  # noqa: S102 (verified: see the module docstring)
    except BaseException:
        del sys.modules[entry.name]
        raise
    return module


__all__ = ["Entry", "Rejected", "check_folder", "check_structure", "execute", "locked",
           "private_folder", "read_record", "remove", "stale_temporaries", "store",
           "untrusted_file", "untrusted_folder", "untrusted_numba_files", "verified"]
