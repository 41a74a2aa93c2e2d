"""Frequency-response functions (FRFs) of one input to named outputs, as an engineer reads them.

``frequency_response_function(model, input, outputs, freq_hz, quantity)`` drives one input
(the excitation ``W`` or an actuator) with a unit-amplitude harmonic force ``cos(omega t)``,
every other input zero, and returns an :class:`FRF`: per output the complex ratio

============================  ==================================  ==============
quantity                      value                               unit
============================  ==================================  ==============
``receptance``                H = y / F                           m/N
``mobility``                  i omega H (velocity / force)        m/s/N
``accelerance``               -omega^2 H (acceleration / force)   m/s²/N
``apparent-stiffness``        1 / H (force / displacement)        N/m
``transmissibility``          H_out / H_reference                 m/m (-)
============================  ==================================  ==============

with its magnitude and its phase [deg] relative to the input's ``cos(omega t)``, unwrapped
along frequency (continuous; it starts at the principal value of the first frequency) or
wrapped to (-180, 180] (``phase="wrapped"`` of the views).  The apparent stiffness is the
inverse receptance of a *path* (the input's force over the displacement of an output, a
mass line across a structure), not a part's stiffness.

``dynamic-stiffness`` is an *element's* (:func:`element_dynamic_stiffness`): the force across
it over its deflection along its own axes, k*(omega) = K_e + i omega C_e [N/m] (for a
Kelvin-Voigt element k + i omega c per axis); for a mount with an actuator its blocked
stiffness (the actuator holding zero force).

Quadratic outputs (the horizontal trends P3 and P5_horiz, Eq. 15 and 17) are *not* linear
in the force: their mean and second harmonic grow with the square of the amplitude, so they
have no FRF.  They are refused with a one-line error naming them (their fundamental is just
their linear part: P3 = l_s3/l_s2 x P2, P5_horiz has none; ``activemount response`` reports
their mean and 2f content).  The values come from the model's generated
``frequency_response`` kernel (:meth:`Model.frequency_response`); nothing is re-derived here.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import validation
from ..atomic import atomic_path
from ..errors import ActivemountError
from ..plotting.frequency import bode_plot
from ..ranges import parse_range
from ..rigid_body import element_rates, geometry_arrays
from ..units import ascii_unit, db20, db_reference, display_unit
from ..validation import suggest
from .elements import axis_extra_stiffness
from .loads import Loads, input_units, per_input
from .outputs import KIND_UNITS

QUANTITIES = ("receptance", "mobility", "accelerance", "apparent-stiffness",
              "dynamic-stiffness", "transmissibility")
#: the unit of each quantity as machine formats write it (ASCII: JSON, CSV, netCDF); text and
#: figures print :func:`activemount.units.display_unit` of it (m/s²/N)
UNITS = {"receptance": "m/N", "mobility": "m/s/N", "accelerance": "m/s^2/N",
         "apparent-stiffness": "N/m",
         "dynamic-stiffness": "N/m", "transmissibility": "m/m"}
LONG_NAMES = {"receptance": "receptance (displacement / force)",
              "mobility": "mobility (velocity / force)",
              "accelerance": "accelerance (acceleration / force)",
              "apparent-stiffness": "apparent stiffness (input force / output displacement "
                                    "of a path, 1 / receptance)",
              "dynamic-stiffness": "dynamic stiffness of an element (force across it / its "
                                   "deflection)",
              "transmissibility": "transmissibility (output / reference displacement)"}


def quantity_unit(quantity: str, input_unit: str = "N") -> str:
    """The unit of ``quantity`` for an input in ``input_unit``: ``m/N`` for a force,
    ``m/(N*m)`` for a moment (``N*m/m`` for the dynamic stiffness, ``m/m`` for a
    transmissibility).

    Parameters
    ----------
    quantity : str
        One of :data:`QUANTITIES`.
    input_unit : str
        The input's SI unit (``N`` or ``N*m``; the generated ``INPUT_UNITS``).

    Returns
    -------
    str
    """
    unit = UNITS[quantity]
    if input_unit == "N":
        return unit
    if unit.endswith("/N"):
        return per_input(unit[:-2], input_unit)
    if unit.startswith("N/"):
        return input_unit + unit[1:]
    return unit


#: the phase a quantity adds to the receptance's (the apparent stiffness negates it instead)
PHASE_OFFSET_DEG = {"receptance": 0.0, "mobility": 90.0, "accelerance": 180.0,
                    "apparent-stiffness": 0.0,
                    "dynamic-stiffness": 0.0, "transmissibility": 0.0}
#: how an FRF's phase is shown (tables, JSON, files, plots)
PHASES = ("unwrapped", "wrapped")
#: the axis names of an element's local stiffness entries (rows, columns x, y, z)
_AXIS_PAIRS = {(0, 0): "x", (1, 1): "y", (2, 2): "z", (0, 1): "xy", (1, 2): "yz", (0, 2): "zx"}
#: largest frequency grid accepted (NW x NOUT complex values held in memory several times)
MAX_POINTS = 1_000_000


@dataclass
class FRF:
    """Frequency-response function of one input to several outputs.

    Attributes
    ----------
    topology, input : str
        Model and the driven input (unit amplitude, every other input zero); for an
        element's dynamic stiffness, the element.
    input_kind : str
        ``"excitation"`` or ``"actuator"`` (an actuator's FRF is a secondary path), or
        ``"element"`` (its dynamic stiffness).
    quantity, unit : str
        One of :data:`QUANTITIES` and its unit.
    freq_hz : ndarray (NW,)
        Frequencies [Hz], strictly increasing.
    outputs : tuple of str
    values : ndarray (NW, NOUT) complex
        The FRF, phase relative to the input's cos(omega t).
    reference : str or None
        The reference output of a transmissibility.
    modes : tuple of (int, float, float)
        (mode number as in ``activemount info``, undamped natural frequency [Hz], modal
        damping ratio) of the model, for marking on plots.
    derivation_hash : str
        The generated kernels' derivation hash.
    input_unit : str
        The input's SI unit: ``N`` (a force) or ``N*m`` (a moment).
    topology_file : dict
        For a topology file, its path and content sha256 (``topology_file``,
        ``topology_sha256``; :attr:`activemount.Model.topology_file`); else empty.
    actuators : tuple of (str, tuple of float)
        An element's dynamic stiffness: the actuators acting across it and their direction
        in the element's axes (its stiffness is then the blocked one, the actuator holding
        zero force); empty otherwise.
    """

    topology: str
    input: str
    input_kind: str
    quantity: str
    unit: str
    freq_hz: np.ndarray
    outputs: tuple
    values: np.ndarray = field(repr=False)
    reference: str | None = None
    modes: tuple = ()
    derivation_hash: str = ""
    topology_file: dict = field(default_factory=dict)
    actuators: tuple = ()
    input_unit: str = "N"

    def __getitem__(self, name: str) -> np.ndarray:
        """The complex FRF of one output over frequency."""
        if name not in self.outputs:
            raise ActivemountError(f"output {name!r} is not in this FRF{suggest(name, self.outputs)}"
                                   f"; it has {', '.join(self.outputs)}")
        return self.values[:, self.outputs.index(name)]

    @property
    def omega(self) -> np.ndarray:
        """Frequencies [rad/s]."""
        return 2 * np.pi * self.freq_hz

    @property
    def magnitude(self) -> np.ndarray:
        """|FRF| in :attr:`unit`, (NW, NOUT)."""
        return np.abs(self.values)

    @property
    def phase_deg(self) -> np.ndarray:
        """Phase [deg] relative to the input's cos(omega t), unwrapped along frequency."""
        return np.degrees(np.unwrap(np.angle(self.values), axis=0))

    @property
    def wrapped_phase_deg(self) -> np.ndarray:
        """Phase [deg] relative to the input's cos(omega t), in (-180, 180]."""
        return np.degrees(np.angle(self.values))

    def phase(self, kind: str = "unwrapped") -> np.ndarray:
        """The phase [deg] as :data:`PHASES` name it.

        Parameters
        ----------
        kind : {"unwrapped", "wrapped"}
            Continuous along frequency (:attr:`phase_deg`), or in (-180, 180]
            (:attr:`wrapped_phase_deg`).

        Returns
        -------
        ndarray (NW, NOUT)
        """
        validation.choice(kind, "phase", PHASES)
        return self.phase_deg if kind == "unwrapped" else self.wrapped_phase_deg

    def magnitude_db(self, reference=True) -> np.ndarray:
        """20 log10(|FRF| / reference) [dB].

        Parameters
        ----------
        reference : True, float or str
            The level's reference (:func:`activemount.units.db_reference`): True for 1
            :attr:`unit`, a number in :attr:`unit`, or a quantity such as ``"1 um/N"``.

        Returns
        -------
        ndarray (NW, NOUT)
            [dB re the reference]; -inf where the FRF is 0.
        """
        return db20(self.magnitude / db_reference(reference, self.unit)[0])

    @property
    def label(self) -> str:
        """E.g. ``"receptance of f_ac1 (actuator)"``, with ``", reference P1"`` for a
        transmissibility."""
        ref = f", reference {self.reference}" if self.reference else ""
        return f"{self.quantity} of {self.input} ({self.input_kind}){ref}"

    def to_dict(self, phase: str = "unwrapped") -> dict:
        """The JSON document of ``activemount frf --json``.

        Parameters
        ----------
        phase : {"unwrapped", "wrapped"}
            How ``phase_deg`` is given (:meth:`phase`).

        Returns
        -------
        dict
            ``{"topology", "input", "input_kind", "quantity", "unit", "phase", "freq_hz":
            [...], "responses": {OUTPUT: {"magnitude": [...], "phase_deg": [...]}}}`` plus
            ``"reference"`` for a transmissibility and ``"actuators"`` for an element with
            one.  Magnitudes are in ``unit`` (linear, never dB; ASCII units).
        """
        mag, ph = self.magnitude, self.phase(phase)
        doc = {"topology": self.topology, **self.topology_file, "input": self.input,
               "input_kind": self.input_kind, "input_unit": self.input_unit,
               "quantity": self.quantity, "unit": ascii_unit(self.unit), "phase": phase,
               "freq_hz": self.freq_hz.tolist(),
               "responses": {n: {"magnitude": mag[:, j].tolist(), "phase_deg": ph[:, j].tolist()}
                             for j, n in enumerate(self.outputs)}}
        if self.reference is not None:
            doc["reference"] = self.reference
        if self.actuators:
            doc["actuators"] = [{"name": n, "direction": list(d)} for n, d in self.actuators]
        return doc

    def to_xarray(self, phase: str = "unwrapped"):
        """An xarray Dataset: ``magnitude``, ``phase_deg``, ``real``, ``imag`` over
        (``freq_hz``, ``output``), with ``long_name``/``units`` attributes.

        Parameters
        ----------
        phase : {"unwrapped", "wrapped"}
            How ``phase_deg`` is stored (:meth:`phase`).

        Returns
        -------
        xarray.Dataset
        """
        import xarray as xr

        dims = ("freq_hz", "output")
        long = LONG_NAMES[self.quantity]
        unit = ascii_unit(self.unit)
        how = "unwrapped" if phase == "unwrapped" else "wrapped to (-180, 180]"
        ds = xr.Dataset(
            {"magnitude": (dims, self.magnitude, {"long_name": f"{long}, magnitude",
                                                  "units": unit}),
             "phase_deg": (dims, self.phase(phase),
                           {"long_name": f"{long}, phase ({how}, relative to the input's "
                                         f"cos(wt))", "units": "deg"}),
             "real": (dims, self.values.real, {"long_name": f"{long}, real part",
                                               "units": unit}),
             "imag": (dims, self.values.imag, {"long_name": f"{long}, imaginary part",
                                               "units": unit})},
            coords={"freq_hz": ("freq_hz", self.freq_hz, {"long_name": "frequency",
                                                          "units": "Hz"}),
                    "output": ("output", list(self.outputs), {"long_name": "output position"})})
        ds.attrs.update({"title": f"activemount FRF of {self.topology}: {self.label}",
                         "topology": self.topology, **self.topology_file, "input": self.input,
                         "input_kind": self.input_kind, "input_unit": self.input_unit,
                         "quantity": self.quantity,
                         "unit": unit, "phase": phase, "reference": self.reference or "",
                         "derivation_hash": self.derivation_hash})
        return ds

    @property
    def nlms_phase_band(self) -> list[tuple[float, float]] | None:
        """Where plain NLMS converges in this FRF's phase (:func:`nlms_phase_band`) for an
        actuator input (a secondary path); None for an excitation or a transmissibility."""
        return nlms_phase_band(self.quantity) if self.input_kind == "actuator" else None

    def plot(self, ax=None, db=False, **kwargs):
        """A Bode plot (:func:`activemount.plotting.frequency.bode_plot`).

        Parameters
        ----------
        ax : None, a pair of Axes, or one Axes
            None: a new figure with magnitude over phase; (ax_mag, ax_phase): draw there;
            one Axes: the magnitude only.
        db : bool, float or str
            Magnitude in dB instead of a log axis: True re 1 :attr:`unit`, or re a given
            reference (a number in :attr:`unit`, or a quantity such as ``"1 um/N"``).
        **kwargs
            Other options of :func:`~activemount.plotting.frequency.bode_plot` (``modes``,
            ``nlms_band``, ``title``, ``save``, ``phase``).

        Returns
        -------
        PlotResult
        """
        return bode_plot(self, ax=ax, db=db, **kwargs)

    def save(self, path, phase: str = "unwrapped") -> None:
        """Write ``.csv`` (a ``# activemount frf`` line naming the topology, input, quantity
        and unit; then freq_hz, magnitude and phase per output) or ``.nc`` (the
        :meth:`to_xarray` dataset), atomically; ``fit --measured`` reads either back
        (:mod:`activemount.measured.written`).

        Parameters
        ----------
        path : str or Path
            The file; its suffix (``.csv`` or ``.nc``) chooses the format.
        phase : {"unwrapped", "wrapped"}
            How the phase is written (:meth:`phase`).

        Raises
        ------
        ActivemountError
            Any other suffix.
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in (".csv", ".nc"):
            raise ActivemountError(f"path: {path.name!r} must end in .csv or .nc")
        validation.choice(phase, "phase", PHASES)
        with atomic_path(path) as tmp:
            if suffix == ".nc":
                ds = self.to_xarray(phase)
                ds.attrs["content_sha256"] = frf_dataset_sha256(ds)  # checked when read back
                ds.to_netcdf(tmp, engine="scipy")
                return
            mag, ph = self.magnitude, self.phase(phase)
            unit = ascii_unit(self.unit)
            head = ["freq_hz"] + [c for n in self.outputs
                                  for c in (f"{n}_magnitude [{unit}]", f"{n}_phase_deg")]
            cols = [self.freq_hz] + [c for j in range(len(self.outputs))
                                     for c in (mag[:, j], ph[:, j])]
            table = np.column_stack(cols)
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                # what `fit --measured` needs to read it back (activemount.measured.written)
                fh.write(f"# activemount frf topology={self.topology} input={self.input} "
                         f"quantity={self.quantity} unit={self.unit}"
                         + (f" reference={self.reference}" if self.reference else "") + "\n")
                fh.write(",".join(head) + "\n")
                np.savetxt(fh, table, delimiter=",", fmt="%.17g")


#: what the content hash of an FRF netCDF covers: its attributes, coordinates and values
HASHED_ATTRS = ("topology", "input", "quantity", "unit", "reference")


def frf_dataset_sha256(ds) -> str:
    """The content sha256 of an FRF dataset (:meth:`FRF.to_xarray`): the attributes of
    :data:`HASHED_ATTRS`, the frequencies, the output names and the real and imaginary parts
    (little-endian float64); ``FRF.save`` records it, the reader checks it
    (:mod:`activemount.measured.written`).

    Parameters
    ----------
    ds : xarray.Dataset
        Variables ``real``, ``imag`` over (frequency, ``output``).

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    h = hashlib.sha256(b"activemount frf 1\0")
    for key in HASHED_ATTRS:
        h.update(f"{key}={ds.attrs.get(key, '')}\0".encode())
    h.update("\0".join(str(o) for o in ds["output"].values).encode() + b"\0")
    fdim = ds["real"].dims[0]
    for values in (ds[fdim].values, ds["real"].values, ds["imag"].values):
        h.update(np.ascontiguousarray(values, dtype="<f8").tobytes())
    return h.hexdigest()


