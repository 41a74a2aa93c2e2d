"""What a sweep computes: :class:`SweepSpec` (the request), its resolution against a model
(:class:`ResolvedSweep`, whose key guards resume and overwrite), the variables stored for each
quantity with their CF metadata, and the dataset's attributes.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

from .. import validation
from .._version import __version__
from ..control.zeroing import declared_cases
from ..errors import ActivemountError
from ..model.loads import Loads, resolve_loads
from ..ranges import Range, parse_range
from . import modal
from . import orders as order_sweep

QUANTITIES = ("response", "control-force", "cases", "modes")
SAMPLES = ("grid", "random", "lhs")
DTYPES = ("float64", "float32")
COMPLEX = ("reim", "magphase")
#: the frequency dimension and coordinate of a sweep dataset [Hz] (``freq_hz``, as in every
#: result); datasets written by activemount 0.1.0 named it ``freq``, which the readers still
#: accept (:data:`OLD_FREQ_DIM`)
FREQ_DIM = "freq_hz"
OLD_FREQ_DIM = "freq"
#: a placeholder parsed where no excitation frequency is used (``quantity="modes"``, orders);
#: a sweep that computes at a frequency takes the one given or the topology's declared one
DEFAULT_FREQ = "400"
DEFAULT_FORCE = 10.0


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes: the varied parameters, the frequencies, the quantity and how
    its values are stored.  Checked when made (the rules that need no model); the rest when a
    sweep resolves it against its model (:meth:`resolve`).

    Parameters
    ----------
    vary : dict or sequence of str
        ``{name: "START:STOP:N[:log]"}`` (values may carry units) or ``"NAME=..."`` strings;
        any parameter of the topology, each at most once (kept as ``"NAME=..."`` strings).
        ``rpm=START:STOP:N[:log]`` with ``orders``: the engine speed, in place of ``freq``.
    freq : str, optional
        ``START:STOP:N[:log]`` in Hz, or one value (default: the frequency the topology
        declares on its driven excitation, else an error naming ``freq``; ignored for
        ``quantity="modes"``; not with ``orders``).
    quantity : {"response", "control-force", "cases", "modes"}
        Fundamental phasor (``response_re_m`` + i ``response_im_m``, phase relative to the
        excitation) and RMS per position; the forces of the zeroing cases the topology
        declares (``[[cases]]``); those plus RMS before/after per position; undamped natural
        frequencies and modal damping ratios.
    positions : str or sequence of str, optional
        Positions reported (a comma-separated string or a sequence; default all).
    sample : {"grid", "random", "lhs"}
        Cartesian grid (one dimension per varied parameter) or ``count`` random / Latin-
        hypercube samples (dimension ``sample``), seeded.
    count : int, optional
        Samples of ``random`` / ``lhs`` sampling (not with a grid).
    seed : int
        Seed of the sampling.
    force : float, optional
        Excitation amplitude W [N] (default 10; not with ``orders``).
    actuator : str, optional
        Actuator of the zeroing cases (default the first); with ``orders`` the actuator(s)
        driven when ``orders.actuator`` is not set.
    dtype : {"float64", "float32"}
        Stored precision.
    complex_as : {"reim", "magphase"}, optional
        Complex outputs as real/imaginary parts or amplitude/phase [deg] (default: re/im for
        the response, amplitude/phase for the forces).  The response's ``rms_m`` is stored
        with re/im, and with amplitude/phase only where a position is quadratic
        (:func:`stores_rms`).
    orders : OrderSweep, tuple or str, optional
        Engine orders (:class:`activemount.sweep.orders.OrderSweep`, or the orders alone),
        with ``vary`` ``rpm=START:STOP:N[:log]`` as the last axis in place of ``freq``: each
        order's response (``quantity="response"``) or least-squares force and residual
        (``"control-force"``) at ``o rpm / 60`` Hz; see :mod:`activemount.sweep.orders`.
    loads : Loads or sequence of str, optional
        The driven excitations (``NAME=AMPLITUDE[@PHASE_DEG]``,
        :mod:`activemount.model.loads`; not with ``force`` or ``orders``); default the
        topology's first excitation at ``force`` (else its declared amplitude).
    method : {"auto", "solve", "modal"}
        How the response's frequencies are computed: a direct solve per frequency, or the
        poles and residues of each parameter set (:mod:`activemount.sweep.modal`: one
        eigen-decomposition per set, checked against the solve, agreeing with it to about
        1e-9 relative); ``auto`` chooses per chunk by the frequencies per set
        (:func:`~activemount.sweep.modal.sweep_method`).  Not part of the sweep's identity:
        a store resumes whichever method computed its chunks.
    """

    vary: Mapping | tuple = ()
    freq: str | float | None = None
    quantity: str = "response"
    positions: str | tuple | None = None
    sample: str = "grid"
    count: int | None = None
    seed: int = 0
    force: float | None = None
    actuator: str | None = None
    dtype: str = "float64"
    complex_as: str | None = None
    orders: order_sweep.OrderSweep | tuple | str | None = None
    loads: Loads | tuple | list | None = None
    method: str = "auto"

    def __post_init__(self):
        if self.orders is not None:
            for name in ("freq", "force"):
                if getattr(self, name) is not None:
                    raise ActivemountError(
                        f"{name}: not used with `orders` (the order frequencies are o rpm/60 "
                        f"of `vary` rpm=..., the amplitudes `amplitudes`); drop `{name}`")
            if self.loads is not None:  # the orders' drives (runup's rule), not phasors
                orders = self.orders if isinstance(self.orders, order_sweep.OrderSweep) \
                    else order_sweep.OrderSweep(self.orders)
                if orders.drives:
                    raise validation.fail("loads", "give the drives once: in `loads` or in "
                                                   "`orders.drives`")
                drives = (self.loads.drives if isinstance(self.loads, Loads)
                          else tuple([self.loads] if isinstance(self.loads, str)
                                     else self.loads))
                object.__setattr__(self, "orders", replace(orders, drives=drives))
                object.__setattr__(self, "loads", None)
        object.__setattr__(self, "vary", tuple(f"{name}={text}" for name, text in
                                               _parse_vary(self.vary).items()))
        validation.choice(self.quantity, "quantity", QUANTITIES)
        validation.choice(self.sample, "sample", SAMPLES)
        validation.choice(self.dtype, "dtype", DTYPES)
        validation.choice(self.method, "method", modal.METHODS)
        if self.complex_as is not None:
            validation.choice(self.complex_as, "complex_as", COMPLEX)
        count = self.count
        if self.sample == "grid" and count is not None:
            raise ActivemountError("count: only with `sample` random or lhs (a grid's size is "
                                   "the product of the `vary` N's)")
        if self.sample != "grid" and (count is None or isinstance(count, bool)
                                      or int(count) != count or count <= 0):
            raise ActivemountError(f"count: {self.sample} sampling needs `count` N with N >= 1")
        if self.force is not None and not math.isfinite(float(self.force)):
            raise ActivemountError(f"force: must be finite, got {self.force!r}")
        positions = self.positions
        if isinstance(positions, str):
            positions = [p.strip() for p in positions.split(",")] if positions else None
        object.__setattr__(self, "positions", tuple(positions) if positions else None)

    def resolve(self, model) -> ResolvedSweep:
        """This sweep on ``model``: its ranges, frequencies, positions and fixed parameters,
        checked against the topology.

        Parameters
        ----------
        model : Model
            Topology and the fixed parameters (every parameter not varied).

        Returns
        -------
        ResolvedSweep
        """
        k = model.kernels
        vary = _parse_vary(self.vary)
        prep = None  # engine orders: vary's rpm becomes the last axis in place of freq
        if self.orders is not None or order_sweep.AXIS in vary:
            prep = order_sweep.prepare(model, vary, self.quantity, self.orders, self.actuator)
        quantity, grid = self.quantity, self.sample == "grid"
        ranges = []
        for name, text in vary.items():
            if name not in k.PARAM_NAMES:
                raise ActivemountError(f"vary: unknown parameter {name!r}"
                                       f"{validation.suggest(name, k.PARAM_NAMES)}; "
                                       f"`Model.params.names` lists them")
            r = parse_range(text, f"vary[{name!r}]", model.params.kinds[name], need_n=grid)
            r.name = name
            ranges.append(r)
        if quantity in ("control-force", "cases") and prep is None:
            self._check_cases(model)  # before the frequency: its error says more
        if self.freq is None and prep is None and quantity != "modes":
            declared = model.declared_frequency(self._loads(model))
            if declared is None:
                raise validation.fail("freq", f"{model.topology} declares no frequency for "
                                              f"its driven excitation; give `freq` "
                                              f"START:STOP:N[:log]")
            default_freq = f"{declared!r}"
        else:
            default_freq = DEFAULT_FREQ
        fr = parse_range(default_freq if self.freq is None else self.freq, "freq") \
            if prep is None else prep.rpm
        if quantity != "modes" and fr.start <= 0:
            raise ActivemountError(f"freq: frequencies must be > 0 Hz, got {fr.start:g}")
        if quantity != "modes" and fr.n is None:
            raise ActivemountError("freq: expected START:STOP:N[:log] or one value")
        if quantity == "modes":
            fr = Range("freq", 0.0, 0.0, 1, False)
        positions = self._positions(model, prep)
        if quantity in ("control-force", "cases") and prep is None:
            self._check_cases(model)
        fixed = {n: model.params[n] for n in k.PARAM_NAMES if n not in vary}
        loads = self._loads(model)
        force = (float(loads.drives[0].amplitude) if loads.default else DEFAULT_FORCE) \
            if self.force is None else float(self.force)
        drives = () if loads.default else tuple((d.input, float(d.amplitude),
                                                 float(d.phase_deg or 0.0)) for d in loads)
        complex_as = self.complex_as or ("reim" if quantity == "response" else "magphase")
        for r in ranges:  # validates the range ends with the parameter's own rules
            for end in (r.start, r.stop):
                validation.parameter_value(r.name, model.params.kinds[r.name], float(end),
                                           f"vary[{r.name!r}]")
        return ResolvedSweep(
            model.topology, ranges, fr, quantity if prep is None else prep.quantity,
            positions, self.sample, None if grid else int(self.count), self.seed, force,
            self.actuator if prep is None else None, fixed, k.DERIVATION_HASH, self.dtype,
            complex_as, None if prep is None else prep.doc, drives,
            modal.check_method(model, quantity if prep is None else prep.quantity,
                               self.method))

    def _loads(self, model) -> Loads:
        """The sweep's loads: ``loads`` (not with ``force``), else the default input."""
        if self.loads is None:
            return resolve_loads(model)
        if self.force is not None:
            raise validation.fail("force", "is the amplitude of the default input; with "
                                           "`loads` give every amplitude there")
        loads = self.loads if isinstance(self.loads, Loads) else Loads.parse(list(self.loads))
        return resolve_loads(model, loads)

    def _positions(self, model, prep) -> tuple:
        outputs = model.kernels.OUTPUT_NAMES
        rated = set(model.rate_maps.rows)  # velocity, acceleration, force: when named
        positions = self.positions or tuple(o for j, o in enumerate(outputs) if j not in rated)
        if self.quantity == "modes" or prep is not None and prep.quantity == "order-control":
            return ()  # modes (and the order forces) have no position dimension
        for p in positions:
            if p not in outputs:
                raise ActivemountError(f"positions: unknown position {p!r}"
                                       f"{validation.suggest(p, outputs)}")
        if len(set(positions)) != len(positions):
            raise ActivemountError("positions: a position is given twice; give distinct "
                                   "positions")
        if self.quantity in ("control-force", "cases"):
            targets = tuple(case_table(model)[0].values())
            validation.displacement_outputs(model, targets, "quantity",
                                            f"{self.quantity} (the compiled zeroing lanes; "
                                            f"`activemount control` takes any target)")
            return validation.displacement_outputs(model, positions, "positions",
                                                   f"{self.quantity} (the compiled zeroing "
                                                   f"lanes)")
        return tuple(positions)

    def _check_cases(self, model) -> None:
        if not model.actuators:
            raise ActivemountError(f"quantity: {model.topology} has no actuator")
        if self.actuator is not None and self.actuator not in model.actuators:
            raise ActivemountError(f"actuator: {self.actuator!r} is not an actuator of "
                                   f"{model.topology}"
                                   f"{validation.suggest(self.actuator, model.actuators)}")
        if not case_table(model)[0]:
            raise ActivemountError(f"quantity: {self.quantity} needs zeroing cases ([[cases]] "
                                   f"in the topology file) and {model.topology} has none; use "
                                   f"response (or `orders` with control-force)")


