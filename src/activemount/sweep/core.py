"""Parameter sweeps: batched generated kernels over chunks, streamed to a verified store.

A sweep is cut into chunks (blocks of the parameter x frequency grid); each chunk runs in the
batched generated kernels (parallel over parameter sets), in process or on a Dask cluster, is
checked (shape, dtype, every value finite) and, with ``out``, written at once to a chunked,
compressed zarr store with its checksum (see :mod:`activemount.store`).  Memory stays bounded by
a chunk, an interrupted sweep resumes from the chunks the store can vouch for, and a ``.nc``
output is exported from the verified store at the end.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._version import __version__
from ..control.zeroing import declared_cases
from ..errors import ActivemountError
from ..params import suggest
from ..ranges import Range, parse_range
from ..validation import parameter_value
from . import orders as order_sweep

QUANTITIES = ("response", "control-force", "cases", "modes")
SAMPLES = ("grid", "random", "lhs")
DTYPES = ("float64", "float32")
COMPLEX = ("reim", "magphase")
TABLES = ("auto", "csv", "parquet", "none")
OUT_SUFFIXES = (".zarr", ".nc")
#: parameter sets x frequencies evaluated per chunk (one task, one zarr chunk per variable)
CHUNK_POINTS = 500_000
#: ... and at most this much working memory per chunk (kernel outputs + stored copies)
CHUNK_BYTES = 256 * 2**20
#: refuse a result (no ``out``) or a chunk larger than this fraction of the available memory
MEMORY_FRACTION = 0.5
#: ``table="auto"`` writes a CSV up to this many rows
TABLE_AUTO_ROWS = 1_000_000


@dataclass
class SweepSpec:
    """Everything that defines a sweep's result (its hash guards resume and overwrite)."""

    topology: str
    vary: list
    freq: Range
    quantity: str = "response"
    positions: tuple = ()
    sample: str = "grid"
    count: int | None = None
    seed: int = 0
    force: float = 10.0
    actuator: str | None = None
    fixed: dict = field(default_factory=dict)
    derivation_hash: str = ""
    dtype: str = "float64"
    complex_as: str = "reim"
    orders: dict | None = None  # engine orders (activemount.order_sweep): freq is the rpm axis

    def key(self) -> str:
        doc = {"topology": self.topology, "quantity": self.quantity,
               "positions": list(self.positions), "sample": self.sample, "count": self.count,
               "seed": self.seed, "force": self.force, "actuator": self.actuator,
               "vary": [[r.name, r.start, r.stop, r.n, r.log] for r in self.vary],
               "freq": [self.freq.start, self.freq.stop, self.freq.n, self.freq.log],
               "fixed": self.fixed, "derivation_hash": self.derivation_hash,
               "dtype": self.dtype, "complex": self.complex_as, "store": "zarr-v2/1"}
        if self.orders is not None:
            doc["orders"] = self.orders
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


# --- the plan: sizes, layout and chunk parameters, computed before anything is allocated ---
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


def _cf_units(u: str) -> str:
    """pint-style units as UDUNITS strings (``kg*m**2`` -> ``kg m2``)."""
    return u.replace("**", "").replace("*", " ")


def _variables(quantity: str, complex_as: str) -> dict:
    """(variable name -> trailing dims) of what is stored for the quantity."""
    if quantity.startswith("order-"):
        return order_sweep.variables(quantity, complex_as)
    if quantity == "modes":
        return {"natural_frequency_hz": ("mode",), "damping_ratio": ("mode",)}
    if quantity == "response":
        pair = ("response_re_m", "response_im_m") if complex_as == "reim" else \
            ("response_amp_m", "response_phase_deg")
        return {pair[0]: ("position",), pair[1]: ("position",), "rms_m": ("position",)}
    pair = ("force_amplitude_n", "force_phase_deg") if complex_as == "magphase" else \
        ("force_re_n", "force_im_n")
    out = {pair[0]: ("case",), pair[1]: ("case",)}
    if quantity == "cases":
        out.update({"rms_before_m": ("position",), "rms_after_m": ("case", "position")})
    return out


def _output_layout(spec: SweepSpec):
    """(variable name -> trailing dims) for the chosen quantity."""
    return _variables(spec.quantity, spec.complex_as)


@dataclass
class _Plan:
    spec: SweepSpec
    layout: object  # store.Layout
    set_dims: tuple
    set_shape: tuple
    freq_hz: np.ndarray | None
    axes: dict  # grid: name -> axis values
    base: np.ndarray
    param_index: dict
    lhs_u: np.ndarray | None = None

    @property
    def n_sets(self) -> int:
        return math.prod(self.set_shape)

    def params(self, region: tuple) -> np.ndarray:
        """Parameter matrix (sets of the chunk ``region``, NPARAM), SI."""
        sl = region[:len(self.set_dims)]
        spec = self.spec
        if spec.sample == "grid":
            sub = [self.axes[r.name][s] for r, s in zip(spec.vary, sl, strict=True)]
            mesh = np.meshgrid(*sub, indexing="ij") if sub else []
            n = math.prod(s.stop - s.start for s in sl)
            cols = {r.name: m.reshape(-1) for r, m in zip(spec.vary, mesh, strict=True)}
        else:
            a, b = sl[0].start, sl[0].stop
            n = b - a
            cols = self.sample_values(a, b)
        P = np.tile(self.base, (n, 1))
        for name, v in cols.items():
            P[:, self.param_index[name]] = v
        return P

    def sample_values(self, a: int, b: int) -> dict:
        """Values of the varied parameters for samples ``a:b`` (seeded, any block of them)."""
        spec = self.spec
        d = len(spec.vary)
        if spec.sample == "random":
            # the same numbers as default_rng(seed).random((count, d)), from row a on
            bitgen = np.random.PCG64(spec.seed)
            bitgen.advance(a * d)
            u = np.random.Generator(bitgen).random((b - a, d))
        else:
            u = self.lhs_u[a:b]
        vals = {}
        for i, r in enumerate(spec.vary):
            if r.log:
                vals[r.name] = np.exp(np.log(r.start) + u[:, i] * (np.log(r.stop)
                                                                     - np.log(r.start)))
            else:
                vals[r.name] = r.start + u[:, i] * (r.stop - r.start)
        return vals

    def freqs(self, region: tuple) -> np.ndarray:
        if self.freq_hz is None:
            return np.zeros(1)
        return self.freq_hz[region[-1]]

    def where(self, region: tuple, local: tuple) -> str:
        """``k_m2z=1e+05, freq=400 Hz`` of an element of a chunk (for error messages)."""
        idx = [s.start + int(k) for s, k in zip(region, local, strict=False)]
        parts = []
        spec = self.spec
        if spec.sample == "grid":
            for r, k in zip(spec.vary, idx, strict=False):
                parts.append(f"{r.name}={self.axes[r.name][k]:.6g}")
        else:
            vals = self.sample_values(idx[0], idx[0] + 1)
            parts.append(f"sample {idx[0]} (" + ", ".join(f"{n}={v[0]:.6g}"
                                                          for n, v in vals.items()) + ")")
        if self.freq_hz is not None:
            parts.append(f"rpm={self.freq_hz[idx[-1]]:.6g}" if spec.orders is not None else
                         f"freq={self.freq_hz[idx[-1]]:.6g} Hz")
        return ", ".join(parts)


def _case_table(model) -> tuple[dict, dict]:
    """(case number -> target position, case number -> description) of the zeroing cases the
    topology declares (``[[cases]]``, :func:`activemount.control.zeroing.declared_cases`);
    empty without."""
    cases = declared_cases(model)
    return ({n: c.target for n, c in cases.items()}, {n: c.label for n, c in cases.items()})


