"""Actuator limits and saturation of the adaptive and order controllers.

An actuator declares the largest |command| it takes in its topology file
(``[[actuators]] force_limit`` of an ideal actuator, ``voltage_limit`` of a piezo's command
voltage; the generated ``INPUT_LIMITS``, in the input's unit); a run may override it
(:attr:`~activemount.timedomain.settings.RunSettings.actuator_limits`, ``NAME=VALUE``).
The controller's command is clipped at the limit, exactly: the force applied to the plant
is ``sign(f) min(|f|, limit)``, never beyond.  Clipping alone lets an adaptive filter wind
up (the error it cannot cancel keeps growing its weights; the command runs away until the
divergence guard stops the run), so a saturated sample also acts on the weights by the
``saturation`` strategy (:data:`STRATEGIES`):

- ``clip``: nothing more (what the hardware does; the weights may wind up);
- ``leak``: the weights of the saturated actuator are multiplied by
  ``1 - saturation_leak`` (leakage only while saturated: a bounded equilibrium);
- ``rescale`` (the default): the weights of the saturated actuator are scaled by
  ``limit / |f|``, so the command itself equals the limit (the weight vector projected back
  onto the achievable set at the current reference).

:class:`SaturationPlan` is what the kernels take; :class:`SaturationReport` what a run
reports: the fraction of the controlled samples at the limit per actuator and the
attenuation lost against the same run without limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import validation
from ..params import to_si

#: saturation strategies, in the order of their kernel codes 0, 1, 2
STRATEGIES = ("clip", "leak", "rescale")
#: default strategy: the one that keeps the loop bounded without a tuning constant
DEFAULT_STRATEGY = "rescale"
#: default weight leakage per saturated sample of ``leak``: at 15 kHz a weight held at the
#: limit for 10 ms decays by e^-1.5
DEFAULT_LEAK = 0.01


def limit_items(limits) -> tuple:
    """Actuator limit overrides as ``((name, value), ...)``: a dict, pairs, or
    ``"NAME=VALUE"`` strings (a value a number in the input's SI unit or a string with
    units, ``"f_a=150 N"``).  Values are converted against the model by
    :func:`actuator_limits`.

    Parameters
    ----------
    limits : dict, sequence of (str, value) or of str, str, or None

    Returns
    -------
    tuple of (str, float or str)
    """
    if limits is None:
        return ()
    if isinstance(limits, str):
        limits = [x for x in limits.split(",") if x.strip()]
    items = limits.items() if isinstance(limits, dict) else limits
    out = []
    for item in items:
        if isinstance(item, str):
            name, eq, value = item.partition("=")
            if not eq or not name.strip() or not value.strip():
                raise validation.fail("actuator_limits", f"cannot read "
                                      f"{validation.snippet(item)}; give NAME=VALUE, e.g. "
                                      f"f_a=150 N")
            item = (name.strip(), value.strip())
        try:
            name, value = item
        except (TypeError, ValueError):
            raise validation.fail("actuator_limits", f"cannot read "
                                  f"{validation.snippet(item)}; give (name, value) pairs or "
                                  f"NAME=VALUE") from None
        out.append((str(name), value if isinstance(value, str) else
                    validation.number(value, "actuator_limits")))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise validation.fail("actuator_limits", "an actuator's limit is given twice; give "
                                                 "each once")
    return tuple(out)


def declared_limits(kernels) -> dict:
    """Actuator name -> the ``force_limit`` its topology file declares (SI), where it does.

    Parameters
    ----------
    kernels : module or KernelSet

    Returns
    -------
    dict
    """
    values = getattr(kernels, "INPUT_LIMITS", (math.nan,) * len(kernels.INPUT_NAMES))
    return {n: float(v) for n, v, kind in zip(kernels.INPUT_NAMES, values, kernels.INPUT_KINDS,
                                               strict=True)
            if kind == "actuator" and math.isfinite(v)}


def actuator_limits(model, actuators, overrides=()) -> np.ndarray:
    """The force limit of each of ``actuators`` [SI: N or N m], inf where none: the
    topology's ``force_limit``, replaced by ``overrides`` (:func:`limit_items`).

    Parameters
    ----------
    model : Model
    actuators : sequence of str
        The run's actuators.
    overrides : sequence of (str, value)

    Returns
    -------
    ndarray (NA,)
    """
    k = model.kernels
    limits = declared_limits(k)
    quantities = getattr(k, "INPUT_QUANTITIES", ("force",) * len(k.INPUT_NAMES))
    for name, value in limit_items(overrides):
        validation.actuator(model, name, "actuator_limits")
        v = to_si(value, quantities[k.INPUT_NAMES.index(name)], "actuator_limits")
        if not (math.isfinite(v) and v > 0):
            raise validation.fail("actuator_limits", f"{name}: must be finite and > 0, got "
                                                     f"{v:g}; give the largest |force| the "
                                                     f"actuator applies")
        limits[name] = float(v)
    return np.array([limits.get(a, math.inf) for a in actuators], dtype=float)


@dataclass(frozen=True)
class SaturationPlan:
    """The limits and strategy the kernels take.

    Attributes
    ----------
    limits : ndarray (NA,)
        Force limit per actuator [N], inf where none.
    strategy : str
        One of :data:`STRATEGIES`.
    leak : float
        Weight leakage per saturated sample (``leak``).
    units : tuple of str
        The limits' units (N, N*m), per actuator.
    """

    limits: np.ndarray
    strategy: str = DEFAULT_STRATEGY
    leak: float = DEFAULT_LEAK
    units: tuple = ()

    @property
    def active(self) -> bool:
        """Whether any actuator has a limit."""
        return bool(np.any(np.isfinite(self.limits)))

    @property
    def code(self) -> int:
        """The strategy's kernel code (its index in :data:`STRATEGIES`)."""
        return STRATEGIES.index(self.strategy)

    def unlimited(self) -> SaturationPlan:
        """The same plan without limits (the reference run of the attenuation lost)."""
        return SaturationPlan(np.full_like(self.limits, math.inf), self.strategy, self.leak,
                              self.units)

    def saturated_fraction(self, forces: np.ndarray, start: int, stop: int) -> np.ndarray:
        """Per actuator, the fraction of the samples ``start:stop`` whose applied force is at
        its limit (the kernel sets a clipped force to +-limit exactly).

        Parameters
        ----------
        forces : ndarray (NT, NA)
            The applied forces [N].
        start, stop : int
            The controlled samples.

        Returns
        -------
        ndarray (NA,)
        """
        f = np.abs(np.asarray(forces)[start:stop])
        if f.shape[0] == 0:
            return np.zeros(self.limits.shape)
        return np.mean(f >= self.limits[None, :], axis=0)


