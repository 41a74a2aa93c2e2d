"""activemount.topologies.cache: nothing in the derived-module cache runs before it is verified.

Every tampering below would write a marker file (``ran``, in the test's working folder) if
the tampered module were executed; each test checks that it was not, that the outcome is the
stated one (the module refused and derived again, or the cache not used), that one warning
line says why, and that the module then loaded is the untampered one.

The module is derived once per test session by the real child process (``python -m
derivation render``); the tests re-derive through ``files.render`` replaced by a function
returning that text (and counting its calls), so each case costs no SymPy.  The command-line
cases of the issue run the real derivation in tests/topologies/test_files.py.
"""

from __future__ import annotations

import json
import marshal
import os
import re
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY

from activemount.topologies import cache, files
from activemount.topologies.files import CACHE_ENV, load_file, module_name

ROOT_USER = hasattr(os, "geteuid") and os.geteuid() == 0
POSIX = hasattr(os, "geteuid")
#: a statement that writes the marker when run (relative to the test's working folder)
MARKER_CODE = "open('ran', 'w').write('tampered module ran')"
#: the stiffness line the issue edited: ``c[i] = k1  # K[0, 0]``
K00 = re.compile(r"(c\[\d+\] = )(\w+)  (# K\[0, 0\])")


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """(toml bytes, module text): TINY derived once by the real child process."""
    work = tmp_path_factory.mktemp("pristine")
    p = work / "tamper.toml"
    p.write_text(TINY.replace("a test topology", "a tamper test topology"), encoding="utf-8")
    data = p.read_bytes()
    return data, files.render(p, data)


class Setup:
    """A fresh cache, the topology file, and ``load()`` (a new process's view: the module is
    dropped from ``sys.modules`` first) returning (module, warning messages)."""

    def __init__(self, tmp_path, monkeypatch, pristine):
        self.data, self.text = pristine
        self.root = tmp_path / "cache"
        monkeypatch.setenv(CACHE_ENV, str(self.root))
        monkeypatch.chdir(tmp_path)
        self.marker = tmp_path / "ran"
        self.path = tmp_path / "tamper.toml"
        self.path.write_bytes(self.data)
        self.name = module_name(self.path, self.data)
        self.folder = self.root / "topologies"
        self.entry = cache.Entry(self.folder, self.name)
        self.renders = []
        monkeypatch.setattr(files, "render", self._render)
        monkeypatch.setattr(files, "_REFUSED", set())
        monkeypatch.setattr(cache, "_PRIVATE", [])  # a private folder of this test's own

    def _render(self, path, data):
        self.renders.append(path)
        return self.text

    def load(self):
        sys.modules.pop(self.name, None)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            module = load_file(self.path)
        sys.modules.pop(self.name, None)
        return module, [str(w.message) for w in caught]

    def marked(self, text: str | None = None) -> str:
        """The module text with its docstring line replaced by the marker statement, padded
        to the same length (a change the size check alone does not see)."""
        text = self.text if text is None else text
        line = next(ln for ln in text.splitlines() if ln.startswith('"""Topology-dependent'))
        repl = f"{MARKER_CODE}  # "
        assert len(repl) <= len(line)
        return text.replace(line, repl + "x" * (len(line) - len(repl)), 1)

    def forge_record(self, text: str, **fields) -> None:
        """Write ``text`` as the module with a record consistent with it (sha256, size, code),
        as only someone writing the cache as the user could."""
        code = compile(text, str(self.entry.module), "exec", dont_inherit=True)
        data, code_bytes = text.encode(), marshal.dumps(code)
        self.folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        cache._write(self.entry.module, data)
        cache._write(self.entry.code, code_bytes)
        doc = {"format": cache.RECORD_FORMAT, "module": self.name,
               "sha256": cache._digest(data), "bytes": len(data), "topology": "tiny-user",
               "derivation_hash": "a" * 64, "source": str(self.path), "source_sha256": "",
               "generator": "", "code": {sys.implementation.cache_tag: {
                   "magic": cache.MAGIC, "sha256": cache._digest(code_bytes)}}}
        consts = cache._constants(code)
        if isinstance(consts.get("DERIVATION_HASH"), str):
            doc["derivation_hash"] = consts["DERIVATION_HASH"]
        cache._write_record(self.entry, {**doc, **fields})

    def check_pristine(self, module) -> None:
        """The loaded module is the untampered derivation, its files as written."""
        assert not self.marker.exists(), "a tampered module was executed"
        assert self.entry.module.read_text(encoding="utf-8") == self.text
        assert Path(module.__file__) == self.entry.module
        cache.verified(self.entry, topology="tiny-user")  # its record verifies
        p = np.array(module.PARAM_DEFAULTS)
        c = np.empty(module.NCOEF)
        module.coefficients.py_func(p, c)
        assert c[module.OFF_K] == pytest.approx(200e3 + 150e3)  # k_1 + k_2 on e_z


