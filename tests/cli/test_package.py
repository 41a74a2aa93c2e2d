"""activemount.cli: ``main``, every command once on powertrain-3d (12 DOF, no closed form) and on
a user .toml file (exit 0, finite numbers in today's JSON shapes), and one-line errors with
exit code 2, no traceback."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import P3D, TINY, finite, run

from activemount import Model
from activemount.topologies.files import CACHE_ENV

BAD = [
    (["response", "--set", "m_1=-1"], "m_1"),
    (["response", "--set", "I_2=0"], "I_2"),
    (["response", "--set", "m_1=3 parsecs"], "not a mass"),
    (["response", "--set", "m_1=nan"], "finite"),
    (["response", "--set", "m_1=abc"], "m_1"),
    (["response", "--set", "k_m1=5"], "did you mean 'k_m1z'"),
    (["response", "--set", "k_m1z"], "NAME=VALUE"),
    (["response", "--set", "c_m1z=-3"], "c_m1z"),
    (["response", "--freq", "0"], "--freq"),
    (["response", "--freq", "-400"], "--freq"),
    (["response", "--freq", "inf"], "--freq"),
    (["response", "--force", "abc"], "--force"),
    (["response", "--topology", "papr"], "did you mean 'paper'"),
    (["info", "--params", "/nonexistent/params.toml"], "does not exist"),
    (["response", "--set", "m_1=(1"], "cannot read"),
    (["response", "--set", "m_1=1 +"], "cannot read"),
    (["response", "--set", "m_1=10**400 kg"], "out of range"),
    (["response", "--set", "l_s2=0"], "degenerate"),
    (["response", "-t", "paper-5dof", "--set", "l_r3=0.2", "--set", "l_r4=0.2"], "degenerate"),
    (["response", "--force", "1e300"], "not finite"),
    (["cases", "--actuator", "f_ac3"], "did you mean 'f_ac1'"),
]


@pytest.mark.parametrize("argv,needle", BAD)
def test_bad_input_one_line_exit_2(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_subprocess_exit_code_and_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "activemount", "response", "--set", "m_1=0"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == "" and proc.stderr.count("\n") == 1
    assert "Traceback" not in proc.stderr and "m_1" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "activemount", "response", "--help"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0 and "--freq" in proc.stdout


@pytest.fixture(scope="module")
def user_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("user")
    p = folder / "tiny.toml"
    p.write_text(TINY, encoding="utf-8")
    return p


@pytest.fixture(autouse=True)
def cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path_factory.getbasetemp() / "p3d-cache"))


COMMANDS = [
    ("info",),
    ("response", "--freq", "30"),
    ("frf", "--input", "{act}", "--outputs", "{pos}", "--freq", "5:200:200"),
    ("simulate", "--freq", "30", "--duration", "0.2", "--window", "0.1:0.2", "--fs", "2000"),
    ("nlms", "--freq", "30", "--ref-freqs", "30", "--duration", "0.3", "--window", "0.2:0.3",
     "--fs", "2000", "--algorithm", "multi-fxlms", "--error-sensor", "{sensors}",
     "--actuator", "{acts}", "--mu", "1e-4"),
    ("runup", "--rpm", "1200:3000", "--duration", "1.5", "--fs", "2000", "--algorithm",
     "fxlms", "--error-sensor", "{sensors}", "--actuator", "{acts}", "--mu", "1e-4"),
]


@pytest.mark.parametrize("which", ["powertrain", "user"])
@pytest.mark.parametrize("argv", COMMANDS, ids=[c[0] for c in COMMANDS])
def test_every_command(cli, user_file, tmp_path, which, argv):
    if which == "powertrain":
        top, fill = P3D, {"act": "f_em1", "pos": "em1_engine_z", "acts": "f_em1,f_em2",
                          "sensors": "em1_engine_z,em2_engine_z"}
    else:
        top, fill = str(user_file), {"act": "f_1", "pos": "front_z", "acts": "f_1",
                                     "sensors": "front_z"}
    args = [a.format(**fill) for a in argv]
    code, out, err = cli(*args, "--topology", top, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert finite(doc) and doc["topology"] in (P3D, "tiny-user")


@pytest.mark.parametrize("which", ["powertrain", "user"])
def test_sweep_and_export(cli, user_file, tmp_path, which):
    top, vary, pos = ((P3D, "k_em1z=200e3:300e3:2", "em1_engine_z") if which == "powertrain"
                      else (str(user_file), "k_1=1e5:3e5:2", "front_z"))
    code, out, err = cli("sweep", "--topology", top, "--vary", vary, "--freq", "10:100:3",
                         "--positions", pos, "--out", tmp_path / "s.nc", "--no-progress",
                         "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["points"] == 6 and doc["topology"] in (P3D, "tiny-user")
    code, out, err = cli("export", "--topology", top, "--out", tmp_path / "ss.json", "--json")
    assert code == 0, err
    assert json.loads(out)["shapes"]["A"][0] == 2 * Model(top).kernels.NDOF
