"""Topologies by name or file: which exist, their generated modules and their kernels.

A topology is either shipped (``derivation/topologies/NAME.toml``, rendered into
``activemount.generated`` by ``make derive``) or a user's ``.toml`` file, derived on first
use into the cache (:mod:`.files`).  :func:`load` returns its generated module,
:func:`kernels` the general numerics bound to it (:class:`activemount._kernels.KernelSet`).
"""

from __future__ import annotations

import functools
import importlib
import os

from .._kernels import KernelSet, kernel_set
from ..errors import ActivemountError
from ..validation import suggest
from .files import is_topology_file, load_file, loaded_files

#: The generated package (``generated/``, rendered by ``make derive``): loaded by name, as
#: every generated module is, since it lives beside the runtime's sources, not among them.
GENERATED = f"{__package__.rpartition('.')[0]}.generated"
#: shipped topology name -> its module in :data:`GENERATED`
TOPOLOGIES: dict[str, str] = importlib.import_module(GENERATED).TOPOLOGIES

#: The topology of ``Model()`` and of every CLI command that takes ``--topology``: the
#: 5-coordinate model the paper's Sections 2.3 and 3 compute with (no zero-stiffness mode, so
#: its time response does not drift; the 6-DOF ``paper`` needs ``--topology paper``).
DEFAULT_TOPOLOGY = "paper-5dof"


def available_topologies() -> tuple[str, ...]:
    """Names of the shipped topologies (those with generated kernels)."""
    return tuple(TOPOLOGIES)


def check_topology(topology) -> None:
    """Refuse a name that is neither a shipped topology nor a file path (one line).

    Only the name is checked: a file path is not opened here (:func:`load` reads it).

    Parameters
    ----------
    topology : str or path
        A shipped topology name (:func:`available_topologies`) or the path of a topology
        ``.toml`` file (:func:`.files.is_topology_file`).

    Raises
    ------
    ActivemountError
        An unknown name: the closest shipped name is suggested and every one listed.
    """
    names = available_topologies()
    if not is_topology_file(topology) and topology not in names:
        raise ActivemountError(f"topology: unknown topology {topology!r}"
                               f"{suggest(topology, names)}; choose from {', '.join(names)}"
                               f" or give the path of a topology .toml file")


def load(topology):
    """The generated module of a shipped topology name or of a topology file (derived on
    first use, :func:`.files.load_file`).

    Parameters
    ----------
    topology : str or path
        A shipped topology name (:func:`available_topologies`) or the path of a topology
        ``.toml`` file.

    Returns
    -------
    module
        The generated module (``PARAM_NAMES``, ``OUTPUT_NAMES``, ``DERIVATION_HASH``, the
        kernels, ...).

    Raises
    ------
    ActivemountError
        A name without generated kernels; for a file, a
        :class:`~.files.TopologyFileError` (missing, unreadable, or refused by the
        derivation).
    """
    if is_topology_file(topology):
        return load_file(topology)
    return _shipped_module(topology)


def kernels(topology) -> KernelSet:
    """The :class:`~activemount._kernels.KernelSet` of a shipped topology or of a topology
    file; one per process and generated module.

    Parameters
    ----------
    topology : str or path
        A shipped topology name or the path of a topology ``.toml`` file, as :func:`load`.

    Returns
    -------
    KernelSet
        The general numerics bound to the generated module of :func:`load`.

    Raises
    ------
    ActivemountError
        As :func:`load`.
    """
    return kernel_set(load(topology))


def file_identity(source, kernels) -> dict:
    """What results and datasets of a topology file record besides its name: the file's
    absolute path and the sha256 of its content as loaded; nothing for a shipped topology.

    Parameters
    ----------
    source : str or path
        What the model was made from (:attr:`activemount.Model.source`): a shipped name or
        a topology file.
    kernels : KernelSet or module
        Its kernels (or generated module): a file's carry ``TOPOLOGY_FILE_SHA256``
        (:func:`.files.load_file`).

    Returns
    -------
    dict
        ``{"topology_file": str, "topology_sha256": str}`` for a file, else ``{}``.
    """
    digest = getattr(kernels, "TOPOLOGY_FILE_SHA256", None)
    if not is_topology_file(source) or digest is None:
        return {}
    return {"topology_file": os.path.abspath(os.fspath(source)), "topology_sha256": digest}


def generated_module(topology):
    """The generated module a result's views read (labels, pairs, geometry), or None.

    A result carries its topology's name (``FrequencyResponse.topology``) and, where it was
    made from a topology file, that file's path (``topology_file``); either resolves here.

    Parameters
    ----------
    topology : str, path or module
        A shipped topology name; the path of a topology ``.toml`` file (loaded, derived on
        first use, as :func:`load`); a generated module or :class:`KernelSet` (returned as
        it is); or the name of a topology file already loaded in this process, when exactly
        one loaded file has that name.

    Returns
    -------
    module or None
        None for a name that is neither shipped nor the name of one loaded file.

    Raises
    ------
    ActivemountError
        A file path that cannot be loaded (:func:`load`).
    """
    if hasattr(topology, "OUTPUT_NAMES"):
        return topology
    if isinstance(topology, str) and topology in TOPOLOGIES:
        return _shipped_module(topology)
    if is_topology_file(topology):
        return load(topology)
    loaded = {m.DERIVATION_HASH: m for m in loaded_files() if m.TOPOLOGY == topology}
    return next(iter(loaded.values())) if len(loaded) == 1 else None


def output_labels(topology) -> dict:
    """The display labels of a topology's positions.

    Parameters
    ----------
    topology : str, path or module
        A shipped name, a topology file's path, a generated module, or the name of a file
        loaded in this process (:func:`generated_module`; e.g. a result's ``source`` or
        ``topology``).

    Returns
    -------
    dict of str to str
        Position name -> label (the generated ``OUTPUT_LABELS``, from the file's
        ``[labels]``); ``{}`` for a name that resolves to no module (its plots show the
        names).
    """
    module = generated_module(topology)
    if module is None:
        return {}
    labels = getattr(module, "OUTPUT_LABELS", None) or module.OUTPUT_NAMES
    return dict(zip(module.OUTPUT_NAMES, labels, strict=True))


def transmissibility_pairs(topology) -> tuple:
    """The source -> receiver pairs a topology declares.

    Parameters
    ----------
    topology : str, path or module
        As :func:`output_labels`.

    Returns
    -------
    tuple of (str, str)
        The generated ``TRANSMISSIBILITY_PAIRS`` (the file's ``[[transmissibility]]``);
        ``()`` for a name that resolves to no module.
    """
    module = generated_module(topology)
    return () if module is None else tuple(getattr(module, "TRANSMISSIBILITY_PAIRS", ()))


@functools.cache
def _shipped_module(topology: str):
    if topology not in TOPOLOGIES:
        raise ActivemountError(f"no generated kernels for topology {topology!r}; "
                               f"choose from {', '.join(TOPOLOGIES)}")
    return importlib.import_module(f"{GENERATED}.{TOPOLOGIES[topology]}")


__all__ = ["DEFAULT_TOPOLOGY", "available_topologies", "check_topology", "file_identity",
           "generated_module", "is_topology_file", "kernels", "load", "load_file",
           "loaded_files", "output_labels",
           "transmissibility_pairs"]