@pytest.fixture
def setup(tmp_path, monkeypatch, pristine):
    return Setup(tmp_path, monkeypatch, pristine)


def one_line(messages, *needles):
    """Exactly one warning, on one line, containing every needle."""
    assert len(messages) == 1, messages
    assert "\n" not in messages[0] and all(n in messages[0] for n in needles), messages[0]


def test_the_pristine_module_passes_every_check_and_loads_without_a_warning(setup):
    module, msgs = setup.load()  # first use: derived
    assert msgs == [] and len(setup.renders) == 1
    setup.check_pristine(module)
    assert stat_mode(setup.root) == stat_mode(setup.folder) == 0o700
    assert stat_mode(setup.entry.module) & 0o022 == 0 and stat_mode(setup.entry.record) & 0o022 == 0
    module, msgs = setup.load()  # warm: loaded from the cache, nothing derived
    assert msgs == [] and len(setup.renders) == 1
    setup.check_pristine(module)
    assert module.TOPOLOGY_FILE_SHA256 == cache._digest(setup.data)


def stat_mode(p) -> int:
    return os.stat(p).st_mode & 0o777


# --- a module changed after it was written ------------------------------------------------
def _append(s: Setup):
    with open(s.entry.module, "a", encoding="utf-8") as fh:
        fh.write(f"\n{MARKER_CODE}\n")


def _coefficient(s: Setup):
    # the edit (K[0, 0] doubled), of the same length, with the marker, also same length
    text, n = K00.subn(r"\g<1>2*\g<2>\g<3>", s.marked(), count=1)
    assert n == 1 and len(text) == len(s.text)
    s.entry.module.write_text(text, encoding="utf-8")


def _truncated(s: Setup):
    # the first 40 lines: valid Python that would write the marker
    s.entry.module.write_text("".join(s.marked().splitlines(True)[:40]), encoding="utf-8")


def _symlink(s: Setup):
    elsewhere = s.path.parent / "elsewhere.py"
    elsewhere.write_text(s.marked(), encoding="utf-8")
    s.entry.module.unlink()
    s.entry.module.symlink_to(elsewhere)


def _record_symlink(s: Setup):
    elsewhere = s.path.parent / "record.json"
    elsewhere.write_bytes(s.entry.record.read_bytes())
    s.entry.module.write_text(s.marked(), encoding="utf-8")
    s.entry.record.unlink()
    s.entry.record.symlink_to(elsewhere)


def _world_writable_file(s: Setup):
    s.entry.module.write_text(s.marked(), encoding="utf-8")
    os.chmod(s.entry.module, 0o666)


def _other_owner(s: Setup):
    s.entry.module.write_text(s.marked(), encoding="utf-8")
    os.chown(s.entry.module, 4242, 4242)


def _record_deleted(s: Setup):
    s.entry.module.write_text(s.marked(), encoding="utf-8")
    s.entry.record.unlink()


def _record_edited(s: Setup):
    # the record re-pointed at the tampered module without its own sha256 updated
    s.entry.module.write_text(s.marked(), encoding="utf-8")
    doc = s.entry.record.read_text(encoding="utf-8")
    digest = cache._digest(s.marked().encode())
    s.entry.record.write_text(re.sub(r'\n "sha256": "[0-9a-f]{64}"', f'\n "sha256": "{digest}"',
                                     doc, count=1), encoding="utf-8")