def _parse_vary(vary) -> dict:
    if isinstance(vary, Mapping):
        return dict(vary)
    items = {}
    for item in vary:
        name, sep, rng = str(item).partition("=")
        name = name.strip()
        if not sep or not name:
            raise ActivemountError(f"vary: expected NAME=START:STOP:N[:log], got {item!r}")
        if name in items:
            raise ActivemountError(f"vary: {name} is given twice; give each parameter once")
        items[name] = rng
    return items


@dataclass
class ResolvedSweep:
    """Everything that defines a sweep's result on its model (its :meth:`key` guards resume
    and overwrite), made by :meth:`SweepSpec.resolve`.

    Parameters
    ----------
    topology : str
        The model's topology name.
    vary : list of Range
        The varied parameters' ranges, SI.
    freq : Range
        The frequencies [Hz] (the engine speeds [rpm] with ``orders``; 0 for the modes).
    quantity : str
        As :class:`SweepSpec`, or ``order-response`` / ``order-control`` with engine orders.
    positions : tuple of str
        Positions reported (empty for the modes and the order forces).
    sample, count, seed :
        As :class:`SweepSpec` (``count`` None for a grid).
    force : float
        Excitation amplitude [N].
    actuator : str or None
        Actuator of the zeroing cases (None: the first; always None with orders).
    fixed : dict
        Every parameter not varied -> its value, SI.
    derivation_hash : str
        The generated kernels' derivation.
    dtype, complex_as : str
        Stored precision and complex form.
    orders : dict or None
        The engine orders' JSON definition (:func:`activemount.sweep.orders.prepare`).
    loads : tuple
        ``(input, amplitude, phase_deg)`` of each driven excitation; empty for the default
        input at ``force``.
    method : str
        As :class:`SweepSpec` (not in the :meth:`key`).
    """

    topology: str
    vary: list
    freq: Range
    quantity: str = "response"
    positions: tuple = ()
    sample: str = "grid"
    count: int | None = None
    seed: int = 0
    force: float = DEFAULT_FORCE
    actuator: str | None = None
    fixed: dict = field(default_factory=dict)
    derivation_hash: str = ""
    dtype: str = "float64"
    complex_as: str = "reim"
    orders: dict | None = None  # engine orders (activemount.sweep.orders): freq is the rpm axis
    #: (input, amplitude, phase_deg) of each driven excitation; () for the default input at
    #: ``force``
    loads: tuple = ()
    method: str = "auto"  # how, not what: not in the key

    def key(self) -> str:
        """sha256 of the definition (the sweep's identity in its store and files).

        Returns
        -------
        str
            64 hex digits.
        """
        doc = {"topology": self.topology, "quantity": self.quantity,
               "positions": list(self.positions), "sample": self.sample, "count": self.count,
               "seed": self.seed, "force": self.force, "actuator": self.actuator,
               "vary": [[r.name, r.start, r.stop, r.n, r.log] for r in self.vary],
               "freq": [self.freq.start, self.freq.stop, self.freq.n, self.freq.log],
               "fixed": self.fixed, "derivation_hash": self.derivation_hash,
               "dtype": self.dtype, "complex": self.complex_as, "store": "zarr-v2/1"}
        if self.orders is not None:
            doc["orders"] = self.orders
        if self.loads:  # absent for the default input: the stores of earlier sweeps resume
            doc["loads"] = [list(d) for d in self.loads]
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