def frequency_response_function(model, input: str | None = None, outputs=None, freq_hz=None,
                                quantity: str = "receptance", reference: str | None = None
                                ) -> FRF:
    """The FRF of one input of ``model`` to named outputs.

    Parameters
    ----------
    model : Model
    input : str, optional
        An input of ``model`` (``model.inputs``: an excitation or an actuator), driven with
        1 N cos(omega t), every other input zero.  Default: the topology's first input
        (``model.inputs[0]``, its excitation).  With ``quantity="dynamic-stiffness"``: the
        element (:func:`element_dynamic_stiffness`).
    outputs : sequence of str or str, optional
        Linear output positions (comma-separated string accepted).  Default: every linear
        output (for a transmissibility, every linear output but the reference).
    freq_hz : array_like or str
        Frequencies [Hz], finite, > 0, strictly increasing; or ``"START:STOP:N[:log]"``.
    quantity : str
        One of :data:`QUANTITIES`.
    reference : str, optional
        The reference output of a transmissibility (required for it, refused otherwise).

    Raises
    ------
    ActivemountError
        Unknown input/output/quantity (with the closest name suggested), a quadratic output,
        a malformed grid, a reference missing or out of place, or a zero response that a
        dynamic stiffness or transmissibility would divide by.

    Returns
    -------
    FRF

    Warns
    -----
    UserWarning
        A grid too coarse to unwrap the phase with confidence (a step above 90 deg between
        neighbouring frequencies).
    """
    k = model.kernels
    validation.choice(quantity, "quantity", QUANTITIES)
    if quantity == "dynamic-stiffness":  # an element's, not a path's
        if outputs or reference is not None:
            raise ActivemountError("outputs: an element's dynamic stiffness is along its own "
                                   "axes; drop `outputs` (and `reference`), name the element")
        return element_dynamic_stiffness(model, input, freq_hz)
    if input is None:
        input = k.INPUT_NAMES[0]
    if input not in k.INPUT_NAMES:
        raise ActivemountError(f"input: unknown input {input!r}{suggest(input, k.INPUT_NAMES)};"
                               f" {model.topology} has {_kinds(k)}")
    linear = model.linear_outputs
    if quantity == "transmissibility":
        if reference is None:
            raise ActivemountError(f"reference: a transmissibility needs a reference output, "
                                   f"e.g. `reference` {linear[0]} (one of {', '.join(linear)})")
        _check_outputs(model, [reference], "reference")
    elif reference is not None:
        raise ActivemountError(f"reference: only a transmissibility has a reference output, "
                               f"not a {quantity}; drop `reference` or use `quantity` "
                               f"transmissibility")
    outputs = _check_outputs(model, outputs, "outputs", allow_empty=True)
    kinds = dict(zip(model.outputs, model.output_kinds, strict=True))
    if not outputs:  # the displacements: one unit for the FRF
        outputs = tuple(n for n in linear if n != reference and kinds[n] == "displacement")
    iu = input_units(k)[input]
    unit = _output_unit(outputs, reference, quantity, kinds, iu)
    f = _freq_grid(freq_hz)

    fr = model.frequency_response(freq=f, controls={input: 1.0}, loads=Loads())
    cols = [fr.outputs.index(n) for n in outputs]
    h = fr.y1[:, cols]
    w = fr.omega[:, None]
    if quantity == "receptance":
        values = h.copy()
    elif quantity == "mobility":
        values = 1j * w * h
    elif quantity == "accelerance":
        values = -(w**2) * h
    elif quantity == "apparent-stiffness":
        _nonzero(h, outputs, f, "quantity", "an apparent stiffness")
        values = 1.0 / h
    else:
        ref = fr.y1[:, fr.outputs.index(reference)]
        _nonzero(ref[:, None], (reference,), f, "reference", "the transmissibility")
        values = h / ref[:, None]
    if not np.all(np.isfinite(values)):
        raise ActivemountError("freq_hz: the FRF is not finite (floating-point overflow); use "
                               "a smaller frequency range")
    _warn_coarse(values, outputs, f)
    modal = model.modal
    modes = tuple((i, float(m.freq_hz), float(m.damping_ratio))
                  for i, m in enumerate(modal.modes, 1))
    kind = k.INPUT_KINDS[k.INPUT_NAMES.index(input)]
    return FRF(model.topology, input, kind, quantity, unit, f, outputs,
               np.ascontiguousarray(values), reference, modes, k.DERIVATION_HASH,
               model.topology_file, input_unit=iu)