TAMPERED = {  # name -> (tampering, words of the warning: why it was refused)
    "append": (_append, "size differs from its record"),
    "coefficient": (_coefficient, "sha256 differs"),
    "truncated": (_truncated, "truncated"),
    "symlink": (_symlink, "symbolic link"),
    "record-symlink": (_record_symlink, "record is not trusted: it is a symbolic link"),
    "world-writable-file": (_world_writable_file, "writable by others (mode 0666)"),
    "other-owner": (_other_owner, "owned by uid 4242"),
    "record-deleted": (_record_deleted, "no record"),
    "record-edited": (_record_edited, "does not match its own sha256"),
}


@pytest.mark.parametrize("case", list(TAMPERED))
def test_a_tampered_module_is_refused_removed_and_derived_again(setup, case):
    tamper, why = TAMPERED[case]
    if case == "other-owner" and not ROOT_USER:
        pytest.skip("changing a file's owner needs root (os.chown); the test runs as a user")
    if case in ("world-writable-file", "other-owner") and not POSIX:
        pytest.skip("no POSIX owners and modes here")
    setup.load()
    tamper(setup)
    module, msgs = setup.load()
    one_line(msgs, "tamper.toml", why, "removed and derived again")
    assert len(setup.renders) == 2
    setup.check_pristine(module)
    module, msgs = setup.load()  # and from then on, silently
    assert msgs == [] and len(setup.renders) == 2
    setup.check_pristine(module)


def _owned_by_another(monkeypatch, target: Path, uid: int = 4242):
    """``os.stat``/``os.lstat`` of ``target`` report owner ``uid`` (what a file of another
    user looks like, without root's chown); every other path as it is."""
    real_stat, real_lstat = os.stat, os.lstat

    def fake(real):
        def stat(path, *args, **kwargs):
            st = real(path, *args, **kwargs)
            if os.fspath(path) != os.fspath(target):
                return st
            fields = list(st[:10])
            fields[4] = uid  # st_uid
            return os.stat_result(fields)
        return stat

    monkeypatch.setattr(os, "stat", fake(real_stat))
    monkeypatch.setattr(os, "lstat", fake(real_lstat))


@pytest.mark.parametrize("what", ["module", "record", "folder", "root"])
def test_a_file_or_folder_of_another_user_is_not_trusted(setup, monkeypatch, what):
    """As a user who cannot chown: the owner another uid through os.stat; a module or record
    of another user is refused and derived again, a folder of another user is not used."""
    if not POSIX:
        pytest.skip("no POSIX owners here")
    setup.load()
    setup.forge_record(setup.marked())  # what the other user left there
    target = {"module": setup.entry.module, "record": setup.entry.record,
              "folder": setup.folder, "root": setup.root}[what]
    _owned_by_another(monkeypatch, target)
    module, msgs = setup.load()
    assert not setup.marker.exists()
    if what in ("module", "record"):
        one_line(msgs, "owned by uid 4242", "removed and derived again")
        monkeypatch.undo()
        setup.check_pristine(module)
    else:
        one_line(msgs, "the cache is not used", "owned by uid 4242", "private folder")
        assert Path(module.__file__).parent == cache.private_folder()
        assert setup.entry.module.read_text(encoding="utf-8") == setup.marked()  # left alone


# --- a module planted under the expected name -------------------------------------------------
def test_a_module_planted_before_first_use_does_not_run(setup):
    """The issue's case: it used to run, then every later run ended in a traceback."""
    setup.folder.mkdir(parents=True, mode=0o700)
    setup.entry.module.write_text(f"{MARKER_CODE}\nTOPOLOGY = 'tiny-user'\n", encoding="utf-8")
    module, msgs = setup.load()
    one_line(msgs, "no record", "removed and derived again")
    setup.check_pristine(module)
    for _ in range(2):
        module, msgs = setup.load()
        assert msgs == [] and len(setup.renders) == 1
        setup.check_pristine(module)


#: a function added to a module (its body runs only when called: the names are what is checked)
EXTRA = "\n\n@njit(cache=True)\ndef extra(x):\n    return {}\n"


def _strip(text: str, name: str) -> str:
    return text.replace(f"def {name}(", f"def {name}_gone(", 1)


