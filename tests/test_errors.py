"""Errors in API terms: no library message names a CLI flag; the CLI maps names to flags in
one table (activemount.cli.flags), for errors and warnings alike."""

import ast
import re
from pathlib import Path

import pytest
from conftest import run

import activemount
from activemount.errors import ActivemountError

SRC = Path(activemount.__file__).parent
#: a command-line flag inside a string: --freq, --sp-phase-deg (not "x--y", not "---")
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def _library_files():
    for p in sorted(SRC.rglob("*.py")):
        rel = p.relative_to(SRC).as_posix()
        if rel.startswith("cli/") or re.fullmatch(r"studies/\w+/cli\.py", rel):
            continue  # the command lines (the CLI's and the studies' commands) name flags
        yield rel, p


def _docstrings(tree) -> set:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
    return out


def _is_warn(node) -> bool:
    f = node.func
    return (isinstance(f, ast.Attribute) and f.attr == "warn") or \
        (isinstance(f, ast.Name) and f.id == "warn")


def _flag_literals(tree, any_string: bool = True):
    """(line, text) of every string that names a flag: inside a raise or a warnings.warn call,
    and (``any_string``) any other string literal but a docstring (messages built and
    returned, e.g. the cause of a stopped run, count too)."""
    docs = _docstrings(tree)
    seen = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) or (isinstance(node, ast.Call) and _is_warn(node)):
            scope = ast.walk(node)
        elif any_string and isinstance(node, ast.Constant) and id(node) not in docs:
            scope = (node,)
        else:
            continue
        for sub in scope:
            if isinstance(sub, ast.Constant) and isinstance(sub.value, str) \
                    and FLAG.search(sub.value) and id(sub) not in seen:
                seen.add(id(sub))
                yield sub.lineno, sub.value


def test_the_scan_finds_a_flag_in_a_message():
    tree = ast.parse('def f(x):\n    """Use --freq."""\n    if x:\n'
                     '        raise ValueError(f"--freq: bad {x}")\n'
                     '    warnings.warn("raise --fs")\n    return "lower --mu"\n')
    assert [line for line, _ in _flag_literals(tree)] == [4, 5, 6]


def test_no_library_message_names_a_cli_flag():
    found = [f"{rel}:{line}: {text!r}" for rel, p in _library_files()
             for line, text in _flag_literals(ast.parse(p.read_text(encoding="utf-8")))]
    assert not found, "library messages must use API names (the CLI maps them):\n" + \
        "\n".join(found)


def test_no_topology_file_error_names_a_cli_flag():
    """derivation/ raises the errors of a topology file, which reach users through the library
    (``Model("file.toml")``): API terms too.  Only raised and warned messages count here:
    ``python -m derivation`` has its own command line (``--check``)."""
    import derivation

    files = sorted(Path(derivation.__file__).parent.rglob("*.py"))
    assert {"loader.py", "sections.py", "expr.py", "render.py"} <= {p.name for p in files}
    found = [f"{p.name}:{line}: {text!r}" for p in files
             for line, text in _flag_literals(ast.parse(p.read_text(encoding="utf-8")),
                                              any_string=False)]
    assert not found, "topology-file errors must not name a flag:\n" + "\n".join(found)


def test_the_scan_of_raised_messages_alone_skips_other_strings():
    tree = ast.parse('ap.add_argument("--check")\nraise ValueError("give --fs")\n')
    assert [line for line, _ in _flag_literals(tree, any_string=False)] == [2]


def test_the_scan_covers_the_sweep_and_its_store():
    rels = {rel for rel, _ in _library_files()}
    assert "model/core.py" in rels and sum(r.startswith("sweep/") for r in rels) >= 3


# --- the error's argument -------------------------------------------------------------------
@pytest.mark.parametrize("message,arg", [
    ("freq_hz: must be finite and > 0 Hz, got -1", "freq_hz"),
    ("fs/duration: 10 samples exceed the limit", "fs"),
    ("weights['P1']: must be >= 0", "weights"),
    ("the controller diverged at 0.1 s", None),
    ("/tmp/p.toml: not valid TOML", None),
    ("--freq: a flag is not an argument", None),
])
def test_arg_is_read_from_the_leading_name(message, arg):
    assert ActivemountError(message).arg == arg
    assert ActivemountError(message, arg="given").arg == "given"


# --- through the command line: errors and warnings -------------------------------------------
@pytest.mark.parametrize("argv,line", [
    (["nlms", "--duration", "0.3", "--window", "0.2:0.3", "--leakage", "2"],
     "activemount: error: --leakage: must be in (0, 1], got 2.0"),
    (["simulate", "--duration", "0.2", "--window", "0.1:0.3"],
     "activemount: error: --duration: 0.2 s is shorter than the RMS window end (0.3 s); make "
     "--duration at least 0.3 s"),
    (["failure", "-t", "both-active", "--weights=-1,1,1,1"],
     "activemount: error: --weights: 'P1' must be finite and >= 0, got -1.0"),
    (["runup", "--rpm", "3000"],
     "activemount: error: --duration: needed with --rpm; give the run length in s"),
    (["cases", "--actuator", "f_ac9"],
     "activemount: error: --actuator: 'f_ac9' is not an actuator of paper-5dof (did you mean "
     "'f_ac1'?); actuators: f_ac1"),
    (["response", "--params", "/nonexistent/p.toml"],
     "activemount: error: --params: file '/nonexistent/p.toml' does not exist; give an existing "
     "TOML file"),
    (["response", "--set", "k_m1z=-1"],
     "activemount: error: --set k_m1z: stiffness must be >= 0, got -1; give a value >= 0"),
])
def test_cli_maps_errors_to_flags(capsys, argv, line):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and err == line + "\n"


def test_cli_maps_warnings_to_flags(capsys):
    code, out, err = run(capsys, "simulate", "--duration", "0.2", "--window", "0.1:0.2",
                          "--fs", "1000", "--json")
    assert code == 0 and out
    assert err.startswith("activemount: warning: --fs: at 1000 Hz the input hold changes")
    assert "raise --fs for continuous-time accuracy" in err and "`" not in err
    code, out, err = run(capsys, "frf", "--freq", "1:2000:3", "--json")
    assert code == 0 and err.startswith("activemount: warning: --freq: the phase of P1")


def test_library_messages_keep_api_names():
    """Outside the CLI the same messages read in API terms, backticks as they are."""
    from activemount.timedomain.settings import RunSettings

    with pytest.raises(ActivemountError) as exc:
        RunSettings(duration=0.2, window=(0.1, 0.3))
    assert str(exc.value).startswith("duration: 0.2 s is shorter than the RMS window end")
    assert "make `duration` at least 0.3 s" in str(exc.value) and exc.value.arg == "duration"