def _per_point_bytes(quantity: str, npos: int, k, dtype_size: int, nvars_trail: int,
                     nt: int) -> int:
    """Working memory of one (set, frequency) point in a chunk: kernel outputs + stored copies
    (``nt`` zeroing cases)."""
    if quantity == "modes":  # coefficients, M, C, K, transforms, eigenvectors
        raw = 8 * (k.NCOEF + 6 * k.NDOF**2 + 3 * k.NDOF)
    elif quantity == "response":
        raw = 3 * 8 * npos * 2  # re, im, rms and the magnitude/phase or cast copies
    else:
        raw = 16 * nt + 8 * k.NOUTPUT + 8 * nt * k.NOUTPUT + 2 * 8 * nt + 8 * npos \
            + 8 * nt * npos
    return raw + dtype_size * nvars_trail


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def _plan(model, spec: SweepSpec, chunk_points: int, out_path: Path | None):
    """Sizes, guards, layout — no array larger than a grid axis is allocated here."""
    from ..params import KIND_UNITS
    from .store import Coord, Layout, Var

    k = model.kernels
    quantity = spec.quantity
    names = [r.name for r in spec.vary]
    if spec.sample == "grid":
        set_dims, set_shape = tuple(names), tuple(int(r.n) for r in spec.vary)
    else:
        set_dims, set_shape = ("sample",), (int(spec.count),)
    axis = "freq" if spec.orders is None else "rpm"  # engine orders: rpm in place of freq
    nw = 1 if quantity == "modes" else int(spec.freq.n)
    lead_dims = set_dims + (() if quantity == "modes" else (axis,))
    lead_shape = set_shape + (() if quantity == "modes" else (nw,))
    points = math.prod(lead_shape)
    cases = _case_table(model)[0] if quantity in ("control-force", "cases") else {}
    trail = {"position": len(spec.positions), "case": len(cases), "mode": k.NDOF}
    if spec.orders is not None:
        trail.update(order_sweep.trail_sizes(spec.orders))
    variables = _variables(quantity, spec.complex_as)
    dsize = np.dtype(spec.dtype).itemsize
    trail_items = sum(math.prod(trail[d] for d in dims) for dims in variables.values())
    data_bytes = points * trail_items * dsize
    axis_bytes = 8 * (sum(set_shape) if spec.sample == "grid" else 0) + 8 * nw
    sample_bytes = 8 * set_shape[0] * (1 + len(names)) if spec.sample != "grid" else 0
    lhs_bytes = 8 * 4 * set_shape[0] * max(1, len(names)) if spec.sample == "lhs" else 0
    per_point = (_per_point_bytes(quantity, len(spec.positions), k, dsize, trail_items,
                                  len(cases))
                 if spec.orders is None else order_sweep.point_bytes(
                     quantity, spec.orders, len(spec.positions), dsize, trail_items))
    chunk_points = max(1, min(int(chunk_points), CHUNK_BYTES // per_point))
    chunk_lead = Layout.chunk_shape(lead_shape, chunk_points)
    chunk_pts = math.prod(chunk_lead)
    chunk_bytes = chunk_pts * per_point + 8 * k.NPARAM * chunk_pts
    avail = _available_memory()
    for name, n in list(zip(set_dims, set_shape, strict=True)) + [(axis, nw)]:
        if (spec.sample == "grid" or name == axis) and 8 * n > MEMORY_FRACTION * avail / 4:
            raise ActivemountError(
                f"{'freq' if name == 'freq' else f'vary[{name!r}]'}: {n:,} values need "
                f"{_gib(8 * n)} for the axis alone ({avail / 2**30:.1f} GiB of memory are "
                f"available); give a smaller N")
    fixed_bytes = axis_bytes + lhs_bytes + (sample_bytes if out_path is None else 0)
    what = (f"{points:,} points x {trail_items} values ({spec.dtype}) = {_gib(data_bytes)}")
    if out_path is not None:
        final, store_path = _out_paths(out_path)
        need = data_bytes + sample_bytes + (data_bytes + sample_bytes if final.suffix == ".nc"
                                            else 0)
        free = _free_disk(store_path) + _usage(store_path) + \
            (_usage(final) if final != store_path else 0)
        if need > free:
            raise ActivemountError(
                f"sweep: the output needs up to {_gib(need)} of disk ({what}, uncompressed"
                f"{'; the .nc and its store side by side' if final.suffix == '.nc' else ''}) "
                f"but {_gib(free)} are free at {store_path.parent}; fewer points or "
                f"`positions`, `dtype` float32, or `out` on a larger disk")
    if out_path is None:
        need = data_bytes + fixed_bytes + chunk_bytes
        if need > MEMORY_FRACTION * avail:
            raise ActivemountError(
                f"sweep: the result needs {_gib(need)} in memory ({what}), more than half the "
                f"{_gib(avail)} available; stream it to a store with `out` FILE.zarr (bounded "
                f"memory), or fewer points, fewer `positions`, `dtype` float32")
    elif chunk_bytes + fixed_bytes > MEMORY_FRACTION * avail:
        raise ActivemountError(
            f"sweep: one chunk needs {_gib(chunk_bytes + fixed_bytes)} in memory, more than "
            f"half the {_gib(avail)} available; fewer frequencies, fewer `positions`, or a "
            f"smaller `count` for lhs sampling")

    # arrays from here on: grid axes, frequencies, LHS draws (all guarded above)
    axes = {r.name: r.values() for r in spec.vary} if spec.sample == "grid" else {}
    freq_hz = None if quantity == "modes" else spec.freq.values()
    coords = []
    for r in spec.vary:
        attrs = {"units": _cf_units(KIND_UNITS[model.params.kinds[r.name]]),
                 "long_name": f"parameter {r.name}"}
        if spec.sample == "grid":
            coords.append(Coord(r.name, r.name, r.n, "<f8", attrs,
                                lambda a, b, v=axes[r.name]: v[a:b]))
    plan = _Plan(spec, None, set_dims, set_shape, freq_hz, axes, model.params.array(),
                 {n: i for i, n in enumerate(k.PARAM_NAMES)})
    if spec.sample == "lhs":
        from scipy.stats import qmc

        d = len(spec.vary)
        plan.lhs_u = qmc.LatinHypercube(d=max(d, 1), seed=spec.seed).random(spec.count)[:, :d]
    if spec.sample != "grid":
        coords.append(Coord("sample", "sample", spec.count, "<i8",
                            {"long_name": "sample number"},
                            lambda a, b: np.arange(a, b, dtype=np.int64)))
        for r in spec.vary:
            coords.append(Coord(r.name, "sample", spec.count, "<f8",
                                {"units": _cf_units(KIND_UNITS[model.params.kinds[r.name]]),
                                 "long_name": f"parameter {r.name} of the sample"},
                                lambda a, b, n=r.name: plan.sample_values(a, b)[n]))
    if spec.orders is not None:
        coords += order_sweep.coords(spec.orders, Coord, freq_hz)
    elif freq_hz is not None:
        coords.append(Coord("freq", "freq", nw, "<f8",
                            {"units": "Hz", "long_name": "excitation frequency"},
                            lambda a, b: freq_hz[a:b]))
    pos = list(spec.positions)
    if pos:  # not for modes (no position)
        coords.append(Coord("position", "position", len(pos), f"<U{max(map(len, pos))}",
                            {"long_name": "output position"}, lambda a, b: np.array(pos[a:b])))
    if quantity in ("control-force", "cases"):
        numbers = sorted(cases)
        targets = [cases[c] for c in numbers]
        coords.append(Coord("case", "case", len(numbers), "<i8",
                            {"long_name": "zeroing case (the study's): the position zeroed"},
                            lambda a, b: np.array(numbers[a:b], dtype=np.int64)))
        coords.append(Coord("case_target", "case", len(cases),
                            f"<U{max(map(len, targets))}",
                            {"long_name": "position the Case's control force zeroes"},
                            lambda a, b: np.array(targets[a:b])))
    if quantity == "modes":
        coords.append(Coord("mode", "mode", k.NDOF, "<i8", {"long_name": "mode number"},
                            lambda a, b: np.arange(a + 1, b + 1, dtype=np.int64)))
    aux = [c.name for c in coords if c.name != c.dim]
    aux += [order_sweep.FREQ_VAR] if spec.orders is not None else []  # read as a coordinate
    vars_ = []
    for name, dims in variables.items():
        units, long_name = (VAR_INFO if spec.orders is None else order_sweep.VAR_INFO)[name]
        attrs = {"units": units, "long_name": long_name}
        if name in VAR_COMMENTS:
            attrs["comment"] = VAR_COMMENTS[name]
        if any(n != name for n in aux):
            attrs["coordinates"] = " ".join(n for n in aux if n != name)
        vars_.append(Var(name, dims, tuple(trail[d] for d in dims), attrs))
    plan.layout = Layout(lead_dims, lead_shape, chunk_lead, vars_, coords,
                         np.dtype(spec.dtype).str)
    plan.data_bytes = data_bytes
    plan.coord_bytes = axis_bytes + sample_bytes
    return plan


# --- evaluation of one chunk (what a Dask worker runs) ---------------------------------------
def evaluate_chunk(topology: str, params: np.ndarray, freq_hz: np.ndarray, quantity: str,
                   positions: tuple, force: float, actuator: str | None,
                   complex_as: str | None = None, orders: dict | None = None) -> dict:
    """Evaluate one chunk of parameter sets (rows of ``params``, SI) over ``freq_hz``.

    Runs entirely in the generated batched kernels (parallel over sets) and returns plain
    ``(sets, frequencies, ...)`` float64 arrays.  ``complex_as`` picks re/im or amplitude/
    phase for the complex outputs (default: re/im for the response, amplitude/phase for
    the control forces).  ``orders`` (:mod:`activemount.order_sweep`): ``freq_hz`` is the
    engine speed [rpm] and the quantity an order quantity.
    """
    from ..model.core import Model

    if orders is not None:
        return order_sweep.evaluate_chunk(topology, params, freq_hz, quantity, positions,
                                          complex_as, orders)

    model = Model(topology)
    k = model.kernels
    params = np.ascontiguousarray(params, dtype=np.float64)
    ns = params.shape[0]
    omega = np.ascontiguousarray(2 * np.pi * np.asarray(freq_hz, dtype=float))
    pos_idx = np.array([k.OUTPUT_NAMES.index(p) for p in positions], dtype=np.int64)
    if quantity == "modes":
        out = np.empty((ns, k.NDOF))
        k.natural_frequencies_batch(params, out)
        return {"natural_frequency_hz": out, "damping_ratio": modal_damping_ratios(k, params)}
    u = model.input_vector(force)
    if quantity == "response":
        shape = (ns, omega.size, pos_idx.size)
        re, im, rms = np.empty(shape), np.empty(shape), np.empty(shape)
        k.response_batch(omega, params, u, pos_idx, re, im, rms)
        if complex_as == "magphase":
            return {"response_amp_m": np.hypot(re, im),
                    "response_phase_deg": np.degrees(np.arctan2(im, re)), "rms_m": rms}
        return {"response_re_m": re, "response_im_m": im, "rms_m": rms}
    act = actuator or model.actuators[0]
    ua = np.zeros(k.NINPUT, np.complex128)
    ua[k.INPUT_NAMES.index(act)] = 1.0
    cases = _case_table(model)[0]
    targets = np.array([k.OUTPUT_NAMES.index(cases[c]) for c in sorted(cases)], dtype=np.int64)
    nt = targets.size
    f = np.empty((ns, omega.size, nt), np.complex128)
    rb = np.empty((ns, omega.size, k.NOUTPUT))
    ra = np.empty((ns, omega.size, nt, k.NOUTPUT))
    k.cases_batch(omega, params, u, ua, targets, f, rb, ra)
    if complex_as == "reim":
        out = {"force_re_n": f.real.copy(), "force_im_n": f.imag.copy()}
    else:
        out = {"force_amplitude_n": np.abs(f), "force_phase_deg": np.degrees(np.angle(f))}
    if quantity == "cases":
        out["rms_before_m"] = rb[..., pos_idx]
        out["rms_after_m"] = ra[..., pos_idx]
    return out


def modal_damping_ratios(k, params: np.ndarray, zero_tol: float = 1e-9) -> np.ndarray:
    """Modal damping ratios phi^T C phi / (2 omega phi^T M phi) per parameter set, (NS, NDOF).

    The modes of (K, M) in ascending order (those of ``natural_frequencies_batch`` and
    :meth:`activemount.Model.modes`), by a batched symmetric eigen-solve after the Cholesky
    congruence M = R R^T.  A mode without stiffness (eigenvalue below ``zero_tol`` times the
    largest, 0 Hz) has no damping ratio: 0 is stored (``Model.modes`` gives NaN).
    """
    ns, n = params.shape[0], k.NDOF
    c = np.empty((ns, k.NCOEF))
    for s in range(ns):
        k.coefficients(params[s], c[s])

    def block(off):
        return c[:, off:off + n * n].reshape(ns, n, n)

    Rinv = np.linalg.inv(np.linalg.cholesky(block(k.OFF_M)))
    RinvT = np.swapaxes(Rinv, 1, 2)
    S = Rinv @ block(k.OFF_K) @ RinvT
    lam, Y = np.linalg.eigh(0.5 * (S + np.swapaxes(S, 1, 2)))
    cr = np.einsum("sir,sij,sjr->sr", Y, Rinv @ block(k.OFF_C) @ RinvT, Y)  # phi^T M phi = 1
    zero = lam < zero_tol * np.maximum(np.abs(lam).max(axis=1, keepdims=True), 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = cr / (2 * np.sqrt(np.where(zero, 1.0, lam)))
    return np.where(zero, 0.0, zeta)


def compute_chunk(topology: str, params: np.ndarray, freq_hz: np.ndarray, quantity: str,
                  positions: tuple, force: float, actuator: str | None, complex_as: str,
                  dtype: str, lead: tuple, orders: dict | None = None) -> dict:
    """:func:`evaluate_chunk` shaped to the chunk's block ``lead`` and cast to ``dtype``."""
    with np.errstate(over="ignore", invalid="ignore"):  # non-finite values are refused after
        raw = evaluate_chunk(topology, params, freq_hz, quantity, positions, force, actuator,
                             complex_as, orders)
        out = {}
        for name, a in raw.items():
            trail = a.shape[1:] if quantity == "modes" else a.shape[2:]
            out[name] = np.ascontiguousarray(a.reshape(tuple(lead) + trail), dtype=dtype)
    return out


def _available_memory() -> int:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES"))


def _usage(path: Path) -> int:
    """Bytes a previous run already put at ``path`` (a file or a store folder)."""
    if path.is_file():
        return path.stat().st_size
    if not path.is_dir():
        return 0
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def _free_disk(path: Path) -> int:
    probe = path
    while not probe.exists():
        probe = probe.parent
    return shutil.disk_usage(probe if probe.is_dir() else probe.parent).free


# --- the run --------------------------------------------------------------------------------
@dataclass
class SweepRun:
    """What a sweep did: the dataset, and the counts and times a user should see."""

    _dataset: object
    points: int
    points_computed: int = 0
    chunks: int = 0
    chunks_verified: int = 0
    out: Path | None = None
    store: Path | None = None
    stored_bytes: int = 0
    data_bytes: int = 0
    content_sha256: str | None = None
    table: Path | None = None
    table_rows: int = 0
    table_note: str = ""
    finished_before: bool = False
    seconds: dict = field(default_factory=dict)
    dims: dict = field(default_factory=dict)
    variables: list = field(default_factory=list)
    _opener: object = None

    @property
    def dataset(self):
        """The labelled dataset (opened lazily from ``out``: xarray loads only when asked)."""
        if self._dataset is None and self._opener is not None:
            self._dataset = self._opener()
        return self._dataset

    @dataset.setter
    def dataset(self, ds):
        self._dataset = ds


def sweep(model, vary: dict | list, freq="400", quantity: str = "response", positions=None,
          sample: str = "grid", count: int | None = None, seed: int = 0, force: float = 10.0,
          actuator: str | None = None, out=None, overwrite: bool = False,
          scheduler: str | None = None, workers: int | None = None, progress: bool = True,
          chunk_points: int = CHUNK_POINTS, command: str | None = None, table: str = "auto",
          dtype: str = "float64", complex_as: str | None = None, force_workers: bool = False,
          orders=None):
    """Evaluate a quantity over a parameter grid or sample and return an xarray Dataset.

    Parameters
    ----------
    model : Model
        Topology and the fixed parameters (every parameter not varied).
    vary : dict or list
        ``{name: "START:STOP:N[:log]"}`` (values may carry units) or a list of such
        ``"NAME=..."`` strings; any parameter of the topology, each at most once.
    freq : str
        ``START:STOP:N[:log]`` in Hz, or one value (ignored for ``quantity="modes"``).
    quantity : {"response", "control-force", "cases", "modes"}
        Fundamental phasor (``response_re_m`` + i ``response_im_m``, phase relative to the
        excitation) and RMS per position; the Case 1-4 zeroing forces; those
        plus RMS before/after per position; undamped natural frequencies.
    positions : sequence of str, optional
        Positions reported (default all).
    sample : {"grid", "random", "lhs"}
        Cartesian grid (one dimension per varied parameter) or ``count`` random / Latin-
        hypercube samples (dimension ``sample``), seeded.
    out : path, optional
        ``FILE.zarr`` (the chunked, compressed store itself) or ``FILE.nc`` (netCDF4, exported
        from a verified store ``FILE.nc.parts.zarr`` at the end).  Chunks are written as they
        finish, so memory stays bounded and running the same command again resumes; the
        returned dataset is then read lazily from ``out``.
    scheduler : str, optional
        Dask scheduler address (trusted only: Dask unpickles what comes back), or ``"local"``
        for a LocalCluster of ``workers`` workers in this process (capped to the cores unless
        ``force_workers``).
    table : {"auto", "csv", "parquet", "none"}
        Also write a flat table next to ``out`` (auto: CSV up to 10^6 rows).
    dtype : {"float64", "float32"}
        Stored precision.
    complex_as : {"reim", "magphase"}, optional
        Complex outputs as real/imaginary parts or amplitude/phase [deg] (default: re/im for
        the response, amplitude/phase for the forces).
    orders : activemount.order_sweep.OrderSweep, optional
        Engine orders, with ``vary`` ``rpm=START:STOP:N[:log]`` as the last axis in place of
        ``freq``: each order's response (``quantity="response"``) or least-squares force and
        residual (``"control-force"``) at ``o rpm / 60`` Hz (``freq`` and ``force`` are not
        used); see :mod:`activemount.order_sweep`.

    Returns
    -------
    xarray.Dataset
    """
    return run_sweep(model, vary, freq, quantity, positions, sample, count, seed, force,
                     actuator, out, overwrite, scheduler, workers, progress, chunk_points,
                     command, table, dtype, complex_as, force_workers, orders).dataset


def _parse_vary(vary) -> dict:
    if isinstance(vary, dict):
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


_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ws|wss|ucx|inproc)://)?"
                      r"(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)(?::\d{1,5})?/?$")


def check_scheduler(scheduler: str | None) -> None:
    """A one-line error unless ``scheduler`` is ``local`` or a plausible Dask address."""
    if scheduler is None or scheduler == "local":
        return
    if not _ADDRESS.match(scheduler) or "://" not in scheduler and ":" not in scheduler:
        raise ActivemountError(f"scheduler: {scheduler!r} is not a Dask scheduler address; "
                               f"give tcp://HOST:PORT (a trusted scheduler) or local")


def _out_paths(out: Path) -> tuple[Path, Path]:
    """(the final output, the store the chunks stream into)."""
    if out.suffix == ".zarr":
        return out, out
    return out, out.with_name(out.name + ".parts.zarr")


def check_out(out) -> Path | None:
    """Validate ``out`` before any work: suffix, folder, writability."""
    if out is None:
        return None
    p = Path(out)
    if p.suffix not in OUT_SUFFIXES or not p.stem:
        raise ActivemountError(f"out: {p.name!r} must end in .zarr (the chunked store) or "
                               f".nc (netCDF4)")
    if p.suffix == ".nc" and p.is_dir():
        raise ActivemountError(f"out: {str(p)!r} is a folder; give a file name")
    if p.suffix == ".zarr" and p.exists() and not p.is_dir():
        raise ActivemountError(f"out: {str(p)!r} is a file, not a zarr store; choose "
                               f"another name")
    probe = p.parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ActivemountError(f"out: {str(probe)!r} is a file, not a folder; choose another "
                               f"path")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ActivemountError(f"out: cannot write in {str(probe)!r}; choose a writable "
                               f"folder")
    return p


def run_sweep(model, vary, freq="400", quantity="response", positions=None, sample="grid",
              count=None, seed=0, force=10.0, actuator=None, out=None, overwrite=False,
              scheduler=None, workers=None, progress=True, chunk_points=CHUNK_POINTS,
              command=None, table="auto", dtype="float64", complex_as=None,
              force_workers=False, orders=None) -> SweepRun:
    """:func:`sweep`, returning a :class:`SweepRun` (counts, times, files) with the dataset."""
    t_start = time.perf_counter()
    k = model.kernels
    vary = _parse_vary(vary)
    if quantity not in QUANTITIES:
        raise ActivemountError(f"quantity: {quantity!r} is not one of {', '.join(QUANTITIES)}"
                               f"{suggest(quantity, QUANTITIES)}")
    prep = None  # engine orders: vary's rpm becomes the last axis in place of freq
    if orders is not None or order_sweep.AXIS in vary:
        prep = order_sweep.prepare(model, vary, quantity, orders, actuator)
    if sample not in SAMPLES:
        raise ActivemountError(f"sample: {sample!r} is not one of {', '.join(SAMPLES)}")
    if dtype not in DTYPES:
        raise ActivemountError(f"dtype: {dtype!r} is not one of {', '.join(DTYPES)}")
    if complex_as is not None and complex_as not in COMPLEX:
        raise ActivemountError(f"complex_as: {complex_as!r} is not one of {', '.join(COMPLEX)}")
    if table not in TABLES:
        raise ActivemountError(f"table: {table!r} is not one of {', '.join(TABLES)}")
    if sample == "grid" and count is not None:
        raise ActivemountError("count: only with `sample` random or lhs (a grid's size is "
                               "the product of the `vary` N's)")
    if sample != "grid" and (count is None or isinstance(count, bool) or int(count) != count
                             or count <= 0):
        raise ActivemountError(f"count: {sample} sampling needs `count` N with N >= 1")
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers
                                or workers < 1):
        raise ActivemountError(f"workers: must be >= 1, got {workers}")
    check_scheduler(scheduler)
    out_path = check_out(out)
    ranges = []
    for name, text in vary.items():
        if name not in k.PARAM_NAMES:
            raise ActivemountError(f"vary: unknown parameter {name!r}"
                                   f"{suggest(name, k.PARAM_NAMES)}; `Model.params.names` lists "
                                   f"them")
        r = parse_range(text, f"vary[{name!r}]", model.params.kinds[name],
                        need_n=(sample == "grid"))
        r.name = name
        ranges.append(r)
    fr = parse_range(freq, "freq") if prep is None else prep.rpm
    if quantity != "modes" and fr.start <= 0:
        raise ActivemountError(f"freq: frequencies must be > 0 Hz, got {fr.start:g}")
    if quantity != "modes" and fr.n is None:
        raise ActivemountError("freq: expected START:STOP:N[:log] or one value")
    if quantity == "modes":
        fr = Range("freq", 0.0, 0.0, 1, False)
    positions = tuple(positions) if positions else tuple(k.OUTPUT_NAMES)
    if quantity == "modes" or prep is not None and prep.quantity == "order-control":
        positions = ()  # modes (and the order forces) have no position dimension
    for p in positions:
        if p not in k.OUTPUT_NAMES:
            raise ActivemountError(f"positions: unknown position {p!r}"
                                   f"{suggest(p, k.OUTPUT_NAMES)}")
    if len(set(positions)) != len(positions):
        raise ActivemountError("positions: a position is given twice; give distinct positions")
    if quantity in ("control-force", "cases") and prep is None:
        if not model.actuators:
            raise ActivemountError(f"quantity: {model.topology} has no actuator")
        if actuator is not None and actuator not in model.actuators:
            raise ActivemountError(f"actuator: {actuator!r} is not an actuator of "
                                   f"{model.topology}{suggest(actuator, model.actuators)}")
        cases = _case_table(model)[0]
        if not cases:
            raise ActivemountError(f"quantity: {quantity} needs zeroing cases ([[cases]] in the "
                                   f"topology file) "
                                   f"and {model.topology} has none; use response (or "
                                   f"`orders` with control-force)")
    if not math.isfinite(float(force)):
        raise ActivemountError(f"force: must be finite, got {force!r}")
    if complex_as is None:
        complex_as = "reim" if quantity == "response" else "magphase"
    fixed = {n: model.params[n] for n in k.PARAM_NAMES if n not in vary}
    spec = SweepSpec(model.topology, ranges, fr, quantity, positions, sample,
                     None if sample == "grid" else int(count), seed, float(force), actuator,
                     fixed, k.DERIVATION_HASH, dtype, complex_as)
    if prep is not None:
        spec.quantity, spec.actuator, spec.orders = prep.quantity, None, prep.doc
    for r in ranges:  # validates the range ends with the parameter's own rules
        for end in (r.start, r.stop):
            parameter_value(r.name, model.params.kinds[r.name], float(end), f"vary[{r.name!r}]")
    if table == "parquet" and out_path is not None:
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ActivemountError("table: parquet needs pyarrow (pip install pyarrow); use "
                                   "`table` csv or none") from None
    plan = _plan(model, spec, chunk_points, out_path)
    lay = plan.layout
    if spec.sample == "grid":
        for r in ranges:
            _validate_axis(model, r.name, plan.axes[r.name])
    attrs = _dataset_attrs(model, spec, ranges, command)
    if prep is not None:
        attrs = order_sweep.dataset_attrs(attrs, spec)
    key = spec.key()
    run = SweepRun(None, math.prod(lay.lead_shape), chunks=lay.n_chunks,
                   data_bytes=plan.data_bytes, out=out_path)
    run.dims = dict(zip(lay.lead_dims, lay.lead_shape, strict=True))
    for v in lay.variables:
        run.dims.update(zip(v.trail_dims, v.trail_shape, strict=True))
    run.variables = [v.name for v in lay.variables]
    nworkers = _workers(scheduler, workers, force_workers)
    if out_path is None:
        data = _compute(plan, model, list(range(lay.n_chunks)), None, progress, scheduler,
                        nworkers, run)
        run.dataset = _assemble(plan, data, attrs)
        run.seconds["total"] = time.perf_counter() - t_start
        return run
    from .store import OutputLock

    lock = OutputLock(out_path)
    lock.acquire()
    try:
        if lock.stale_pid:
            warnings.warn(f"out: took over the lock of pid {lock.stale_pid}, which is no "
                          f"longer running", RuntimeWarning, stacklevel=2)
        _run_to_store(plan, model, key, attrs, out_path, overwrite, progress, scheduler,
                      nworkers, table, run)
    finally:
        lock.release()
    run.seconds["total"] = time.perf_counter() - t_start
    return run


