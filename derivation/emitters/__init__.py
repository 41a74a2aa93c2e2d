"""The emitters: a derived model (:mod:`derivation.model`) into the typed template input
(:mod:`derivation.spec`), one module per family of generated code.

- :mod:`.layout` — ``Layout`` of the coefficient vector, ``BLOCK_ORDER``, ``force_columns``;
- :mod:`.lines` — straight-line code: parameter inputs, the shared CSE, one line per value;
- :mod:`.constants` — the module constants (identity, names, labels, sizes, offsets);
- :mod:`.coefficients` — ``coefficients`` and ``coefficient_jacobian`` (and their M, C, K
  parts, ``DYNAMICS_FUNCTIONS``);
- :mod:`.frequency` — the closed-form solve, the output maps, the frequency-sweep lanes;
- :mod:`.stepping` — the unrolled pieces of the modal block stepping;
- :mod:`.geometry` — points, elements and loads for sketches, and the elements' own rates;
- :mod:`.kernel` — ``kernel_spec``: all of them for one topology.
"""

from .coefficients import DYNAMICS_FUNCTIONS
from .kernel import kernel_spec
from .layout import BLOCK_ORDER, Layout, force_columns

__all__ = ["BLOCK_ORDER", "DYNAMICS_FUNCTIONS", "Layout", "force_columns", "kernel_spec"]
