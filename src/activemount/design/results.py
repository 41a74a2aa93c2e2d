"""The result of a design run: :class:`DesignResult` (``to_dict``, ``plot``,
``write_params``) and the report of each objective and constraint."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..params import KIND_UNITS, Parameters
from ..plotting.design import design_plot


@dataclass
class GoalReport:
    """One objective or constraint before and after.

    Attributes
    ----------
    spec, role, unit : str
    sense : str or None
        An objective's ``"min"``/``"max"``.
    labels : list of str
        One per value.
    values_before, values_after : ndarray
        The term's values at the initial and the returned design.
    before, after : float or None
        An objective's value (mean of the values, or sum of squared violations).
    satisfied : bool
        A constraint met at the returned design (always True for an objective).
    """

    spec: str
    role: str
    unit: str
    sense: str | None
    labels: list
    values_before: np.ndarray
    values_after: np.ndarray
    before: float | None
    after: float | None
    satisfied: bool

    def to_dict(self) -> dict:
        """JSON-ready fields (objective: before/after; constraint: values and satisfied)."""
        d = {"unit": self.unit,
             "values_before": dict(zip(self.labels, map(float, self.values_before),
                                       strict=False)),
             "values_after": dict(zip(self.labels, map(float, self.values_after),
                                      strict=False))}
        if self.role == "objective":
            return {"before": self.before, "after": self.after, "sense": self.sense, **d}
        return {**d, "satisfied": self.satisfied}


@dataclass
class DesignResult:
    """What :func:`activemount.design.optimize` found, re-checked on a rebuilt model.

    Attributes
    ----------
    topology : str
    dofs : tuple of str
    variables : list of Variable
        The varied parameters (initial values, bounds, log space or not).
    values : dict of str to float
        The returned value of each varied parameter (SI).
    params : Parameters
        Every parameter of the returned design.
    goals : list of GoalReport
        Objectives then constraints.
    modes_before, modes_after : (ndarray (NMODE,), ndarray (NMODE, NDOF))
        Natural frequencies [Hz] and kinetic-energy fractions of the initial and the returned
        design (from :meth:`Model.modes` of each).
    iterations, evaluations, starts : int
        Solver iterations (NSGA-II: generations), model evaluations, starts.
    at_bound : dict of str to str or None
        Per varied parameter: ``"lower"``, ``"upper"`` or None.
    pareto : list of dict or None
        With several objectives: the front's points (``parameters``, ``objectives``).
    warnings : list of str
        Constraints not met, parameters at a bound.
    settings : dict
        The objectives, constraints, starts, seed and method used.
    topology_file : dict
        A topology file's path and content sha256 (``topology_file``, ``topology_sha256``;
        :attr:`activemount.Model.topology_file`), else empty.
    """

    topology: str
    dofs: tuple
    variables: list
    values: dict
    params: Parameters
    goals: list
    modes_before: tuple
    modes_after: tuple
    iterations: int
    evaluations: int
    starts: int
    at_bound: dict
    pareto: list | None
    warnings: list
    settings: dict
    topology_file: dict = field(default_factory=dict)

    @property
    def satisfied(self) -> bool:
        """Every constraint met at the returned design."""
        return all(g.satisfied for g in self.goals)

    @property
    def objectives(self) -> list:
        """The objectives' reports."""
        return [g for g in self.goals if g.role == "objective"]

    @property
    def constraints(self) -> list:
        """The constraints' reports."""
        return [g for g in self.goals if g.role == "constraint"]

    def _modes(self, which) -> list:
        freq, ke = which
        return [{"freq_hz": float(f), "kinetic_energy": dict(zip(self.dofs, map(float, row),
                                                                 strict=True))}
                for f, row in zip(freq, ke, strict=True)]

    def to_dict(self) -> dict:
        """The JSON document of ``activemount design --json``.

        Returns
        -------
        dict
            ``topology`` (and ``topology_file``, ``topology_sha256`` for a file),
            ``parameters`` (per varied name: ``value``, ``initial``, ``unit``,
            ``lower``, ``upper``, ``log_space``, ``at_bound``), ``objectives`` and
            ``constraints`` (per spec; ``constraints.satisfied`` for all of them),
            ``modes`` and ``modes_before`` (``freq_hz``, ``kinetic_energy`` per DOF),
            ``iterations``, ``evaluations``, ``starts``, ``pareto`` (or None), ``warnings``.
        """
        return {"topology": self.topology, **self.topology_file,
                "parameters": {v.name: {"value": self.values[v.name], "initial": v.initial,
                                        "unit": v.unit, "lower": v.lo, "upper": v.hi,
                                        "log_space": v.log, "at_bound": self.at_bound[v.name]}
                               for v in self.variables},
                "objectives": {g.spec: g.to_dict() for g in self.objectives},
                "constraints": {**{g.spec: g.to_dict() for g in self.constraints},
                                "satisfied": self.satisfied},
                "modes": self._modes(self.modes_after),
                "modes_before": self._modes(self.modes_before),
                "iterations": self.iterations, "evaluations": self.evaluations,
                "starts": self.starts, "pareto": self.pareto, "warnings": list(self.warnings)}

    def write_params(self, path) -> Path:
        """Write every parameter of the returned design (SI) as a ``--params`` TOML file,
        atomically.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
            The file written.
        """
        path = Path(path)
        specs = ", ".join(g.spec for g in self.objectives)
        lines = [f"# activemount design: {self.topology}, varied "
                 f"{', '.join(self.values)} for {specs}; values in SI",
                 "# a parameter file for every activemount command (Parameters.with_file)"]
        for n in self.params.names:
            mark = "  (designed)" if n in self.values else ""
            lines.append(f"{n} = {float(self.params[n])!r}  # "
                         f"{KIND_UNITS[self.params.kinds[n]]}{mark}")
        path.parent.mkdir(parents=True, exist_ok=True)
        return write_text(path, "\n".join(lines) + "\n")

    def plot(self, ax=None, save=None, title: str | None = None):
        """The kinetic-energy tables before and after, the mode frequencies, and the Pareto
        front when there is one (:func:`activemount.plotting.design.design_plot`).

        Parameters
        ----------
        ax : array of Axes, optional
            Three (four with a Pareto front).
        save : str or Path, optional
        title : str, optional

        Returns
        -------
        PlotResult
        """
        return design_plot(self, ax=ax, title=title, save=save)


__all__ = ["DesignResult", "GoalReport"]