def _workers(scheduler, workers, force_workers) -> int | None:
    """Kernel threads (in process) or LocalCluster processes, capped to this machine's cores
    (a LocalCluster: unless ``force_workers``; threads never exceed Numba's pool).  A remote
    cluster's workers are its own: ``workers`` only sizes the chunks in flight."""
    if workers is None:
        return None
    if scheduler is None:
        import numba

        limit = int(numba.config.NUMBA_NUM_THREADS)
        if workers > limit:
            warnings.warn(f"workers: {workers} capped to the {limit} kernel threads of this "
                          f"machine (NUMBA_NUM_THREADS; in process `force_workers` cannot "
                          f"raise it)", RuntimeWarning, stacklevel=3)
            return limit
        return int(workers)
    cores = os.cpu_count() or 1
    if scheduler == "local" and workers > cores and not force_workers:
        warnings.warn(f"workers: {workers} capped to the {cores} cores of this machine "
                      f"(`force_workers` keeps {workers})", RuntimeWarning, stacklevel=3)
        return cores
    return int(workers)


def _dataset_attrs(model, spec: SweepSpec, ranges, command) -> dict:
    return {
        "title": f"activemount sweep of {model.topology}: {spec.quantity}",
        "Conventions": "CF-1.10",
        "source": f"activemount {__version__} generated kernels ({spec.topology}, derivation "
                  f"{model.kernels.DERIVATION_HASH[:12]})",
        "topology": model.topology, "derivation_hash": model.kernels.DERIVATION_HASH,
        "activemount_version": __version__, "quantity": spec.quantity, "sample": spec.sample,
        "seed": spec.seed, "force_n": float(spec.force), "actuator": spec.actuator or "",
        "dtype": spec.dtype, "complex": spec.complex_as,
        "fixed_parameters_si": json.dumps(spec.fixed, sort_keys=True),
        "varied": json.dumps({r.name: [r.start, r.stop, r.n, r.log] for r in ranges}),
        "case_labels": json.dumps(_case_table(model)[1]),
        "command": command if command is not None else " ".join(sys.argv),
        "sweep_key": spec.key(),
    }


