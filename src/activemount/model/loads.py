"""The loads of a run: which excitations are driven, at what amplitude (with its unit) and
phase.

An input of a topology is a force [N] or a moment [N m] (a torque about an axis, or a
generalised force on a rotation DOF): the generated ``INPUT_QUANTITIES`` and ``INPUT_UNITS``.
An excitation may declare the defaults of a run that drives it (``amplitude``,
``phase_deg``, ``frequency`` in its topology file: ``INPUT_AMPLITUDES``,
``INPUT_PHASES_DEG``, ``INPUT_FREQUENCIES_HZ``).

:class:`Loads` is the one type every command that excites a model takes: a tuple of
:class:`Drive` (input, amplitude, phase), parsed from ``NAME=AMPLITUDE[@PHASE_DEG]`` and
checked against a model by :func:`resolve_loads`, the one rule:

- nothing given: the topology's **first excitation alone**, at its declared amplitude (1 unit
  where it declares none) and phase;
- ``force`` given: the first excitation alone at ``force`` (the amplitude ``W`` of the paper's
  commands; a complex value carries its phase);
- ``loads`` given: exactly those excitations, every other input at zero.

The input vector is ``u_i = A_i e^{i phase_i}`` (the force ``Re(u_i e^{i omega t})``), so
responses superpose: two drives give the sum of the responses to each alone.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, field, replace

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..params import to_si
from ..validation import snippet, suggest

#: the quantity of an input -> its SI unit (as the generated ``INPUT_UNITS``)
QUANTITY_UNITS = {"force": "N", "moment": "N*m", "voltage": "V"}
#: unit text for people (tables, labels): the SI unit as written in JSON -> as printed
UNIT_TEXT = {"N*m": "N·m"}


def unit_text(unit: str) -> str:
    """A unit as printed in tables and labels: ``"N*m"`` -> ``"N·m"``, also inside a
    composite unit (``"m/(N*m)"`` -> ``"m/(N·m)"``); JSON keeps the ASCII form, which pint
    reads.

    Parameters
    ----------
    unit : str
        An SI unit string, e.g. an entry of ``INPUT_UNITS``.

    Returns
    -------
    str
    """
    for ascii_form, text in UNIT_TEXT.items():
        unit = unit.replace(ascii_form, text)
    return unit


def per_input(unit: str, input_unit: str) -> str:
    """A quantity's unit per unit input: ``per_input("m", "N*m")`` -> ``"m/(N*m)"``.

    Parameters
    ----------
    unit : str
        The unit of the response (``m``, ``m/s``, ``m/s^2``).
    input_unit : str
        The input's unit (``N`` or ``N*m``).

    Returns
    -------
    str
    """
    return f"{unit}/{input_unit}" if input_unit.isalpha() else f"{unit}/({input_unit})"


def input_quantities(kernels) -> tuple:
    """``"force"`` or ``"moment"`` of every input of a generated module (``"force"`` for a
    module rendered before inputs had quantities).

    Parameters
    ----------
    kernels : module or KernelSet
        A generated topology module (or the kernels bound to it).

    Returns
    -------
    tuple of str
    """
    return tuple(getattr(kernels, "INPUT_QUANTITIES", ("force",) * len(kernels.INPUT_NAMES)))


def input_units(kernels) -> dict:
    """Input name -> its SI unit (``N`` or ``N*m``).

    Parameters
    ----------
    kernels : module or KernelSet

    Returns
    -------
    dict of str to str
    """
    return {n: QUANTITY_UNITS[q] for n, q in zip(kernels.INPUT_NAMES, input_quantities(kernels),
                                                 strict=True)}


def _declared(kernels, name: str, index: int, default):
    values = getattr(kernels, name, None)
    if values is None:
        return default
    v = float(values[index])
    return default if math.isnan(v) else v


@dataclass(frozen=True)
class Drive:
    """One driven excitation: ``Re(amplitude e^{i phase} e^{i omega t})``.

    Parameters
    ----------
    input : str
        An excitation of the topology.
    amplitude : float, str or None
        In the input's SI unit (N or N m), a value with units (``"50 N*m"``), or None for
        the amplitude the topology declares.
    phase_deg : float or None
        Phase [deg] relative to ``cos(omega t)``; None: the declared phase (0 where none).
    unit : str
        The input's unit, filled in by :func:`resolve_loads` (``""`` before).
    exact : complex or None
        The phasor exactly as given (a complex ``force``), else None: ``amplitude`` and
        ``phase_deg`` round-trip it only to the last bit.
    """

    input: str
    amplitude: float | str | None = None
    phase_deg: float | None = None
    unit: str = ""
    exact: complex | None = field(default=None, repr=False, compare=False)

    @classmethod
    def parse(cls, text: str) -> Drive:
        """``NAME=AMPLITUDE[@PHASE_DEG]`` (``NAME`` alone, or ``NAME@PHASE_DEG``: the declared
        amplitude), e.g. ``"T_roll=50 N*m@90"``.

        Parameters
        ----------
        text : str

        Returns
        -------
        Drive
            Unresolved: the amplitude as text, its unit checked by :func:`resolve_loads`.

        Raises
        ------
        ActivemountError
            Text that is not of that form, or a phase that is not a finite number.
        """
        if not isinstance(text, str) or not text.strip():
            raise validation.fail("loads", f"expected NAME=AMPLITUDE[@PHASE_DEG], got "
                                           f"{snippet(text)}, e.g. T_roll='50 N*m@90'")
        body, at, phase = text.strip().rpartition("@") if "@" in text else (text.strip(), "", "")
        name, eq, amp = body.partition("=")
        name = name.strip()
        if not name or (eq and not amp.strip()) or (at and not phase.strip()):
            raise validation.fail("loads", f"expected NAME=AMPLITUDE[@PHASE_DEG], got "
                                           f"{snippet(text)}, e.g. T_roll='50 N*m@90'")
        ph = None
        if at:
            try:
                ph = float(phase)
            except ValueError:
                raise validation.fail("loads", f"{name}: phase {snippet(phase.strip())} is not a "
                                               f"number of degrees; write e.g. "
                                               f"{name}=10@90") from None
            validation.finite(ph, f"loads[{name!r}]", "deg")
        return cls(name, amp.strip() if eq else None, ph)

    @property
    def phasor(self) -> complex:
        """``amplitude e^{i phase}`` in the input's unit (a resolved drive)."""
        if self.exact is not None:
            return self.exact
        return complex(self.amplitude) * cmath.exp(1j * math.radians(self.phase_deg or 0.0))

    def text(self) -> str:
        """``"T_roll = 50 N·m at 90°"`` (the phase only when not 0)."""
        ph = f" at {self.phase_deg:g}°" if self.phase_deg else ""
        return f"{self.input} = {self.amplitude:g} {unit_text(self.unit)}{ph}"

    def to_dict(self) -> dict:
        """``{"input", "amplitude", "unit", "phase_deg"}`` (the unit as in JSON: ``N*m``)."""
        return {"input": self.input, "amplitude": float(self.amplitude), "unit": self.unit,
                "phase_deg": float(self.phase_deg or 0.0)}