def saturation_plan(model, actuators, settings) -> SaturationPlan:
    """The :class:`SaturationPlan` of a run of ``settings``
    (:class:`~activemount.timedomain.settings.RunSettings`) on ``model``'s ``actuators``.

    Parameters
    ----------
    model : Model
    actuators : sequence of str
    settings : RunSettings

    Returns
    -------
    SaturationPlan
    """
    k = model.kernels
    units = getattr(k, "INPUT_UNITS", ("N",) * len(k.INPUT_NAMES))
    return SaturationPlan(actuator_limits(model, actuators, settings.actuator_limits),
                          settings.saturation, settings.saturation_leak,
                          tuple(units[k.INPUT_NAMES.index(a)] for a in actuators))


@dataclass(frozen=True)
class SaturationReport:
    """What a run with actuator limits reports.

    Attributes
    ----------
    actuators : tuple of str
    limits : tuple of float
        Force limit per actuator [N] (inf: none).
    strategy : str
    leak : float
    saturated_fraction : tuple of float
        Per actuator, the fraction of the controlled samples at the limit.
    attenuation_db : float or None
        The run's final attenuation [dB] (None: diverged).
    unsaturated_attenuation_db : float or None
        The same run without limits [dB] (None: it diverged).
    units : tuple of str
        The limits' units per actuator.
    """

    actuators: tuple
    limits: tuple
    strategy: str
    leak: float
    saturated_fraction: tuple
    attenuation_db: float | None
    unsaturated_attenuation_db: float | None
    units: tuple = ()

    @property
    def attenuation_lost_db(self) -> float | None:
        """The unsaturated run's attenuation minus this run's [dB] (None if either is)."""
        if self.attenuation_db is None or self.unsaturated_attenuation_db is None:
            return None
        return float(self.unsaturated_attenuation_db - self.attenuation_db)

    def to_dict(self) -> dict:
        """The JSON block ``saturation`` of a run.

        Returns
        -------
        dict
        """
        return {"strategy": self.strategy,
                "leak": self.leak if self.strategy == "leak" else None,
                "actuators": {a: {"force_limit": None if not math.isfinite(lim) else lim,
                                  "unit": unit, "saturated_fraction": float(fr)}
                              for a, lim, fr, unit in zip(self.actuators, self.limits,
                                                          self.saturated_fraction,
                                                          self._units(), strict=True)},
                "attenuation_db": self.attenuation_db,
                "unsaturated_attenuation_db": self.unsaturated_attenuation_db,
                "attenuation_lost_db": self.attenuation_lost_db}

    def _units(self) -> tuple:
        return self.units or ("N",) * len(self.actuators)

    def lines(self) -> list:
        """The lines a report prints (one per actuator, then the attenuation lost)."""
        out = [f"  saturation ({self.strategy}): " + "; ".join(
            f"{a} limit {lim:.4g} {unit}, saturated {100 * fr:.1f} % of the controlled time"
            for a, lim, fr, unit in zip(self.actuators, self.limits, self.saturated_fraction,
                                        self._units(), strict=True) if math.isfinite(lim))]
        lost = self.attenuation_lost_db
        unsat = self.unsaturated_attenuation_db
        if lost is not None:
            out.append(f"  attenuation lost to the limits: {lost:.1f} dB (unlimited "
                       f"{unsat:.1f} dB)")
        elif unsat is not None:
            out.append(f"  without the limits the run reaches {unsat:.1f} dB")
        return out