def _run_to_store(plan, model, key, attrs, out_path, overwrite, progress, scheduler, nworkers,
                  table, run: SweepRun) -> None:
    from . import store as st

    lay = plan.layout
    final, store_path = _out_paths(out_path)
    run.store = store_path
    table_path = _table_path(out_path, table)
    st.remove_stale_temps(out_path.parent, [out_path.name, out_path.name + ".lock",
                                         out_path.stem + ".csv", out_path.stem + ".parquet"])
    if overwrite and final.suffix == ".nc":
        final.unlink(missing_ok=True)
    if final.suffix == ".nc" and final.exists():
        t0 = time.perf_counter()
        status, why = st.verify_netcdf(final, key, lay)  # why: the content hash when "ok"
        run.seconds["open"] = time.perf_counter() - t0
        if status == "ok":
            if store_path.exists():
                shutil.rmtree(store_path, ignore_errors=True)
            run.finished_before = True
            run.chunks_verified = lay.n_chunks
            run._opener = lambda: st.open_dataset(final)
            run.content_sha256 = why
            run.stored_bytes = final.stat().st_size
            _maybe_table(run, final, lay, table, table_path, progress, exists_ok=True)
            return
        if status in ("different", "foreign"):
            raise ActivemountError(f"out: {final} exists from a different command"
                                   f"{'' if status == 'different' else f' ({why})'}; delete it "
                                   f"or pass `overwrite`")
        warnings.warn(f"out: {final.name} failed its content check ({why}); recomputing it",
                      RuntimeWarning, stacklevel=3)
    fresh = not store_path.exists() and not (final.suffix == ".nc" and final.exists())
    if (table_path is not None and table_path.exists() and fresh and not overwrite
            and _table_rows(lay) <= (TABLE_AUTO_ROWS if table == "auto" else math.inf)):
        raise ActivemountError(f"table: {table_path} exists and is not from this sweep; "
                               f"delete it, pass `overwrite`, or `table` none")
    t0 = time.perf_counter()
    store = st.ChunkStore.open(store_path, key, lay, attrs, overwrite=overwrite)
    store.clean_partials()
    for note in store.notes:
        warnings.warn(note, RuntimeWarning, stacklevel=3)
    run.seconds["open"] = time.perf_counter() - t0
    run.chunks_verified = len(store.records)
    run.finished_before = store.complete
    todo = [i for i in range(lay.n_chunks) if not store.has(i)]
    try:
        _compute(plan, model, todo, store, progress, scheduler, nworkers, run)
    except ActivemountError:
        if fresh and not store.records:
            store.remove()  # nothing of this run is worth keeping
        raise
    t0 = time.perf_counter()
    content = store.content_sha256() if store.complete else store.finish()
    run.content_sha256 = content
    run.seconds["finish"] = time.perf_counter() - t0
    if final.suffix == ".nc":
        t0 = time.perf_counter()
        bar = _progress(progress, run.points, 0, f"write {final.name}")
        try:
            st.export_netcdf(store, final, bar)
        finally:
            bar.close()
        run.stored_bytes = final.stat().st_size
        store.remove()
        run.seconds["export"] = time.perf_counter() - t0
    else:
        try:
            run.stored_bytes = store.stored_bytes()
        except OSError as exc:
            raise st.write_error(exc, final) from None
    run._opener = lambda: st.open_dataset(final)
    _maybe_table(run, final, lay, table, table_path, progress, exists_ok=False)