@dataclass(frozen=True)
class Loads:
    """The driven excitations of a run, each at its amplitude and phase (every other input
    zero).  Build it with :meth:`parse` or from :class:`Drive` s, check it against a model
    with :func:`resolve_loads`.

    Parameters
    ----------
    drives : tuple of Drive
        At most one per input.
    default : bool
        Whether these are the topology's default loads (its first excitation), not chosen
        by the caller (set by :func:`resolve_loads`).
    """

    drives: tuple = ()
    default: bool = False

    def __post_init__(self):
        drives = tuple(Drive.parse(d) if isinstance(d, str) else d for d in self.drives)
        for d in drives:
            if not isinstance(d, Drive):
                raise validation.fail("loads", f"expected Drive or 'NAME=AMPLITUDE[@PHASE_DEG]' "
                                               f"entries, got {snippet(d)}")
        names = [d.input for d in drives]
        for n in names:
            if names.count(n) > 1:
                raise validation.fail("loads", f"{n} is driven twice; give each excitation "
                                               f"once")
        object.__setattr__(self, "drives", drives)

    @classmethod
    def parse(cls, texts) -> Loads:
        """Loads from ``NAME=AMPLITUDE[@PHASE_DEG]`` texts (:meth:`Drive.parse`).

        Parameters
        ----------
        texts : str or sequence of str

        Returns
        -------
        Loads
        """
        if isinstance(texts, str):
            texts = [texts]
        return cls(tuple(Drive.parse(t) for t in texts))

    @property
    def inputs(self) -> tuple:
        """The driven inputs, in order."""
        return tuple(d.input for d in self.drives)

    def __iter__(self):
        return iter(self.drives)

    def __len__(self) -> int:
        return len(self.drives)

    def vector(self, model) -> np.ndarray:
        """The input vector (NINPUT,) complex: each drive's phasor, every other input 0.

        Parameters
        ----------
        model : Model
            The model the loads were resolved against.

        Returns
        -------
        ndarray (NINPUT,) complex
        """
        names = model.kernels.INPUT_NAMES
        u = np.zeros(len(names), dtype=np.complex128)
        for d in self.drives:
            u[names.index(d.input)] = d.phasor
        return u

    def scaled(self, gain: complex) -> Loads:
        """The same loads times a complex ``gain`` (amplitudes and phases of every drive).

        Parameters
        ----------
        gain : complex

        Returns
        -------
        Loads
        """
        out = []
        for d in self.drives:
            z = d.phasor * complex(gain)
            out.append(replace(d, amplitude=abs(z), phase_deg=_phase(z), exact=z))
        return Loads(tuple(out), self.default)

    def text(self) -> str:
        """``"F_2nd = 10 N, T_roll = 50 N·m at 90°"``; ``"nothing"`` without drives."""
        return ", ".join(d.text() for d in self.drives) or "nothing"

    def to_dict(self) -> list:
        """One ``{"input", "amplitude", "unit", "phase_deg"}`` per drive (JSON)."""
        return [d.to_dict() for d in self.drives]


