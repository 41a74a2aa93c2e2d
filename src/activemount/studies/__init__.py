"""Studies: published systems analysed with the general library.

A study holds what belongs to one paper: its parameter table, its named positions, cases
and scenarios, and the report that sets our numbers beside the paper's.  The general
runtime (``activemount.model``, ``control``, ``optimize``, ``timesim``, ``adaptive``, ...)
names no study's positions, actuators or topologies; it asks a study only for what a
generated module does not carry yet (:func:`position_labels`, :func:`zeroing_cases`,
:func:`sine_phase_note`, :func:`transmissibility_pairs`, and the parameter defaults of
:func:`activemount.params.default_parameters`).

- :mod:`activemount.studies.hong2024` — Hong, Moon & Kim, Actuators 2024, 13, 171.
"""

from __future__ import annotations


def position_labels(topology: str) -> dict | None:
    """Display labels (position name -> label) of a topology a study covers, else None."""
    from . import hong2024

    return dict(hong2024.POSITION_LABELS) if topology in hong2024.TOPOLOGIES else None


def sine_phase_note(topology: str) -> str | None:
    """What a study says of a sine excitation run in the cosine phase on one of its
    topologies (its published runs use the sine), else None."""
    from . import hong2024

    return hong2024.SINE_PHASE_NOTE if topology in hong2024.TOPOLOGIES else None


def transmissibility_pairs(topology: str) -> tuple | None:
    """The (source, receiver) position pairs a study compares for a topology, else None."""
    from . import hong2024

    if topology not in hong2024.TOPOLOGIES:
        return None
    from .hong2024.plots import TRANSMISSIBILITY_PAIRS

    return TRANSMISSIBILITY_PAIRS


def zeroing_cases(topology: str) -> tuple[dict, dict] | None:
    """The zeroing cases a study defines for a topology, else None: (case number -> the
    position its actuator force zeroes, case number -> description), as the sweeps'
    ``control-force`` and ``cases`` quantities and their ``case`` dimension use them."""
    from . import hong2024

    if topology not in hong2024.TOPOLOGIES:
        return None
    from .hong2024.cases import CASE_LABELS, CASES

    return dict(CASES), dict(CASE_LABELS)
