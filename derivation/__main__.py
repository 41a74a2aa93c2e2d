"""`python -m derivation`: derive every topology and render generated/; `render FILE`: one
topology file's generated module on standard output (what the runtime runs for a user file).
Exit 3 with one line when the derive extra (SymPy, Jinja2) is missing."""

import sys

try:
    from .codegen import main
except ImportError as exc:  # the derive extra is not installed
    missing = getattr(exc, "name", None) or "sympy/jinja2"
    print(f"derivation needs the derive extra ({missing} is missing): "
          f"pip install activemount[derive]", file=sys.stderr)
    sys.exit(3)

sys.exit(main())
