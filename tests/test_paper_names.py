"""A general library with the paper as a study: outside ``activemount.studies`` no string
literal of the runtime names the paper's positions, actuators, topologies or tables (one
default topology excepted), and no input defaults to the paper's excitation ``W``.  Scanned
as tests/test_errors.py scans for flags: every string constant but docstrings."""

import ast
import re

from test_errors import SRC, _docstrings

#: a paper name inside a string: P1..P5, P5_vert, P5_horiz, f_ac1/2, the paper's topologies,
#: its Table 1, or the word "paper" ("the paper's"); not inside a longer name (P10, xP1)
PAPER = re.compile(r"(?<![\w-])(P[1-5]|P5_vert|P5_horiz|f_ac[12]|paper-5dof|both-active|"
                   r"table1(?:\.toml)?|[Pp]aper)(?![\w-])")
#: (file, the literal) -> why it may name the paper.  Short on purpose: a new entry needs a
#: reason as good as these.
ALLOWED: dict = {}  # the study's own commands live in the study (studies/hong2024/cli.py)


def _runtime_files():
    for p in sorted(SRC.rglob("*.py")):
        rel = p.relative_to(SRC).as_posix()
        if not rel.startswith("studies/"):
            yield rel, p


def _default_topology(tree) -> set:
    """ids of the constant assigned to DEFAULT_TOPOLOGY (the one topology the runtime names)."""
    return {id(node.value) for node in ast.walk(tree)
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant)
            and any(isinstance(t, ast.Name) and t.id == "DEFAULT_TOPOLOGY" for t in node.targets)}


def paper_names(tree):
    """(line, text) of every string constant (not a docstring, not DEFAULT_TOPOLOGY's value)
    naming the paper, and of every ``"W"`` (the paper's excitation as a default)."""
    skip = _docstrings(tree) | _default_topology(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and id(node) not in skip and (node.value == "W" or PAPER.search(node.value)):
            yield node.lineno, node.value


def _found():
    return {(rel, text): line for rel, p in _runtime_files()
            for line, text in paper_names(ast.parse(p.read_text(encoding="utf-8")))}


def test_the_scan_finds_paper_names():
    tree = ast.parse('DEFAULT_TOPOLOGY = "paper-5dof"\n'
                     'def f(x, input="W", y="P10"):\n    """At P1, the paper\'s."""\n'
                     '    if x:\n        raise ValueError(f"{x}: e.g. f_ac1=s.csv")\n'
                     '    warn("use both-active")\n    return ("P5_vert", "the paper\'s 400 Hz",'
                     ' "W cos(wt)", "xP1", "table1.toml")\n')
    assert sorted(line for line, _ in paper_names(tree)) == [2, 5, 6, 7, 7, 7]
    texts = {t for _, t in paper_names(tree)}
    assert texts == {"W", ": e.g. f_ac1=s.csv", "use both-active", "P5_vert",
                     "the paper's 400 Hz", "table1.toml"}


def test_the_scan_covers_the_runtime_and_the_cli_but_not_the_study():
    rels = {rel for rel, _ in _runtime_files()}
    assert {"model/core.py", "model/frf.py", "cli/time.py", "cli/sweep.py",
            "cli/model.py"} <= rels
    assert all(any(r.startswith(f"{pkg}/") for r in rels) for pkg in ("plotting", "orders"))
    assert not any(r.startswith("studies/") for r in rels)


def test_no_runtime_string_names_the_paper():
    found = _found()
    bad = [f"{rel}:{line}: {text!r}" for (rel, text), line in sorted(found.items())
           if (rel, text) not in ALLOWED]
    assert not bad, ("the runtime names the paper (move it to activemount.studies, or take "
                     "it from the model):\n" + "\n".join(bad))


def test_every_allowed_entry_is_still_there():
    assert set(ALLOWED) <= set(_found()), set(ALLOWED) - set(_found())
