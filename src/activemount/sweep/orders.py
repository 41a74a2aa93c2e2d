"""Engine speed as a sweep axis: the steady-state response and least-squares force per order.

``sweep(model, SweepSpec({"rpm": "1200:6000:49", "k_m2z": ...}, orders=OrderSweep((2, 4))))``
evaluates, at every rpm of the axis (and every parameter set of the other axes, a grid or a
sample), the steady state of each engine order ``o`` of the excitation of
:class:`~activemount.orders.profiles.OrderExcitation` (amplitude ``A_o(rpm)``, constant or on
the rpm^2 law, phase of its cosine or sine): at the order frequency ``f_o = o rpm / 60`` [Hz]
the order's force phasor is ``A_o(rpm) e^{i phase}`` relative to ``e^{i o theta}`` (the crank
angle), and

- ``quantity="response"``: the fundamental phasor of every position,
  ``A_o e^{i phase} H(f_o)`` (``H`` the response per newton of excitation);
- ``quantity="control-force"``: the complex least-squares force of every order with the
  chosen actuators against the chosen error sensors, and the residual at those sensors --
  the steady-state optimum of ``runup --algorithm optimal``
  (:func:`activemount.orders.steady.least_squares_forces`, the same solve as
  :func:`~activemount.orders.steady.order_optimum`).

The rpm axis takes the place of the sweep's frequency axis (the last lead dimension,
``rpm``); ``order`` (and ``actuator`` / ``error_sensor``) are trailing dimensions, and the
order frequency ``order_freq_hz`` is stored beside the results and read back as a
coordinate.  Everything else -- chunks, the verified store, resume, the size guards, the
non-finite check -- is the sweep's own (:mod:`activemount.sweep`).  A chunk runs in the
topology's batched generated ``response_batch`` kernel (parallel over parameter sets): one
call per unit input (the excitation, each actuator) over the chunk's order frequencies.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from .. import validation
from ..errors import ActivemountError
from ..model.core import Model
from ..orders.profiles import MAX_RPM, OrderExcitation, RpmProfile, order_label
from ..orders.steady import least_squares_forces, order_loads
from ..ranges import parse_range
from ..timedomain.settings import RunSettings

#: The sweep's quantities with ``orders`` -> the internal quantity stored in the dataset.
QUANTITIES = {"response": "order-response", "control-force": "order-control"}
#: The engine-speed axis (a ``vary`` entry, the last lead dimension).
AXIS = "rpm"
#: The variable holding o rpm / 60, read back as a coordinate.
FREQ_VAR = "order_freq_hz"

_PHASE = "relative to the order's force A_o cos(o theta)"
VAR_INFO = {  # name -> (units, long_name)
    FREQ_VAR: ("Hz", "order frequency o rpm / 60"),
    "response_re_m": ("m", f"real part of the order's fundamental response phasor ({_PHASE})"),
    "response_im_m": ("m", "imaginary part of the order's fundamental response phasor"),
    "response_amp_m": ("m", "amplitude of the order's fundamental response"),
    "response_phase_deg": ("degree", f"phase of the order's fundamental response {_PHASE}"),
    "force_re_n": ("N", f"real part of the order's least-squares actuator force ({_PHASE})"),
    "force_im_n": ("N", "imaginary part of the order's least-squares actuator force"),
    "force_amplitude_n": ("N", "amplitude of the order's least-squares actuator force"),
    "force_phase_deg": ("degree", f"phase of the order's least-squares force {_PHASE}"),
    "residual_re_m": ("m", "real part of the order's residual at the error sensor with the "
                           "least-squares force"),
    "residual_im_m": ("m", "imaginary part of the order's residual at the error sensor"),
    "residual_amp_m": ("m", "amplitude of the order's residual at the error sensor with the "
                            "least-squares force"),
    "residual_phase_deg": ("degree", f"phase of the order's residual {_PHASE}"),
}


@dataclass(frozen=True)
class OrderSweep:
    """The engine orders of an rpm sweep (the definitions of ``activemount runup``).

    Parameters
    ----------
    orders : tuple of float or str
        Engine orders, e.g. ``(2, 4)`` or ``"2,4"``.
    amplitudes : tuple of float or str
        Amplitude of each order [N] (one value: every order); at ``ref_rpm`` for ``rpm2``.
    force_law : {"constant", "rpm2"}
    ref_rpm : float or None
    phase : {"cosine", "sine"}
        Each order as A cos(o theta) or A sin(o theta) (the phasors' reference).
    error_sensor, actuator : str, tuple or None
        ``quantity="control-force"`` only: the sensors minimised (default the first linear output) and the
        actuators driven (default the topology's first), as ``runup``.
    drives : tuple of str or Drive
        The excitations the orders drive, ``NAME[=AMPLITUDE][@PHASE_DEG]`` as ``runup``'s
        (:class:`~activemount.orders.OrderExcitation`): each at AMPLITUDE (its unit, default
        1) times the order ``amplitudes``, every order shifted by PHASE_DEG; empty: the
        topology's first excitation.
    """

    orders: tuple | str
    amplitudes: tuple | str | float = (10.0,)
    force_law: str = "constant"
    ref_rpm: float | None = None
    phase: str = "cosine"
    error_sensor: str | tuple | None = None
    actuator: str | tuple | None = None
    drives: tuple = ()


@dataclass
class Prepared:
    """What :func:`prepare` hands back to the sweep."""

    rpm: object  # activemount.ranges.Range of the rpm axis
    quantity: str  # internal quantity (order-response, order-control)
    doc: dict  # the JSON-able definition: part of the sweep key, sent to every chunk


def prepare(model, vary: dict, quantity: str, orders, actuator=None) -> Prepared:
    """Validate an rpm sweep and take its axis out of ``vary`` (modified in place).

    ``orders`` is an :class:`OrderSweep`, the orders alone (``(2, 4)``, ``"2,4"``) or None;
    ``vary["rpm"]`` the engine-speed axis
    ``START:STOP:N[:log]`` [rev/min].  ``actuator`` (the sweep's own argument) is used when
    ``orders.actuator`` is not set.  Every problem is a one-line error naming the argument.
    """

    if AXIS not in vary:
        raise ActivemountError("orders: need an engine-speed axis; add `vary` rpm=START:STOP:N "
                               "(rev/min), e.g. rpm=1200:6000:49")
    if orders is None:
        raise ActivemountError("vary['rpm']: is the engine speed and needs `orders`; give "
                               "`orders` O1,O2,... (e.g. 2,4), or vary a parameter of the "
                               "topology instead")
    if AXIS in model.kernels.PARAM_NAMES:  # pragma: no cover - no shipped topology has one
        raise ActivemountError(f"vary['rpm']: {model.topology} has a parameter named rpm; "
                               f"it cannot also be the engine speed")
    if not isinstance(orders, OrderSweep):  # the orders alone, e.g. (2, 4) or "2,4"
        orders = OrderSweep(orders)
    if quantity not in QUANTITIES:
        raise ActivemountError(f"quantity: with `orders` give response (each order's "
                               f"response) or control-force (each order's least-squares "
                               f"force), not {quantity!r}")
    rng = parse_range(vary.pop(AXIS), "vary['rpm']")
    rng.name = AXIS
    if rng.n is None:
        raise ActivemountError("vary['rpm']: expected START:STOP:N[:log] or one rpm")
    for end in (rng.start, rng.stop):
        if not 0 < end <= MAX_RPM:
            raise ActivemountError(f"vary['rpm']: must be in (0, {MAX_RPM:g}] rev/min, got "
                                   f"{end:g}")
    nums = {}
    for name, value in (("orders", orders.orders), ("amplitudes", orders.amplitudes)):
        if isinstance(value, str):
            nums[name] = validation.number_list(value, name)
            continue
        try:
            nums[name] = tuple(np.atleast_1d(np.asarray(value, dtype=float)).ravel().tolist())
        except (TypeError, ValueError):
            raise ActivemountError(f"{name}: expected numbers, e.g. 2,4, got "
                                   f"{type(value).__name__}") from None
    profile = (RpmProfile.constant(rng.start, 1.0) if rng.n == 1
               else RpmProfile.linear(rng.start, rng.stop, 1.0))
    exc = OrderExcitation(profile, nums["orders"], nums["amplitudes"], orders.force_law,
                          orders.ref_rpm, phase=orders.phase, drives=tuple(orders.drives))
    doc = {"orders": list(exc.orders), "amplitudes_n": list(exc.amplitudes),
           "force_law": exc.force_law, "ref_rpm": exc.ref_rpm, "phase": exc.phase,
           "loads": exc.loads_dict(model),
           "input_gains": [[n, g.real, g.imag] for n, g in exc.input_gains(model)]}
    if quantity == "control-force":
        s = RunSettings(orders.error_sensor,
                        orders.actuator if orders.actuator is not None else actuator)
        doc["error_sensor"], doc["actuator"] = list(s.sensors(model)), list(s.actuators(model))
    elif orders.error_sensor is not None:
        raise ActivemountError("error_sensor: only with `quantity` control-force (the "
                               "least-squares force minimises the error sensors)")
    return Prepared(rng, QUANTITIES[quantity], doc)


def excitation(doc: dict):
    """The :class:`~activemount.orders.OrderExcitation` of ``doc`` (its rpm profile is a
    placeholder: a steady state needs only the orders, amplitudes, law and phase)."""

    ref = doc["ref_rpm"]
    return OrderExcitation(RpmProfile.constant(ref or 1000.0, 1.0), doc["orders"],
                           doc["amplitudes_n"], doc["force_law"], ref, phase=doc["phase"])


# --- the layout pieces ------------------------------------------------------------------------
def variables(quantity: str, complex_as: str) -> dict:
    """(variable name -> trailing dims) stored for an order quantity."""
    reim = complex_as == "reim"
    out = {FREQ_VAR: ("order",)}
    if quantity == "order-response":
        names = ("response_re_m", "response_im_m") if reim else ("response_amp_m",
                                                                 "response_phase_deg")
        out.update(dict.fromkeys(names, ("order", "position")))
        return out
    force = ("force_re_n", "force_im_n") if reim else ("force_amplitude_n", "force_phase_deg")
    res = ("residual_re_m", "residual_im_m") if reim else ("residual_amp_m",
                                                           "residual_phase_deg")
    out.update(dict.fromkeys(force, ("order", "actuator")))
    out.update(dict.fromkeys(res, ("order", "error_sensor")))
    return out


def trail_sizes(doc: dict) -> dict:
    return {"order": len(doc["orders"]), "actuator": len(doc.get("actuator", ())),
            "error_sensor": len(doc.get("error_sensor", ()))}


def point_bytes(quantity: str, doc: dict, npos: int, dtype_size: int, trail_items: int) -> int:
    """Working memory of one (parameter set, rpm) point of a chunk [bytes], an upper bound:
    the kernel outputs (re, im, rms) per unit input, their complex copies, the solve's
    temporaries (pseudo-inverse, forces, residual) and the stored copies."""
    no = len(doc["orders"])
    if quantity == "order-response":
        per_order = 3 * 8 * npos + 2 * 16 * npos
    else:
        ne, na = len(doc["error_sensor"]), len(doc["actuator"])
        per_order = (1 + na) * (3 * 8 * ne + 2 * 16 * ne) + 16 * (4 * ne * na + 3 * (ne + na))
    return no * (per_order + 3 * 16) + dtype_size * trail_items


def coords(doc: dict, coord_cls, rpm: np.ndarray) -> list:
    """The rpm axis, the orders and (control-force) the actuators and error sensors."""
    def block(values):
        return lambda a, b: values[a:b]

    c = [coord_cls(AXIS, AXIS, rpm.size, "<f8",
                   {"units": "min-1", "long_name": "engine speed [rev/min]"}, block(rpm)),
         coord_cls("order", "order", len(doc["orders"]), "<f8",
                   {"units": "1", "long_name": "engine order"},
                   block(np.asarray(doc["orders"], dtype=float)))]
    for dim, what in (("actuator", "actuator driven"),
                      ("error_sensor", "error sensor minimised")):
        names = doc.get(dim)
        if names:
            c.append(coord_cls(dim, dim, len(names), f"<U{max(map(len, names))}",
                               {"long_name": what}, block(np.array(names))))
    return c


def dataset_attrs(attrs: dict, spec) -> dict:
    """The sweep's dataset attributes for an rpm sweep: the orders and the rpm axis."""
    out = {n: v for n, v in attrs.items() if n not in ("force_n", "actuator", "case_labels")}
    r = spec.freq
    out["orders"] = json.dumps(spec.orders, sort_keys=True)
    out["rpm_axis"] = json.dumps([r.start, r.stop, r.n, r.log])
    return out


def as_coordinate(ds):
    """``order_freq_hz`` as a coordinate of an in-memory dataset (a store's is read as one
    through the variables' ``coordinates`` attribute)."""
    return ds.set_coords(FREQ_VAR) if FREQ_VAR in ds.data_vars else ds


# --- one chunk --------------------------------------------------------------------------------
def evaluate_chunk(topology: str, params: np.ndarray, rpm: np.ndarray, quantity: str,
                   positions: tuple, complex_as: str, doc: dict) -> dict:
    """One chunk: parameter sets ``params`` (NS, NPARAM) x engine speeds ``rpm`` (NR,).

    Returns float64 arrays (NS, NR, NO, ...) named as :func:`variables`.
    """

    model = Model(topology)
    k = model.kernels
    params = np.ascontiguousarray(params, dtype=np.float64)
    ns = params.shape[0]
    rpm = np.asarray(rpm, dtype=float)
    fo, load = order_loads(excitation(doc), rpm)  # (NR, NO)
    omega = np.ascontiguousarray(2 * np.pi * fo.ravel())

    def gains(u, names):
        """Fundamental phasors of ``names`` per unit input ``u``: (NS, NR, NO, len)."""
        idx = np.array([k.OUTPUT_NAMES.index(p) for p in names], dtype=np.int64)
        re, im, rms = (np.empty((ns, omega.size, idx.size)) for _ in range(3))
        k.response_batch(omega, params, u, idx, re, im, rms)
        return (re + 1j * im).reshape((ns,) + fo.shape + (idx.size,))

    out = {FREQ_VAR: np.broadcast_to(fo, (ns,) + fo.shape).copy()}
    u_exc = _excitation_vector(model, doc)
    if quantity == "order-response":
        out.update(_complex("response", load[..., None] * gains(u_exc, positions), complex_as))
        return out
    sensors, acts = doc["error_sensor"], doc["actuator"]
    d = load[..., None] * gains(u_exc, sensors)  # (NS, NR, NO, NE)
    G = np.stack([gains(model.input_vector(0.0, {a: 1.0}), sensors) for a in acts], axis=-1)
    F, res = least_squares_forces(d, G)
    out.update(_complex("force", F, complex_as))
    out.update(_complex("residual", res, complex_as))
    return out


def _excitation_vector(model, doc: dict) -> np.ndarray:
    """The input vector of the orders' excitation: each driven input at its gain (a store
    written before ``input_gains`` existed: the first excitation at 1)."""
    gains = doc.get("input_gains")
    if not gains:
        return model.input_vector(1.0)
    others = {n: 0.0 for n in model.excitations}
    return model.input_vector(0.0, {**others, **{str(n): complex(re, im)
                                                   for n, re, im in gains}})


def _complex(what: str, z: np.ndarray, complex_as: str) -> dict:
    unit = "n" if what == "force" else "m"
    if complex_as == "reim":
        return {f"{what}_re_{unit}": z.real.copy(), f"{what}_im_{unit}": z.imag.copy()}
    amp = "amplitude" if what == "force" else "amp"
    return {f"{what}_{amp}_{unit}": np.abs(z), f"{what}_phase_deg": np.degrees(np.angle(z))}


def describe(doc: dict) -> str:
    """``orders 2,4 (constant, A cos(o theta))`` for messages."""

    return (f"orders {','.join(order_label(o) for o in doc['orders'])} ({doc['force_law']}, "
            f"A {'sin' if doc['phase'] == 'sine' else 'cos'}(o theta))")