def _compute(plan, model, todo, store, progress, scheduler, nworkers, run: SweepRun):
    """Evaluate the chunks ``todo``; each result is checked, then stored (or kept)."""
    with small_pages():
        return _compute_chunks(plan, model, todo, store, progress, scheduler, nworkers, run)


_PAGES_LOCK = threading.Lock()
_PAGES_USERS = [0, True]  # sweeps in progress, NumPy's setting before the first


@contextlib.contextmanager
def small_pages():
    """NumPy's arrays on the system's base pages while a sweep runs in this process.

    NumPy asks Linux for transparent huge pages (``madvise(MADV_HUGEPAGE)``) for every array
    of 4 MiB or more (its global state, ``NUMPY_MADVISE_HUGEPAGE``).  A sweep's chunk buffers
    are filled once and freed once written, so huge pages save them no TLB misses, and where
    the host's memory is fragmented the first touch of each one can stall in direct
    compaction: on this machine's VM 0.15-0.3 s of system CPU inside a single 24 MB chunk,
    and 0.95 s against 0.35 s of system CPU for a whole 10^7-point sweep.  The setting is
    process-wide: it is restored when the last concurrent sweep ends, and left alone when
    ``NUMPY_MADVISE_HUGEPAGE`` is set (the user's choice).  Results are unchanged.
    """
    setter = getattr(getattr(getattr(np, "_core", None), "multiarray", None),
                     "_set_madvise_hugepage", None)
    if setter is None or "NUMPY_MADVISE_HUGEPAGE" in os.environ:
        yield
        return
    with _PAGES_LOCK:
        if _PAGES_USERS[0] == 0:
            _PAGES_USERS[1] = setter(False)
        _PAGES_USERS[0] += 1
    try:
        yield
    finally:
        with _PAGES_LOCK:
            _PAGES_USERS[0] -= 1
            if _PAGES_USERS[0] == 0:
                setter(_PAGES_USERS[1])


