"""Results of a model in the frequency domain: steady-state responses and modes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ActivemountError
from ..plotting.frequency import frequency_response_plot, transmissibility_plot
from ..plotting.modes import mode_shapes_plot
from ..topologies import output_labels, transmissibility_pairs
from ..units import db20
from ..validation import choice, suggest
from ..views import json_float, pandas, phase_deg, strings, xarray
from .loads import Loads
from .outputs import DB_REFERENCES, KIND_UNITS


def rms_of_harmonics(y0, y1, y2) -> np.ndarray:
    """``sqrt(y0^2 + |y1|^2/2 + |y2|^2/2)``, also where the squares would under- or overflow
    (amplitudes below 1e-154 m or above 1e154 m): those entries are scaled by their largest
    term first, so the RMS of a finite response is finite and never a spurious 0.

    Parameters
    ----------
    y0 : array_like
        Mean [m].
    y1 : array_like complex
        Fundamental phasor [m].
    y2 : array_like complex
        Second-harmonic phasor [m].

    Returns
    -------
    ndarray
        Steady-state RMS [m], the broadcast shape of the three.
    """
    a0, a1, a2 = np.abs(y0), np.abs(y1), np.abs(y2)
    with np.errstate(over="ignore", under="ignore"):
        out = np.sqrt(a0**2 + 0.5 * a1**2 + 0.5 * a2**2)
    top = np.maximum(np.maximum(a0, a1), a2)
    redo = (top > 0) & ((out == 0) | ~np.isfinite(out) | (out < 1e-150) | (out > 1e150))
    if np.any(redo):
        s = np.where(redo, top, 1.0)
        scaled = s * np.sqrt((a0 / s) ** 2 + 0.5 * (a1 / s) ** 2 + 0.5 * (a2 / s) ** 2)
        out = np.where(redo, scaled, out)
    return out


@dataclass
class FrequencyResponse:
    """Steady-state response of the named positions to harmonic inputs.

    Every output is ``y(t) = y0 + Re(y1 e^{i omega t}) + Re(y2 e^{2 i omega t})``: linear
    positions have only the fundamental ``y1``; quadratic ones (the horizontal trends, Eq. 15
    and 17) also have a mean ``y0`` and a second harmonic ``y2``.

    Attributes
    ----------
    topology : str
        Model topology.
    omega : ndarray (NW,)
        Frequencies [rad/s].
    outputs : tuple of str
        Position names.
    y1, y2 : ndarray (NW, NOUT) complex
        Fundamental and second-harmonic phasors [m], phase relative to the excitation.
    y0 : ndarray (NW, NOUT)
        Mean [m].
    inputs : dict
        Input name -> complex amplitude (its unit in ``input_units``).
    quadratic : tuple of bool
        Whether each output is quadratic in the DOFs.
    freq_hz : ndarray (NW,) or None
        The frequencies [Hz] as requested (None when given as ``omega``): the JSON and
        xarray coordinates show them exactly, not ``omega / 2 pi``.
    force : complex, float or None
        The ``force`` argument as given (the default input's amplitude), or None.
    derivation_hash : str
        The generated kernels' derivation hash.
    topology_file : dict
        For a topology file, its path and content sha256 (``topology_file``,
        ``topology_sha256``; :attr:`activemount.Model.topology_file`); else empty.
    loads : Loads or None
        The driven excitations (:mod:`activemount.model.loads`).
    input_units : dict
        Input name -> its SI unit (``N``, ``N*m``).
    kinds : tuple of str
        Kind of every output (displacement, velocity, acceleration, force, deflection); empty
        for all displacements.
    """

    topology: str
    omega: np.ndarray
    outputs: tuple
    y1: np.ndarray
    y0: np.ndarray
    y2: np.ndarray
    inputs: dict
    quadratic: tuple
    #: the frequencies [Hz] as requested (None when given as omega): the JSON and xarray
    #: coordinates show them exactly, not omega / 2 pi
    freq_hz: np.ndarray | None = field(default=None, repr=False)
    #: the default input's amplitude as given (``force``), None when not given
    force: complex | float | None = None
    derivation_hash: str = field(default="", repr=False)
    topology_file: dict = field(default_factory=dict, repr=False)
    #: the driven excitations
    loads: Loads | None = None
    #: input name -> SI unit
    input_units: dict = field(default_factory=dict, repr=False)
    #: kind of every output (displacement, velocity, acceleration, force, deflection); empty:
    #: all displacements
    kinds: tuple = ()

    @property
    def _views_source(self) -> str:
        """Where :meth:`plot` reads labels and pairs: the topology file's path, else the
        name."""
        return self.topology_file.get("topology_file") or self.topology

    @property
    def freq(self) -> np.ndarray:
        """Frequencies [Hz]."""
        return self.omega / (2 * np.pi)

    @property
    def output_kinds(self) -> tuple:
        """Kind of every output (``displacement`` when the topology gives none)."""
        return tuple(self.kinds) or ("displacement",) * len(self.outputs)

    @property
    def output_units(self) -> tuple:
        """SI unit of every output (m, m/s, m/s^2, N)."""
        return tuple(KIND_UNITS[k] for k in self.output_kinds)

    @property
    def rms(self) -> np.ndarray:
        """Steady-state RMS [m] per frequency and output: sqrt(y0^2 + |y1|^2/2 + |y2|^2/2)."""
        return rms_of_harmonics(self.y0, self.y1, self.y2)

    def __getitem__(self, name: str) -> np.ndarray:
        """Fundamental phasor [m] of one output over frequency."""
        return self.y1[:, self._index(name)]

    def _index(self, name: str) -> int:
        try:
            return self.outputs.index(name)
        except ValueError:
            raise ActivemountError(f"position {name!r} unknown{suggest(name, self.outputs)}; "
                                   f"positions: {', '.join(self.outputs)}") from None

    # --- views ----------------------------------------------------------------------------
    def _hz(self) -> np.ndarray:
        return self.freq_hz if self.freq_hz is not None else self.freq

    def _entry(self, i: int, j: int, rms: np.ndarray) -> dict:
        y1 = complex(self.y1[i, j])
        kind = self.output_kinds[j]
        if kind != "displacement":  # the keys of a displacement name their unit (m, um)
            ref, ref_label = DB_REFERENCES[kind]
            r = float(rms[i, j])
            return {"kind": kind, "unit": KIND_UNITS[kind], "amplitude": abs(y1),
                    "phase_deg": phase_deg(y1), "rms": r,
                    "rms_db": float(db20(r / ref)) if r > 0 else None,
                    "db_re": ref_label}
        entry = {"amplitude_m": abs(y1), "phase_deg": phase_deg(y1),
                 "rms_um": float(rms[i, j]) * 1e6}
        if self.quadratic[j]:
            y2 = complex(self.y2[i, j])
            entry.update({"quadratic": True, "mean_m": float(self.y0[i, j]),
                          "amplitude_2f_m": abs(y2), "phase_2f_deg": phase_deg(y2)})
        return entry

    def to_dict(self) -> dict:
        """The JSON document of ``activemount response``.

        Per position: amplitude [m] and phase [deg] of the fundamental (relative to the
        excitation) and the steady-state RMS [µm]; quadratic positions add their mean [m]
        and second harmonic (amplitude [m], phase [deg]).  An output of another kind
        (velocity, acceleration, force, deflection) gives ``kind``, ``unit``, ``amplitude``
        and ``rms`` in that unit, ``rms_db`` and its reference ``db_re``
        (:data:`activemount.model.outputs.DB_REFERENCES`).  With one frequency every value is
        a number; with several, each becomes a list over frequency.
        """
        f = self._hz()
        rms = self.rms
        positions = {}
        for j, name in enumerate(self.outputs):
            rows = [self._entry(i, j, rms) for i in range(f.size)]
            positions[name] = rows[0] if f.size == 1 else {k: [r[k] for r in rows]
                                                           for k in rows[0]}
        doc = {"topology": self.topology, **self.topology_file,
               "freq_hz": float(f[0]) if f.size == 1 else [float(v) for v in f],
               "force_n": self.force_n(), "derivation_hash": self.derivation_hash}
        if self.loads is not None:
            doc["loads"] = self.loads.to_dict()
        doc["positions"] = positions
        return doc

    def force_n(self):
        """The amplitude [N] of the default input when it alone is driven and is a force (the
        ``force_n`` of the JSON; a complex value as ``{"re", "im"}``), else None."""
        force = self.force
        if self.loads is not None:
            if not self.loads.default or self.loads.drives[0].unit != "N":
                return None
            if force is None:
                return float(self.loads.drives[0].amplitude)
        if isinstance(force, complex | np.complexfloating):
            return float(force.real) if force.imag == 0 else {"re": float(force.real),
                                                              "im": float(force.imag)}
        return None if force is None else float(force)

    def to_xarray(self):
        """An ``xarray.Dataset`` with dims ``freq_hz`` x ``output``.

        Variables ``y1``, ``y2`` (complex phasors), ``y0`` (mean) and ``rms``, all [m];
        coordinates ``freq_hz`` [Hz], ``omega`` [rad/s] and ``quadratic`` per output; the
        input amplitudes [N] over dim ``input``.
        """
        xr = xarray()
        dims = ("freq_hz", "output")
        units = set(self.output_units)
        m = {"units": units.pop() if len(units) == 1 else "see the unit coordinate"}
        return xr.Dataset(
            {"y1": (dims, self.y1, {**m, "long_name": "fundamental phasor, phase relative "
                                                      "to the excitation"}),
             "y0": (dims, self.y0, {**m, "long_name": "mean"}),
             "y2": (dims, self.y2, {**m, "long_name": "second-harmonic phasor"}),
             "rms": (dims, self.rms, {**m, "long_name": "steady-state RMS"}),
             "input_amplitude": ("input", np.array(list(self.inputs.values()), complex),
                                 {"long_name": "complex input amplitude, in input_unit"})},
            coords={"freq_hz": ("freq_hz", np.asarray(self._hz(), float), {"units": "Hz"}),
                    "omega": ("freq_hz", self.omega, {"units": "rad/s"}),
                    "output": ("output", strings(self.outputs)),
                    "quadratic": ("output", np.array(self.quadratic, dtype=bool)),
                    "unit": ("output", strings(self.output_units)),
                    "kind": ("output", strings(self.output_kinds)),
                    "input": ("input", strings(self.inputs)),
                    "input_unit": ("input", strings(self.input_units.get(n, "N")
                                                    for n in self.inputs))},
            attrs={"topology": self.topology, **self.topology_file,
                   "derivation_hash": self.derivation_hash})

    def to_pandas(self):
        """A ``pandas.DataFrame`` indexed by (freq_hz, output): y1, y0, y2, rms [m]."""
        pandas()
        return self.to_xarray()[["y1", "y0", "y2", "rms"]].to_dataframe()

    def plot(self, ax=None, kind: str = "frf", **kw):
        """``kind="frf"``: receptance magnitude and phase with the topology's position labels
        (:func:`activemount.plotting.frequency.frequency_response_plot`);
        ``"transmissibility"``: source -> receiver ratios, by default of the pairs the
        topology declares (:func:`activemount.plotting.frequency.transmissibility_plot`).

        Parameters
        ----------
        ax : Axes or array of Axes, optional
            Where to draw (default: a new figure).
        kind : {"frf", "transmissibility"}
        **kw
            Options of the plot function (``labels`` defaults to the topology's position
            labels, ``pairs`` to its declared pairs).

        Returns
        -------
        PlotResult

        Raises
        ------
        ActivemountError
            An unknown ``kind``, or a transmissibility without ``pairs`` for a topology that
            declares none.
        """
        if choice(kind, "kind", ("frf", "transmissibility")) == "frf":
            kw.setdefault("labels", output_labels(self._views_source))
            return frequency_response_plot(self, ax=ax, **kw)
        kw["pairs"] = kw.get("pairs") or transmissibility_pairs(self._views_source)
        if not kw["pairs"]:
            raise ActivemountError(f"pairs: topology {self.topology} has no default source -> "
                                   f"receiver pairs; give (source, receiver) positions")
        return transmissibility_plot(self, ax=ax, **kw)


@dataclass
class Mode:
    """One undamped mode.

    Attributes
    ----------
    freq_hz : float
        Undamped natural frequency [Hz] (0 for a zero-stiffness mode).
    damping_ratio : float
        Modal damping estimate phi^T C phi / (2 omega phi^T M phi) (exact for proportional
        damping; nan for a zero-stiffness mode).
    shape : ndarray
        Mode shape over the DOFs, largest entry +1.
    zero_stiffness : bool
        Eigenvalue of (K, M) below 1e-9 of the largest: the structure can move with no
        restoring force, so a time simulation from rest drifts.
    damped_freq_hz, pole_damping_ratio : float
        From the damped eigenproblem: |Im lambda| / 2 pi and -Re lambda / |lambda| of the
        pole paired with this mode (:func:`activemount.rigid_body.damped_modes`; nan for a
        zero pole).
    kinetic_energy_fraction : ndarray
        Share of the modal kinetic energy per DOF (sums to 1; the decoupling table).
    """

    freq_hz: float
    damping_ratio: float
    shape: np.ndarray
    zero_stiffness: bool
    damped_freq_hz: float = float("nan")
    pole_damping_ratio: float = float("nan")
    kinetic_energy_fraction: np.ndarray | None = field(default=None, repr=False)


@dataclass
class ModalResult:
    """Modes of a model, sorted by frequency, plus the exact damped poles.

    Attributes
    ----------
    dofs : tuple of str
        DOF names, the order of every mode shape.
    modes : list of Mode
        Sorted by undamped natural frequency.
    poles : ndarray complex
        Eigenvalues [rad/s] of the first-order system ``[q, q_dot]``, sorted by magnitude.
    remedies : list of str
        Zero-valued stiffness parameters whose non-zero value removes the zero-stiffness
        mode(s) (empty without one).
    """

    dofs: tuple
    modes: list
    poles: np.ndarray = field(repr=False)
    remedies: list = field(default_factory=list)

    @property
    def freq_hz(self) -> np.ndarray:
        """Undamped natural frequency [Hz] per mode."""
        return np.array([m.freq_hz for m in self.modes])

    @property
    def damping_ratio(self) -> np.ndarray:
        """Modal damping estimate per mode (nan for a zero-stiffness mode)."""
        return np.array([m.damping_ratio for m in self.modes])

    @property
    def zero_stiffness(self) -> list:
        """The zero-stiffness modes (:class:`Mode`)."""
        return [m for m in self.modes if m.zero_stiffness]

    def to_dict(self) -> dict:
        """The modes of ``activemount info --json``: per mode frequency [Hz], damping ratio
        (None for a zero-stiffness mode), the flag and the shape per DOF; and the stiffness
        parameters whose non-zero value removes a zero-stiffness mode."""
        return {"modes": [{"freq_hz": m.freq_hz, "damping_ratio": json_float(m.damping_ratio),
                           "zero_stiffness": m.zero_stiffness,
                           "shape": dict(zip(self.dofs, map(float, m.shape), strict=True)),
                           "damped_freq_hz": json_float(m.damped_freq_hz),
                           "pole_damping_ratio": json_float(m.pole_damping_ratio),
                           "kinetic_energy_fraction": dict(zip(
                               self.dofs, map(float, m.kinetic_energy_fraction), strict=True))}
                          for m in self.modes],
                "zero_stiffness_remedies": self.remedies}

    def to_xarray(self):
        """An ``xarray.Dataset``: ``freq_hz``, ``damping_ratio``, ``zero_stiffness`` over dim
        ``mode`` (1, 2, ...), ``shape`` over ``mode`` x ``dof``, damped ``poles`` [rad/s]."""
        xr = xarray()
        return xr.Dataset(
            {"freq_hz": ("mode", self.freq_hz, {"units": "Hz",
                                                "long_name": "undamped natural frequency"}),
             "damping_ratio": ("mode", self.damping_ratio, {"units": "1"}),
             "zero_stiffness": ("mode", np.array([m.zero_stiffness for m in self.modes])),
             "shape": (("mode", "dof"), np.array([m.shape for m in self.modes], float),
                       {"units": "1", "long_name": "mode shape, largest entry +1"}),
             "poles": ("pole", np.asarray(self.poles, complex),
                       {"units": "rad/s", "long_name": "damped poles"})},
            coords={"mode": ("mode", np.arange(1, len(self.modes) + 1)),
                    "dof": ("dof", strings(self.dofs))},
            attrs={"zero_stiffness_remedies": ", ".join(self.remedies)})

    def plot(self, ax=None, **kw):
        """Mode shapes (:func:`activemount.plotting.modes.mode_shapes_plot`).

        Parameters
        ----------
        ax : Axes, optional
            Where to draw (default: a new figure).
        **kw
            Options of :func:`~activemount.plotting.modes.mode_shapes_plot`.

        Returns
        -------
        PlotResult
        """
        return mode_shapes_plot(self, ax=ax, **kw)
