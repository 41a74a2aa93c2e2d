"""The plan of a sweep: its sizes, chunk grid and layout, computed before anything is allocated,
the memory and disk guards, and the parameter sets and checks of each chunk.

:func:`make_plan` refuses (in one line, naming what to change) a sweep whose result or one
chunk would not fit in memory, or whose output would not fit on the disk; the :class:`Plan`
then hands out each chunk's :class:`~activemount.sweep.compute.ChunkJob` (its parameter sets
checked) and checks what comes back (:meth:`Plan.check`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ActivemountError
from ..params import KIND_UNITS
from . import orders as order_sweep
from .compute import ChunkJob
from .layout import Coord, Layout, Var
from .options import out_paths
from .spec import (
    FREQ_DIM,
    VAR_COMMENTS,
    VAR_INFO,
    ResolvedSweep,
    case_table,
    cf_units,
    variables,
)

#: at most this much working memory per chunk (kernel outputs + stored copies)
CHUNK_BYTES = 256 * 2**20
#: refuse a result (no ``out``) or a chunk larger than this fraction of the available memory
MEMORY_FRACTION = 0.5
#: what a malformed result from a worker asks of the user
MALFORMED_FIX = "; run the workers with this activemount version, or sweep in process"


@dataclass
class Plan:
    """A sweep's layout and the means to cut it into chunk jobs (see :func:`make_plan`)."""

    spec: ResolvedSweep
    layout: Layout | None
    set_dims: tuple
    set_shape: tuple
    freq_hz: np.ndarray | None
    axes: dict  # grid: name -> axis values
    base: np.ndarray
    param_index: dict
    kernels: object
    base_job: ChunkJob
    data_bytes: int = 0
    coord_bytes: int = 0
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

    def job(self, i: int) -> ChunkJob:
        """Chunk ``i``'s job: its parameter sets (each checked, see :func:`validate_sets`)
        and frequencies."""
        region = self.layout.region(i)
        P = self.params(region)
        validate_sets(self.kernels, P)
        return dataclasses.replace(self.base_job, params=P, freq_hz=self.freqs(region),
                                   lead=tuple(s.stop - s.start for s in region))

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

    def check(self, i: int, arrays) -> None:
        """Chunk ``i``'s result must have exactly the layout's variables, shapes and dtype,
        all finite (a one-line error naming the point otherwise)."""
        lay = self.layout
        region = lay.region(i)
        lead = tuple(s.stop - s.start for s in region)
        if not isinstance(arrays, dict) or sorted(arrays) != sorted(v.name for v in
                                                                    lay.variables):
            got = sorted(arrays) if isinstance(arrays, dict) else type(arrays)
            raise ActivemountError(f"sweep: chunk {i} came back malformed (variables {got})"
                                   f"{MALFORMED_FIX}")
        for v in lay.variables:
            a = arrays[v.name]
            want = lead + tuple(v.trail_shape)
            if not isinstance(a, np.ndarray) or a.shape != want or a.dtype.str != lay.dtype:
                raise ActivemountError(f"sweep: chunk {i} came back malformed ({v.name}: "
                                       f"{getattr(a, 'dtype', type(a))} "
                                       f"{getattr(a, 'shape', '')}, expected "
                                       f"{np.dtype(lay.dtype)} {want}){MALFORMED_FIX}")
        for v in lay.variables:
            a = arrays[v.name]
            if not np.isfinite(a).all():
                flat = int(np.flatnonzero(~np.isfinite(a))[0])
                local = np.unravel_index(flat, a.shape)[:len(lead)]
                overflow = " in float32" if np.dtype(lay.dtype).itemsize == 4 else ""
                what = "`force` or `freq`" if self.spec.orders is None else "`amplitudes`"
                raise ActivemountError(
                    f"sweep: {v.name} is not finite{overflow} at {self.where(region, local)} "
                    f"— the model is singular or overflows there (a zero length, a huge "
                    f"{what}); change the `vary` range, {what}. Nothing was written for it")