def _phase(z: complex) -> float:
    return math.degrees(cmath.phase(z)) if z != 0 else 0.0


def excitations(model) -> tuple:
    """The inputs of kind ``"excitation"``, in order.

    Parameters
    ----------
    model : Model

    Returns
    -------
    tuple of str
    """
    k = model.kernels
    return tuple(n for n, kind in zip(k.INPUT_NAMES, k.INPUT_KINDS, strict=True)
                 if kind == "excitation")


def declared_drive(model, name: str) -> Drive:
    """The drive an excitation declares: its amplitude (1 unit where none) and phase.

    Parameters
    ----------
    model : Model
    name : str
        An excitation.

    Returns
    -------
    Drive
        Resolved (amplitude in SI, unit set).
    """
    k = model.kernels
    i = k.INPUT_NAMES.index(name)
    return Drive(name, _declared(k, "INPUT_AMPLITUDES", i, 1.0),
                 _declared(k, "INPUT_PHASES_DEG", i, 0.0), input_units(k)[name])


def resolve_loads(model, loads=None, force=None) -> Loads:
    """The loads of a run on ``model`` (see the module docstring: the one rule).

    Parameters
    ----------
    model : Model
    loads : Loads, sequence of Drive or str, or None
        The driven excitations (None: the default).
    force : float or complex, optional
        The amplitude of the default input (the first excitation) instead of its declared
        one; not with ``loads``.

    Returns
    -------
    Loads
        Every drive with its amplitude in SI and its unit.

    Raises
    ------
    ActivemountError
        Both ``loads`` and ``force``; a name that is no excitation (the closest suggested,
        an actuator named as such); an amplitude that is not a value of the input's
        quantity (``"50 N"`` for a moment); a drive without amplitude for an excitation that
        declares none; a non-finite ``force``.
    """
    first = excitations(model)[0]
    if loads is None:
        d = declared_drive(model, first)
        if force is not None:
            f = complex(validation.number(force, "force") if not isinstance(force, complex)
                        else force)
            if not (math.isfinite(f.real) and math.isfinite(f.imag)):
                raise validation.fail("force", f"must be finite, got {force!r}; give the "
                                               f"amplitude of {first} in {unit_text(d.unit)}")
            d = replace(d, amplitude=abs(f) if f.imag else f.real,
                        phase_deg=_phase(f) if f.imag else 0.0, exact=f if f.imag else None)
        return Loads((d,), default=True)
    if force is not None:
        raise validation.fail("force", f"is the amplitude of the default input {first}; with "
                                       f"`loads` give every amplitude there, not `force`")
    if isinstance(loads, Loads) and loads.default:
        return loads
    if isinstance(loads, str):
        loads = Loads.parse(loads)
    elif not isinstance(loads, Loads):
        loads = Loads(tuple(loads))
    return Loads(tuple(_resolve(model, d) for d in loads.drives))


def _resolve(model, d: Drive) -> Drive:
    k = model.kernels
    exc = excitations(model)
    if d.input not in exc:
        if d.input in k.INPUT_NAMES:
            raise validation.fail("loads", f"{d.input} is an actuator; drive the excitations "
                                           f"({', '.join(exc)}) and let the control set the "
                                           f"actuators")
        raise validation.fail("loads", f"{d.input!r} is not an excitation of {model.topology}"
                                       f"{suggest(d.input, exc)}; excitations: {', '.join(exc)}")
    declared = declared_drive(model, d.input)
    i = k.INPUT_NAMES.index(d.input)
    quantity = input_quantities(k)[i]
    unit = declared.unit
    if d.amplitude is None:
        if math.isnan(float(getattr(k, "INPUT_AMPLITUDES", (math.nan,) * (i + 1))[i])):
            raise validation.fail("loads", f"{model.topology} declares no amplitude for "
                                           f"{d.input}; give {d.input}=AMPLITUDE (in "
                                           f"{unit_text(unit)})")
        amp = declared.amplitude
    else:
        amp = to_si(d.amplitude, quantity, f"loads[{d.input!r}]")
    phase = declared.phase_deg if d.phase_deg is None else float(d.phase_deg)
    validation.finite(amp, f"loads[{d.input!r}]", unit)
    return Drive(d.input, float(amp), phase, unit)


