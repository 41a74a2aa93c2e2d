"""Symbolic side of activemount: topology files -> SymPy model -> generated Numba kernels.

Not imported by the runtime (``src/activemount``); needs sympy and jinja2.
"""

from .closed_form import ClosedForm, closed_form, compliance_entry, kappa_values, transfer_function
from .model import SymbolicModel, derive
from .topology import Topology, TopologyError, load_topology

__all__ = ["ClosedForm", "SymbolicModel", "Topology", "TopologyError", "closed_form",
           "compliance_entry", "derive", "kappa_values", "load_topology", "transfer_function"]
