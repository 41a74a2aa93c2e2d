"""Symbolic side of activemount: topology files -> SymPy model -> generated Numba kernels.

The runtime (``src/activemount``) imports only :mod:`derivation.quantities` (parameter kinds
and units, no SymPy) and derives a user's topology file by running
``python -m derivation render FILE``; everything else needs the derive extra (SymPy,
Jinja2).  The public API, by module:

- :mod:`derivation.quantities` — ``KIND_UNITS``, ``to_si``, ``validate``, ``QuantityError``;
- :mod:`derivation.topology` — ``load_topology``, ``Topology``, ``TopologyError``;
- :mod:`derivation.model` — ``derive``, ``SymbolicModel``;
- :mod:`derivation.closed_form` — ``closed_form``, ``compliance_entry``, ``kappa_values``,
  ``transfer_function``;
- :mod:`derivation.spec` — ``KernelSpec``, ``Function``, ``Line``, ``Constant``, ``Section``
  (the typed template input) and the printer ``code``;
- :mod:`derivation.emitters` — ``kernel_spec``: a derived model into its ``KernelSpec``;
- :mod:`derivation.render` — ``render_all``, ``render_file``, ``stale_files``,
  ``derivation_hash``;
- :mod:`derivation.cli` — ``python -m derivation [--check | render FILE]``.
"""
