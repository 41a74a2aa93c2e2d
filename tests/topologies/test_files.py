"""activemount.topologies.files: user topology files derived on first use into the cache (and by
`activemount derive`), loaded without SymPy after."""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY

from activemount import Model
from activemount.topologies.files import CACHE_ENV, cache_dir, is_topology_file, module_name


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv(CACHE_ENV, str(folder))
    return folder


def write(tmp_path, text=TINY, name="tiny.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


#: Python lines making the derive extra unimportable (any import of it raises ImportError)
BLOCK_EXTRA = ("import sys\n"
               "for name in ('sympy', 'jinja2'):\n"
               "    sys.modules[name] = None\n")
#: Python expression: the modules of the symbolic side a process holds (of derivation/, the
#: dependency-free quantities module is allowed)
SYMBOLIC_LOADED = ("[k for k in sys.modules if sys.modules[k] is not None and (k.split('.')[0] == "
                   "'sympy' or k.split('.')[0] == 'derivation' and k not in ('derivation', "
                   "'derivation.quantities'))]")


def blocked(code: str) -> str:
    """``code`` run with sympy and jinja2 unimportable."""
    return BLOCK_EXTRA + code


def without_extra(tmp_path) -> dict:
    """Environment variables under which every Python process, the child that would derive a
    file too, finds no sympy or jinja2 (a sitecustomize on PYTHONPATH)."""
    site = tmp_path / "site"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(BLOCK_EXTRA, encoding="utf-8")
    return {"PYTHONPATH": os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])])}


def run_py(code, cache, cwd, env=None):
    env = {**os.environ, CACHE_ENV: str(cache), **(env or {})}
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_cache_dir_and_names(cache, tmp_path, monkeypatch):
    assert cache_dir() == cache
    monkeypatch.delenv(CACHE_ENV)
    assert cache_dir().name == "activemount"
    assert is_topology_file("x.toml") and is_topology_file("a/b") and not is_topology_file("paper")
    p = write(tmp_path)
    n1 = module_name(p)
    p.write_text(TINY.replace("20 kg", "21 kg"), encoding="utf-8")
    assert module_name(p) != n1 and module_name(p).startswith("activemount_topology_tiny_")


def test_derived_on_first_use_then_loaded_without_sympy(cache, tmp_path):
    """First use derives into the cache (written atomically: no temporaries left); a second
    process with sympy and jinja2 blocked loads it, and its answers equal the
    first process's; a numpy solve of the model's own matrices agrees to 1e-10."""
    # content of its own: not derived (nor loaded) earlier in this process
    p = write(tmp_path, TINY.replace("a test topology", "a first-use test topology"))
    m = Model(str(p))
    assert m.topology == "tiny-user" and m.dofs == ("e_z", "e_pitch", "s_z")
    assert m.kernels.module.__name__ in sys.modules
    files = sorted(f.name for f in (cache / "topologies").iterdir() if f.suffix == ".py")
    assert files == [f"{module_name(p)}.py"]
    fr = m.frequency_response(freq=[5.0, 40.0, 300.0], force=10.0, controls={"f_1": 2.0})
    w = 2 * np.pi * np.array([5.0, 40.0, 300.0])
    for i, wi in enumerate(w):
        x = np.linalg.solve(-wi**2 * m.M + 1j * wi * m.C + m.K, m.B @ m.input_vector(10.0,
                                                                                  {"f_1": 2.0}))
        np.testing.assert_allclose(fr.y1[i], m.L @ x, rtol=1e-10, atol=1e-10 * abs(x).max())
    assert m.with_params(k_1=1e5).source == str(p)
    code = blocked(
        "import json\n"
        "from activemount import Model\n"
        f"m = Model({str(p)!r})\n"
        "fr = m.frequency_response(freq=[5.0, 40.0, 300.0], force=10.0, controls={'f_1': 2.0})\n"
        f"bad = {SYMBOLIC_LOADED}\n"
        "print(json.dumps({'bad': bad, 're': fr.y1.real.tolist(), 'im': fr.y1.imag.tolist()}))\n")
    proc = run_py(code, cache, tmp_path)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["bad"] == []
    np.testing.assert_array_equal(np.array(doc["re"]) + 1j * np.array(doc["im"]), fr.y1)