def constant_inputs(model, drives) -> dict:
    """Constant (static) input values from ``NAME=VALUE`` drives: the one parser of loads
    (:meth:`Drive.parse`) with the static rules — a signed value in the input's quantity
    (N for a force, N m for a moment; ``"150 N*m"``, ``"-2 kN"``), any input (an excitation
    or an actuator's constant force), no phase.

    Parameters
    ----------
    model : Model
    drives : Loads, sequence of Drive or str, or dict
        ``NAME=VALUE`` texts, drives, or a mapping input -> value (SI or with units).

    Returns
    -------
    dict
        Input name -> value in its SI unit, in the order given.

    Raises
    ------
    ActivemountError
        Not ``NAME=VALUE``, a name that is no input (the closest suggested), a phase, or a
        value that is not a finite value of the input's quantity (``"3 m"``; ``"50 N"`` for
        a moment).
    """
    k = model.kernels
    if isinstance(drives, dict):
        drives = [Drive(str(n), v) for n, v in drives.items()]
    elif isinstance(drives, str):
        drives = [drives]
    parsed = Loads(tuple(drives)).drives
    quantities = input_quantities(k)
    values = {}
    for d in parsed:
        if d.input not in k.INPUT_NAMES:
            raise validation.fail("drives", f"unknown input {d.input!r}"
                                            f"{suggest(d.input, k.INPUT_NAMES)}; inputs: "
                                            f"{', '.join(k.INPUT_NAMES)}")
        if d.amplitude is None:
            raise validation.fail("drives", f"expected NAME=VALUE, got {d.input!r} without a "
                                            f"value; e.g. {d.input}=150")
        if d.phase_deg is not None:
            raise validation.fail("drives", f"{d.input}: a constant load has no phase; give a "
                                            f"signed value, e.g. {d.input}=-150")
        q = quantities[k.INPUT_NAMES.index(d.input)]
        amp = d.amplitude
        if isinstance(amp, str):
            try:
                amp = float(amp)
            except ValueError:
                pass
        value = to_si(amp, q, f"drives[{d.input!r}]")
        validation.finite(value, f"drives[{d.input!r}]", QUANTITY_UNITS.get(q, ""))
        values[d.input] = float(value)
    return values


def run_frequency(model, freq_hz=None, loads: Loads | None = None) -> float:
    """The frequency [Hz] of a harmonic run: ``freq_hz`` when given, else the one the
    topology declares for the first driven excitation that declares one.

    Parameters
    ----------
    model : Model
    freq_hz : float or None
        The frequency asked for.
    loads : Loads or None
        The run's loads (default :func:`resolve_loads` ``(model)``).

    Returns
    -------
    float

    Raises
    ------
    ActivemountError
        No ``freq_hz`` and no declared frequency (the message says how to give one), or a
        frequency that is not finite and > 0.
    """
    if freq_hz is not None:
        return validation.positive(freq_hz, "freq_hz", "Hz")
    f = declared_frequency(model, loads)
    if f is None:
        loads = loads if loads is not None else resolve_loads(model)
        raise validation.fail("freq_hz", f"{model.topology} declares no frequency for "
                                         f"{', '.join(loads.inputs) or 'its excitations'}; "
                                         f"give `freq_hz` (or declare frequency = \"... Hz\" "
                                         f"on the excitation in the topology file)")
    return f


def declared_frequency(model, loads: Loads | None = None) -> float | None:
    """The frequency [Hz] the topology declares for the first driven excitation that
    declares one (None: none does).

    Parameters
    ----------
    model : Model
    loads : Loads or None
        Default: the topology's default loads.

    Returns
    -------
    float or None
    """
    k = model.kernels
    names = (loads if loads is not None else resolve_loads(model)).inputs
    for n in names:
        f = _declared(k, "INPUT_FREQUENCIES_HZ", k.INPUT_NAMES.index(n), None)
        if f is not None:
            return f
    return None


def check_loads_type(loads) -> None:
    """Refuse a ``loads`` argument of the wrong type early (a one-line error).

    Parameters
    ----------
    loads : object
    """
    if loads is not None and not isinstance(loads, Loads | str | tuple | list):
        raise ActivemountError(f"loads: expected Loads or a list of 'NAME=AMPLITUDE"
                               f"[@PHASE_DEG]', got {type(loads).__name__}")
