"""Topology files: load and validate the TOML description of a rigid-body mount structure.

- :mod:`.structure` — the data types (``Topology``, ``Body``, ``Point``, ``Element``,
  ``Load``, ``ParameterSet``), the file's vocabulary and ``TopologyError``;
- :mod:`.reader` — ``FileReader``, the checks of one field of an untrusted file;
- :mod:`.sections` — one reader per section (parameters, bodies, points, elements, loads,
  outputs, labels, cases, ...);
- :mod:`.loader` — ``load_topology``, the sections read in order into a ``Topology``.
"""

from .loader import load_topology
from .structure import (
    DOF_AXES,
    GROUND,
    KINDS,
    ROTATIONS,
    TRANSLATIONS,
    Body,
    Element,
    Load,
    ParameterSet,
    Point,
    Topology,
    TopologyError,
)

__all__ = ["DOF_AXES", "GROUND", "KINDS", "ROTATIONS", "TRANSLATIONS", "Body", "Element", "Load",
           "ParameterSet", "Point", "Topology", "TopologyError", "load_topology"]
