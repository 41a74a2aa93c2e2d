"""One run-up: an order excitation simulated without and with an order controller.

:func:`run_runup` steps the plant (ZOH, real modal blocks) under the excitation alone, then
with the controller (:mod:`activemount.orders.control`); when the divergence guard stops the
controlled run it names the measured cause (the estimate's phase error beyond +-90 deg at
the order frequency where it stopped, a least-squares force above the limit, else the step
size).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..model.statespace import state_space
from ..timedomain.saturation import error_attenuation_db, saturation_plan, saturation_report
from ..timedomain.settings import RunSettings
from ..timedomain.simulate import discretize
from .control import ALGORITHMS, OrderController, OrderFxLMS, controller_class
from .kernel import CAUSE_NONFINITE, OrderPlant
from .profiles import order_label
from .results import RunupResult
from .steady import order_optimum, secondary_paths


def run_runup(model, excitation, controller: OrderController | str | None = None,
              settings: RunSettings | None = None, *, skip_s: float = 1.0) -> RunupResult:
    """Simulate an order excitation without and with control.

    Parameters
    ----------
    model : Model
    excitation : OrderExcitation
        Its rpm profile sets the duration.
    controller : OrderController, str, type or None
        E.g. ``OrderFxLMS(step_size=3e-3, update="preconditioned")``; a name or class of
        :data:`~activemount.orders.control.ALGORITHMS` runs it with its defaults; default
        :class:`~activemount.orders.control.OrderFxLMS` ().
    settings : RunSettings or None
        Error sensor(s), actuator(s), fs (the sampling and control rate) and switch-on
        (within the rpm profile; one at or after the settings' own 4.05 s needs a
        ``duration`` as long there too); its duration and RMS window have no other role.
    skip_s : float
        Start-up excluded from every metric [s] (default: the first second).

    Returns
    -------
    RunupResult
        Its ``diverged_at`` / ``divergence_cause`` say whether (and why) the guard stopped the
        controlled run; every metric refuses a diverged run.  Its ``controller`` has ``update``
        ``auto`` resolved (``conditioning``, ``update_reason`` say from what).

    Warns
    -----
    RuntimeWarning
        The normalised narrowband update on ill-conditioned paths: the condition number and
        the slow mode's time constant.
    """
    c = _controller(controller)
    s = settings or RunSettings()
    sensors, acts = s.sensors(model), s.actuators(model)
    fs = validation.sampling_rate(s.fs, excitation.max_freq_hz, what="order frequency")
    c, cond, update_why = c.resolved(model, excitation, sensors, acts, fs)
    tau = c.slow_time_constant_s(model, excitation, sensors, acts, fs)
    if cond is not None and cond.ill and c.update == "normalized":
        slow = "" if tau is None else (f": the weights' slowest mode has the time constant "
                                       f"{tau:.3g} s against {excitation.duration:g} s of run")
        warnings.warn(f"update: the secondary paths have {cond.describe()} over the order "
                      f"frequencies; with the normalized update the weights' modes are spread "
                      f"apart{slow}; use `update` preconditioned or auto", RuntimeWarning,
                      stacklevel=2)
    duration = excitation.duration
    if not (math.isfinite(skip_s) and 0 <= skip_s < duration):
        raise ActivemountError(f"duration: {duration:g} s leaves nothing after the first "
                               f"{skip_s:g} s excluded from the metrics; make it longer")
    switch_on = validation.start_time(s.switch_on, duration)
    nt = validation.check_steps(duration, fs)
    if model.modal.zero_stiffness:
        warnings.warn(f"{model.topology}: zero-stiffness mode; the time response drifts "
                      f"(give every body a stiffness path, or choose a topology without one)",
                      RuntimeWarning, stacklevel=2)
    disc = discretize(state_space(model, "linear"), fs, "zoh")
    if disc.blocks is None:
        raise ActivemountError(f"{model.topology}: the discretised plant is ill-conditioned "
                               f"for modal stepping")
    t = np.arange(nt) / fs
    track = excitation.track(t)
    plan = saturation_plan(model, acts, s)
    plant = OrderPlant(model, disc, sensors, acts, saturation=plan)
    before = plant.uncontrolled(track, c)
    run = c.control(plant, track, s.switch_on_step(), before)
    report = _saturation(plant, track, c, (s.switch_on_step(), skip_s), before, run)
    after, why = run.y, None
    if run.done < nt:
        why = _diagnose(plant, track, c, run.done, run.forces[run.done], run.cause)
        after = after.copy()
        after[run.done:] = np.nan  # never reported: every metric refuses a diverged run
    w_hist = None
    if run.weight_history is not None:
        w_hist = (t[::plant.hist_stride][:run.weight_history.shape[0]], run.weight_history)
    return RunupResult(model.topology, c, excitation, sensors, acts, fs, t, track.rpm,
                       track.theta, model.outputs, track.force, before, after, run.forces,
                       int(run.done), why, float(skip_s), weights=run.weights,
                       weight_history=w_hist, model=model, path_table=run.path_table,
                       switch_on=float(switch_on), conditioning=cond, update_reason=update_why,
                       slow_time_constant_s=tau, saturation=report)


def _saturation(plant: OrderPlant, track, c: OrderController, starts, before, run):
    """The :class:`~activemount.timedomain.saturation.SaturationReport` of a run-up with
    actuator limits (None without): the saturated fraction after switch-on and the error
    sensors' attenuation after ``skip_s`` against the same controller run without limits."""
    plan = plant.saturation
    if not plan.active:
        return None
    k_on, skip_s = starts
    nt = track.force.size
    rows = [plant.model.outputs.index(x) for x in plant.sensors]
    first = min(nt - 1, int(math.ceil(skip_s * plant.disc.fs - 1e-9)))
    plant.saturation = plan.unlimited()
    try:
        free = c.control(plant, track, k_on, before)
    finally:
        plant.saturation = plan
    free_y = free.y if free.done == nt else None
    atts = (error_attenuation_db(before, run.y, rows, first, nt) if run.done == nt else None,
            None if free_y is None else error_attenuation_db(before, free_y, rows, first, nt))
    return saturation_report(plan, plant.actuators, run.forces, (k_on, run.done), atts)


