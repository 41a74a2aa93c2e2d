"""`python -m derivation`: derive every topology and render generated/."""

import sys

from .codegen import main

sys.exit(main())
