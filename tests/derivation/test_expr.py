"""derivation.expr: the restricted expression grammar of topology files (hostile token soup,
long and deep expressions), and no file-facing module evaluates text."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from derivation.expr import ExpressionError, parse_expression

ROOT = Path(__file__).resolve().parents[2]


def test_random_token_soup_only_raises_expression_error():
    """Seeded random expressions over a hostile token set: a SymPy expression or an
    ExpressionError, never another exception, and never more than the size limits."""
    rng = np.random.default_rng(7)
    tokens = ["m", "k", "1", "2.5", "1e308", "0", "(", ")", "+", "-", "*", "/", "**", "9", "pi",
              "sqrt(", "sin(", "atan2(", ",", ".", "__", "_", "'", '"', "[", "]", "lambda",
              ":", "import", "os", "{", "}", "f'", "=", "<", "if", "else", "^", "%", "@", "\\",
              "\n", "\x00", "é", "uz(", "p", ";", "#", " "]
    names = {"m": sp.Symbol("m", real=True), "k": sp.Symbol("k", real=True)}
    seen_ok = 0
    for _ in range(3000):
        text = "".join(rng.choice(tokens, size=int(rng.integers(1, 25))))
        try:
            expr = parse_expression(text, names)
        except ExpressionError as exc:
            assert "\n" not in str(exc)
            continue
        assert isinstance(expr, sp.Expr) and expr.free_symbols <= set(names.values())
        seen_ok += 1
    assert seen_ok > 10  # the soup does produce some valid arithmetic


def test_long_and_deep_expressions_refused_quickly():
    names = {"m": sp.Symbol("m", real=True)}
    for text in ("m+" * 1500 + "m", "(" * 500 + "m" + ")" * 500, "m**16**16",
                 "((m+1)**16)**16", "9**9**9**9", "10.0**300*10", "exp(1000)"):
        with pytest.raises(ExpressionError):
            parse_expression(text, names)


OWN_FILES = ("topology/structure.py", "topology/reader.py", "topology/sections.py",
             "topology/loader.py", "model.py", "expr.py", "quantities.py")
FORBIDDEN_CALLS = {"sympify", "eval", "exec", "parse_expr", "S", "__import__"}


@pytest.mark.parametrize("name", OWN_FILES)
def test_derivation_reads_no_text_with_eval_or_sympify(name):
    """The file-facing modules never call sympify/eval/exec/parse_expr (SymPy's S(...) on a
    string is sympify too)."""
    tree = ast.parse((ROOT / "derivation" / name).read_text(encoding="utf-8"))
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            fn = node.func
            fname = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", "")
            if fname in FORBIDDEN_CALLS or (fname == "compile" and isinstance(fn, ast.Name)):
                bad.append((fname, node.lineno))
    assert bad == []