# --- the stored variables and their metadata ------------------------------------------------
VAR_INFO = {  # name -> (units, long_name)
    "response_re_m": ("m", "real part of the fundamental response phasor (phase relative to "
                           "the excitation W cos(wt))"),
    "response_im_m": ("m", "imaginary part of the fundamental response phasor"),
    "response_amp_m": ("m", "amplitude of the fundamental response"),
    "response_phase_deg": ("degree", "phase of the fundamental response relative to the "
                                     "excitation"),
    "rms_m": ("m", "steady-state RMS of the position"),
    "force_amplitude_n": ("N", "amplitude of the actuator force zeroing the Case's target"),
    "force_phase_deg": ("degree", "phase of the actuator force relative to the excitation"),
    "force_re_n": ("N", "real part of the actuator force zeroing the Case's target"),
    "force_im_n": ("N", "imaginary part of the actuator force"),
    "rms_before_m": ("m", "steady-state RMS of the position without control"),
    "rms_after_m": ("m", "steady-state RMS of the position with the Case's control force"),
    "natural_frequency_hz": ("Hz", "undamped natural frequency"),
    "damping_ratio": ("1", "modal damping ratio"),
}
VAR_COMMENTS = {  # name -> CF comment (how a variable is defined, beyond its long_name)
    "damping_ratio": "phi^T C phi / (2 omega phi^T M phi) of each undamped mode (as "
                     "Model.modes); 0 for a mode without stiffness (0 Hz)",
}


