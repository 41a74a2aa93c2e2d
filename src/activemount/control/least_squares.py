"""Multi-target least-squares control with actuator limits and reduced authority.

Beyond the paper (issue 3): the paper zeroes one position with one actuator (Eq. 32).  With
``k`` actuators and several positions there is in general no force that zeroes them all, so
we choose the complex actuator forces ``f`` that minimise the weighted sum of squared
fundamental amplitudes

    J(f) = sum_j w_j |W g_exc,j + sum_a g_act,ja alpha_a f_a|^2        [m^2]

over chosen linear positions ``j`` (``g_exc``, ``g_act`` from
:func:`activemount.control.position_gains`, ``W`` the excitation amplitude, ``alpha_a`` the
authority of actuator ``a``).  ``J`` uses fundamental *amplitudes*; for a linear position
``|y1|^2 = 2 RMS^2``.  Optionally ``|f_a| <= F_a`` per actuator (saturation, the paper's
future work).

Damage model: an actuator at authority ``alpha`` (0 = failed, 1 = healthy) delivers
``alpha f`` to the structure when commanded ``f``; the force limit bounds the *commanded*
force (what the actuator's driver saturates on).  The paper's healthy-against-damaged
comparison is :mod:`activemount.studies.hong2024.failure`.

Quadratic positions (horizontal trends such as Eq. 15 and 17) are rejected as targets, as
in :func:`activemount.control.zeroing_force`: their RMS contains a mean and a second
harmonic that no force at the fundamental cancels (a trend proportional to a linear
position is weighted through that position instead).  They are still reported after
control.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..model.core import Model
from ..model.loads import Loads, resolve_loads
from ..plotting.time import rms_bars_plot
from ..units import change_pct
from ..views import json_float, phase_deg, rms_entry, strings, units_attr, xarray
from .zeroing import actuator_gains, excitation_gains

#: Relative duality gap at which the interior-point solver of the force-limited problem
#: stops: ``J_found - J_optimal <= LIMIT_RTOL * J_found`` (before the active-set polish,
#: which only lowers ``J``).
LIMIT_RTOL = 1e-10
#: A limited actuator with ``|f_a| >= (1 - ACTIVE_RTOL) F_a`` at the solution is reported at
#: its limit.
ACTIVE_RTOL = 1e-6


# --- results -----------------------------------------------------------------------------------
@dataclass
class LSControlResult:
    """Least-squares actuator forces at one frequency and the response before and after.

    Attributes
    ----------
    topology : str
        Model topology.
    freq_hz : float
        Frequency [Hz].
    excitation_n : float or None
        Amplitude of the default input when it alone is driven (W [N]), else None.
    positions : tuple of str
        Positions in the objective.
    weights : dict
        Position -> weight w_j (dimensionless, >= 0).
    actuators : tuple of str
        Actuators the optimiser may use (any other actuator of the model is off).
    authority : dict
        Actuator -> authority factor in [0, 1] (1 healthy, 0 failed).
    force_limit : dict
        Actuator -> maximum commanded ``|f|`` [N], or None for no limit.
    forces : dict
        Actuator -> commanded complex amplitude [N]; the force is ``Re(f e^{i omega t})``
        for the excitation ``W cos(omega t)``.
    delivered : dict
        Actuator -> complex amplitude reaching the structure, ``authority * force`` [N].
    unconstrained_forces : dict
        Actuator -> commanded force of the optimum without force limits [N] (the
        minimum-norm one when it is not unique).
    objective_before, objective_after : float
        ``J`` [m^2] without control and with ``delivered``.
    objective_unconstrained : float
        ``J`` [m^2] of ``unconstrained_forces``.
    outputs : tuple of str
        Every named position of the model.
    amplitude_before, amplitude_after : ndarray (NOUT,)
        Fundamental amplitude ``|y1|`` [m] of every position.
    rms_before, rms_after : ndarray (NOUT,)
        Steady-state RMS [m] of every position (quadratic ones include mean and second
        harmonic), from :meth:`activemount.model.Model.frequency_response`.
    active_constraints : tuple of str
        Actuators at their force limit.
    gap_bound : float
        Upper bound on ``objective_after`` minus the true constrained optimum [m^2] (0 when
        no limit binds and the closed form is used).
    loads : Loads or None
        The driven excitations.
    objective_unit : str
        The unit of J: the square of the positions' one unit (``m^2``; ``N^2`` for
        transmitted forces), the JSON's ``objective_m2`` values are in it.
    output_units : tuple of str
        SI unit of every output (empty: all m).
    """

    topology: str
    freq_hz: float
    excitation_n: float
    positions: tuple
    weights: dict
    actuators: tuple
    authority: dict
    force_limit: dict
    forces: dict
    delivered: dict
    unconstrained_forces: dict
    objective_before: float
    objective_after: float
    objective_unconstrained: float
    outputs: tuple
    amplitude_before: np.ndarray = field(repr=False)
    amplitude_after: np.ndarray = field(repr=False)
    rms_before: np.ndarray = field(repr=False)
    rms_after: np.ndarray = field(repr=False)
    active_constraints: tuple = ()
    gap_bound: float = 0.0
    loads: Loads | None = None
    objective_unit: str = "m^2"
    output_units: tuple = ()

    @property
    def change_pct(self) -> np.ndarray:
        """RMS change per position, (after - before) / before x 100 (-100 = zeroed; NaN where
        before is 0, :func:`activemount.units.change_pct`)."""
        return change_pct(self.rms_before, self.rms_after)

    @property
    def objective_ratio(self) -> float:
        """``objective_after / objective_before`` (0 = every target zeroed)."""
        return self.objective_after / self.objective_before if self.objective_before else 0.0

    def force_rows(self) -> list[dict]:
        """One row per actuator: commanded and delivered amplitude [N] and phase [deg]."""
        rows = []
        for a in self.actuators:
            f, d = self.forces[a], self.delivered[a]
            rows.append({"actuator": a, "authority": self.authority[a],
                         "commanded_n": abs(f), "commanded_phase_deg": _phase_deg(f),
                         "delivered_n": abs(d), "delivered_phase_deg": _phase_deg(d),
                         "limit_n": self.force_limit[a],
                         "at_limit": a in self.active_constraints})
        return rows

    def to_table(self) -> list[dict]:
        """One row per position: RMS before/after [um] (an output of another unit in it,
        :func:`activemount.views.rms_entry`) and % change."""
        ch = self.change_pct
        units = self.output_units or ("m",) * len(self.outputs)
        return [{"position": p, "in_objective": p in self.positions,
                 "weight": self.weights.get(p, 0.0),
                 **rms_entry(units[i], self.rms_before[i], self.rms_after[i]),
                 "change_pct": float(ch[i])}
                for i, p in enumerate(self.outputs)]

    def to_dict(self) -> dict:
        """As JSON: the objective J [m^2] without control, with the forces and without limits,
        the per-position table (:meth:`to_table`, non-finite % as None) and the per-actuator
        forces (:meth:`force_rows`)."""
        table = [{**r, "change_pct": json_float(r["change_pct"])} for r in self.to_table()]
        return {"topology": self.topology, "freq_hz": self.freq_hz,
                "force_n": self.excitation_n,
                "loads": None if self.loads is None else self.loads.to_dict(),
                "positions": list(self.positions),
                "weights": dict(self.weights),
                "objective_m2": {"uncontrolled": self.objective_before,
                                 "controlled": self.objective_after,
                                 "unconstrained": self.objective_unconstrained},
                "objective_unit": self.objective_unit,
                "gap_bound_m2": self.gap_bound,
                "active_constraints": list(self.active_constraints),
                "table": table, "forces": self.force_rows()}

    def to_xarray(self):
        """An ``xarray.Dataset``: per ``output`` the RMS and fundamental amplitude before/after
        [m; a force in N: the ``unit`` coordinate], change [%] and objective weight; per
        ``actuator`` the commanded, delivered and
        unconstrained complex forces [N], authority and force limit [N] (NaN = none)."""
        xr = xarray()
        acts = self.actuators
        o, a = "output", "actuator"
        units = self.output_units or ("m",) * len(self.outputs)
        m = units_attr(units)
        return xr.Dataset(
            {"rms_before": (o, self.rms_before, m), "rms_after": (o, self.rms_after, m),
             "amplitude_before": (o, self.amplitude_before, m),
             "amplitude_after": (o, self.amplitude_after, m),
             "change_pct": (o, self.change_pct, {"units": "%"}),
             "weight": (o, np.array([self.weights.get(p, 0.0) for p in self.outputs]),
                        {"units": "1"}),
             "force": (a, np.array([self.forces[x] for x in acts], complex),
                       {"units": "N", "long_name": "commanded"}),
             "delivered": (a, np.array([self.delivered[x] for x in acts], complex),
                           {"units": "N"}),
             "unconstrained_force": (a, np.array([self.unconstrained_forces[x]
                                                  for x in acts], complex), {"units": "N"}),
             "authority": (a, np.array([self.authority[x] for x in acts], float),
                           {"units": "1"}),
             "force_limit": (a, np.array([np.nan if self.force_limit[x] is None
                                          else self.force_limit[x] for x in acts]),
                             {"units": "N"}),
             "at_limit": (a, np.array([x in self.active_constraints for x in acts]))},
            coords={o: (o, strings(self.outputs)), a: (a, strings(acts)),
                    "unit": (o, strings(units))},
            attrs={"topology": self.topology, "freq_hz": self.freq_hz,
                   **({} if self.excitation_n is None else {"force_n": self.excitation_n}),
                   "objective_before_m2": self.objective_before,
                   "objective_after_m2": self.objective_after,
                   "positions": ", ".join(self.positions)})

    def plot(self, ax=None, **kw):
        """RMS before/after per position (:func:`activemount.plotting.time.rms_bars_plot`).

        Parameters
        ----------
        ax : Axes, optional
            Where to draw (default: a new figure).
        **kw
            Options of :func:`~activemount.plotting.time.rms_bars_plot` (``title`` defaults
            to the frequency and the actuators).

        Returns
        -------
        PlotResult
        """
        kw.setdefault("title", f"least-squares control at {self.freq_hz:g} Hz with "
                               f"{', '.join(self.actuators)}")
        return rms_bars_plot(self, ax=ax, **kw)


# --- the optimiser -------------------------------------------------------------------------------
def least_squares_control(model: Model, freq_hz: float, positions, weights=None,
                          force=None, actuators=None, force_limit=None,
                          authority=None) -> LSControlResult:
    """Actuator forces minimising the weighted squared fundamental response over positions.

    Minimises ``J(f) = sum_j w_j |W g_exc,j + sum_a alpha_a g_act,ja f_a|^2`` [m^2], optionally
    subject to ``|f_a| <= F_a``.  Without limits (or when the optimum respects them) this is
    the complex least-squares problem ``min ||A f - b||`` with ``A_ja = sqrt(w_j) alpha_a
    g_act,ja`` and ``b_j = -sqrt(w_j) W g_exc,j``, solved by ``numpy.linalg.lstsq`` (SVD,
    minimum-norm solution when the optimum is not unique, e.g. two actuators and one target).
    With one actuator and one target it is Eq. 32 (:func:`activemount.control.zeroing_force`).

    When a limit is violated the convex problem over the product of discs is solved by a
    log-barrier interior-point method with Newton steps (stopping at relative duality gap
    ``LIMIT_RTOL``), then polished by Newton's method on the identified active set (limited
    forces on their circle), accepted only if it satisfies the KKT conditions and does not
    raise ``J``.  If several force sets reach the constrained optimum (e.g. two actuators,
    one target), one of them is returned, not necessarily the minimum-norm one.

    Without a limit nothing bounds the commanded force: an actuator at small authority
    ``alpha`` is commanded ``1/alpha`` times harder (the delivered force, and ``J``, are as
    if healthy); only ``alpha = 0`` exactly removes it.  Give ``force_limit`` to model
    saturation.

    Parameters
    ----------
    model : Model
        Any topology with at least one actuator.
    freq_hz : float
        Excitation frequency [Hz], > 0.
    positions : str or sequence of str
        Linear positions in the objective (:attr:`Model.linear_outputs`; not the quadratic
        horizontal trends).
    weights : None, sequence of float or dict, optional
        ``w_j >= 0`` per position (same order as ``positions``, or position -> weight with
        missing positions at 1); default all 1.
    force : float or Loads, optional
        Amplitude of the default input (the first excitation, W [N]), > 0, instead of its
        declared one; or the :class:`~activemount.model.loads.Loads` of the run (several
        excitations, each at its amplitude and phase).
    actuators : sequence of str, optional
        Actuators to use (default every actuator of the model); the others stay off.
    force_limit : None, float or dict, optional
        Maximum commanded ``|f_a|`` [N], > 0: one value for every actuator, or actuator ->
        limit (missing or None = unlimited).
    authority : dict, optional
        Actuator -> factor in [0, 1] on the force reaching the structure (default 1).

    Returns
    -------
    LSControlResult

    Raises
    ------
    ActivemountError
        One line naming the bad argument: unknown or quadratic position, unknown actuator,
        negative or non-finite weight, authority outside [0, 1], limit not > 0, freq or
        force not > 0.
    """
    freq_hz = validation.positive(freq_hz, "freq_hz", "Hz")
    loads = _loads(model, force)
    acts = validation.actuators(model, actuators, "actuators", default_all=True)
    pos = validation.positions(model, positions, "positions", linear=True)
    unit = validation.same_unit(model, pos, "positions", "the least-squares objective")
    w = _check_weights(weights, pos)
    auth = _check_authority(model, authority, acts)
    lim = _check_limits(model, force_limit, acts, max(abs(d.phasor) for d in loads))

    scale, g_exc = excitation_gains(model, freq_hz, loads)
    cols = [actuator_gains(model, freq_hz, a) for a in acts]
    idx = [model.outputs.index(p) for p in pos]
    sw = np.sqrt(np.array([w[p] for p in pos]))
    alpha = np.array([auth[a] for a in acts])
    A = sw[:, None] * np.column_stack(cols)[idx] * alpha[None, :]
    b = -sw * scale * g_exc[idx]

    f_unc = np.linalg.lstsq(A, b, rcond=None)[0]
    f_unc[alpha == 0] = 0.0
    validation.finite_result(f_unc, what="least-squares control")
    radius = np.array([math.inf if lim[a] is None else lim[a] for a in acts])
    f, active, gap = f_unc, (), 0.0
    if np.any(np.abs(f_unc) > radius):
        try:
            f, act_mask, gap = _solve_limited(A, b, radius, f_unc)
        except np.linalg.LinAlgError:  # an overflow inside the barrier iterations
            f = np.full_like(f_unc, np.nan)
            act_mask = np.zeros(len(acts), bool)
        validation.finite_result(f, gap, what="least-squares control")
        active = tuple(a for a, m in zip(acts, act_mask, strict=True) if m)

    forces = {a: complex(v) for a, v in zip(acts, f, strict=True)}
    delivered = {a: complex(auth[a] * v) for a, v in zip(acts, f, strict=True)}
    before = model.frequency_response(freq=[freq_hz], loads=loads)
    after = model.frequency_response(freq=[freq_hz], loads=loads, controls=delivered)
    wv = sw**2

    def objective(fr):
        return float(np.sum(wv * np.abs(fr.y1[0, idx]) ** 2))

    j_unc = float(np.sum(np.abs(A @ f_unc - b) ** 2))
    validation.finite_result(f, f_unc, j_unc, objective(before), objective(after),
                             what="least-squares control")
    return LSControlResult(
        topology=model.topology, freq_hz=freq_hz, excitation_n=before.force_n(),
        positions=pos,
        weights=dict(w), actuators=acts, authority=dict(auth), force_limit=dict(lim),
        forces=forces, delivered=delivered,
        unconstrained_forces={a: complex(v) for a, v in zip(acts, f_unc, strict=True)},
        objective_before=objective(before), objective_after=objective(after),
        objective_unconstrained=j_unc, outputs=tuple(before.outputs),
        amplitude_before=np.abs(before.y1[0]), amplitude_after=np.abs(after.y1[0]),
        rms_before=before.rms[0], rms_after=after.rms[0], active_constraints=active,
        gap_bound=float(gap), loads=loads, objective_unit=_squared(unit),
        output_units=tuple(model.output_units))


def _loads(model: Model, force) -> Loads:
    """The loads of a control problem: ``force`` a :class:`Loads`, or the default input's
    amplitude (> 0), or None (the declared default); something must be driven."""
    if isinstance(force, Loads):
        loads = resolve_loads(model, force)
    else:
        if force is not None and not isinstance(force, complex):
            force = validation.positive(force, "force", "N")
        loads = resolve_loads(model, None, force)
    if not loads.drives or not any(abs(d.phasor) > 0 for d in loads):
        raise validation.fail("loads", "nothing is driven, so no control is needed; drive an "
                                       "excitation at a non-zero amplitude")
    return loads


def evaluate_objective(model: Model, freq_hz: float, positions, weights=None,
                       force=None, controls: dict | None = None) -> float:
    """``J = sum_j w_j |y1_j|^2`` [m^2] for given actuator forces (as delivered) [N].

    The objective of :func:`least_squares_control`, for comparing any control (e.g. the
    paper's single-target cases) on the same footing.

    Parameters
    ----------
    model : Model
    freq_hz : float
        Excitation frequency [Hz], > 0.
    positions : str or sequence of str
        Linear positions in the objective, as :func:`least_squares_control`.
    weights : None, sequence of float or dict, optional
        ``w_j >= 0`` per position, as :func:`least_squares_control`; default all 1.
    force : float or Loads, optional
        The default input's amplitude (W [N], > 0) or the run's loads, as
        :func:`least_squares_control`.
    controls : dict, optional
        Actuator name -> complex force amplitude [N] reaching the structure (e.g.
        :attr:`LSControlResult.delivered`); default none.

    Returns
    -------
    float
        ``J`` [m^2].

    Raises
    ------
    ActivemountError
        An unknown or quadratic position, a bad weight, an unknown input in ``controls``,
        or ``freq_hz`` or ``force`` not > 0.
    """
    freq_hz = validation.positive(freq_hz, "freq_hz", "Hz")
    loads = _loads(model, force)
    pos = validation.positions(model, positions, "positions", linear=True)
    validation.same_unit(model, pos, "positions", "the least-squares objective")
    w = _check_weights(weights, pos)
    fr = model.frequency_response(freq=[freq_hz], loads=loads, controls=controls)
    return float(sum(w[p] * abs(fr[p][0]) ** 2 for p in pos))


# --- force-limited solver ------------------------------------------------------------------------
def _solve_limited(A: np.ndarray, b: np.ndarray, radius: np.ndarray, f_start: np.ndarray):
    """min ||A f - b||^2 subject to |f_a| <= radius_a (inf = free); convex.

    Returns ``(f, at_limit, gap)`` with ``gap`` [units of J] bounding ``J(f) - J_opt``.

    Variables are rescaled so that every limited force lives in the unit disc and the
    objective is ``Jn = ||B u - e||^2 / ||b||^2`` (1 at u = 0); a real positive scale per
    complex coordinate maps discs to discs.  Columns of ``A`` that are exactly zero (failed
    actuators) get zero force.
    """
    n = A.shape[1]
    f = np.zeros(n, dtype=complex)
    at_limit = np.zeros(n, dtype=bool)
    bn = float(np.linalg.norm(b))
    colnorm = np.linalg.norm(A, axis=0)
    live = np.flatnonzero(colnorm > 0)
    if bn == 0 or live.size == 0:
        return f, at_limit, 0.0
    r = radius[live]
    limited = np.isfinite(r)
    scale = np.where(limited, r, bn / colnorm[live])
    B = A[:, live] * scale[None, :] / bn
    e = b / bn
    k = live.size
    Br = np.block([[B.real, -B.imag], [B.imag, B.real]])
    er = np.concatenate([e.real, e.imag])
    Q = 2.0 * Br.T @ Br
    lidx = np.flatnonzero(limited)
    m = lidx.size

    def jn(x):
        return float(np.sum((Br @ x - er) ** 2))

    def slack(x):
        return 1.0 - x[lidx] ** 2 - x[lidx + k] ** 2

    # strictly feasible start: the unconstrained optimum pulled radially inside the discs
    u0 = f_start[live] / scale
    mag = np.abs(u0)
    shrink = np.where(limited & (mag > 0.9), 0.9 / np.maximum(mag, 1e-300), 1.0)
    x = np.concatenate([(u0 * shrink).real, (u0 * shrink).imag])

    t = 1.0
    for _outer in range(200):
        x = _center(x, t, Br, er, Q, lidx, k, slack)
        if m / t <= LIMIT_RTOL * max(jn(x), 1e-300) or m / t <= 1e-15:
            break
        t *= 10.0
    gap = m / t
    x_bar, j_bar = x, jn(x)

    u = x[:k] + 1j * x[k:]
    act = limited & (np.abs(u) >= 1.0 - ACTIVE_RTOL)
    pol = _polish(B, e, u, act, limited)
    if pol is not None and jn(np.concatenate([pol.real, pol.imag])) <= j_bar + 1e-14:
        u = pol
    else:
        u = x_bar[:k] + 1j * x_bar[k:]
    f[live] = u * scale
    at_limit[live] = act
    # never report a limit exceeded by round-off
    over = np.abs(f) > radius
    f[over] *= radius[over] / np.abs(f[over])
    return f, at_limit, gap * bn**2


def _center(x, t, Br, er, Q, lidx, k, slack):
    """Newton's method on ``t Jn(x) - sum log(slack)`` from a strictly feasible ``x``."""
    for _ in range(100):
        res = Br @ x - er
        g = t * 2.0 * Br.T @ res
        H = t * Q
        s = slack(x)
        p, q = x[lidx], x[lidx + k]
        g[lidx] += 2.0 * p / s
        g[lidx + k] += 2.0 * q / s
        H[lidx, lidx] += 2.0 / s + 4.0 * p * p / s**2
        H[lidx + k, lidx + k] += 2.0 / s + 4.0 * q * q / s**2
        H[lidx, lidx + k] += 4.0 * p * q / s**2
        H[lidx + k, lidx] += 4.0 * p * q / s**2
        dx = np.linalg.lstsq(H, -g, rcond=None)[0]
        dec = -float(g @ dx)  # Newton decrement squared
        if not dec > 1e-14:
            break
        step = 1.0
        bd = Br @ dx
        while np.any(slack(x + step * dx) <= 0) and step > 1e-30:
            step *= 0.5
        # Armijo on the exact difference (stable when t Jn is large)
        for _ls in range(60):
            s_new = slack(x + step * dx)
            df = (t * (2.0 * step * float(res @ bd) + step**2 * float(bd @ bd))
                  - float(np.sum(np.log(s_new / s))))
            if np.all(s_new > 0) and df <= -0.25 * step * dec:
                break
            step *= 0.5
        else:
            break
        x = x + step * dx
    return x


def _polish(B, e, u, act, limited):
    """Newton on the active set: active forces on their unit circle, the rest free.

    Returns the polished ``u`` if it satisfies the KKT conditions (inactive limited forces
    inside, multipliers of active ones >= 0), else None.
    """
    sa, fr = np.flatnonzero(act), np.flatnonzero(~act)
    theta = np.angle(u[sa])
    uf = u[fr].copy()
    ns, nf = sa.size, fr.size

    def full(th, v):
        out = np.empty(u.size, dtype=complex)
        out[sa] = np.exp(1j * th)
        out[fr] = v
        return out

    for _ in range(50):
        uu = full(theta, uf)
        res = B @ uu - e
        # complex Jacobian of the residual w.r.t. y = (theta_S, Re u_F, Im u_F)
        Jc = np.column_stack([1j * uu[sa] * B[:, sa], B[:, fr], 1j * B[:, fr]])
        g = 2.0 * np.real(Jc.conj().T @ res)
        H = 2.0 * np.real(Jc.conj().T @ Jc)
        H[np.arange(ns), np.arange(ns)] += -2.0 * np.real(np.conj(uu[sa]) * (B[:, sa].conj().T @ res))
        dy = np.linalg.lstsq(H, -g, rcond=None)[0]
        theta = theta + dy[:ns]
        uf = uf + dy[ns:ns + nf] + 1j * dy[ns + nf:]
        if np.max(np.abs(dy), initial=0.0) < 1e-15:
            break
    uu = full(theta, uf)
    if not np.all(np.isfinite(uu)):
        return None
    res = B @ uu - e
    # radial derivative of Jn at each active force; the multiplier is -1/2 of it
    lam = -np.real(np.conj(uu[sa]) * (B[:, sa].conj().T @ res))
    if np.any(lam < -1e-9):
        return None
    free_lim = fr[limited[fr]]
    if np.any(np.abs(uu[free_lim]) > 1.0):
        return None
    return uu


# --- argument checks (the rules themselves: activemount.validation) ---------------------------
#: what the ends of an authority factor mean, in its error messages
AUTHORITY_NOTE = "1 healthy, 0 failed"


def _check_weights(weights, pos: tuple) -> dict:
    if weights is None:
        w = {p: 1.0 for p in pos}
    elif isinstance(weights, Mapping):
        for p in weights:
            if p not in pos:
                raise ActivemountError(f"weights: {p!r} is not in positions"
                                       f"{validation.suggest(str(p), pos)}; weight only "
                                       f"{', '.join(pos)}")
        w = {p: weights.get(p, 1.0) for p in pos}
    else:
        vals = list(weights) if isinstance(weights, Sequence | np.ndarray) else [weights]
        if len(vals) != len(pos):
            raise ActivemountError(f"weights: {len(vals)} values for {len(pos)} positions; give "
                                   f"one per position or a dict position -> weight")
        w = dict(zip(pos, vals, strict=True))
    out = {p: validation.nonnegative(v, f"weights[{p!r}]") for p, v in w.items()}
    if not any(out.values()):
        raise ActivemountError("weights: all zero, nothing to minimise; give at least one "
                               "weight > 0")
    return out


def _check_authority(model: Model, authority, acts: tuple) -> dict:
    out = {a: 1.0 for a in acts}
    if authority is None:
        return out
    if not isinstance(authority, Mapping):
        raise ActivemountError(f"authority: give a dict actuator -> factor in [0, 1], e.g. "
                               f"{{{acts[-1]!r}: 0.3}}")
    for name, v in authority.items():
        validation.actuator(model, name, "authority")
        x = validation.fraction(v, f"authority[{name!r}]", AUTHORITY_NOTE)
        if name in out:
            out[name] = x
    return out


#: smallest force limit, relative to the excitation W: below it an actuator cannot change
#: the objective measurably (its share is under round-off) and the scaled solver degenerates
LIMIT_FLOOR_REL = 1e-9


def _check_limits(model: Model, force_limit, acts: tuple, force: float = 1.0) -> dict:
    if force_limit is None:
        return {a: None for a in acts}
    if isinstance(force_limit, Mapping):
        for name in force_limit:
            validation.actuator(model, name, "force_limit")
        raw = {a: force_limit.get(a) for a in acts}
    else:
        raw = {a: force_limit for a in acts}
    out = {a: None if v is None else validation.positive(v, f"force_limit[{a!r}]", "N")
           for a, v in raw.items()}
    floor = LIMIT_FLOOR_REL * abs(force)
    for a, v in out.items():
        if v is not None and v < floor:
            raise validation.fail(f"force_limit[{a!r}]", f"{v:g} N is below {LIMIT_FLOOR_REL:g} "
                                  f"x W = {floor:g} N, where the actuator cannot change the "
                                  f"response measurably; give a larger limit")
    return out


def _squared(unit: str) -> str:
    """The unit of a sum of squares of values in ``unit`` (``m^2``, ``N^2``, ``(m/s^2)^2``)."""
    return f"{unit}^2" if unit.isalpha() else f"({unit})^2"


def _phase_deg(z: complex) -> float:
    return phase_deg(z) if z != 0 else 0.0
