"""`python -m derivation`: derive every topology and render generated/; `render FILE`: one
topology file's generated module on standard output (what the runtime runs for a user file).
Exit 3 with one line when the derive extra (SymPy, Jinja2) is missing."""

import sys

#: the packages of the derive extra
EXTRA = ("sympy", "jinja2")

try:
    from .cli import main
except ImportError as exc:
    missing = (getattr(exc, "name", None) or "").split(".")[0]
    if missing not in EXTRA:  # not the extra: a real error, with its traceback
        raise
    print(f"derivation needs the derive extra ({missing} is missing): "
          f"pip install activemount[derive]", file=sys.stderr)
    sys.exit(3)

sys.exit(main())