def test_without_the_derive_extra_the_error_names_it(cache, tmp_path):
    p = write(tmp_path, name="never-derived.toml")
    code = blocked("from activemount.cli import main\n"
                   f"sys.exit(main(['info', '--topology', {str(p)!r}]))\n")
    proc = run_py(code, cache, tmp_path, without_extra(tmp_path))
    assert proc.returncode == 2 and proc.stdout == ""
    assert "pip install activemount[derive]" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (cache / "topologies").exists() or not list((cache / "topologies").glob("*.py"))


@pytest.mark.parametrize("edit,match", [
    ('dofs = { z = "s_z" }', "dofs"),  # replaced below by an unknown axis
    ('kz = "k_b"', "__class__"),
])
def test_a_bad_file_is_one_line_exit_2(cli, cache, tmp_path, edit, match):
    bad = {"dofs": 'dofs = { zz = "s_z" }', "__class__": 'kz = "k_b.__class__"'}[match]
    p = write(tmp_path, TINY.replace(edit, bad), name="bad.toml")
    code, out, err = cli("info", "--topology", p)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err and "bad.toml" in err
    assert not list((cache / "topologies").glob("*.py")) if (cache / "topologies").exists() else True


def test_missing_file_and_unknown_name(cli, cache, tmp_path):
    code, out, err = cli("info", "--topology", tmp_path / "nope.toml")
    assert code == 2 and out == "" and "no topology file" in err and err.count("\n") == 1
    code, out, err = cli("info", "--topology", "papr")
    assert code == 2 and "paper" in err and ".toml" in err


def test_derive_command(cli, cache, tmp_path):
    p = write(tmp_path)
    out_dir = tmp_path / "mods"
    code, out, err = cli("derive", p, "--out", out_dir, "--json")
    assert code == 0, err
    doc = json.loads(out)
    target = Path(doc["path"])
    assert target.parent == out_dir and target.name == f"{module_name(p)}.py"
    assert doc["sha256"] == hashlib.sha256(target.read_bytes()).hexdigest()
    assert json.loads(Path(doc["record"]).read_text())["sha256"] == doc["sha256"]
    text = target.read_text(encoding="utf-8")
    assert "TOPOLOGY = 'tiny-user'" in text and "HAS_CLOSED_FORM = True" in text
    # the default goes to the cache, where --topology finds it
    code, out, err = cli("derive", p)
    assert code == 0 and (cache / "topologies" / target.name).read_text() == text
    code, out, err = cli("info", "--topology", p, "--json")
    assert code == 0 and json.loads(out)["topology"] == "tiny-user"


# --- the cache is verified before it runs (issue 26): the cases, real derivations ----
MARKER_CODE = "open('ran', 'w').write('tampered module ran')"


def am_cli(cache, cwd, *argv):
    """One ``activemount`` process (a fresh view of the cache, as every run is)."""
    code = f"import sys\nfrom activemount.cli import main\nsys.exit(main({[str(a) for a in argv]!r}))\n"
    return run_py(code, cache, cwd)


def test_an_appended_line_does_not_run_on_the_next_info(cache, tmp_path):
    p = write(tmp_path, TINY.replace("a test topology", "an append test topology"), "append.toml")
    assert am_cli(cache, tmp_path, "info", "--topology", p).returncode == 0
    module = cache / "topologies" / f"{module_name(p)}.py"
    with open(module, "a", encoding="utf-8") as fh:
        fh.write(f"\n{MARKER_CODE}\n")
    proc = am_cli(cache, tmp_path, "info", "--topology", p)
    assert proc.returncode == 0 and proc.stdout.startswith("topology tiny-user: ")
    assert not (tmp_path / "ran").exists()
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "append.toml" in lines[0] and "removed and derived again" in lines[0]
    assert MARKER_CODE not in module.read_text(encoding="utf-8")
    proc = am_cli(cache, tmp_path, "info", "--topology", p)
    assert proc.returncode == 0 and proc.stderr == ""