def element_dynamic_stiffness(model, element: str | None, freq_hz) -> FRF:
    """The dynamic stiffness of one element: the force across it over its deflection.

    k*(omega) = K_e + i omega C_e [N/m] along the element's own axes (entries x, y, z and
    the couplings xy, yz, zx that are not zero), with K_e, C_e its local stiffness and
    damping read off the model (:func:`activemount.rigid_body.element_rates`; for a
    Kelvin-Voigt element k + i omega c per axis; a hysteretic, fractional or hydraulic
    axis adds its model's part, :func:`activemount.model.elements.axis_extra_stiffness`).
    The force is the one the element carries
    between its points a and b, F = k* delta with delta = u(a) - u(b) in its axes.

    A mount with an actuator (``[[actuators]]`` with ``element``, or ``a``/``b`` at its
    points): the actuator is a force f across the same points (+f on a, -f on b), so the
    mount carries F = k* delta - f e (e its direction in the element's axes).  k* is then its
    *blocked* dynamic stiffness: the stiffness with the actuator holding zero force (a stroke
    actuator in series blocked at zero stroke), the one a test with the actuator off
    measures.  Its *active* side needs no frequency response: the blocked force per unit
    actuator force is -e (1 N per N along e at every frequency); a stroke d in series gives
    f = k*_ee d, so the blocked force per unit stroke, the active stiffness, is k*_ee again.
    The FRF names those actuators (:attr:`FRF.actuators`).

    Parameters
    ----------
    model : Model
    element : str
        An element of the topology (``kernels.ELEMENT_NAMES``).
    freq_hz : array_like or str
        Frequencies [Hz] as :func:`frequency_response_function`.

    Returns
    -------
    FRF
        ``input`` the element, ``input_kind`` ``"element"``, outputs ``ELEMENT.AXIS``,
        ``unit`` N/m; no modes are marked (a property of the element, not of the system).

    Raises
    ------
    ActivemountError
        No or an unknown element (the closest suggested), an element on no axis of which
        the model has stiffness or damping, or element rates that cannot be read off the
        model.
    """
    k = model.kernels
    names = tuple(getattr(k, "ELEMENT_NAMES", ()))
    if element is None or element not in names:
        what = "name the element" if element is None else f"unknown element {element!r}"
        raise ActivemountError(
            f"element: {what}{suggest(element, names) if element else ''}; the dynamic "
            f"stiffness is an element's, one of {', '.join(names) or 'none'} (the inverse "
            f"receptance of a path is `quantity` apparent-stiffness)")
    f = _freq_grid(freq_hz)
    rates, axes, _ = element_rates(model)
    i = names.index(element)
    K_e, C_e = rates[i]
    scale = max(np.abs(K_e).max(), np.abs(C_e).max() * 2 * np.pi * f[-1], 1e-300)
    extras = axis_extra_stiffness(model, element, 2 * np.pi * f)  # axis models' parts
    pairs = [(r, c) for (r, c) in _AXIS_PAIRS
             if max(abs(K_e[r, c]), abs(C_e[r, c]) * 2 * np.pi * f[-1]) > 1e-9 * scale
             or (r == c and r in extras)]
    if not pairs:
        raise ActivemountError(f"element: the model has no stiffness or damping of "
                               f"{element} (no DOF deflects it); choose another element")
    w = 2 * np.pi * f[:, None]
    values = np.array([K_e[r, c] for r, c in pairs])[None, :] \
        + 1j * w * np.array([C_e[r, c] for r, c in pairs])[None, :]
    for axis, extra in extras.items():
        values[:, pairs.index((axis, axis))] += extra  # hysteretic, fractional, hydraulic
    if not np.all(np.isfinite(values)):
        raise ActivemountError("freq_hz: the dynamic stiffness is not finite (floating-point "
                               "overflow); use a smaller frequency range")
    return FRF(model.topology, element, "element", "dynamic-stiffness",
               UNITS["dynamic-stiffness"], f, tuple(f"{element}.{_AXIS_PAIRS[rc]}" for rc in pairs),
               np.ascontiguousarray(values), None, (), k.DERIVATION_HASH,
               topology_file=model.topology_file,
               actuators=_element_actuators(model, i, axes[i]))