PLANTED = {  # name -> (module text from (setup), record fields, words of the warning)
    # a record consistent with the module: only the structure check stands in the way
    "marker-with-record": (lambda s: s.marked(), {}, "module level uses 'open'"),
    "lacks-coefficients": (lambda s: _strip(s.text, "coefficients"), {}, "lacks coefficients"),
    "lacks-TOPOLOGY": (lambda s: s.text.replace("TOPOLOGY = 'tiny-user'", "TOPOLOGX = 'tiny-user'"),
                       {}, "lacks TOPOLOGY"),
    "other-topology": (lambda s: s.text.replace("TOPOLOGY = 'tiny-user'", "TOPOLOGY = 'tiny-usex'"),
                       {}, "is not 'tiny-user'"),
    "record-other-topology": (lambda s: s.text, {"topology": "other"},
                              "derived for topology 'other'"),
    "derivation-hash": (lambda s: s.text, {"derivation_hash": "b" * 64},
                        "DERIVATION_HASH is not the recorded one"),
    "imports-os": (lambda s: s.text.replace("from math import nan", "from os import system"),
                   {}, "imports 'os'"),
    "dunder": (lambda s: s.text + EXTRA.format("__import__('os')"), {}, "names '__import__'"),
    "builtin": (lambda s: s.text + EXTRA.format("open('ran', 'w')"), {}, "calls 'open'"),
    "other-module": (lambda s: s.text, {"module": "activemount_topology_x"},
                     "record is that of another module"),
    "other-format": (lambda s: s.text, {"format": "x/0"}, "record is damaged"),
}


@pytest.mark.parametrize("case", list(PLANTED))
def test_a_module_planted_with_a_consistent_record_is_still_checked(setup, case):
    """Modules of the wrong shape, written with a record that matches them: refused by the
    record's fields or the code's structure before anything runs."""
    make, fields, why = PLANTED[case]
    text = make(setup)
    assert text != setup.text or fields
    setup.forge_record(text, **fields)
    module, msgs = setup.load()
    one_line(msgs, why, "removed and derived again")
    assert len(setup.renders) == 1
    setup.check_pristine(module)


def test_a_damaged_code_file_is_compiled_again_from_the_verified_source(setup):
    """The compiled code is derived from the verified source: a code file that does not
    match its record is never unmarshalled, only replaced."""
    setup.load()
    evil = compile(setup.marked(), str(setup.entry.module), "exec", dont_inherit=True)
    setup.entry.code.write_bytes(marshal.dumps(evil))
    module, msgs = setup.load()
    assert msgs == [] and len(setup.renders) == 1
    setup.check_pristine(module)
    good = compile(setup.text, str(setup.entry.module), "exec", dont_inherit=True)
    assert marshal.loads(setup.entry.code.read_bytes()).co_consts == good.co_consts


# --- writers that run at once or die mid-way -------------------------------------------------
#: a child process loading the topology file (argv: file, module text, mode, start time) with
#: ``files.render`` returning that text; modes widen or cut the writer's window:
#: ``slow-record`` sleeps 0.3 s between the module and its record, ``kill-record`` and
#: ``kill-module`` SIGKILL the process half-way through writing the record or the module
CHILD = """
import json, os, signal, sys, time, warnings
from pathlib import Path
from activemount import atomic
from activemount.topologies import cache, files
path, mode, start = sys.argv[1], sys.argv[3], float(sys.argv[4])
text = Path(sys.argv[2]).read_text(encoding="utf-8")
renders = []
def render(p, data):
    renders.append(1)
    return text
files.render = render
write, write_record = cache._write, cache._write_record
def slow_record(entry, doc):
    time.sleep(0.3)
    write_record(entry, doc)
def killing(path, data):
    if mode == "kill-" + path.suffix.lstrip(".").replace("json", "record").replace("py", "module"):
        tmp = atomic.temp_path(path)
        tmp.write_bytes(data[: len(data) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
    write(path, data)
if mode == "slow-record":
    cache._write_record = slow_record
elif mode.startswith("kill-"):
    cache._write = killing
time.sleep(max(0.0, start - time.time()))
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    module = files.load_file(path)
print(json.dumps({"file": module.__file__, "renders": len(renders), "topology": module.TOPOLOGY,
                  "warnings": [str(w.message) for w in caught]}))
"""


