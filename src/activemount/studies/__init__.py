"""Studies: published systems analysed with the general library.

A study holds what belongs to one paper: its parameter table, its named positions, cases
and scenarios, and the report that sets our numbers beside the paper's.  The general
runtime (``activemount.model``, ``control``, ``optimize``, ``timesim``, ``adaptive``, ...)
names no study's positions, actuators or topologies; it asks a study only for what a
generated module does not carry yet (:func:`position_labels`, :func:`zeroing_cases`, and the
parameter defaults of :func:`activemount.params.default_parameters`).

- :mod:`activemount.studies.hong2024` — Hong, Moon & Kim, Actuators 2024, 13, 171.
"""

from __future__ import annotations


def position_labels(topology: str) -> dict | None:
    """Display labels (position name -> label) of a topology a study covers, else None."""
    from . import hong2024

    return dict(hong2024.POSITION_LABELS) if topology in hong2024.TOPOLOGIES else None


def zeroing_cases(topology: str) -> tuple[dict, dict] | None:
    """The zeroing cases a study defines for a topology, else None: (case number -> the
    position its actuator force zeroes, case number -> description), as the sweeps'
    ``control-force`` and ``cases`` quantities and their ``case`` dimension use them."""
    from . import hong2024

    if topology not in hong2024.TOPOLOGIES:
        return None
    from .hong2024.cases import CASE_LABELS, CASES

    return dict(CASES), dict(CASE_LABELS)
