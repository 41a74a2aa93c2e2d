"""Bounds on untrusted topology input, so that a hostile or broken file is refused with a
one-line error before it can exhaust time or memory in parsing, SymPy or the generated code.

Each bound is checked where its input is read: the expression limits by :mod:`derivation.expr`
(every expression of a topology file), the file limits by :mod:`derivation.topology`.
"""

from __future__ import annotations

# --- one expression (derivation.expr.parse_expression) ---------------------------------------

#: Characters in one expression string: bounds the text given to :func:`ast.parse` (whose
#: recursion and memory grow with it) and the snippet quoted in an error.
MAX_LENGTH = 2000
#: Syntax nodes of one parsed expression: bounds the SymPy objects built from its tree.
MAX_NODES = 400
#: |exponent| of a power (exponents are numbers only): keeps ``x**1000000`` from expanding
#: into a polynomial of a million terms.
MAX_EXPONENT = 16
#: Polynomial degree an expression can reach (products and powers of names): bounds the size
#: of the expanded equations of motion and of their derivatives.
MAX_DEGREE = 32
#: |x| of every number, literal or computed (``10**300 * 10**300``): keeps each one a finite
#: double, as the generated code computes in float64.
MAX_MAGNITUDE = 1e300

# --- one topology file (derivation.topology.load_topology) -----------------------------------

#: Size of the file [bytes]: bounds what is read and given to the TOML parser.
MAX_FILE_BYTES = 1_000_000
#: Characters of one free text (``description``, ``[labels]``): keeps it one bounded line in
#: ``activemount info`` and the generated module.
MAX_TEXT = 200
#: Degrees of freedom: the mass and stiffness matrices, and so the derivation time and the
#: generated kernels, grow with their square.
MAX_DOFS = 60
#: Entries of one table or list (parameters, points, elements, excitations, actuators,
#: labels, outputs): bounds the number of names, expressions and generated lines.
MAX_ITEMS = 1000