def validate_axis(kernels, name: str, values: np.ndarray) -> None:
    """Values of parameter ``name`` must be finite and obey its kind (masses > 0, ...)."""
    kind = kernels.PARAM_KINDS[kernels.PARAM_NAMES.index(name)]
    if not np.all(np.isfinite(values)):
        raise ActivemountError(f"vary[{name!r}]: non-finite values")
    if kind in ("mass", "inertia") and np.any(values <= 0):
        raise ActivemountError(f"vary[{name!r}]: {kind} must stay > 0 over the range")
    if kind in ("stiffness", "damping") and np.any(values < 0):
        raise ActivemountError(f"vary[{name!r}]: {kind} must stay >= 0 over the range")


def validate_sets(kernels, P: np.ndarray) -> None:
    """Every set must have positive masses and finite geometry (checked vectorised)."""
    for j, name in enumerate(kernels.PARAM_NAMES):
        validate_axis(kernels, name, P[:, j])


# --- sizes and guards -----------------------------------------------------------------------
@dataclass
class _Sizes:
    """What a sweep holds, in counts and bytes (nothing allocated)."""

    set_dims: tuple
    set_shape: tuple
    axis: str  # freq_hz, or rpm with engine orders
    nw: int
    lead_dims: tuple
    lead_shape: tuple
    cases: dict
    trail: dict
    variables: dict
    trail_items: int
    data_bytes: int
    axis_bytes: int
    sample_bytes: int
    lhs_bytes: int
    chunk_lead: tuple
    chunk_bytes: int

    @property
    def points(self) -> int:
        return math.prod(self.lead_shape)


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