def _element_actuators(model, i: int, axes) -> tuple:
    """(name, direction in the element's axes) of every actuator across element i's points."""
    k = model.kernels
    a, b = k.ELEMENT_POINTS[i]
    _, _, dirs = geometry_arrays(model)
    out = []
    for j, (name, kind, at) in enumerate(zip(k.INPUT_NAMES, k.INPUT_KINDS, k.INPUT_AT,
                                             strict=True)):
        if kind == "actuator" and at[0] == "pair" and {at[1], at[2]} == {a, b}:
            sign = 1.0 if at[1] == a else -1.0
            out.append((name, tuple(float(v) + 0.0 for v in np.round(sign * axes @ dirs[j], 12))))
    return tuple(out)


def _output_unit(outputs, reference, quantity: str, kinds: dict, input_unit: str) -> str:
    """The FRF's unit: :func:`quantity_unit` for displacements; an FRF of another output kind
    (a transmitted force, an acceleration) is its output per unit input (N or N*m),
    ``receptance`` only, every output of one kind."""
    other = sorted({kinds[n] for n in (*outputs, *([reference] if reference else ()))}
                   - {"displacement"})
    if not other:
        return quantity_unit(quantity, input_unit)
    if len({kinds[n] for n in outputs}) > 1 or reference is not None:
        raise ActivemountError(f"outputs: {', '.join(outputs)} mix "
                               f"{' and '.join(sorted({kinds[n] for n in outputs}))} outputs; "
                               f"an FRF has one unit, give outputs of one kind")
    if quantity != "receptance":
        raise ActivemountError(f"quantity: a {quantity} converts a displacement; "
                               f"{', '.join(outputs)} {'is' if len(outputs) == 1 else 'are'} "
                               f"{other[0]} output(s), whose FRF is the output per unit input "
                               f"(the default `quantity` receptance)")
    return per_input(KIND_UNITS[other[0]], input_unit)


