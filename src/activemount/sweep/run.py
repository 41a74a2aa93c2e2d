"""Running a sweep: :func:`sweep` and :func:`run_sweep` resolve the spec, plan it, compute its
chunks (in process or on Dask), check each one and keep it in memory or write it to the verified
store at once, resume from the chunks a store vouches for, and export the ``.nc`` and the table
at the end; :class:`SweepRun` reports what was done.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import sys
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ActivemountError
from . import orders as order_sweep
from .compute import compute_chunk
from .dask import run_dask
from .files import OutputLock, remove_stale_temps, write_error
from .netcdf import NetcdfStream, verify_netcdf
from .options import ComputeOptions, StoreOptions, out_paths
from .pages import small_pages
from .plan import Plan, make_plan, validate_axis
from .spec import SweepSpec, dataset_attrs
from .store import ChunkStore
from .table import TABLE_AUTO_ROWS, table_rows, write_table
from .verify import open_unverified


@dataclass
class SweepRun:
    """What a sweep did: the dataset, and the counts and times a user should see.

    Attributes
    ----------
    dataset : xarray.Dataset
        The result (read lazily from ``out`` when there is one).
    points : int
        Points of the sweep (parameter sets x frequencies).
    points_computed, chunks, chunks_verified : int
        Points computed by this run, chunks of the sweep, chunks a resumed store vouched for.
    out, store, table : Path or None
        The output, the store the chunks streamed into, the flat table.
    stored_bytes, data_bytes : int
        Bytes on disk, bytes of the data uncompressed.
    content_sha256 : str or None
        The finished dataset's content hash (with ``out``).
    table_rows : int
    table_note : str
        What became of the table (written, kept, or why not).
    finished_before : bool
        ``out`` was already the finished dataset of this sweep.
    seconds : dict
        Times of the steps (open, compute, kernel, check_write, finish, export, table, total).
    dims : dict
        Dimension sizes of the dataset.
    variables : list of str
        Its data variables.
    """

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


def sweep(model, spec: SweepSpec, store: StoreOptions | None = None,
          compute: ComputeOptions | None = None, command: str | None = None):
    """Evaluate a quantity over a parameter grid or sample and return an xarray Dataset.

    Parameters
    ----------
    model : Model
        Topology and the fixed parameters (every parameter not varied).
    spec : SweepSpec
        What to compute.
    store : StoreOptions, optional
        Where the result goes (default: in memory, chunks of
        :data:`~activemount.sweep.options.CHUNK_POINTS` points).
    compute : ComputeOptions, optional
        Where the chunks are computed (default: in process, with a progress bar).
    command : str, optional
        The command recorded in the dataset's attributes (default ``sys.argv``).

    Returns
    -------
    xarray.Dataset
    """
    return run_sweep(model, spec, store, compute, command).dataset


def run_sweep(model, spec: SweepSpec, store: StoreOptions | None = None,
              compute: ComputeOptions | None = None, command: str | None = None) -> SweepRun:
    """:func:`sweep`, returning a :class:`SweepRun` (counts, times, files) with the dataset.

    Parameters
    ----------
    model : Model
        Topology and the fixed parameters (every parameter not varied).
    spec : SweepSpec
        What to compute.
    store : StoreOptions, optional
        Where the result goes (default: in memory).
    compute : ComputeOptions, optional
        Where the chunks are computed (default: in process, with a progress bar).
    command : str, optional
        The command recorded in the dataset's attributes (default ``sys.argv``).

    Returns
    -------
    SweepRun
    """
    t_start = time.perf_counter()
    store = StoreOptions() if store is None else store
    compute = ComputeOptions() if compute is None else compute
    resolved = spec.resolve(model)
    out_path = store.out
    if store.table == "parquet" and out_path is not None:
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ActivemountError("table: parquet needs pyarrow (pip install pyarrow); use "
                                   "`table` csv or none") from None
    plan = make_plan(model, resolved, store.chunk_points, out_path)
    lay = plan.layout
    if resolved.sample == "grid":
        for r in resolved.vary:
            validate_axis(model.kernels, r.name, plan.axes[r.name])
    attrs = dataset_attrs(model, resolved, command)
    run = SweepRun(None, math.prod(lay.lead_shape), chunks=lay.n_chunks,
                   data_bytes=plan.data_bytes, out=out_path)
    run.dims = dict(zip(lay.lead_dims, lay.lead_shape, strict=True))
    for v in lay.variables:
        run.dims.update(zip(v.trail_dims, v.trail_shape, strict=True))
    run.variables = [v.name for v in lay.variables]
    state = _RunState(plan, compute, compute.capped_workers(), run)
    if out_path is None:
        data = _compute(state, list(range(lay.n_chunks)), None)
        run.dataset = _assemble(plan, data, attrs)
        run.seconds["total"] = time.perf_counter() - t_start
        return run
    lock = OutputLock(out_path)
    lock.acquire()
    try:
        if lock.stale_pid:
            warnings.warn(f"out: took over the lock of pid {lock.stale_pid}, which is no "
                          f"longer running", RuntimeWarning, stacklevel=2)
        _run_to_store(state, resolved.key(), attrs, store)
    finally:
        lock.release()
    run.seconds["total"] = time.perf_counter() - t_start
    return run


@dataclass
class _RunState:
    """What one run of a sweep works with: its plan, how it computes, the workers, the
    report it fills."""

    plan: Plan
    compute: ComputeOptions
    nworkers: int | None
    run: SweepRun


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


def _run_to_store(state: _RunState, key: str, attrs: dict, options: StoreOptions) -> None:
    lay, run = state.plan.layout, state.run
    out_path, overwrite, table = options.out, options.overwrite, options.table
    final, store_path = out_paths(out_path)
    run.store = store_path
    table_path = options.table_path
    remove_stale_temps(out_path.parent, [out_path.name, out_path.name + ".lock",
                                         out_path.stem + ".csv", out_path.stem + ".parquet"])
    if overwrite and final.suffix == ".nc":
        final.unlink(missing_ok=True)
    if final.suffix == ".nc" and final.exists():
        t0 = time.perf_counter()
        status, why = verify_netcdf(final, key, lay)  # why: the content hash when "ok"
        run.seconds["open"] = time.perf_counter() - t0
        if status == "ok":
            if store_path.exists():
                shutil.rmtree(store_path, ignore_errors=True)
            run.finished_before = True
            run.chunks_verified = lay.n_chunks
            run._opener = lambda: open_unverified(final)
            run.content_sha256 = why
            run.stored_bytes = final.stat().st_size
            _maybe_table(state, table, table_path, exists_ok=True)
            return
        if status in ("different", "foreign"):
            raise ActivemountError(f"out: {final} exists from a different command"
                                   f"{'' if status == 'different' else f' ({why})'}; delete it "
                                   f"or pass `overwrite`")
        warnings.warn(f"out: {final.name} failed its content check ({why}); recomputing it",
                      RuntimeWarning, stacklevel=3)
    fresh = not store_path.exists() and not (final.suffix == ".nc" and final.exists())
    if (table_path is not None and table_path.exists() and fresh and not overwrite
            and table_rows(lay) <= (TABLE_AUTO_ROWS if table == "auto" else math.inf)):
        raise ActivemountError(f"table: {table_path} exists and is not from this sweep; "
                               f"delete it, pass `overwrite`, or `table` none")
    t0 = time.perf_counter()
    store = ChunkStore.open(store_path, key, lay, attrs, overwrite=overwrite)
    store.clean_partials()
    for note in store.notes:
        warnings.warn(note, RuntimeWarning, stacklevel=3)
    run.seconds["open"] = time.perf_counter() - t0
    run.chunks_verified = len(store.records)
    run.finished_before = store.complete
    todo = [i for i in range(lay.n_chunks) if not store.has(i)]
    with contextlib.ExitStack() as stack:
        # a .nc output is streamed: each chunk written as it is stored (netcdf.NetcdfStream)
        nc = stack.enter_context(NetcdfStream(final, lay)) if final.suffix == ".nc" else None
        try:
            _compute(state, todo, store, nc)
        except ActivemountError:
            if fresh and not store.records:
                store.remove()  # nothing of this run is worth keeping
            raise
        t0 = time.perf_counter()
        content = store.content_sha256() if store.complete else store.finish()
        run.content_sha256 = content
        run.seconds["finish"] = time.perf_counter() - t0
        if nc is not None:
            t0 = time.perf_counter()
            copied = run.points - run.points_computed  # chunks a resumed run finds stored
            bar = _progress(state.compute.progress and copied > 0, copied, 0,
                            f"write {final.name}")
            try:
                nc.finish(store, bar)
            finally:
                bar.close()
            run.seconds["export"] = time.perf_counter() - t0
    if final.suffix == ".nc":
        run.stored_bytes = final.stat().st_size
        store.remove()
    else:
        try:
            run.stored_bytes = store.stored_bytes()
        except OSError as exc:
            raise write_error(exc, final) from None
    run._opener = lambda: open_unverified(final)
    _maybe_table(state, table, table_path, exists_ok=False)


def _maybe_table(state: _RunState, table: str, table_path: Path | None, exists_ok: bool) -> None:
    """The flat table, unless none is asked for, ``auto`` finds it too long, or (resumed)
    it is there already; ``run.table_note`` says which."""
    run, lay = state.run, state.plan.layout
    rows = table_rows(lay)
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
    bar = _progress(state.compute.progress, math.prod(lay.lead_shape), 0,
                    f"write {table_path.name}")
    try:
        write_table(run.dataset, lay, table_path, bar)
    finally:
        bar.close()
    run.table = table_path
    run.table_note = f"{table_path.name} ({rows:,} rows)"
    run.seconds["table"] = time.perf_counter() - t0


# --- progress -------------------------------------------------------------------------------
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


# --- the chunks -----------------------------------------------------------------------------
def _compute(state: _RunState, todo: list, store: ChunkStore | None, nc=None) -> dict:
    """Evaluate the chunks ``todo``; each result is checked, then stored (or kept), and
    written to the streamed ``.nc`` ``nc`` when there is one."""
    with small_pages():
        return _compute_chunks(state, todo, store, nc)


def _compute_chunks(state: _RunState, todo: list, store: ChunkStore | None, nc=None) -> dict:
    plan, run = state.plan, state.run
    lay = plan.layout
    scheduler, nworkers = state.compute.scheduler, state.nworkers
    kept: dict = {}
    done_pts = run.points - sum(lay.region_points(i) for i in todo)
    bar = _progress(state.compute.progress, run.points, done_pts, "sweep")
    t0 = time.perf_counter()
    _sleeping_kernel_threads()

    if store is None:  # the result itself, filled chunk by chunk (size guarded by the plan)
        kept = {v.name: np.empty(lay.full_shape(v), dtype=lay.dtype) for v in lay.variables}

    split = {"kernel": 0.0, "check_write": 0.0}  # of "compute": in the kernels, after them
    closing = None  # the Dask cluster's shutdown, in a thread while the last writes finish

    def accept(i, arrays):
        t = time.perf_counter()
        plan.check(i, arrays)
        if store is None:
            region = lay.region(i)
            for name, a in arrays.items():
                kept[name][region] = a
        else:  # written while the next chunks compute; recorded once its files are in place
            store.submit(i, arrays)
            if nc is not None:  # the .nc's copy of the same checked arrays
                nc.write(i, arrays)
        run.points_computed += lay.region_points(i)
        bar.update(lay.region_points(i))
        split["check_write"] += time.perf_counter() - t

    try:
        if scheduler:
            closing = run_dask(plan, todo, accept, scheduler, nworkers, run.seconds)
        else:
            _compute_here(plan, todo, accept, nworkers, split)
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


def _compute_here(plan: Plan, todo: list, accept, nworkers: int | None, split: dict) -> None:
    """The chunks in this process: the next one computes in a thread while this one is
    checked and handed to the store (what the GIL-free parts of checking and writing overlap
    with)."""
    def work(i):
        if nworkers:  # Numba's thread count is per calling thread
            import numba

            numba.set_num_threads(max(1, min(int(nworkers), numba.config.NUMBA_NUM_THREADS)))
        chunk = plan.job(i)
        t = time.perf_counter()
        arrays = compute_chunk(chunk)
        return arrays, time.perf_counter() - t

    with ThreadPoolExecutor(1, thread_name_prefix="activemount-kernel") as ex:
        nxt = ex.submit(work, todo[0]) if todo else None
        for n, i in enumerate(todo):
            arrays, dt = nxt.result()
            split["kernel"] += dt
            nxt = ex.submit(work, todo[n + 1]) if n + 1 < len(todo) else None
            try:
                accept(i, arrays)
            except BaseException:
                if nxt is not None:
                    nxt.cancel()
                raise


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