def _sizes(model, spec: ResolvedSweep, chunk_points: int) -> _Sizes:
    k = model.kernels
    quantity = spec.quantity
    names = [r.name for r in spec.vary]
    if spec.sample == "grid":
        set_dims, set_shape = tuple(names), tuple(int(r.n) for r in spec.vary)
    else:
        set_dims, set_shape = ("sample",), (int(spec.count),)
    axis = FREQ_DIM if spec.orders is None else "rpm"  # engine orders: rpm in place of freq
    nw = 1 if quantity == "modes" else int(spec.freq.n)
    lead_dims = set_dims + (() if quantity == "modes" else (axis,))
    lead_shape = set_shape + (() if quantity == "modes" else (nw,))
    cases = case_table(model)[0] if quantity in ("control-force", "cases") else {}
    trail = {"position": len(spec.positions), "case": len(cases), "mode": k.NDOF}
    if spec.orders is not None:
        trail.update(order_sweep.trail_sizes(spec.orders))
    quad = dict(zip(k.OUTPUT_NAMES, k.OUTPUT_IS_QUADRATIC, strict=True))
    var_dims = variables(quantity, spec.complex_as, any(quad[p] for p in spec.positions))
    dsize = np.dtype(spec.dtype).itemsize
    trail_items = sum(math.prod(trail[d] for d in dims) for dims in var_dims.values())
    per_point = (_per_point_bytes(quantity, len(spec.positions), k, dsize, trail_items,
                                  len(cases))
                 if spec.orders is None else order_sweep.point_bytes(
                     quantity, spec.orders, len(spec.positions), dsize, trail_items))
    chunk_points = max(1, min(int(chunk_points), CHUNK_BYTES // per_point))
    chunk_lead = Layout.chunk_shape(lead_shape, chunk_points)
    chunk_pts = math.prod(chunk_lead)
    return _Sizes(
        set_dims, set_shape, axis, nw, lead_dims, lead_shape, cases, trail, var_dims,
        trail_items, data_bytes=math.prod(lead_shape) * trail_items * dsize,
        axis_bytes=8 * (sum(set_shape) if spec.sample == "grid" else 0) + 8 * nw,
        sample_bytes=8 * set_shape[0] * (1 + len(names)) if spec.sample != "grid" else 0,
        lhs_bytes=8 * 4 * set_shape[0] * max(1, len(names)) if spec.sample == "lhs" else 0,
        chunk_lead=chunk_lead, chunk_bytes=chunk_pts * per_point + 8 * k.NPARAM * chunk_pts)


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def _check_fits(spec: ResolvedSweep, s: _Sizes, out_path: Path | None) -> None:
    """One-line errors for an axis, a result, a chunk or an output too large."""
    avail = _available_memory()
    for name, n in list(zip(s.set_dims, s.set_shape, strict=True)) + [(s.axis, s.nw)]:
        if (spec.sample == "grid" or name == s.axis) and 8 * n > MEMORY_FRACTION * avail / 4:
            raise ActivemountError(
                f"{'freq' if name == FREQ_DIM else f'vary[{name!r}]'}: {n:,} values need "
                f"{_gib(8 * n)} for the axis alone ({avail / 2**30:.1f} GiB of memory are "
                f"available); give a smaller N")
    fixed_bytes = s.axis_bytes + s.lhs_bytes + (s.sample_bytes if out_path is None else 0)
    what = (f"{s.points:,} points x {s.trail_items} values ({spec.dtype}) = "
            f"{_gib(s.data_bytes)}")
    if out_path is not None:
        final, store_path = out_paths(out_path)
        nc = final.suffix == ".nc"
        need = s.data_bytes + s.sample_bytes + (s.data_bytes + s.sample_bytes if nc else 0)
        free = _free_disk(store_path) + _usage(store_path) + \
            (_usage(final) if final != store_path else 0)
        if need > free:
            raise ActivemountError(
                f"sweep: the output needs up to {_gib(need)} of disk ({what}, uncompressed"
                f"{'; the .nc and its store side by side' if nc else ''}) "
                f"but {_gib(free)} are free at {store_path.parent}; fewer points or "
                f"`positions`, `dtype` float32, or `out` on a larger disk")
    if out_path is None:
        need = s.data_bytes + fixed_bytes + s.chunk_bytes
        if need > MEMORY_FRACTION * avail:
            raise ActivemountError(
                f"sweep: the result needs {_gib(need)} in memory ({what}), more than half the "
                f"{_gib(avail)} available; stream it to a store with `out` FILE.zarr (bounded "
                f"memory), or fewer points, fewer `positions`, `dtype` float32")
    elif s.chunk_bytes + fixed_bytes > MEMORY_FRACTION * avail:
        raise ActivemountError(
            f"sweep: one chunk needs {_gib(s.chunk_bytes + fixed_bytes)} in memory, more than "
            f"half the {_gib(avail)} available; fewer frequencies, fewer `positions`, or a "
            f"smaller `count` for lhs sampling")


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


# --- the plan -------------------------------------------------------------------------------
def make_plan(model, spec: ResolvedSweep, chunk_points: int, out_path: Path | None) -> Plan:
    """Sizes, guards, layout of a sweep — no array larger than a grid axis is allocated here.

    Parameters
    ----------
    model : Model
        The sweep's model (its kernels and fixed parameters).
    spec : ResolvedSweep
        The sweep (:meth:`SweepSpec.resolve`).
    chunk_points : int
        Points per chunk at most (fewer if a chunk would need more than :data:`CHUNK_BYTES`).
    out_path : Path or None
        The output (its disk space is checked), or None for a result in memory.

    Returns
    -------
    Plan
    """
    k = model.kernels
    s = _sizes(model, spec, chunk_points)
    _check_fits(spec, s, out_path)
    # arrays from here on: grid axes, frequencies, LHS draws (all guarded above)
    axes = {r.name: r.values() for r in spec.vary} if spec.sample == "grid" else {}
    freq_hz = None if spec.quantity == "modes" else spec.freq.values()
    base_job = ChunkJob(topology=model.source, quantity=spec.quantity,
                        positions=spec.positions, force=spec.force, actuator=spec.actuator,
                        complex_as=spec.complex_as, dtype=spec.dtype, orders=spec.orders,
                        loads=spec.loads, method=spec.method)
    plan = Plan(spec, None, s.set_dims, s.set_shape, freq_hz, axes, model.params.array(),
                {n: i for i, n in enumerate(k.PARAM_NAMES)}, k, base_job,
                data_bytes=s.data_bytes, coord_bytes=s.axis_bytes + s.sample_bytes)
    if spec.sample == "lhs":
        from scipy.stats import qmc

        d = len(spec.vary)
        plan.lhs_u = qmc.LatinHypercube(d=max(d, 1), seed=spec.seed).random(spec.count)[:, :d]
    coords = _coords(model, plan, s)
    aux = [c.name for c in coords if c.name != c.dim]
    aux += [order_sweep.FREQ_VAR] if spec.orders is not None else []  # read as a coordinate
    vars_ = []
    for name, dims in s.variables.items():
        units, long_name = (VAR_INFO if spec.orders is None else order_sweep.VAR_INFO)[name]
        if units == "m" and "position" in dims:  # a force, velocity, acceleration position
            units = _position_units(model, spec.positions)
        attrs = {"units": units, "long_name": long_name}
        if name in VAR_COMMENTS:
            attrs["comment"] = VAR_COMMENTS[name]
        if any(n != name for n in aux):
            attrs["coordinates"] = " ".join(n for n in aux if n != name)
        vars_.append(Var(name, dims, tuple(s.trail[d] for d in dims), attrs))
    plan.layout = Layout(s.lead_dims, s.lead_shape, s.chunk_lead, vars_, coords,
                         np.dtype(spec.dtype).str)
    return plan


def _position_units(model, positions) -> str:
    """The units attribute of a position variable: the positions' one unit (UDUNITS), or a
    pointer to the ``position_unit`` coordinate when they differ (forces in N beside
    displacements in m)."""
    units = {cf_units(model.output_units[model.outputs.index(p)]) for p in positions}
    return units.pop() if len(units) == 1 else "see position_unit"


def _coords(model, plan: Plan, s: _Sizes) -> list:
    """The dataset's coordinates, each streamed block by block from the plan's values."""
    spec, k = plan.spec, model.kernels
    axes, freq_hz = plan.axes, plan.freq_hz

    def units(r):
        return cf_units(KIND_UNITS[model.params.kinds[r.name]])

    coords = []
    if spec.sample == "grid":
        for r in spec.vary:
            coords.append(Coord(r.name, r.name, r.n, "<f8",
                                {"units": units(r), "long_name": f"parameter {r.name}"},
                                lambda a, b, v=axes[r.name]: v[a:b]))
    else:
        coords.append(Coord("sample", "sample", spec.count, "<i8",
                            {"long_name": "sample number"},
                            lambda a, b: np.arange(a, b, dtype=np.int64)))
        for r in spec.vary:
            coords.append(Coord(r.name, "sample", spec.count, "<f8",
                                {"units": units(r),
                                 "long_name": f"parameter {r.name} of the sample"},
                                lambda a, b, n=r.name: plan.sample_values(a, b)[n]))
    if spec.orders is not None:
        coords += order_sweep.coords(spec.orders, Coord, freq_hz)
    elif freq_hz is not None:
        coords.append(Coord(FREQ_DIM, FREQ_DIM, s.nw, "<f8",
                            {"units": "Hz", "long_name": "excitation frequency"},
                            lambda a, b: freq_hz[a:b]))
    pos = list(spec.positions)
    if pos:  # not for modes (no position)
        coords.append(Coord("position", "position", len(pos), f"<U{max(map(len, pos))}",
                            {"long_name": "output position"}, lambda a, b: np.array(pos[a:b])))
        if _position_units(model, pos) not in ("m", "m2"):  # kinds beyond displacements
            j = [model.outputs.index(p) for p in pos]
            for what, vals in (("unit", [cf_units(model.output_units[i]) for i in j]),
                               ("kind", [model.output_kinds[i] for i in j])):
                coords.append(Coord(f"position_{what}", "position", len(pos),
                                    f"<U{max(map(len, vals))}",
                                    {"long_name": f"{what} of the output position's values"},
                                    lambda a, b, v=vals: np.array(v[a:b])))
    if spec.quantity in ("control-force", "cases"):
        numbers = sorted(s.cases)
        targets = [s.cases[c] for c in numbers]
        coords.append(Coord("case", "case", len(numbers), "<i8",
                            {"long_name": "zeroing case (the study's): the position zeroed"},
                            lambda a, b: np.array(numbers[a:b], dtype=np.int64)))
        coords.append(Coord("case_target", "case", len(s.cases),
                            f"<U{max(map(len, targets))}",
                            {"long_name": "position the Case's control force zeroes"},
                            lambda a, b: np.array(targets[a:b])))
    if spec.quantity == "modes":
        coords.append(Coord("mode", "mode", k.NDOF, "<i8", {"long_name": "mode number"},
                            lambda a, b: np.arange(a + 1, b + 1, dtype=np.int64)))
    return coords