def saturation_report(plan: SaturationPlan, actuators, forces, span,
                      attenuations) -> SaturationReport:
    """The :class:`SaturationReport` of a run.

    Parameters
    ----------
    plan : SaturationPlan
    actuators : sequence of str
    forces : ndarray (NT, NA)
        The applied forces [N].
    span : (int, int)
        The controlled samples (start, stop).
    attenuations : (float or None, float or None)
        The run's and the unlimited run's final attenuation [dB].

    Returns
    -------
    SaturationReport
    """
    frac = plan.saturated_fraction(forces, *span)
    att, unsat = attenuations
    return SaturationReport(tuple(actuators), tuple(float(x) for x in plan.limits),
                            plan.strategy, plan.leak, tuple(float(x) for x in frac),
                            None if att is None else float(att),
                            None if unsat is None else float(unsat), tuple(plan.units))


def error_attenuation_db(before: np.ndarray, after: np.ndarray, rows, start: int,
                         stop: int) -> float | None:
    """20 log10 of the RMS over the error sensors ``rows`` (all together) without over with
    control, over the samples ``start:stop``, capped at 300 dB; None when the controlled run
    is not finite there (it diverged).

    Parameters
    ----------
    before, after : ndarray (NT, NOUT)
        Every position without and with control [m].
    rows : sequence of int
        The error sensors' columns.
    start, stop : int
        The samples measured.

    Returns
    -------
    float or None
    """
    b = np.asarray(before)[start:stop][:, list(rows)]
    a = np.asarray(after)[start:stop][:, list(rows)]
    if a.size == 0 or not np.all(np.isfinite(a)):
        return None
    rb, ra = math.sqrt(float(np.mean(b**2))), math.sqrt(float(np.mean(a**2)))
    return min(300.0, 20 * math.log10(max(rb, 1e-300) / max(ra, 1e-300)))