def _compute_chunks(plan, model, todo, store, progress, scheduler, nworkers, run: SweepRun):
    lay = plan.layout
    spec = plan.spec
    kept: dict = {}
    done_pts = run.points - sum(lay.region_points(i) for i in todo)
    bar = _progress(progress, run.points, done_pts, "sweep")
    args = (spec.positions, spec.force, spec.actuator, spec.complex_as, spec.dtype)
    t0 = time.perf_counter()
    _sleeping_kernel_threads()

    if store is None:  # the result itself, filled chunk by chunk (size guarded by the plan)
        kept = {v.name: np.empty(lay.full_shape(v), dtype=lay.dtype) for v in lay.variables}

    split = {"kernel": 0.0, "check_write": 0.0}  # of "compute": in the kernels, after them
    closing = None  # the Dask cluster's shutdown, in a thread while the last writes finish

    def accept(i, arrays):
        t = time.perf_counter()
        _check_chunk(plan, i, arrays)
        if store is None:
            region = lay.region(i)
            for name, a in arrays.items():
                kept[name][region] = a
        else:  # written while the next chunks compute; recorded once its files are in place
            store.submit(i, arrays)
        run.points_computed += lay.region_points(i)
        bar.update(lay.region_points(i))
        split["check_write"] += time.perf_counter() - t

    try:
        if scheduler:
            closing = _run_dask(scheduler, nworkers, plan, model, args, todo, accept,
                                run.seconds)
        else:
            from concurrent.futures import ThreadPoolExecutor

            def job(i):
                if nworkers:  # Numba's thread count is per calling thread
                    import numba

                    numba.set_num_threads(max(1, min(int(nworkers),
                                                     numba.config.NUMBA_NUM_THREADS)))
                region = lay.region(i)
                P = plan.params(region)
                _validate_sets(model, P)
                lead = tuple(s.stop - s.start for s in region)
                t = time.perf_counter()
                arrays = compute_chunk(model.source, P, plan.freqs(region), spec.quantity,
                                       *args, lead, spec.orders)
                return arrays, time.perf_counter() - t

            # the next chunk computes in a thread while this one is checked and handed to
            # the store (what the GIL-free parts of checking and writing overlap with)
            with ThreadPoolExecutor(1, thread_name_prefix="activemount-kernel") as ex:
                nxt = ex.submit(job, todo[0]) if todo else None
                for n, i in enumerate(todo):
                    arrays, dt = nxt.result()
                    split["kernel"] += dt
                    nxt = ex.submit(job, todo[n + 1]) if n + 1 < len(todo) else None
                    try:
                        accept(i, arrays)
                    except BaseException:
                        if nxt is not None:
                            nxt.cancel()
                        raise
        if store is not None:
            t = time.perf_counter()
            store.drain()
            split["check_write"] += time.perf_counter() - t
        if closing is not None:
            closing.join()
    except KeyboardInterrupt:
        _settle(store)
        bar.close()
        where = ""
        if store is not None:
            where = (f"; {len(store.records)}/{lay.n_chunks} chunks are saved in {store.path} "
                     f"— run the same command again to resume")
        raise KeyboardInterrupt(f"sweep interrupted{where}") from None
    except BaseException:
        _settle(store)
        raise
    finally:
        bar.close()
    run.seconds["compute"] = time.perf_counter() - t0
    if not scheduler:
        run.seconds["kernel"] = split["kernel"]
    run.seconds["check_write"] = split["check_write"]
    return kept


def _sleeping_kernel_threads() -> None:
    """Start Numba's kernel threads with OpenMP's passive wait policy, unless they run already
    or ``OMP_WAIT_POLICY`` is set.

    A sweep's parallel regions are long (a chunk, ~10 ms), so waking sleeping threads costs
    nothing, while threads spinning after a region (OpenMP's default) take the cores the
    checksum, compression and write threads of the previous chunks need (0.1 s of CPU of a
    10^7-point sweep).  OpenMP reads the policy once, when Numba loads it: set for that moment.
    """
    try:
        from numba.np.ufunc import parallel
    except ImportError:  # pragma: no cover - numba is a dependency
        return
    if getattr(parallel, "_is_initialized", True) or "OMP_WAIT_POLICY" in os.environ:
        return
    os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    try:
        import numba

        numba.get_num_threads()  # loads the threading layer
    finally:
        os.environ.pop("OMP_WAIT_POLICY", None)


