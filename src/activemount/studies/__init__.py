"""Studies: published systems analysed with the general library.

A study holds what belongs to one paper: its parameter table, its cases and scenarios, its
report that sets our numbers beside the paper's, and its own commands.  It imports the
runtime; the runtime never imports a study.  Importing this package imports every study,
which registers its notes and commands with :mod:`activemount.extensions`; what a study
needs of its topologies (labels, defaults, zeroing cases, transmissibility pairs) their
topology files declare.

- :mod:`activemount.studies.hong2024` — Hong, Moon & Kim, Actuators 2024, 13, 171.
"""

from __future__ import annotations

from . import hong2024

#: The studies, by module name.
STUDIES = (hong2024.__name__,)

__all__ = ["STUDIES"]
