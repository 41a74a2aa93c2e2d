"""Restricted expression grammar for topology files, which are untrusted input.

An expression is parsed with :func:`ast.parse` and the tree is walked against a whitelist of
node types; SymPy objects are built directly from the nodes, so no text is ever given to
``eval``, ``exec`` or ``sympify``.  Grammar::

    expr     := number | name | expr (+ - * /) expr | expr ** exponent | -expr | +expr
              | ( expr ) | func(expr[, expr]) | point_fn(point)
    number   := decimal integer or float literal (finite, |x| <= 1e300)
    name     := [A-Za-z][A-Za-z0-9_]*  (a declared parameter, a DOF in outputs, or pi)
    exponent := an expression of numbers only, |exponent| <= MAX_EXPONENT
    func     := sqrt | sin | cos | tan | exp | atan2
    point_fn := ux | uy | uz | vx | vy | vz | ax | ay | az  (outputs only; a point name)
              | fx | fy | fz | Fx | Fy | Fz | dx | dy | dz  (outputs only; an element name)

Anything else -- attribute access, subscripts, strings, f-strings, lambdas, comprehensions,
comparisons, boolean or bitwise operators, keyword or starred arguments, calls to any other
name, names with a leading underscore, non-ASCII text -- is refused with a one-line
:class:`ExpressionError`.  Size limits (text length, node count, exponent, polynomial degree,
magnitude: :mod:`derivation.limits`) keep a hostile file from exhausting time or memory during
the derivation.

Numeric sub-expressions that are not rational (``sqrt(2)``, ``cos(pi/6)``, ``pi``) are
evaluated to double precision, so generated code needs no math functions unless a function
is applied to a parameter (``sin(alpha)``).
"""

from __future__ import annotations

import ast
import math
import re
import warnings
from collections.abc import Callable, Mapping

import sympy as sp

from .limits import MAX_DEGREE, MAX_EXPONENT, MAX_LENGTH, MAX_MAGNITUDE, MAX_NODES

NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}\Z")
_PRINTABLE_ASCII = re.compile(r"[ -~]*\Z")

#: Whitelisted functions: name -> (number of arguments, SymPy constructor).
FUNCTIONS: dict[str, tuple[int, Callable]] = {
    "sqrt": (1, sp.sqrt), "sin": (1, sp.sin), "cos": (1, sp.cos), "tan": (1, sp.tan),
    "exp": (1, sp.exp), "atan2": (2, sp.atan2),
}
CONSTANTS = {"pi": sp.pi}
POINT_FUNCTIONS = {"ux": 0, "uy": 1, "uz": 2}
#: Output functions beyond the displacements: name -> (kind, axis 0/1/2, what the argument
#: names).  Velocity and acceleration of a point; an element's force on its ``b`` side along
#: its own axes (f) or topology axes (F); its deflection (b relative to a) along its own axes.
OUTPUT_FUNCTIONS = {
    **{f"v{a}": ("velocity", i, "point") for i, a in enumerate("xyz")},
    **{f"a{a}": ("acceleration", i, "point") for i, a in enumerate("xyz")},
    **{f"f{a}": ("force", i, "element") for i, a in enumerate("xyz")},
    **{f"F{a}": ("force_global", i, "element") for i, a in enumerate("xyz")},
    **{f"d{a}": ("deflection", i, "element") for i, a in enumerate("xyz")},
}
#: Names a topology may not use for a parameter, DOF, point or output.
RESERVED_NAMES = (frozenset(FUNCTIONS) | frozenset(CONSTANTS) | frozenset(POINT_FUNCTIONS)
                  | frozenset(OUTPUT_FUNCTIONS))

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_BAD_BINOPS = {ast.BitXor: "'^' (write ** for a power)", ast.Mod: "'%'", ast.FloorDiv: "'//'",
               ast.MatMult: "'@'", ast.BitAnd: "'&'", ast.BitOr: "'|'", ast.LShift: "'<<'",
               ast.RShift: "'>>'"}
_DESCRIBE = {ast.Attribute: "attribute access", ast.Subscript: "subscripts",
             ast.Lambda: "lambda", ast.JoinedStr: "f-strings", ast.FormattedValue: "f-strings",
             ast.Compare: "comparisons", ast.BoolOp: "boolean operators",
             ast.IfExp: "conditional expressions", ast.NamedExpr: "assignment expressions",
             ast.Starred: "starred arguments", ast.Tuple: "tuples", ast.List: "lists",
             ast.Dict: "dicts", ast.Set: "sets", ast.ListComp: "comprehensions",
             ast.SetComp: "comprehensions", ast.DictComp: "comprehensions",
             ast.GeneratorExp: "comprehensions", ast.Await: "await", ast.Yield: "yield",
             ast.YieldFrom: "yield", ast.Slice: "slices"}

PointFn = Callable[[int, str], sp.Expr]


class ExpressionError(ValueError):
    """An expression is outside the grammar; the message is one line without the file name."""