def _settle(store) -> None:
    """After an error or interrupt: record the chunks whose writes finish, drop the rest."""
    if store is None:
        return
    try:
        store.drain()
    except Exception:
        store.abandon()


#: what a malformed result from a worker asks of the user
MALFORMED_FIX = "; run the workers with this activemount version, or sweep in process"


def _check_chunk(plan, i: int, arrays) -> None:
    """A chunk must have exactly the layout's variables, shapes and dtype, all finite."""
    lay = plan.layout
    region = lay.region(i)
    lead = tuple(s.stop - s.start for s in region)
    if not isinstance(arrays, dict) or sorted(arrays) != sorted(v.name for v in lay.variables):
        raise ActivemountError(f"sweep: chunk {i} came back malformed (variables "
                               f"{sorted(arrays) if isinstance(arrays, dict) else type(arrays)})"
                               f"{MALFORMED_FIX}")
    for v in lay.variables:
        a = arrays[v.name]
        want = lead + tuple(v.trail_shape)
        if not isinstance(a, np.ndarray) or a.shape != want or a.dtype.str != lay.dtype:
            raise ActivemountError(f"sweep: chunk {i} came back malformed ({v.name}: "
                                   f"{getattr(a, 'dtype', type(a))} {getattr(a, 'shape', '')}, "
                                   f"expected {np.dtype(lay.dtype)} {want}){MALFORMED_FIX}")
    for v in lay.variables:
        a = arrays[v.name]
        if not np.isfinite(a).all():
            flat = int(np.flatnonzero(~np.isfinite(a))[0])
            local = np.unravel_index(flat, a.shape)[:len(lead)]
            overflow = " in float32" if np.dtype(lay.dtype).itemsize == 4 else ""
            what = "`force` or `freq`" if plan.spec.orders is None else "`amplitudes`"
            raise ActivemountError(
                f"sweep: {v.name} is not finite{overflow} at {plan.where(region, local)} — the "
                f"model is singular or overflows there (a zero length, a huge {what}); change "
                f"the `vary` range, {what}. Nothing was written for it")


def _assemble(plan, data: dict, attrs: dict):
    """The in-memory dataset of a sweep without ``out`` (size guarded by the plan)."""
    import xarray as xr

    lay = plan.layout
    dvars = {}
    for v in lay.variables:
        arr = data[v.name]
        dims = tuple(lay.lead_dims) + tuple(v.trail_dims)
        a = {n: x for n, x in v.attrs.items() if n != "coordinates"}
        dvars[v.name] = (dims, arr, a)
    coords = {c.name: ((c.dim,), c.values(), c.attrs) for c in lay.coords}
    return order_sweep.as_coordinate(xr.Dataset(dvars, coords=coords, attrs=attrs))


def _validate_axis(model, name, values):
    k = model.kernels
    kind = k.PARAM_KINDS[k.PARAM_NAMES.index(name)]
    if not np.all(np.isfinite(values)):
        raise ActivemountError(f"vary[{name!r}]: non-finite values")
    if kind in ("mass", "inertia") and np.any(values <= 0):
        raise ActivemountError(f"vary[{name!r}]: {kind} must stay > 0 over the range")
    if kind in ("stiffness", "damping") and np.any(values < 0):
        raise ActivemountError(f"vary[{name!r}]: {kind} must stay >= 0 over the range")


def _validate_sets(model, P):
    """Every set must have positive masses and finite geometry (checked vectorised)."""
    k = model.kernels
    for j, name in enumerate(k.PARAM_NAMES):
        _validate_axis(model, name, P[:, j])


# --- the flat table -------------------------------------------------------------------------
def _table_rows(lay) -> int:
    dims = dict(zip(lay.lead_dims, lay.lead_shape, strict=True))
    for v in lay.variables:
        dims.update(zip(v.trail_dims, v.trail_shape, strict=True))
    return math.prod(dims.values())


def _table_path(out_path: Path, table: str) -> Path | None:
    if table == "none":
        return None
    return out_path.with_suffix(".parquet" if table == "parquet" else ".csv")


def _maybe_table(run, final, lay, table, table_path, progress, exists_ok) -> None:
    rows = _table_rows(lay)
    run.table_rows = rows
    if table_path is None:
        run.table_note = "no table (`table` none)"
        return
    if table == "auto" and rows > TABLE_AUTO_ROWS:
        run.table_note = (f"no table: {rows:,} rows > {TABLE_AUTO_ROWS:,} (`table` csv or "
                          f"parquet writes it anyway)")
        return
    if exists_ok and table_path.exists():
        run.table = table_path
        run.table_note = f"{table_path.name} kept ({rows:,} rows)"
        return
    t0 = time.perf_counter()
    _write_table(run.dataset, lay, table_path, progress)
    run.table = table_path
    run.table_note = f"{table_path.name} ({rows:,} rows)"
    run.seconds["table"] = time.perf_counter() - t0


def _write_table(ds, lay, path: Path, progress) -> None:
    """The flat table, chunk by chunk (bounded memory), to a temp name, fsynced, renamed."""
    from ..atomic import write_with
    from .store import _checkpoint, write_error

    bar = _progress(progress, math.prod(lay.lead_shape), 0, f"write {path.name}")
    drop = [c for c in ds.coords if c == "case_target"]

    def frames():
        for i in range(lay.n_chunks):
            sel = dict(zip(lay.lead_dims, lay.region(i), strict=True))
            yield ds.isel(sel).drop_vars(drop).to_dataframe().reset_index()
            bar.update(lay.region_points(i))

    def write_csv(fh):
        for j, df in enumerate(frames()):
            df.to_csv(fh, index=False, header=(j == 0))

    def write_parquet(fh):
        import pyarrow as pa
        import pyarrow.parquet as pq

        writer = None
        for df in frames():
            t = pa.Table.from_pandas(df, preserve_index=False)
            if writer is None:
                writer = pq.ParquetWriter(fh, t.schema)
            writer.write_table(t)
        if writer is not None:
            writer.close()

    def write(fh):
        (write_parquet if path.suffix == ".parquet" else write_csv)(fh)
        _checkpoint("table-written")

    try:
        write_with(path, write)
    except OSError as exc:
        raise write_error(exc, path) from None
    finally:
        bar.close()


# --- progress, Dask -------------------------------------------------------------------------
class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def _progress(enabled: bool, total: int, done: int, desc: str):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="pt", unit_scale=True, desc=desc,
                file=sys.stderr, smoothing=0.1, mininterval=0.5)


def _worker_chunks(threads, topology, quantity, args, orders, jobs):
    """:func:`compute_chunk` of each ``(params, freq_hz, lead)`` in ``jobs`` on a Dask worker,
    with ``threads`` kernel threads (None: all): a list of the chunks' arrays."""
    if threads:
        import numba

        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    return [compute_chunk(topology, P, freq_hz, quantity, *args, lead, orders)
            for P, freq_hz, lead in jobs]


#: chunks per Dask task: as many as fit in this many bytes of results (at least one, at most
#: :data:`DASK_GROUP_MAX`): each task costs its worker, the scheduler and the client ~5 ms of
#: event-loop CPU whatever its size (1.0 s of 12 s of CPU for a 10^8-point sweep in 200 tasks)
DASK_GROUP_BYTES = 64 * 2**20
DASK_GROUP_MAX = 4