def _children(s: Setup, modes, delay=4.0):
    """Start one child per mode at the same instant; (returncode, doc or stderr) each."""
    text = s.path.parent / "module.txt"
    text.write_text(s.text, encoding="utf-8")
    env = {**os.environ, CACHE_ENV: str(s.root)}
    start = time.time() + delay  # after every child has imported activemount
    procs = [subprocess.Popen([sys.executable, "-c", CHILD, str(s.path), str(text), m, str(start)],
                              cwd=s.path.parent, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for m in modes]
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=240)
        out.append((p.returncode, json.loads(stdout) if p.returncode == 0 else stderr))
    return out


@pytest.mark.parametrize("tampered", [False, True], ids=["fresh-cache", "tampered-entry"])
def test_concurrent_writers_leave_one_verified_module(setup, tampered):
    """Four processes load the file at once, each writer pausing 0.3 s between module and
    record (the window a reader without the lock would see a module lacking its record):
    every one loads the pristine module; on a fresh cache none warns, on a tampered entry
    exactly one says it was removed; what is left verifies."""
    if tampered:
        setup.load()
        _append(setup)
    results = _children(setup, ["slow-record"] * 4)
    assert all(code == 0 for code, _ in results), results
    docs = [doc for _, doc in results]
    assert {d["file"] for d in docs} == {str(setup.entry.module)}
    assert {d["topology"] for d in docs} == {"tiny-user"}
    messages = [m for d in docs for m in d["warnings"]]
    if tampered:
        one_line(messages, "size differs from its record", "removed and derived again")
    else:
        assert messages == []
    assert not setup.marker.exists()
    cache.verified(setup.entry, topology="tiny-user")
    module, msgs = setup.load()
    assert msgs == [] and len(setup.renders) == (1 if tampered else 0)
    setup.check_pristine(module)


@pytest.mark.parametrize("mode,why", [("kill-record", "no record"), ("kill-module", None)])
def test_a_writer_killed_mid_way_leaves_nothing_a_later_run_trusts(setup, mode, why):
    """SIGKILL half-way through the record (the module written) or the module (nothing
    renamed): the next run refuses the module without record (one line) or finds none,
    derives it, and removes the dead writer's temporaries."""
    [(code, err)] = _children(setup, [mode], delay=0.0)
    assert code == -9, err
    temps = list(setup.folder.glob(".activemount-tmp-*"))
    assert len(temps) == 1 and setup.name in temps[0].name
    assert setup.entry.module.exists() == (mode == "kill-record")
    assert not setup.entry.record.exists()
    module, msgs = setup.load()
    if why:
        one_line(msgs, why, "removed and derived again")
    else:
        assert msgs == []
    assert len(setup.renders) == 1
    setup.check_pristine(module)
    assert not list(setup.folder.glob(".activemount-tmp-*"))


# --- folders -------------------------------------------------------------------------------
def _world_writable_dir(s: Setup):
    os.chmod(s.folder, 0o777)


def _group_writable_root(s: Setup):
    os.chmod(s.root, 0o770)


def _other_owner_dir(s: Setup):
    os.chown(s.folder, 4242, 4242)


def _numba_dir_writable(s: Setup):
    os.chmod(s.folder / "__pycache__", 0o777)


def _symlinked_folder(s: Setup):
    other = s.path.parent / "shared"
    other.mkdir(mode=0o777)
    os.chmod(other, 0o777)
    for f in s.folder.iterdir():
        os.replace(f, other / f.name)
    s.folder.rmdir()
    s.folder.symlink_to(other)


FOLDERS = {
    "world-writable": (_world_writable_dir, "writable by others (mode 0777)"),
    "group-writable-root": (_group_writable_root, "writable by others (mode 0770)"),
    "other-owner": (_other_owner_dir, "owned by uid 4242"),
    "numba-pycache-writable": (_numba_dir_writable, "__pycache__"),
    "symlink-to-shared": (_symlinked_folder, "writable by others (mode 0777)"),
}


