"""The model: a topology's generated kernels bound to its parameters, and what it computes.

- :mod:`.core` — :class:`Model` (responses, modes, matrices, rigid bodies).
- :mod:`.results` — :class:`FrequencyResponse`, :class:`ModalResult`, :class:`Mode`.
- :mod:`.statespace` — :class:`StateSpace` and :func:`state_space` (Eq. 33-36).
- :mod:`.export` — python-control / scipy objects, ``.mat`` and ``.json`` files.
- :mod:`.frf` — :class:`FRF`: the FRF of one input as an engineer reads it.
- :mod:`.outputs` — output kinds and units, the velocity/acceleration/input parts of the
  output map (frequency and time domain).
- :mod:`.static` — :func:`~activemount.model.static.static_analysis`: K u = f under gravity
  and constant loads.
"""

from .core import Model
from .export import NamedStateSpace, export_model, model_document, to_statespace
from .frf import FRF, frequency_response_function
from .results import FrequencyResponse, ModalResult, Mode, rms_of_harmonics
from .statespace import StateSpace, state_space

__all__ = ["FRF", "FrequencyResponse", "ModalResult", "Mode", "Model", "NamedStateSpace",
           "StateSpace", "export_model", "frequency_response_function", "model_document",
           "rms_of_harmonics", "state_space", "to_statespace"]