def cf_units(u: str) -> str:
    """pint-style units as UDUNITS strings (``kg*m**2`` -> ``kg m2``)."""
    return u.replace("**", "").replace("*", " ")


def current_names(ds):
    """A sweep dataset with today's names: the frequency dimension of a dataset written by
    activemount 0.1.0 (``freq``, in Hz) renamed :data:`FREQ_DIM`, so that ``--select
    freq_hz=...`` and the readers see one name; any other dataset as it is.

    Parameters
    ----------
    ds : xarray.Dataset

    Returns
    -------
    xarray.Dataset
    """
    old = ds.coords.get(OLD_FREQ_DIM)
    if (old is None or FREQ_DIM in ds.variables or OLD_FREQ_DIM not in ds.dims
            or str(old.attrs.get("units", "")) != "Hz"):
        return ds
    return ds.rename({OLD_FREQ_DIM: FREQ_DIM})


def stores_rms(complex_as: str, quadratic: bool) -> bool:
    """Whether a response sweep stores ``rms_m`` beside its phasors.

    With ``reim`` always (the default form, and the default variable of its plots).  With
    ``magphase`` only where a position is quadratic: a linear position's RMS is its
    amplitude / sqrt(2), derived, not stored, while a quadratic one's holds its mean and second
    harmonic, which the fundamental's amplitude and phase do not.

    Parameters
    ----------
    complex_as : {"reim", "magphase"}
    quadratic : bool
        Whether any reported position is quadratic in the DOFs.

    Returns
    -------
    bool
    """
    return complex_as == "reim" or bool(quadratic)


