"""activemount: active engine-mount models with symbolically derived, generated Numba kernels."""

from ._version import __version__
from .errors import ActivemountError
from .model.core import Model
from .model.results import FrequencyResponse, ModalResult, Mode
from .model.statespace import StateSpace, state_space
from .params import Parameters, default_parameters
from .topologies import available_topologies, kernels

__all__ = ["ActivemountError", "FrequencyResponse", "ModalResult", "Mode", "Model",
           "Parameters", "StateSpace", "available_topologies", "default_parameters",
           "kernels", "state_space", "__version__"]
