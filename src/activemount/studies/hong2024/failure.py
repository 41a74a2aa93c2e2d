"""Beyond the paper (issue 3): healthy against damaged vertical actuator, by least squares.

The paper's premise is a failed vertical actuator.  The ``both-active`` topology keeps it
working (``f_ac2`` across mount 1); both scenarios minimise the same objective
(:func:`activemount.control.least_squares.least_squares_control`) and differ only in the
authority of the vertical actuator (0 = off, the paper's damaged case).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...control.least_squares import AUTHORITY_NOTE, LSControlResult, least_squares_control
from ...errors import ActivemountError
from ...model.core import Model
from ...units import change_db, format_change
from ...validation import fraction
from ...views import json_float
from . import HEALTHY_TOPOLOGY, VERTICAL_ACTUATOR
from .cases import CASES

#: Default objective of the failure analysis: the four targets of the paper's Cases 1-4.
DEFAULT_POSITIONS = tuple(CASES.values())


# --- results -----------------------------------------------------------------------------------
@dataclass
class FailureReport:
    """Healthy (both actuators) against damaged (vertical actuator weakened) control.

    Both scenarios use the ``both-active`` model, the same excitation and the same objective
    (positions, weights, force limit); only the vertical actuator's authority differs.

    Attributes
    ----------
    freq_hz, excitation_n : float
        Frequency [Hz] and excitation amplitude W [N].
    authority_vertical : float
        Authority of ``f_ac2`` in the damaged scenario (0 = off, the paper's case).
    healthy, damaged : LSControlResult
        The two optimisations.
    """

    freq_hz: float
    excitation_n: float
    authority_vertical: float
    healthy: LSControlResult
    damaged: LSControlResult

    @property
    def outputs(self) -> tuple:
        return self.healthy.outputs

    @property
    def rms_uncontrolled(self) -> np.ndarray:
        """RMS [m] per position without control."""
        return self.healthy.rms_before

    def to_table(self) -> list[dict]:
        """One row per position: RMS [um] uncontrolled / healthy / damaged and the changes in
        % and dB (20 log10(after / before); None for a perfect zero)."""
        h, d = self.healthy, self.damaged
        ch_h, ch_d = h.change_pct, d.change_pct
        db_h, db_d = (change_db(h.rms_before, r.rms_after) for r in (h, d))
        return [{"position": p, "in_objective": p in h.positions,
                 "rms_uncontrolled_um": 1e6 * float(h.rms_before[i]),
                 "rms_healthy_um": 1e6 * float(h.rms_after[i]),
                 "rms_damaged_um": 1e6 * float(d.rms_after[i]),
                 "change_healthy_pct": json_float(ch_h[i]),
                 "change_damaged_pct": json_float(ch_d[i]),
                 "change_healthy_db": json_float(float(db_h[i])),
                 "change_damaged_db": json_float(float(db_d[i]))}
                for i, p in enumerate(self.outputs)]

    def force_table(self) -> list[dict]:
        """One row per scenario and actuator: the force it needs (commanded and delivered)."""
        rows = []
        for name, res in (("healthy", self.healthy), ("damaged", self.damaged)):
            for r in res.force_rows():
                rows.append({"scenario": name, **r})
        return rows

    def to_markdown(self, db: bool = False) -> str:
        """Both tables and the objectives as Markdown; ``db``: each change also in dB
        (:func:`activemount.units.format_change`, as ``activemount failure`` prints it)."""
        h, d = self.healthy, self.damaged
        unit = "[%, dB]" if db else "[%]"
        lines = [f"Failure analysis, {h.topology}, {self.freq_hz:g} Hz, W = {self.excitation_n:g} N; "
                 f"objective J = sum w |y1|^2 over {', '.join(h.positions)}; damaged: "
                 f"{VERTICAL_ACTUATOR} at {100 * self.authority_vertical:g} % authority.", "",
                 f"| position | uncontrolled [um] | healthy [um] | change {unit} | damaged [um] "
                 f"| change {unit} |",
                 "|---|---|---|---|---|---|"]
        for r in self.to_table():
            mark = "" if r["in_objective"] else " (not in J)"
            b = r["rms_uncontrolled_um"]
            ch = [format_change(b, r[k], 2) if db else _pct(r[f"change_{s}_pct"])
                  for s, k in (("healthy", "rms_healthy_um"), ("damaged", "rms_damaged_um"))]
            lines.append(f"| {r['position']}{mark} | {b:.4g} | {r['rms_healthy_um']:.4g} | "
                         f"{ch[0]} | {r['rms_damaged_um']:.4g} | {ch[1]} |")
        lines += ["", "| scenario | actuator | authority | commanded [N] | phase [deg] "
                      "| delivered [N] | at limit |",
                  "|---|---|---|---|---|---|---|"]
        for r in self.force_table():
            lines.append(f"| {r['scenario']} | {r['actuator']} | {r['authority']:g} | "
                         f"{r['commanded_n']:.4g} | {r['commanded_phase_deg']:.2f} | "
                         f"{r['delivered_n']:.4g} | {'yes' if r['at_limit'] else 'no'} |")
        lines += ["", f"J uncontrolled = {h.objective_before:.4g} m^2, healthy = "
                      f"{h.objective_after:.4g} m^2 ({100 * h.objective_ratio:.3g} %), damaged = "
                      f"{d.objective_after:.4g} m^2 ({100 * d.objective_ratio:.3g} %)."]
        return "\n".join(lines) + "\n"


def _pct(v) -> str:
    """A % change cell: ``+2.62``, or ``—`` where none exists (the uncontrolled RMS is 0)."""
    return "—" if v is None else f"{v:+.2f}"


@dataclass
class AuthoritySweep:
    """Objective and forces of the damaged model as the vertical actuator's authority varies.

    Attributes
    ----------
    authorities : ndarray (N,)
        Authority of ``f_ac2`` (dimensionless, in [0, 1]).
    objective_uncontrolled, objective_healthy : float
        ``J`` [m^2] without control and with both actuators at full authority.
    objective_damaged : ndarray (N,)
        ``J`` [m^2] at each authority.
    forces : dict
        Actuator -> ndarray (N,) complex commanded force [N] at each authority.
    active_constraints : list of tuple
        Actuators at their force limit, per authority.
    """

    freq_hz: float
    excitation_n: float
    authorities: np.ndarray
    objective_uncontrolled: float
    objective_healthy: float
    objective_damaged: np.ndarray
    forces: dict
    active_constraints: list

    def to_table(self) -> list[dict]:
        """One row per authority: J [m^2], J / J_healthy, commanded |f| [N] per actuator."""
        rows = []
        for i, a in enumerate(self.authorities):
            row = {"authority": float(a), "objective_m2": float(self.objective_damaged[i]),
                   "objective_over_healthy": (float(self.objective_damaged[i])
                                              / self.objective_healthy
                                              if self.objective_healthy else math.inf)}
            for name, f in self.forces.items():
                row[f"{name}_commanded_n"] = float(abs(f[i]))
            row["at_limit"] = ",".join(self.active_constraints[i])
            rows.append(row)
        return rows


# --- scenario functions ------------------------------------------------------------------------
def failure_analysis(freq_hz: float = 400.0, force: float = 10.0,
                     positions=DEFAULT_POSITIONS, weights=None,
                     authority_vertical: float = 0.0, force_limit=None, *,
                     model: Model | None = None) -> FailureReport:
    """Healthy against damaged vertical actuator, same excitation and objective.

    Healthy: ``f_ac1`` and ``f_ac2`` at full authority.  Damaged: ``f_ac2`` at
    ``authority_vertical`` (0 = off, the paper's damaged case), ``f_ac1`` doing what it can.
    Note that without a force limit any authority > 0 reaches the healthy objective exactly
    (the optimiser commands ``1/authority`` times the healthy force); a ``force_limit`` makes
    partial authority cost performance.

    Parameters
    ----------
    freq_hz : float
        Frequency [Hz], > 0.
    force : float
        Excitation amplitude W [N], > 0.
    positions, weights, force_limit
        As :func:`activemount.control.least_squares.least_squares_control` (default
        positions: P1, P2, P4, P5_vert).
    authority_vertical : float
        Authority of ``f_ac2`` in the damaged scenario, in [0, 1].
    model : Model, optional
        A ``both-active`` model (e.g. with other parameters); default Table 1.

    Returns
    -------
    FailureReport
    """
    model = _failure_model(model)
    a = fraction(authority_vertical, "authority_vertical", AUTHORITY_NOTE)
    healthy = least_squares_control(model, freq_hz, positions, weights, force,
                                    force_limit=force_limit)
    damaged = least_squares_control(model, freq_hz, positions, weights, force,
                                    force_limit=force_limit,
                                    authority={VERTICAL_ACTUATOR: a})
    return FailureReport(healthy.freq_hz, healthy.excitation_n, a, healthy, damaged)


def authority_sweep(authorities=None, freq_hz: float = 400.0, force: float = 10.0,
                    positions=DEFAULT_POSITIONS, weights=None, force_limit=None, *,
                    model: Model | None = None) -> AuthoritySweep:
    """Damaged-model objective over a grid of vertical-actuator authorities.

    Parameters
    ----------
    authorities : array_like, optional
        Authorities of ``f_ac2`` in [0, 1]; default 21 values 0, 0.05, ..., 1.
    freq_hz, force, positions, weights, force_limit, model
        As :func:`failure_analysis`.

    Returns
    -------
    AuthoritySweep
    """
    model = _failure_model(model)
    grid = np.linspace(0.0, 1.0, 21) if authorities is None else np.atleast_1d(
        np.asarray(authorities, dtype=float))
    if grid.ndim != 1 or grid.size == 0:
        raise ActivemountError("authorities: give a non-empty 1-D list of values in [0, 1]")
    for v in grid:
        fraction(v, "authorities", AUTHORITY_NOTE)
    healthy = least_squares_control(model, freq_hz, positions, weights, force,
                                    force_limit=force_limit)
    jd, active = np.empty(grid.size), []
    forces = {a: np.empty(grid.size, dtype=complex) for a in healthy.actuators}
    for i, v in enumerate(grid):
        r = least_squares_control(model, freq_hz, positions, weights, force,
                                  force_limit=force_limit, authority={VERTICAL_ACTUATOR: v})
        jd[i] = r.objective_after
        active.append(r.active_constraints)
        for a in forces:
            forces[a][i] = r.forces[a]
    return AuthoritySweep(healthy.freq_hz, healthy.excitation_n, grid, healthy.objective_before,
                          healthy.objective_after, jd, forces, active)


def _failure_model(model: Model | None) -> Model:
    if model is None:
        return Model(HEALTHY_TOPOLOGY)
    if set(model.actuators) != {"f_ac1", VERTICAL_ACTUATOR}:
        has = f"only {', '.join(model.actuators)}" if model.actuators else "no actuator"
        raise ActivemountError(f"model: the failure analysis needs actuators on both mounts "
                               f"(f_ac1 and {VERTICAL_ACTUATOR}); {model.topology} has {has}; "
                               f"use the {HEALTHY_TOPOLOGY} topology")
    return model