def _kinds(k) -> str:
    return ", ".join(f"{n} ({kind})" for n, kind in zip(k.INPUT_NAMES, k.INPUT_KINDS, strict=True))


#: why a quadratic output has no FRF (in its error message)
NO_FRF_NOTE = ("(the mean and 2f part grow with the square of the force), so no FRF exists "
               "(`Model.frequency_response` gives them)")


def _check_outputs(model, names, arg: str, allow_empty: bool = False) -> tuple:
    return validation.positions(model, names, arg, linear=True, allow_empty=allow_empty,
                                noun="output", note=NO_FRF_NOTE)


def _nonzero(h, names, f, arg: str, what: str) -> None:
    zero = np.abs(h) == 0
    if np.any(zero):
        j = int(np.nonzero(zero.any(axis=0))[0][0])
        at = f[zero[:, j]][0]
        raise ActivemountError(f"{arg}: the response of {names[j]} is exactly 0 at {at:g} Hz, "
                               f"which {what} would divide by; choose another output")


#: a phase step between neighbouring frequencies above this [deg] may be unwrapped wrongly
COARSE_PHASE_STEP_DEG = 90.0


def _warn_coarse(values, outputs, f) -> None:
    """Warn when the grid is too coarse to unwrap the phase with confidence (np.unwrap
    assumes the true change between neighbours is below 180 deg)."""
    import warnings

    if f.size < 2:
        return
    step = np.abs(np.diff(np.unwrap(np.angle(values), axis=0), axis=0))
    i, j = np.unravel_index(int(np.argmax(step)), step.shape)
    if np.degrees(step[i, j]) > COARSE_PHASE_STEP_DEG:
        warnings.warn(f"freq_hz: the phase of {outputs[j]} changes by "
                      f"{np.degrees(step[i, j]):.0f} deg between {f[i]:g} and {f[i + 1]:g} Hz; "
                      f"the grid may be too coarse to unwrap the phase, use more points",
                      UserWarning, stacklevel=3)


