"""activemount: active engine-mount models with symbolically derived, generated Numba kernels.

The public names below are loaded when first used (PEP 562, from :data:`_PUBLIC`): importing
``activemount`` — and so the command line, whose package lives inside it — loads neither
numpy nor numba until a model is asked for (``activemount --help`` answers in ~0.1 s).
"""

import importlib
import importlib.util

from ._version import __version__
from .errors import ActivemountError

#: public name -> the module that defines it (imported on first use of the name)
_PUBLIC = {
    "Model": "activemount.model.core",
    "FrequencyResponse": "activemount.model.results",
    "ModalResult": "activemount.model.results",
    "Mode": "activemount.model.results",
    "StateSpace": "activemount.model.statespace",
    "state_space": "activemount.model.statespace",
    "Parameters": "activemount.params",
    "default_parameters": "activemount.params",
    "available_topologies": "activemount.topologies",
    "kernels": "activemount.topologies",
}

__all__ = ["ActivemountError", "FrequencyResponse", "ModalResult", "Mode", "Model",
           "Parameters", "StateSpace", "available_topologies", "default_parameters",
           "kernels", "state_space", "__version__"]


def __getattr__(name):
    """A public name, imported from its module on first use (then cached here); a
    subpackage or module (``activemount.sweep``) is imported when first named, as it was
    when this package imported the model eagerly."""
    module = _PUBLIC.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
    elif not name.startswith("__") and importlib.util.find_spec(f"{__name__}.{name}"):
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC))