def snippet(value, limit: int = 40) -> str:
    """A bounded, one-line, quoted rendering of untrusted text for an error message."""
    text = value if isinstance(value, str) else repr(value)
    short = text[:limit] + ("..." if len(text) > limit else "")
    return repr(short)


def valid_name(name) -> bool:
    """An ASCII identifier that cannot collide with the grammar's own names."""
    return isinstance(name, str) and bool(NAME_RE.match(name)) and name not in RESERVED_NAMES


def parse_expression(value, names: Mapping[str, sp.Expr], point_fn: PointFn | None = None
                     ) -> sp.Expr:
    """Parse ``value`` (a string, or an int/float TOML literal) into a real SymPy expression.

    Parameters
    ----------
    value : str, int or float
        The untrusted text.
    names : mapping
        Every name the expression may use -> its SymPy value (parameters, and DOFs for
        outputs).
    point_fn : callable, optional
        ``point_fn(axis, point)`` -> displacement of ``point`` along axis 0/1/2; enables
        ``ux(p)``, ``uy(p)``, ``uz(p)``.  It raises :class:`ExpressionError` for an unknown
        point.  The functions of :data:`OUTPUT_FUNCTIONS` call it as ``point_fn(name, arg)``
        (``"fz"``, an element name; ``"vx"``, a point name).

    Raises
    ------
    ExpressionError
        One line, quoting at most a bounded snippet of the text.
    """
    if isinstance(value, bool):
        raise ExpressionError(f"expected an expression or a number, got {value!r}")
    if isinstance(value, int | float):
        return _floatify(_number(value))
    if not isinstance(value, str):
        raise ExpressionError(f"expected an expression string or a number, got a "
                              f"{type(value).__name__}")
    if len(value) > MAX_LENGTH:
        raise ExpressionError(f"expression of {len(value)} characters is too long "
                              f"(limit {MAX_LENGTH})")
    if not _PRINTABLE_ASCII.match(value):
        raise ExpressionError(f"{snippet(value)} contains a non-ASCII or control character; "
                              f"write plain ASCII")
    if not value.strip():
        raise ExpressionError("empty expression; write a number or an expression")
    try:
        with warnings.catch_warnings():  # e.g. SyntaxWarning for "1e3m": the error says enough
            warnings.simplefilter("ignore")
            tree = ast.parse(value.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise ExpressionError(f"cannot parse {snippet(value)}; write an arithmetic expression "
                              f"of the declared names") from None
    count = sum(1 for _ in ast.walk(tree))
    if count > MAX_NODES:
        raise ExpressionError(f"expression has {count} syntax nodes (limit {MAX_NODES}); "
                              f"simplify it")
    walker = _Walker(names, point_fn, value)
    expr, _ = walker.visit(tree.body)
    if expr.has(sp.zoo, sp.oo, -sp.oo, sp.nan):
        raise ExpressionError(f"{snippet(value)} divides by zero or is infinite")
    if expr.has(sp.I):
        raise ExpressionError(f"{snippet(value)} is not real")
    return _floatify(expr)


def _number(v) -> sp.Expr:
    if isinstance(v, int):
        if abs(v) > MAX_MAGNITUDE:
            raise ExpressionError("number too large; keep |x| <= 1e300")
        return sp.Integer(v)
    if not math.isfinite(v) or abs(v) > MAX_MAGNITUDE:
        raise ExpressionError(f"number {v!r} is not finite or too large; keep |x| <= 1e300")
    return sp.Float(v)


def _floatify(expr: sp.Expr) -> sp.Expr:
    """Replace non-rational numeric sub-expressions (sqrt(2), pi, cos(1)) by doubles."""
    def numeric(e):
        return e.is_number and not (e.is_Rational or e.is_Float)

    if numeric(expr):
        return sp.Float(float(expr))
    return expr.replace(numeric, lambda e: sp.Float(float(e)))


def _magnitude_ok(expr: sp.Expr) -> bool:
    if not expr.is_number:
        return True
    try:
        v = complex(expr.evalf(20))
    except (TypeError, ValueError, OverflowError):
        return False
    return math.isfinite(v.real) and math.isfinite(v.imag) and abs(v) <= MAX_MAGNITUDE


class _Walker:
    def __init__(self, names, point_fn, text):
        self.names = names
        self.point_fn = point_fn
        self.text = text

    def fail(self, what: str):
        raise ExpressionError(f"{snippet(self.text)}: {what} not allowed; write an arithmetic "
                              f"expression (+ - * / **, {', '.join(FUNCTIONS)}, pi)")

    def visit(self, node) -> tuple[sp.Expr, int]:
        """(expression, degree bound) of an AST node on the whitelist."""
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, int | float):
                self.fail("strings, bytes and complex numbers")
            return _number(v), 0
        if isinstance(node, ast.Name):
            return self.name(node.id)
        if isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, ast.USub | ast.UAdd):
                self.fail("'not' and '~'")
            e, d = self.visit(node.operand)
            return (-e if isinstance(node.op, ast.USub) else e), d
        if isinstance(node, ast.BinOp):
            return self.binop(node)
        if isinstance(node, ast.Call):
            return self.call(node)
        self.fail(_DESCRIBE.get(type(node), f"{type(node).__name__} syntax"))
        raise AssertionError  # pragma: no cover

    def name(self, ident: str) -> tuple[sp.Expr, int]:
        if ident.startswith("_") or not NAME_RE.match(ident):
            self.fail(f"the name {snippet(ident, 20)} (a leading underscore)")
        if ident in CONSTANTS:
            return CONSTANTS[ident], 0
        if ident in FUNCTIONS or ident in POINT_FUNCTIONS or ident in OUTPUT_FUNCTIONS:
            self.fail(f"{ident} without a call")
        if ident not in self.names:
            raise ExpressionError(f"{ident} not declared; add it to [parameters]")
        value = self.names[ident]
        return value, (0 if value.is_number else 1)

    def binop(self, node: ast.BinOp) -> tuple[sp.Expr, int]:
        op = type(node.op)
        if op not in _BINOPS:
            self.fail(_BAD_BINOPS.get(op, f"'{op.__name__}'"))
        a, da = self.visit(node.left)
        b, db = self.visit(node.right)
        if op is ast.Pow:
            if not b.is_number:
                raise ExpressionError(f"{snippet(self.text)}: an exponent must be a number")
            ev = complex(b.evalf(20))
            if ev.imag != 0 or abs(ev.real) > MAX_EXPONENT:
                raise ExpressionError(f"{snippet(self.text)}: exponent {snippet(str(b), 20)} "
                                      f"outside [-{MAX_EXPONENT}, {MAX_EXPONENT}]")
            if a.is_number:
                self.check_power(a, ev.real)
            result, degree = a**b, da * max(1, math.ceil(abs(ev.real)))
        elif op is ast.Add:
            result, degree = a + b, max(da, db)
        elif op is ast.Sub:
            result, degree = a - b, max(da, db)
        elif op is ast.Mult:
            result, degree = a * b, da + db
        else:
            if b == 0:
                raise ExpressionError(f"{snippet(self.text)} divides by zero")
            result, degree = a / b, da + db
        if degree > MAX_DEGREE:
            raise ExpressionError(f"{snippet(self.text)}: degree above {MAX_DEGREE}; "
                                  f"simplify the expression")
        if not _magnitude_ok(result):
            raise ExpressionError(f"{snippet(self.text)}: number too large; keep |x| <= 1e300")
        return result, degree

    def check_power(self, base: sp.Expr, exponent: float) -> None:
        """Refuse a numeric power before SymPy computes it exactly."""
        try:
            magnitude = abs(complex(base.evalf(20))) ** exponent
        except ZeroDivisionError:
            raise ExpressionError(f"{snippet(self.text)} divides by zero") from None
        except OverflowError:
            magnitude = math.inf
        if not magnitude <= MAX_MAGNITUDE:
            raise ExpressionError(f"{snippet(self.text)}: number too large; keep |x| <= 1e300")

    def call(self, node: ast.Call) -> tuple[sp.Expr, int]:
        if not isinstance(node.func, ast.Name):
            self.fail("calling anything but a plain function name")
        fname = node.func.id
        if node.keywords:
            self.fail("keyword arguments")
        if any(isinstance(a, ast.Starred) for a in node.args):
            self.fail("starred arguments")
        if fname in POINT_FUNCTIONS or fname in OUTPUT_FUNCTIONS:
            what = "point" if fname in POINT_FUNCTIONS else OUTPUT_FUNCTIONS[fname][2]
            if self.point_fn is None:
                raise ExpressionError(f"{fname}({what}) is only allowed in [outputs]")
            if len(node.args) != 1 or not isinstance(node.args[0], ast.Name):
                raise ExpressionError(f"{snippet(self.text)}: {fname} takes one {what} name, "
                                      f"e.g. {fname}({'p1' if what == 'point' else 'e1'})")
            point = node.args[0].id
            if not NAME_RE.match(point):
                self.fail(f"the {what} name {snippet(point, 20)}")
            if fname in POINT_FUNCTIONS:
                return self.point_fn(POINT_FUNCTIONS[fname], point), 2
            return self.point_fn(fname, point), 2
        if fname not in FUNCTIONS:
            raise ExpressionError(f"{snippet(self.text)}: function {snippet(fname, 20)} is not "
                                  f"allowed; allowed: {', '.join(FUNCTIONS)}")
        arity, fn = FUNCTIONS[fname]
        if len(node.args) != arity:
            raise ExpressionError(f"{snippet(self.text)}: {fname} takes {arity} argument"
                                  f"{'s' if arity > 1 else ''}")
        parts = [self.visit(a) for a in node.args]
        result = fn(*(e for e, _ in parts))
        if not _magnitude_ok(result):
            raise ExpressionError(f"{snippet(self.text)}: {fname} gives an undefined or too large "
                                  f"number; keep |x| <= 1e300")
        return result, max(d for _, d in parts)