def _freq_grid(freq_hz) -> np.ndarray:
    if freq_hz is None:
        raise ActivemountError("freq_hz: give the frequencies, START:STOP:N[:log] [Hz]")
    if isinstance(freq_hz, str):
        r = parse_range(freq_hz, "freq_hz")
        _max_points(r.n)
        freq_hz = r.values()
    f = validation.frequency_grid(freq_hz, "freq_hz")
    _max_points(f.size)
    if f.size > 1 and not np.all(np.diff(f) > 0):
        raise ActivemountError("freq_hz: frequencies must be strictly increasing (an FRF's "
                               "phase is unwrapped along them)")
    return f


def _max_points(n) -> None:
    if n is not None and n > MAX_POINTS:
        raise ActivemountError(f"freq_hz: {n} points is more than {MAX_POINTS:,}; use a "
                               f"coarser grid or several runs")


def nlms_phase_band(quantity: str) -> list[tuple[float, float]] | None:
    """Where plain NLMS converges, in this quantity's phase, as offsets from 180 + 360 k.

    Plain NLMS (Eq. 39 as printed) assumes the secondary path (actuator -> error sensor
    displacement) inverts the sign: it converges where the receptance's phase is within
    +-90 deg of 180 deg (mod 360).

    Parameters
    ----------
    quantity : str
        One of :data:`QUANTITIES`.

    Returns
    -------
    list of (float, float) or None
        ``[(offset_lo, offset_hi)]`` in degrees to add to ``180 + 360 k``, or ``None`` for a
        transmissibility (not a secondary path).
    """
    if quantity == "transmissibility":
        return None
    off = PHASE_OFFSET_DEG[quantity]
    return [(off - 90.0, off + 90.0)]