def test_an_edited_coefficient_does_not_change_the_response(cache, tmp_path):
    """The issue's edit, K[0, 0] doubled: refused, derived again, the response unchanged; a
    numpy solve of the model's own matrices (from the topology file's defaults, not the
    module) agrees to 1e-10 (the solves differ in rounding only)."""
    p = write(tmp_path, TINY.replace("a test topology", "a coefficient test topology"), "coef.toml")
    argv = ("response", "--topology", p, "--freq", "55", "--json")
    before = am_cli(cache, tmp_path, *argv)
    assert before.returncode == 0, before.stderr
    module = cache / "topologies" / f"{module_name(p)}.py"
    text = module.read_text(encoding="utf-8")
    edited, n = re.subn(r"(c\[\d+\] = )(\w+)(  # K\[0, 0\])", r"\g<1>2.0 * \g<2>\g<3>", text)
    assert n == 1
    module.write_text(edited, encoding="utf-8")
    after = am_cli(cache, tmp_path, *argv)
    assert after.returncode == 0 and "removed and derived again" in after.stderr
    assert after.stderr.count("\n") == 1
    doc = json.loads(after.stdout)
    assert doc == json.loads(before.stdout)
    m = Model(str(p))
    w = 2 * np.pi * 55.0
    x = np.linalg.solve(-w**2 * m.M + 1j * w * m.C + m.K, m.B @ m.input_vector(1.0))
    y = m.L @ x
    for j, name in enumerate(m.outputs):
        amp = doc["positions"][name]["amplitude_m"]
        assert amp == pytest.approx(abs(y[j]) * doc["force_n"], rel=1e-10)
    # the doubled stiffness would have moved it (so the check above can fail)
    k = m.K.copy()
    k[0, 0] *= 2
    x2 = np.linalg.solve(-w**2 * m.M + 1j * w * m.C + k, m.B @ m.input_vector(1.0))
    assert abs(abs((m.L @ x2)[0]) / abs(y[0]) - 1) > 1e-3


def test_a_module_planted_before_first_use_neither_runs_nor_breaks_later_runs(cache, tmp_path):
    """It used to run, then every later run ended in a traceback (``RuntimeError: ...
    generated kernels lack TOPOLOGY``): now it is removed and the file derived."""
    p = write(tmp_path, TINY.replace("a test topology", "a planted test topology"), "plant.toml")
    folder = cache / "topologies"
    folder.mkdir(parents=True, mode=0o700)
    (folder / f"{module_name(p)}.py").write_text(f"{MARKER_CODE}\n", encoding="utf-8")
    for i in range(2):
        proc = am_cli(cache, tmp_path, "info", "--topology", p)
        assert proc.returncode == 0 and "Traceback" not in proc.stderr
        assert not (tmp_path / "ran").exists()
        assert proc.stderr.count("\n") == (1 if i == 0 else 0), proc.stderr
        assert "no record" in proc.stderr or i


# --- identity: a file may not pass for a shipped topology ------------------------------------
@pytest.mark.parametrize("shipped", ["paper-5dof", "powertrain-3d"])
@pytest.mark.parametrize("command", [("info",), ("response", "--freq", "30"),
                                     ("sweep", "--vary", "k_1=1e5:2e5:2", "--freq", "10:20:2")])
def test_a_file_named_as_a_shipped_topology_is_refused(cli, cache, tmp_path, shipped, command):
    p = write(tmp_path, TINY.replace('name = "tiny-user"', f'name = "{shipped}"'), "clash.toml")
    out_file = tmp_path / "out.nc"
    extra = ("--out", out_file) if command[0] == "sweep" else ()
    code, out, err = cli(*command, "--topology", p, *extra)
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    assert "clash.toml" in err and repr(shipped) in err and "shipped topology" in err
    assert not out_file.exists()
    assert not (cache / "topologies").exists() or not list((cache / "topologies").glob("*.py"))


def test_derive_refuses_a_shipped_name_and_an_untrusted_cache(cli, cache, tmp_path):
    p = write(tmp_path, TINY.replace('name = "tiny-user"', 'name = "paper"'), "clash.toml")
    code, out, err = cli("derive", p)
    assert code == 2 and out == "" and err.count("\n") == 1 and "'paper'" in err
    if not hasattr(os, "geteuid"):
        return
    cache.mkdir(mode=0o777)
    os.chmod(cache, 0o777)
    code, out, err = cli("derive", write(tmp_path))
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "not trusted" in err and "mode 0777" in err and CACHE_ENV in err
    assert not (cache / "topologies").exists()
