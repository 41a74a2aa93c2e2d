"""The paper's Cases 1-4 (Section 3.1): the actuator force of Eq. 32 that zeroes one target."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from ...control.problem import ControlSettings, control
from ...control.zeroing import FORCE_KEYS, ControlForce
from ...errors import ActivemountError
from ...model.loads import Loads, resolve_loads
from ...plotting.time import change_bars_plot, rms_bars_plot
from ...topologies import load
from ...units import change_pct
from ...validation import positive
from ...views import per_position_db, per_position_pct, per_position_um, strings, xarray
from . import TIME_DOMAIN_TOPOLOGY

#: The paper's four cases (Section 3.1), as its topology files declare them (``[[cases]]``):
#: case number -> target position, and -> description.
_DECLARED = load(TIME_DOMAIN_TOPOLOGY).CASES
CASES = {i: target for i, (target, _, _) in enumerate(_DECLARED, 1)}
CASE_LABELS = {i: label for i, (_, _, label) in enumerate(_DECLARED, 1)}

@dataclass
class CaseResult:
    """One case: control force and the RMS per position before and after control [m]."""

    case: int
    control: ControlForce
    positions: tuple
    rms_before: np.ndarray
    rms_after: np.ndarray
    #: a description of the case (e.g. "source at the vertical mount")
    label: str = ""
    #: excitation amplitude W [N]
    excitation_n: float | None = None

    @property
    def change_pct(self) -> np.ndarray:
        """(after - before) / before x 100; -100 is a perfect reduction (NaN where before
        is 0; :func:`activemount.units.change_pct`)."""
        return change_pct(self.rms_before, self.rms_after)

    @property
    def outputs(self) -> tuple:
        """Position names (the same as ``positions``)."""
        return self.positions

    def to_dict(self) -> dict:
        """One entry of ``cases`` in ``activemount cases --json``: the control force (and its
        amplitude relative to the excitation), RMS before/after [µm] and change [%] and
        [dB] (``change_db``: 20 log10(after / before), None for a perfect zero)."""
        c, names, w = self.control, self.positions, self.excitation_n
        cf = c.to_dict()
        force = {k: cf[k] for k in FORCE_KEYS}
        force["over_excitation"] = c.amplitude_n / abs(w) if w else None
        return {"case": self.case, "target": c.target, "label": self.label,
                "actuator": c.actuator, "control_force": force,
                "rms_before_um": per_position_um(names, self.rms_before),
                "rms_after_um": per_position_um(names, self.rms_after),
                "change_pct": per_position_pct(names, self.change_pct),
                "change_db": per_position_db(names, self.rms_before, self.rms_after)}

    def plot(self, ax=None, **kw):
        """RMS before/after per position (:func:`activemount.plotting.time.rms_bars_plot`)."""
        kw.setdefault("title", f"Case {self.case}: zero {self.control.target} with "
                               f"{self.control.actuator}")
        return rms_bars_plot(self, ax=ax, **kw)


@dataclass
class CaseResults:
    """The cases of :func:`run_cases` at one frequency (a sequence of :class:`CaseResult`)."""

    topology: str
    freq_hz: float
    force_n: float
    cases: list
    derivation_hash: str = field(default="", repr=False)

    def __iter__(self) -> Iterator[CaseResult]:
        return iter(self.cases)

    def __len__(self) -> int:
        return len(self.cases)

    def __getitem__(self, i):
        return self.cases[i]

    @property
    def outputs(self) -> tuple:
        return self.cases[0].positions if self.cases else ()

    def to_dict(self) -> dict:
        """The JSON document of ``activemount cases``."""
        return {"topology": self.topology, "freq_hz": self.freq_hz, "force_n": self.force_n,
                "derivation_hash": self.derivation_hash,
                "cases": [r.to_dict() for r in self.cases]}

    def to_xarray(self):
        """An ``xarray.Dataset`` over dims ``case`` x ``output``: ``rms_before`` (output) and
        ``rms_after`` [m], ``change_pct`` [%]; per case the target, actuator and the complex
        control force ``force`` [N]."""
        xr = xarray()
        dims = ("case", "output")
        return xr.Dataset(
            {"rms_before": ("output", self.cases[0].rms_before, {"units": "m"}),
             "rms_after": (dims, np.array([r.rms_after for r in self.cases]), {"units": "m"}),
             "change_pct": (dims, np.array([r.change_pct for r in self.cases]),
                            {"units": "%"}),
             "force": ("case", np.array([r.control.force for r in self.cases], complex),
                       {"units": "N", "long_name": "complex control force amplitude"}),
             "target": ("case", strings(r.control.target for r in self.cases)),
             "actuator": ("case", strings(r.control.actuator for r in self.cases))},
            coords={"case": ("case", np.array([r.case for r in self.cases])),
                    "output": ("output", strings(self.outputs))},
            attrs={"topology": self.topology, "freq_hz": self.freq_hz,
                   "force_n": self.force_n, "derivation_hash": self.derivation_hash})

    def plot(self, ax=None, **kw):
        """RMS change per position, one panel per case
        (:func:`activemount.plotting.time.change_bars_plot`)."""
        panels = {f"Case {r.case}: zero {r.control.target}": {"change": r} for r in self.cases}
        kw.setdefault("title", f"{self.topology}: RMS change after control at "
                               f"{self.freq_hz:g} Hz")
        return change_bars_plot(panels, ax=ax, **kw)


def run_cases(model, freq_hz: float = 400.0, force=10.0, actuator: str | None = None,
              cases=None) -> CaseResults:
    """The paper's Cases 1-4 (Section 3.1) at one frequency, in the frequency domain: each
    a zeroing control (:func:`activemount.control.problem.control`) of its target.

    ``force`` is the amplitude W [N] of the default input, or the run's
    :class:`~activemount.model.loads.Loads`.
    """
    freq_hz = positive(freq_hz, "freq_hz", "Hz")
    loads = force if isinstance(force, Loads) else None
    if loads is None and force == 0:
        raise ActivemountError("force: 0 N excites nothing, so every Case force is 0 N with no "
                               "phase; give a non-zero excitation amplitude")
    loads = resolve_loads(model, loads, None if loads is not None else force)
    if not any(abs(d.phasor) > 0 for d in loads):
        raise ActivemountError("force: 0 N excites nothing, so every Case force is 0 N with no "
                               "phase; give a non-zero excitation amplitude")
    amplitude = loads.drives[0].amplitude if loads.default else None
    missing = [CASES[c] for c in cases or CASES if CASES[c] not in model.outputs]
    if missing:
        raise ActivemountError(f"topology: {model.topology} has no position "
                               f"{', '.join(missing)} of the paper's Cases; for its own "
                               f"positions use the general control with `targets` of its own "
                               f"(activemount.control.problem.control, the command "
                               f"'control')")
    out = []
    for case in cases or CASES:
        r = control(model, freq_hz, ControlSettings((CASES[case],),
                                                    None if actuator is None else (actuator,),
                                                    loads=loads))
        out.append(CaseResult(case, r.detail, r.outputs, r.rms_before, r.rms_after,
                              CASE_LABELS[case], amplitude))
    return CaseResults(model.topology, freq_hz, amplitude, out, model.kernels.DERIVATION_HASH)