def format_table(frf: FRF, db=False, phase: str = "unwrapped") -> str:
    """The text table of ``activemount frf``: one row per frequency, magnitude and phase per
    output, in columns that never run together.

    Parameters
    ----------
    frf : FRF
    db : bool, float or str
        Magnitudes in dB instead of linear: True re 1 unit, or re a reference
        (:func:`activemount.units.db_reference`), stated in every magnitude column.
    phase : {"unwrapped", "wrapped"}
        The phase columns (:meth:`FRF.phase`).

    Returns
    -------
    str
    """
    mag = frf.magnitude_db(db) if db is not False else frf.magnitude
    ph = frf.phase(phase)
    munit = (f"dB {db_reference(db, frf.unit)[1]}" if db is not False
             else display_unit(frf.unit))
    w = max(14, *(len(n) + 9 for n in frf.outputs))
    lines = [f"{'freq [Hz]':>12}" + "".join(f"  {n + ' |H|':>{w}}  {n + ' phase':>{w}}"
                                             for n in frf.outputs),
             f"{'':>12}" + "".join(f"  {'[' + munit + ']':>{w}}  {'[deg]':>{w}}"
                                   for _ in frf.outputs)]
    for i, f in enumerate(frf.freq_hz):
        cells = []
        for j in range(len(frf.outputs)):
            m = mag[i, j]
            cm = (f"{m:.3f}" if math.isfinite(m) else str(m)) if db else f"{m:.5e}"
            cells.append(f"  {cm:>{w}}  {ph[i, j]:>{w}.2f}")
        lines.append(f"{f:>12.6g}" + "".join(cells))
    return "\n".join(lines)