def variables(quantity: str, complex_as: str, quadratic: bool = False) -> dict:
    """(variable name -> trailing dims) of what is stored for the (internal) quantity;
    ``quadratic``: whether a reported position is quadratic (:func:`stores_rms`)."""
    if quantity.startswith("order-"):
        return order_sweep.variables(quantity, complex_as)
    if quantity == "modes":
        return {"natural_frequency_hz": ("mode",), "damping_ratio": ("mode",)}
    if quantity == "response":
        pair = ("response_re_m", "response_im_m") if complex_as == "reim" else \
            ("response_amp_m", "response_phase_deg")
        out = {pair[0]: ("position",), pair[1]: ("position",)}
        if stores_rms(complex_as, quadratic):
            out["rms_m"] = ("position",)
        return out
    pair = ("force_amplitude_n", "force_phase_deg") if complex_as == "magphase" else \
        ("force_re_n", "force_im_n")
    out = {pair[0]: ("case",), pair[1]: ("case",)}
    if quantity == "cases":
        out.update({"rms_before_m": ("position",), "rms_after_m": ("case", "position")})
    return out


def case_table(model) -> tuple[dict, dict]:
    """(case number -> target position, case number -> description) of the zeroing cases the
    topology declares (``[[cases]]``, :func:`activemount.control.zeroing.declared_cases`);
    empty without."""
    cases = declared_cases(model)
    return ({n: c.target for n, c in cases.items()}, {n: c.label for n, c in cases.items()})


def dataset_attrs(model, spec: ResolvedSweep, command: str | None) -> dict:
    """The dataset's global attributes (CF conventions, provenance, the definition)."""
    attrs = {
        "title": f"activemount sweep of {model.topology}: {spec.quantity}",
        "Conventions": "CF-1.10",
        "source": f"activemount {__version__} generated kernels ({spec.topology}, derivation "
                  f"{model.kernels.DERIVATION_HASH[:12]})",
        "topology": model.topology, **model.topology_file,
        "derivation_hash": model.kernels.DERIVATION_HASH,
        "activemount_version": __version__, "quantity": spec.quantity, "sample": spec.sample,
        "seed": spec.seed, "force_n": float(spec.force), "actuator": spec.actuator or "",
        **({"loads": json.dumps([list(d) for d in spec.loads])} if spec.loads else {}),
        "dtype": spec.dtype, "complex": spec.complex_as,
        "fixed_parameters_si": json.dumps(spec.fixed, sort_keys=True),
        "varied": json.dumps({r.name: [r.start, r.stop, r.n, r.log] for r in spec.vary}),
        "case_labels": json.dumps(case_table(model)[1]),
        "command": command if command is not None else " ".join(sys.argv),
        "sweep_key": spec.key(),
    }
    return attrs if spec.orders is None else order_sweep.dataset_attrs(attrs, spec)
