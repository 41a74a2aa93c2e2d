"""Model export: the state space of Eq. 33-36 as python-control / scipy objects or a file.

``to_statespace(model, kind="control")`` returns a python-control ``StateSpace`` with named
states, inputs and outputs; ``kind="scipy"`` a :class:`NamedStateSpace` holding a
``scipy.signal.StateSpace`` and the names.  ``export_model(model, path, format)`` writes A,
B, C, D, the quadratic parts Q and every name to a MATLAB ``.mat`` file (scipy.io.savemat)
or a JSON file, atomically.

The quadratic outputs (the horizontal trends P3, P5_horiz; Eq. 15, 17) are not linear: their
C row is only their linear part (P3: l_s3/l_s2 x P2; P5_horiz: zero), and a warning says so.
Their full value is ``C x + q^T Q_j q`` with ``q`` the first half of the state; the files
carry Q for that.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import validation
from .._version import __version__
from ..atomic import atomic_path
from ..errors import ActivemountError
from .statespace import state_space

KINDS = ("control", "scipy")
FORMATS = ("mat", "json")


@dataclass
class NamedStateSpace:
    """A ``scipy.signal.StateSpace`` (``system``) and the names of its signals.

    Attributes
    ----------
    system : scipy.signal.StateSpace
        The continuous system x' = A x + B u, y = C x + D u.
    inputs, outputs, states : tuple of str
        Names of its inputs, outputs and states, in the order of its matrices.
    quadratic_outputs : tuple of str
        The outputs whose C row is only their linear part (quadratic in the motion).
    """

    system: object
    inputs: tuple
    outputs: tuple
    states: tuple
    quadratic_outputs: tuple


def _state_space(model):
    ss = state_space(model, "linear")  # the quadratic outputs warn in to_statespace/export
    for name in ("A", "B", "C", "D", "Q"):
        if not np.all(np.isfinite(getattr(ss, name))):
            raise ActivemountError(f"parameters: the state-space matrix {name} is not finite "
                                   f"(a singular mass matrix?); check the masses and inertias")
    return ss


def _quadratic(model) -> tuple:
    k = model.kernels
    return tuple(n for n, q in zip(k.OUTPUT_NAMES, k.OUTPUT_IS_QUADRATIC, strict=True) if q)


def _warn_quadratic(model) -> None:
    quad = _quadratic(model)
    if quad:
        warnings.warn(f"{', '.join(quad)} {'is' if len(quad) == 1 else 'are'} quadratic in the "
                      f"motion, not linear: {'its' if len(quad) == 1 else 'their'} "
                      f"C row is the linear part only (the mean and 2f part are q^T Q q)",
                      UserWarning, stacklevel=3)


def to_statespace(model, kind: str = "control"):
    """The continuous state space x' = A x + B u, y = C x + D u (x = [q, q_dot]).

    Parameters
    ----------
    model : Model
    kind : {"control", "scipy"}
        ``"control"``: a ``control.StateSpace`` with ``inputs``/``outputs``/``states`` named
        (needs python-control: ``pip install control``).  ``"scipy"``: a
        :class:`NamedStateSpace` around a ``scipy.signal.StateSpace``.

    Returns
    -------
    control.StateSpace or NamedStateSpace

    Raises
    ------
    ActivemountError
        An unknown ``kind``, python-control missing for ``"control"``, or a non-finite
        state-space matrix.

    Warns
    -----
    UserWarning
        When the topology has quadratic outputs (their C row is the linear part only).
    """
    validation.choice(kind, "kind", KINDS)
    ss = _state_space(model)
    if kind == "control":
        try:
            import control
        except ImportError:
            raise ActivemountError("kind: the python-control package is not installed; "
                                   "`pip install control`, or use kind=\"scipy\"") from None
        sys = control.ss(ss.A, ss.B, ss.C, ss.D, inputs=list(ss.inputs),
                         outputs=list(ss.outputs), states=list(ss.states),
                         name=model.topology)
    else:
        from scipy.signal import StateSpace

        sys = NamedStateSpace(StateSpace(ss.A, ss.B, ss.C, ss.D), tuple(ss.inputs),
                              tuple(ss.outputs), tuple(ss.states), _quadratic(model))
    _warn_quadratic(model)
    return sys


def model_document(model) -> dict:
    """Everything :func:`export_model` writes, as numpy arrays and names.

    Parameters
    ----------
    model : Model

    Returns
    -------
    dict
        ``topology`` (with ``topology_file`` and ``topology_sha256`` for a topology file:
        :attr:`Model.topology_file`), ``derivation_hash``, ``activemount_version``; the matrices ``A``,
        ``B``, ``C``, ``D``, ``Q``; ``state_names``, ``input_names``, ``input_kinds``,
        ``output_names``, ``output_is_quadratic``; ``parameter_names`` and
        ``parameter_values_si``; a ``note`` on the equations.

    Raises
    ------
    ActivemountError
        A non-finite state-space matrix.
    """
    ss = _state_space(model)
    k = model.kernels
    return {"topology": model.topology, **model.topology_file,
            "derivation_hash": k.DERIVATION_HASH, "activemount_version": __version__,
            "A": ss.A, "B": ss.B, "C": ss.C, "D": ss.D, "Q": ss.Q,
            "state_names": list(ss.states), "input_names": list(ss.inputs),
            "input_kinds": list(k.INPUT_KINDS), "output_names": list(ss.outputs),
            "output_is_quadratic": [bool(q) for q in k.OUTPUT_IS_QUADRATIC],
            "parameter_names": list(model.params.names),
            "parameter_values_si": model.params.array().copy(),
            "note": "x' = A x + B u, y = C x + D u with x = [q, q_dot]; a quadratic output "
                    "adds q^T Q[j] q (C holds its linear part only)"}


def export_model(model, path, format: str | None = None) -> Path:
    """Write the state space, Q and the names to ``path`` (``.mat`` or ``.json``), atomically.

    ``format`` defaults to the suffix.  Non-finite matrices are refused.  Warns about the
    quadratic outputs as :func:`to_statespace`.

    Parameters
    ----------
    model : Model
    path : str or Path
        The file to write, ending in ``.mat`` or ``.json``.
    format : {"mat", "json"}, optional
        MATLAB (``scipy.io.savemat``, compressed) or JSON; default the suffix of ``path``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ActivemountError
        An unknown ``format``, a suffix that does not match it, or non-finite matrices
        (nothing is written).
    """
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    if format is None:
        format = suffix
    validation.choice(format, "format", FORMATS)
    if suffix != format:
        raise ActivemountError(f"path: {path.name!r} must end in .{format} for `format` "
                               f"{format}")
    doc = model_document(model)
    for key, v in doc.items():
        if isinstance(v, np.ndarray) and not np.all(np.isfinite(v)):
            raise ActivemountError(f"model: the exported {key} has non-finite values; refusing "
                                   f"to write it")
    with atomic_path(path) as tmp:
        if format == "mat":
            from scipy.io import savemat

            mat = {key: (np.array(v, dtype=object) if isinstance(v, list) and v
                         and isinstance(v[0], str) else v) for key, v in doc.items()}
            mat["output_is_quadratic"] = np.array(doc["output_is_quadratic"], dtype=bool)
            savemat(str(tmp), mat, do_compression=True, oned_as="row")
        else:
            js = {key: (v.tolist() if isinstance(v, np.ndarray) else v) for key, v in doc.items()}
            text = json.dumps(js, indent=1, allow_nan=False)
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
    _warn_quadratic(model)
    return path