def _dask_tasks(chunk_nbytes: int, todo: list, nworkers: int) -> list:
    """``todo`` cut into the chunk lists of Dask tasks, in order: single chunks for the first
    ``nworkers`` and the last ``2 * nworkers`` tasks (the first results arrive, and the last
    ones are written, without waiting for a group), groups in between (as many chunks of
    ``chunk_nbytes`` as fit in :data:`DASK_GROUP_BYTES`, at most :data:`DASK_GROUP_MAX`)."""
    group = max(1, min(DASK_GROUP_MAX, DASK_GROUP_BYTES // max(1, chunk_nbytes)))
    head, tail = nworkers, max(0, len(todo) - 2 * nworkers)
    tasks = [[i] for i in todo[:head]]
    tasks += [todo[k:min(k + group, tail)] for k in range(head, tail, group)]
    return tasks + [[i] for i in todo[max(head, tail):]]


#: ``scheduler="local"``: a LocalCluster of worker processes (True) or of workers in this
#: process (False, the default: no interpreter, import or JIT-cache load per worker and no
#: pickling of the chunks; the kernels release the GIL, so the workers compute side by side
#: while this thread checks and writes the finished chunks)
LOCAL_PROCESSES = False


def import_dask() -> None:
    """Import dask.distributed (0.2 s of CPU, ~90 collections of the cyclic collector) with
    the collector paused, as a command does before its model loads; :func:`_run_dask` imports
    it otherwise.  A failed import is reported there, not here.

    The import holds the GIL throughout, so a thread overlapping it with the model's load
    gains nothing on the critical path and loses to GIL hand-offs (measured: 0.03-0.1 s
    later to the first chunk than importing it in turn); the collections it triggers only
    walk the new modules' objects, which live until the process ends (0.03 s).
    """
    import gc

    if "distributed" in sys.modules:
        return
    enabled = gc.isenabled()
    gc.disable()
    try:
        with contextlib.suppress(Exception), _libyaml():
            import distributed  # noqa: F401
    finally:
        if enabled:
            gc.enable()


@contextlib.contextmanager
def _libyaml():
    """``yaml.safe_load`` through libyaml's ``CSafeLoader`` (the same safe constructors),
    while dask and distributed read their YAML configuration as they import: PyYAML's pure
    Python parser takes 14 ms of the import's 0.18 s for ``distributed.yaml`` and
    ``dask.yaml``, libyaml 1.6 ms.  Without libyaml, nothing changes."""
    try:
        import yaml
    except ImportError:  # dask needs it; its import reports that
        yield
        return
    fast = getattr(yaml, "CSafeLoader", None)
    saved = yaml.safe_load
    if fast is not None:
        yaml.safe_load = lambda stream: yaml.load(stream, Loader=fast)
    try:
        yield
    finally:
        yaml.safe_load = saved


def _run_dask(scheduler, workers, plan, model, args, todo, accept, seconds=None):
    """Chunks on a Dask cluster, a bounded number in flight, each accepted as it finishes.

    Only a trusted scheduler may be named: Dask unpickles what the workers send back.  The
    results are still checked like local ones (variables, shapes, dtype, finite) before use.
    ``seconds`` gets the time to import dask.distributed and to start (or reach) the cluster.
    Returns the thread closing the client (and a LocalCluster) once every chunk is accepted:
    join it when the last writes are done.
    """
    seconds = {} if seconds is None else seconds
    t0 = time.perf_counter()
    import_dask()
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ActivemountError("scheduler: needs dask.distributed (pip install "
                               "'activemount[dask]')") from None
    seconds["dask_import"] = time.perf_counter() - t0
    import dask

    with dask.config.set(IN_PROCESS_DASK if scheduler == "local" and not LOCAL_PROCESSES
                         else LOCAL_DASK if scheduler == "local" else {}):
        return _dask_session(Client, LocalCluster, as_completed, scheduler, workers, plan, model,
                             args, todo, accept, seconds)


#: Dask settings for a LocalCluster: its HTTP servers (which a private cluster's scheduler and
#: workers start anyway, the scheduler's on every interface at port 8787, or another with a
#: warning when that one is taken) serve no routes, so none of their modules is imported
LOCAL_DASK = {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
#: ... and for workers in this process: no statistical profiler sampling every thread (and
#: taking the GIL) every 10 ms, slower event-loop and memory watchdogs (they would only
#: sample threads that spend a whole chunk inside a kernel; the result is the same)
IN_PROCESS_DASK = {**LOCAL_DASK, "distributed.worker.profile.enabled": False,
                   "distributed.admin.tick.interval": "1s",
                   "distributed.admin.tick.limit": "30s",
                   "distributed.admin.system-monitor.interval": "5s",
                   "distributed.worker.memory.monitor-interval": "1s"}


def _dask_session(Client, LocalCluster, as_completed, scheduler, workers, plan, model, args,
                  todo, accept, seconds):
    t0 = time.perf_counter()
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=int(workers or os.cpu_count() or 1),
                               threads_per_worker=1, processes=LOCAL_PROCESSES,
                               dashboard_address=None,  # and its HTTP server on loopback only
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, ValueError, TypeError) as exc:
            msg = " ".join(str(exc).split())[:200]
            raise ActivemountError(f"scheduler: cannot reach {scheduler!r} ({msg})") from None
    seconds["cluster_start"] = time.perf_counter() - t0
    lay = plan.layout
    spec = plan.spec
    # a LocalCluster's workers share this machine's cores: cores / workers kernel threads
    # each (a parallel kernel releases the GIL, so workers in this process run side by side
    # too, without a thread team's barriers per chunk); a remote worker's cores are its own
    threads = max(1, (os.cpu_count() or 1) // int(workers or os.cpu_count() or 1)) \
        if cluster is not None else None
    try:
        nw = max(1, len(client.scheduler_info().get("workers", {})) or int(workers or 1))
        pending = _dask_tasks(lay.chunk_nbytes, list(todo), nw)
        futures = {}
        flight = 0  # chunks submitted and not yet accepted

        def submit():
            nonlocal flight
            chunks, jobs = pending.pop(0), []
            flight += len(chunks)
            for i in chunks:
                region = lay.region(i)
                P = plan.params(region)
                _validate_sets(model, P)
                jobs.append((P, plan.freqs(region), tuple(s.stop - s.start for s in region)))
            fut = client.submit(_worker_chunks, threads, model.source, spec.quantity, args,
                                spec.orders, jobs, pure=False)
            futures[fut] = chunks
            return fut

        def room() -> bool:  # a task queued behind each running one, ~2 chunks per worker
            return bool(pending) and (len(futures) < nw + 1
                                      or flight + len(pending[0]) <= 2 * nw)

        # results are fetched by the client's event loop as tasks finish; the next tasks are
        # submitted before this one's chunks are checked and written, so the workers keep
        # their queue
        first = []
        while room():
            first.append(submit())
        ac = as_completed(first, with_results=True)
        for fut, results in ac:
            chunks = futures.pop(fut)
            fut.release()
            flight -= len(chunks)
            while room():
                ac.add(submit())
            if not isinstance(results, list) or len(results) != len(chunks):
                raise ActivemountError(f"sweep: chunks {chunks} came back malformed "
                                       f"({type(results).__name__} of "
                                       f"{len(results) if isinstance(results, list) else '?'})"
                                       f"{MALFORMED_FIX}")
            for i, arrays in zip(chunks, results, strict=True):
                accept(i, arrays)
    except BaseException:
        _close_dask(client, cluster)
        raise
    # every chunk is accepted: the cluster shuts down (0.01-0.04 s of its event loop) while
    # the store finishes the last writes (threads waiting on the disk)
    closing = threading.Thread(target=_close_dask, args=(client, cluster, True), daemon=True,
                               name="activemount-dask-close")
    closing.start()
    return closing


def _close_dask(client, cluster, quiet: bool = False) -> None:
    """Close the client, then the LocalCluster (``cluster``, or None for a remote one).

    ``quiet``: after a complete run a failure to close changes no result (Dask logs it).
    """
    with contextlib.suppress(Exception) if quiet else contextlib.nullcontext():
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()