@pytest.mark.parametrize("case", list(FOLDERS))
def test_an_untrusted_cache_folder_is_not_used(setup, case):
    """A folder others can write: one warning, the module derived into a private folder of
    the process; the module planted in the untrusted folder (with a consistent record) never
    runs and the cache is left as it is."""
    if not POSIX:
        pytest.skip("no POSIX owners and modes here")
    if case == "other-owner" and not ROOT_USER:
        pytest.skip("changing a folder's owner needs root (os.chown); the test runs as a user")
    setup.load()
    setup.forge_record(setup.marked())
    tamper, why = FOLDERS[case]
    tamper(setup)
    planted = setup.entry.module.read_bytes()
    module, msgs = setup.load()
    one_line(msgs, "the cache is not used", why, "private folder")
    assert not setup.marker.exists()
    assert len(setup.renders) == 2
    private = cache.private_folder()
    assert Path(module.__file__) == private / f"{setup.name}.py"
    assert stat_mode(private) == 0o700
    assert setup.entry.module.read_bytes() == planted  # not ours to clean
    p = np.array(module.PARAM_DEFAULTS)
    c = np.empty(module.NCOEF)
    module.coefficients.py_func(p, c)
    assert c[module.OFF_K] == pytest.approx(200e3 + 150e3)


def test_a_folder_above_the_cache_that_others_can_write(setup, tmp_path, monkeypatch):
    """Above the cache, a folder others can write lets them replace the cache: refused,
    unless it is sticky (as /tmp is)."""
    if not POSIX:
        pytest.skip("no POSIX owners and modes here")
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    monkeypatch.setenv(CACHE_ENV, str(shared / "cache"))
    module, msgs = setup.load()
    one_line(msgs, "a folder above the cache", "mode 0777", "private folder")
    assert Path(module.__file__).parent == cache.private_folder()
    os.chmod(shared, 0o1777)  # sticky: others cannot rename what is ours
    module, msgs = setup.load()
    assert msgs == [] and Path(module.__file__).parent == shared / "cache" / "topologies"


def test_untrusted_numba_cache_files_of_the_module_are_removed(setup):
    """Numba unpickles its cache files: one others can write is removed before the module
    runs (Numba compiles again)."""
    if not POSIX:
        pytest.skip("no POSIX modes here")
    setup.load()
    nbi = setup.folder / "__pycache__" / f"{setup.name}.coefficients-1.py311.nbi"
    nbi.write_bytes(b"not a pickle")
    os.chmod(nbi, 0o666)
    ok = setup.folder / "__pycache__" / f"{setup.name}.coefficients-2.py311.nbi"
    ok.write_bytes(b"ours")
    module, msgs = setup.load()
    assert msgs == [] and not nbi.exists() and ok.exists()
    setup.check_pristine(module)


# --- the structure check on what ships ----------------------------------------------------------
def test_every_shipped_generated_module_passes_the_structure_check():
    """The check is no narrower than what the generator writes (a module extending a base
    imports from it, which a derived user module never does)."""
    gen = Path(files.__file__).resolve().parents[3] / "generated"
    checked = 0
    for f in sorted(gen.glob("*.py")):
        text = f.read_text(encoding="utf-8")
        if f.name == "__init__.py" or "\nfrom ." in text:
            continue
        consts = cache.check_structure(compile(text, str(f), "exec"), topology=None,
                                       derivation_hash=None)
        assert consts["TOPOLOGY"].replace("-", "_") == f.stem
        checked += 1
    assert checked >= 3


@pytest.mark.parametrize("folder_mode,file_mode,reason", [
    (0o700, 0o644, None), (0o700, 0o600, None), (0o700, 0o664, "it is writable by others (mode 0664)"),
    (0o700, 0o646, "it is writable by others (mode 0646)"),
])
def test_untrusted_file_modes(tmp_path, folder_mode, file_mode, reason):
    if not POSIX:
        pytest.skip("no POSIX modes here")
    d = tmp_path / "d"
    d.mkdir(mode=folder_mode)
    f = d / "m.py"
    f.write_text("x = 1\n")
    os.chmod(f, file_mode)
    assert cache.untrusted_file(f) == reason
    assert cache.untrusted_folder(d) is None
    os.chmod(d, 0o1777)  # sticky is no excuse inside the cache
    assert "writable by others" in cache.untrusted_folder(d)
    assert cache.untrusted_folder(d, own=False) is None
