"""One closed-loop adaptive run against the same excitation without control.

The control loop, per sample k at ``fs`` (zero-order hold: the controller drives a DAC):
the error sensor (a named position, default the topology's first linear one — in the
paper's topologies the source next to the vertical mount) is measured with optional noise;
one adaptive FIR per reference component (sin 2 pi f_c t, Eq. 42-44) is updated; their
outputs are summed into the actuator force.  The algorithm (:mod:`activemount.adaptive.base`)
gives the kernel its arguments; a filtered-x algorithm whose secondary path is identified
online runs its own kernel (:mod:`activemount.adaptive.online`).
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np

from ..errors import ActivemountError
from ..model.statespace import state_space
from ..timedomain.saturation import error_attenuation_db, saturation_plan, saturation_report
from ..timedomain.settings import RunSettings, measurement_noise
from ..timedomain.signals import Signal, build_signal, drives_formula
from ..timedomain.simulate import discretize, no_feedthrough, rate_outputs, sensor_maps
from .base import AdaptiveAlgorithm, KernelArguments
from .convergence import (
    MAX_MODE_WEIGHTS,
    MODE_AVERAGE_S,
    WeightModes,
    sine_responses,
    weight_modes,
)
from .diagnosis import ClosedLoop, check_run, check_uncontrolled
from .online import run_online
from .results import TAIL_S, AdaptiveResult, LoopRun, adaptive_result
from .secondary import model_paths


def run_adaptive(model, signal: Signal | str, algorithm: AdaptiveAlgorithm,
                 settings: RunSettings | None = None) -> AdaptiveResult:
    """Simulate the excitation ``signal`` without and with adaptive control.

    Parameters
    ----------
    model : Model
    signal : callable, dict or str
        Excitation W(t) [N] (see :mod:`activemount.timedomain.signals`) on the topology's
        first input; input name -> signal for several driven excitations
        (:func:`~activemount.timedomain.signals.drive_signals`; the first gives the
        reference tones); or the name :func:`~activemount.timedomain.signals.build_signal`
        builds it from.  Noise is refused: it has no tonal reference.
    algorithm : AdaptiveAlgorithm
        E.g. ``NLMS()``, ``FxLMS(step_size=1e-3)``, ``MultiNLMS()`` (one filter per tone of
        the excitation), ``FxLMS(secondary_path=OnlinePath())``.
    settings : RunSettings or None
        Error sensor(s) (several and/or several actuators need a filtered-x algorithm),
        actuator(s), duration, fs, RMS window, switch-on, measurement noise (``snr_db``,
        seeded by ``seed``); default :class:`~activemount.timedomain.settings.RunSettings` ().

    Returns
    -------
    AdaptiveResult
        Its ``diverged_at`` says whether the divergence guard stopped the controlled run.

    Warns
    -----
    RuntimeWarning
        The normalised filtered-x update with ill-conditioned secondary paths (an explicit
        ``update="normalized"``, or a path identified online): the condition number and the
        slow mode's time constant.
    """
    s = settings or RunSettings()
    if isinstance(signal, str):
        signal = build_signal(signal, s)
    drives = dict(signal) if isinstance(signal, dict) else None
    if drives is not None:
        if not drives:
            raise ActivemountError("signal: drives no excitation; give at least one")
        signal = next(iter(drives.values()))  # the first: the reference tones and W(t)
    loop = check_run(model, signal, algorithm, s)
    if drives is not None:
        loop = replace(loop, excitations={n: np.asarray(g(loop.timepts), dtype=float)
                                          for n, g in drives.items()})
    if getattr(loop.algorithm, "identifies_online", False):
        if saturation_plan(model, loop.actuators, s).active:
            raise ActivemountError("actuator_limits: the online secondary-path "
                                   "identification runs without actuator limits; use a "
                                   "model or measured `secondary_path`, or no limits")
        result = run_online(loop)
    else:
        result = _run_model_based(loop)
    result.excitation = drives_formula(drives or {model.inputs[0]: signal}, model.input_units)
    if result.diverged_at is None:
        _warn_if_inert(result)
    return result


#: loop gain per sample below which a controller cannot adapt within any run
LOOP_GAIN_MIN = 1e-9
#: a control force below this fraction of the excitation's peak: the controller never adapted
INERT_FORCE = 1e-9


def _warn_loop_gain(loop: ClosedLoop, S_hat) -> None:
    """Before the run: a loop gain per sample below :data:`LOOP_GAIN_MIN` cannot adapt."""
    S = model_paths(loop.model, loop.sensors, loop.actuators, loop.freqs, loop.settings.fs)
    with np.errstate(all="ignore"):
        mu_n = loop.algorithm.normalized_step(S, S_hat)
    if not mu_n >= LOOP_GAIN_MIN:
        warnings.warn(f"step_size: the loop gain per sample is {mu_n:.3g}, below "
                      f"{LOOP_GAIN_MIN:g}: the controller cannot adapt in this run; raise "
                      f"`step_size` (or check `offset` and `secondary_path`: an estimate far "
                      f"larger than the path scales the loop gain down)", RuntimeWarning,
                      stacklevel=3)


def _warn_if_inert(result) -> None:
    """After the run: a controller whose force stayed ~0 (below :data:`INERT_FORCE` of the
    excitation's peak) never adapted (0.0 dB).  The diagnosis stays lazy."""
    with np.errstate(all="ignore"):
        peak = float(np.max(np.abs(result.forces))) if result.forces is not None else 0.0
        exc = (float(np.max(np.abs(result.excitation_force)))
               if result.excitation_force is not None else 0.0)
    if exc > 0 and not peak > INERT_FORCE * exc:
        warnings.warn(f"the controller never adapted: its force peaked at {peak:.3g} N, "
                      f"below {INERT_FORCE:g} of the excitation's {exc:.3g} N (weights "
                      f"unchanged, 0.0 dB); raise `step_size`, or check `offset` and "
                      f"`secondary_path`", RuntimeWarning, stacklevel=3)


def _run_model_based(loop: ClosedLoop) -> AdaptiveResult:
    """The fused kernel ``adaptive_blocks_zoh`` of the topology, without and with control."""
    model, s, alg = loop.model, loop.settings, loop.algorithm
    k = model.kernels
    nt, t = loop.steps, loop.timepts
    disc = discretize(state_space(model, "linear"), s.fs, "zoh")
    if disc.blocks is None:
        raise ActivemountError(f"{model.topology}: the discretised plant is ill-conditioned "
                               f"for modal stepping")
    Ab, Gb, Vb, _ = disc.blocks
    u0 = loop.input_matrix()
    ka = alg.kernel_arguments(model, loop.sensors, loop.actuators, loop.freqs, t, s.fs)
    modes = loop_modes(loop, ka)
    warn_ill_conditioned(loop, modes)
    _warn_loop_gain(loop, ka.secondary_path_estimate)
    ne, na = len(loop.sensors), len(loop.actuators)
    errs = np.array([k.OUTPUT_NAMES.index(x) for x in loop.sensors], dtype=np.int64)
    act_idx = np.array([k.INPUT_NAMES.index(x) for x in loop.actuators], dtype=np.int64)
    c = model.coefficients
    # force sensors: exact errors in the kernel, a load cell's feedthrough included
    sensed = sensor_maps(model, disc, errs, feedthrough=True)
    c_run, Vb_run, feed = (c, Vb, no_feedthrough(model, ne)) if sensed is None else sensed

    plan = saturation_plan(model, loop.actuators, s)

    def run(k_on, noise, plan=plan) -> LoopRun:
        y = np.empty((nt, k.NOUTPUT))
        f = np.zeros((nt, na))
        e = np.zeros((nt, ne))
        w = np.zeros((na, ka.refs.shape[1], ka.length))
        st = np.empty(2 * k.NDOF)
        u = u0.copy()
        done = k.adaptive_blocks_zoh(Ab, Gb, Vb_run, c_run, u, act_idx, errs, ka.refs, ka.xf,
                                     ka.length, ka.step_size, ka.offset, ka.leakage,
                                     ka.normalized, k_on, noise, ka.max_force,
                                     np.ascontiguousarray(plan.limits), plan.code, plan.leak,
                                     y, f, e, w, np.zeros(2 * k.NDOF), st, feed)
        if model.rate_maps.rows:  # force, velocity, acceleration outputs from the state
            d = max(int(done), 1)
            rate_outputs(model, disc, u[:d], y[:d], every=sensed is not None)
        return LoopRun(y, f, e, w, int(done))

    before = run(nt, np.zeros((nt, ne)))
    check_uncontrolled(before.y, before.errors, loop.sensors)
    noise, noise_rms = measurement_noise(s, np.mean(before.y[:, errs] ** 2, axis=0), (nt, ne))
    e_b = before.errors if noise_rms is None else before.y[:, errs] + noise
    after = run(s.switch_on_step(), noise)
    if after.done < nt:
        after.y[after.done:] = np.nan  # never reported: every metric refuses a diverged run
    result = adaptive_result(loop, before, after, e_b, ka.secondary_path_estimate, noise_rms,
                             modes)
    if not plan.active:
        return result
    free = run(s.switch_on_step(), noise, plan.unlimited())
    tail = (max(nt - max(1, int(TAIL_S * s.fs)), 0), nt)
    atts = tuple(error_attenuation_db(before.y, r.y, errs, *tail) if r.done == nt else None
                 for r in (after, free))
    report = saturation_report(plan, loop.actuators, after.forces,
                               (s.switch_on_step(), after.done), atts)
    return replace(result, saturation=report)


def loop_modes(loop: ClosedLoop, ka: KernelArguments) -> WeightModes | None:
    """The modes of the averaged weight update of a model-based run
    (:func:`~activemount.adaptive.convergence.weight_modes`): the kernel's filtered
    references against the model's secondary paths with the hold.

    Parameters
    ----------
    loop : ClosedLoop
    ka : KernelArguments

    Returns
    -------
    WeightModes or None
    """
    s, alg = loop.settings, loop.algorithm
    cols, phasors = alg.reference_phasors(loop.freqs)
    if ka.refs.shape[1] * len(loop.actuators) * ka.length > MAX_MODE_WEIGHTS:
        return None
    n = min(loop.steps, ka.length + int(MODE_AVERAGE_S * s.fs))
    S = model_paths(loop.model, loop.sensors, loop.actuators, cols, s.fs)
    resp = sine_responses(S, loop.timepts[:n], cols, phasors)
    return weight_modes(ka.xf[:n], resp, ka.length, ka.step_size,
                        (ka.normalized, ka.offset, ka.leakage), s.fs)


def warn_ill_conditioned(loop: ClosedLoop, modes: WeightModes | None) -> None:
    """The warning of a normalised filtered-x update on ill-conditioned paths.

    Parameters
    ----------
    loop : ClosedLoop
    modes : WeightModes or None
    """
    cond, alg = loop.conditioning, loop.algorithm
    if cond is None or not cond.ill or getattr(alg, "update", "") != "normalized":
        return
    tau = None if modes is None else modes.slow_time_constant_s
    left = float(loop.timepts[-1]) - loop.settings.switch_on
    slow = ("" if tau is None else f": the weights' slowest mode has the time constant "
                                   f"{tau:.3g} s against {left:.3g} s of control")
    warnings.warn(f"update: the secondary paths have {cond.describe()}; with the normalized "
                  f"update the weights' modes are spread apart{slow}; use `update` "
                  f"preconditioned or auto", RuntimeWarning, stacklevel=3)