def _controller(controller) -> OrderController:
    """``controller`` as an instance (a name or class: with its defaults)."""
    if controller is None:
        return OrderFxLMS()
    if isinstance(controller, OrderController):
        return controller
    if isinstance(controller, str | type):
        return controller_class(controller)()
    raise ActivemountError(f"controller: expected an order controller such as OrderFxLMS() "
                           f"or one of {', '.join(ALGORITHMS)}, got "
                           f"{validation.snippet(controller)}")


def _diagnose(plant: OrderPlant, track, c: OrderController, k: int, force, cause) -> str:
    """Name the measured cause of a run stopped at sample ``k`` (a one-line message naming
    the setting)."""
    model, excitation = plant.model, track.excitation
    rpm, t = track.rpm[k], track.timepts[k]
    fo = np.asarray(excitation.orders) * rpm / 60.0
    S = secondary_paths(model, fo, plant.sensors, plant.actuators, plant.disc.fs)  # (NO, NE, NA)
    where = f"at {t:.3g} s ({rpm:,.0f} rpm)"
    if c.adaptive:
        worst, at = 0.0, 0
        for o in range(fo.size):
            # S^^H S (Q^H S preconditioned): converges iff Re(eig) > 0
            M = ((S[o] * c.rotation) if c.update == "normalized"
                 else c.estimate(S[o])).conj().T @ S[o]
            lam = np.linalg.eigvals(M)
            lam = lam[np.abs(lam) > 1e-9 * np.abs(lam).max()]
            ang = np.degrees(np.abs(np.angle(lam))).max() if lam.size else 0.0
            if ang > worst:
                worst, at = ang, o
        if worst > 90.0:
            return (f"secondary_path_phase_deg: the secondary-path estimate's phase error is "
                    f"{worst:.0f} deg at the order-{order_label(excitation.orders[at])} "
                    f"frequency {fo[at]:.1f} Hz {where}, beyond +-90 deg, so the adaptive "
                    f"loop diverges; correct the estimate to within +-90 deg")
    opt = order_optimum(model, excitation, plant.sensors, plant.actuators, [rpm])
    need = np.abs(opt.forces[0]).sum(axis=0).max()  # worst actuator, orders in phase
    big = float(np.abs(force).max()) if np.all(np.isfinite(force)) else float("inf")
    what = ("a non-finite force" if cause == CAUSE_NONFINITE else
            f"|force| {big:.4g} N > `force_limit` {c.force_limit:g} N")
    if need > c.force_limit:
        return (f"force_limit: the controller stopped {where} with {what}: the least-squares "
                f"force there needs up to {need:.4g} N, above the limit; raise "
                f"`force_limit` or lower `amplitudes`")
    if not c.adaptive:
        return f"force_limit: the feedforward force stopped {where} with {what}"
    return (f"step_size: the {c.name} controller diverged {where} with {what} (the "
            f"least-squares force there is {need:.4g} N and the estimate's phase error "
            f"within +-90 deg), so the step size {c.step_size:g} is too large; lower "
            f"`step_size`")
