"""``activemount sweep | plot``."""

from __future__ import annotations

import argparse
import gc
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import ActivemountError
from ..plotting.base import pyplot, savefig
from ..plotting.sweep import sweep_plot
from ..sweep.dask import import_dask
from ..sweep.modal import METHODS
from ..sweep.options import CHUNK_POINTS, TABLES, ComputeOptions, StoreOptions
from ..sweep.orders import OrderSweep
from ..sweep.run import run_sweep
from ..sweep.spec import COMPLEX, DTYPES, SAMPLES, SweepSpec, current_names
from ..sweep.verify import open_dataset
from ..validation import first_line
from .common import (
    DRIVE_HELP,
    add_command,
    check_output,
    finite_doc,
    finite_float,
    load_model,
    model_args,
    order_args,
    seed_int,
)
from .flags import to_flags


def add_parsers(sub) -> None:
    for add in (_add_sweep, _add_plot):
        add(sub)


def _count(text: str) -> int:
    """An integer >= 1 (``--count``, ``--chunk-points``)."""
    v = int(text) if re.fullmatch(r"\s*\+?\d+\s*", text) else 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return v


def _add_sweep(sub) -> None:
    p = add_command(sub, "sweep", cmd_sweep)
    model_args(p)
    p.add_argument("--vary", action="append", default=[], metavar="NAME=START:STOP:N[:log]",
                   help="a parameter to vary (repeatable, each parameter once); values in SI "
                        "or with units, e.g. --vary k_m2z='0.1 kN/mm:2 kN/mm:50:log'; "
                        "rpm=START:STOP:N (rev/min) with --orders: the engine speed, in "
                        "place of --freq")
    p.add_argument("--freq", default=None, metavar="START:STOP:N[:log]",
                   help="frequencies [Hz] (default: the frequency the topology declares on "
                        "the driven excitation; not with --orders)")
    p.add_argument("--force", type=finite_float("--force"), default=None, metavar="A",
                   help="amplitude of the default input, the topology's first excitation "
                        "(default: its declared amplitude; not with --orders or --drive)")
    p.add_argument("--drive", dest="drives", action="append", default=None,
                   metavar="NAME=AMPLITUDE[@PHASE_DEG]",
                   help=DRIVE_HELP + "; with --orders as runup's: the excitation the orders "
                                     "drive, AMPLITUDE (default 1) times each order's")
    order_args(p, None, "engine orders, with --vary rpm=...: each order's response at o rpm/60 "
                        "Hz, or with --quantity control-force its least-squares force and "
                        "residual (the optimum of runup --algorithm optimal)",
               "the reference of the phasors", defaults=False,
               amplitudes_help="amplitude of each order in the driven input's unit (one "
                               "value: every order; default 10); with --drive the relative "
                               "weight of each order (default 1), the drive giving the "
                               "amplitude as runup's")
    p.add_argument("--error-sensor", default=None, metavar="POS[,POS,...]",
                   help="with --orders and --quantity control-force: the position(s) "
                        "minimised (default the first linear position)")
    p.add_argument("--sample", default="grid", choices=SAMPLES,
                   help="grid (default), seeded random or Latin-hypercube sampling")
    p.add_argument("--count", type=_count, default=None,
                   help="samples for random/lhs (not with a grid)")
    p.add_argument("--seed", type=seed_int, default=0, help="sampling seed (default 0)")
    p.add_argument("--quantity", default="response",
                   help="response | control-force | cases | modes (default response)")
    p.add_argument("--positions", default=None, metavar="POS,POS,...",
                   help="positions to report (default all)")
    p.add_argument("--actuator", default=None,
                   help="actuator of the cases (default the first); with --orders the actuator(s) "
                        "A[,B] driven (default the topology's first)")
    p.add_argument("--complex", dest="complex_as", default=None, choices=COMPLEX,
                   help="complex outputs as re/im or amplitude/phase [deg] (default: re/im "
                        "for the response, amplitude/phase for the forces); the response's "
                        "rms_m is stored with reim, and with magphase only where a position "
                        "is quadratic (its mean and 2f part)")
    p.add_argument("--dtype", default="float64", choices=DTYPES,
                   help="stored precision (default float64)")
    p.add_argument("--method", default="auto", choices=METHODS,
                   help="the response's frequencies by a direct solve each (solve), or from "
                        "the poles and residues of each parameter set (modal: one "
                        "eigen-decomposition a set, checked against the solve; agrees to "
                        "about 1e-9 relative); auto (default): modal from 4096 frequencies "
                        "per set in a chunk, 10 DOF or more")
    p.add_argument("--out", default=None, metavar="FILE.zarr|FILE.nc",
                   help="FILE.zarr: the chunked store itself; FILE.nc: netCDF4 for MATLAB's "
                        "ncread, written chunk by chunk as the sweep computes beside the store "
                        "FILE.nc.parts.zarr (kept until the end for resume)")
    p.add_argument("--table", default="auto", choices=TABLES,
                   help="flat table next to --out (auto: CSV up to 10^6 rows; none: no table)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing --out (and its table)")
    p.add_argument("--workers", type=int, default=None,
                   help="threads in-process, or the LocalCluster's Dask workers with --scheduler local "
                        "(capped to the cores)")
    p.add_argument("--force-workers", action="store_true",
                   help="allow --workers above the number of cores")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS|local",
                   help="run the chunks on a Dask cluster (\"local\" starts a LocalCluster); "
                        "name only a scheduler you trust: Dask unpickles what the workers send "
                        "back, so a hostile one can run code on this machine")
    p.add_argument("--chunk-points", type=_count, default=None, metavar="N",
                   help="parameter sets x frequencies per chunk (default 5e5, fewer if a chunk "
                        "would need more than 256 MiB)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def cmd_sweep(args) -> int:
    """parameter sweeps: grid/random/LHS, streamed to a store, resumable, Dask

    Evaluate a quantity over a parameter grid or sample in the batched generated kernels
    (parallel over parameter sets). With --out, every chunk is checked (finite, shape, dtype)
    and written at once to a chunked, compressed zarr store with its checksum, so memory
    stays bounded and re-running the same command resumes from the chunks that verify;
    FILE.nc (netCDF4) is written chunk by chunk as the sweep computes and published when
    the store is complete. Also writes a flat CSV/Parquet table."""

    store = StoreOptions(args.out, args.overwrite, args.table,
                         args.chunk_points or CHUNK_POINTS)
    compute = ComputeOptions(args.scheduler, args.workers, args.force_workers,
                             progress=not args.no_progress)
    imported = _import_dask_first() if args.scheduler else None
    model = load_model(args)
    orders = _orders(args)
    spec = SweepSpec(args.vary, args.freq, args.quantity, args.positions, args.sample,
                     args.count, args.seed, args.force, args.actuator, args.dtype,
                     args.complex_as, orders, args.drives, args.method)
    try:
        run = run_sweep(model, spec, store, compute, " ".join(["activemount"] + sys.argv[1:]))
    except KeyboardInterrupt as exc:
        print(f"activemount: {exc}", file=sys.stderr)
        return 130
    if imported is not None:  # before the model loaded, outside run_sweep's total
        run.seconds["dask_import"] = imported + run.seconds.get("dask_import", 0.0)
    if args.json:
        print(json.dumps(_sweep_doc(model, args, run), indent=2))
    else:
        _print_sweep(model, args, run)
    return 0


def _import_dask_first() -> float:
    """dask.distributed imported before the model loads (:func:`import_dask`); its seconds."""
    t0 = time.perf_counter()
    import_dask()
    imported = time.perf_counter() - t0
    if gc.get_freeze_count():  # the command's process froze its imports (main()): these
        gc.freeze()            # too live until it ends, no collection need walk them
    return imported


def _sweep_doc(model, args, run) -> dict:
    """The JSON document of ``sweep --json``."""
    sec = run.seconds
    return {"topology": model.topology, **model.topology_file, "quantity": args.quantity,
            "points": run.points,
            "points_computed": run.points_computed, "chunks": run.chunks,
            "chunks_verified": run.chunks_verified, "seconds": sec.get("total"),
            "timing_s": sec, "out": args.out, "stored_bytes": run.stored_bytes,
            "content_sha256": run.content_sha256,
            "table": str(run.table) if run.table else None,
            "table_note": to_flags(run.table_note, "sweep"),
            "dims": run.dims, "variables": run.variables}


def _print_sweep(model, args, run) -> None:
    """The text report of ``sweep``: resume, points and rate, the files written."""
    sec = run.seconds
    total = sec.get("total", 0.0)
    rate = (f" ({run.points_computed / sec['compute']:,.0f} points/s computed)"
            if run.points_computed and sec.get("compute") else "")
    if run.chunks_verified:
        print(f"resumed: {run.chunks_verified} of {run.chunks} chunks verified in "
              f"{sec.get('open', 0.0):.2f} s, {run.points_computed:,} points computed"
              if not run.finished_before else
              f"already done: {args.out} verified (content sha256) in {sec.get('open', 0.0):.2f} s, "
              f"0 points computed")
    print(f"sweep {model.topology}: {args.quantity}, {run.points:,} points in {total:.2f} s"
          f"{rate}; dims {run.dims}")
    if not args.out:
        print(run.dataset)
        return
    steps = ", ".join(f"{name} {sec[name]:.2f} s" for name in ("open", "compute", "finish",
                                                                "export", "table")
                      if name in sec)
    size = (f"{run.stored_bytes / 1e6:,.1f} MB" if run.stored_bytes >= 1e5 else
            f"{run.stored_bytes / 1e3:,.1f} kB")
    ratio = (f", {run.data_bytes / run.stored_bytes:.2f}x compressed"
             if args.out.endswith(".zarr") and run.stored_bytes else "")
    verb = "kept" if run.finished_before else "wrote"
    print(f"{verb} {args.out} ({size}{ratio}; content sha256 "
          f"{(run.content_sha256 or '')[:16]}); table: {to_flags(run.table_note, 'sweep')}"
          + (f"; {steps}" if steps else ""))


def _orders(args):
    """The engine orders of ``--orders`` (None without), or a one-line error for an order
    flag without --orders."""

    given = {k: v for k, v in (("amplitudes", args.order_amplitudes),
                               ("force_law", args.force_law), ("ref_rpm", args.ref_rpm),
                               ("phase", args.phase), ("error_sensor", args.error_sensor))
             if v is not None}
    if args.orders is None:
        if given:
            name = next(iter(given))
            raise ActivemountError(f"{to_flags(name + ':', 'sweep')} only with --orders (and "
                                   f"--vary rpm=START:STOP:N); add --orders or drop it")
        return None
    if args.drives and "amplitudes" not in given:  # runup's rule: the drive is the amplitude
        given["amplitudes"] = "1"
    return OrderSweep(args.orders, actuator=args.actuator, **given)


def _add_plot(sub) -> None:
    p = add_command(sub, "plot", cmd_plot)
    p.add_argument("file", metavar="FILE.nc|.zarr", help="the dataset")
    p.add_argument("--var", default=None,
                   help="variable to plot (default rms_m, rms_after_m, force_amplitude_n, "
                        "natural_frequency_hz or response_amp_m, the first present)")
    p.add_argument("--x", default=None, metavar="DIM",
                   help="dimension on the horizontal axis of a map, or the sampled parameter "
                        "of a scatter (default freq_hz, or the first)")
    p.add_argument("--select", action="append", default=[], metavar="DIM=VALUE",
                   help="fix a dimension (nearest value for numbers), repeatable, e.g. "
                        "--select position=POS --select freq_hz=400")
    p.add_argument("--db", action="store_true", help="values in dB re 1 unit")
    p.add_argument("--out", default=None, metavar="FILE.png",
                   help="figure (default FILE.png beside the dataset)")
    p.add_argument("--json", action="store_true", help="print what was drawn as JSON")
    p.add_argument("--no-verify", action="store_true",
                   help="draw a dataset whose checksums fail (or that has none): a warning "
                        "says so, on the figure's title line too")


def cmd_plot(args) -> int:
    """plot a sweep dataset (.nc/.zarr): lines or maps

    Plot one variable of a sweep dataset written by `activemount sweep --out`: lines over
    one swept dimension, colour maps over two (one panel per position/case), a scatter for
    random/LHS samples; log axes on logarithmic grids; labels from the long_name/units
    attributes. The dataset is verified first (every chunk against the manifest checksums
    of a .zarr store, the content hash of a .nc file): damage is a one-line error naming
    the variable and chunk; --no-verify draws it anyway with a warning."""
    src = Path(args.file)
    if src.suffix.lower() not in (".nc", ".zarr"):
        raise ActivemountError(f"FILE: {src.name!r} must end in .nc or .zarr (a sweep dataset)")
    if not src.exists():
        raise ActivemountError(f"FILE: {str(src)!r} does not exist; give a dataset written by "
                               f"`activemount sweep --out`")
    out = check_output(args.out or src.with_suffix(".png"), (".png", ".pdf", ".svg"), "--out")
    select = {}
    for item in args.select:
        dim, sep, value = item.partition("=")
        if not sep or not dim.strip():
            raise ActivemountError(f"--select: expected DIM=VALUE, got {item!r}")
        select[dim.strip()] = value.strip()
    ds = current_names(_open_dataset(src, verify=not args.no_verify))  # 0.1.0: freq is freq_hz
    if args.no_verify:  # on the figure's title line (the default title is the dataset's)
        ds.attrs["title"] = f"{ds.attrs.get('title', 'sweep')} [NOT VERIFIED: --no-verify]"
    _check_finite(ds, src)
    result = sweep_plot(ds, var=args.var, x=args.x, select=select, db=args.db)
    drawn = result.info
    try:
        doc = finite_doc({"file": str(src), "out": str(out), **drawn}, "plot")
        text = _plot_text(drawn, out)
        if NON_FINITE.search(text):  # a coordinate value: nothing is written
            raise ActivemountError(f"FILE: {src.name!r} has a non-finite coordinate value; a "
                                   f"sweep never writes one: give a dataset written by "
                                   f"`activemount sweep --out`")
        savefig(result.figure, out)  # last: a command that fails leaves no figure behind
    finally:
        pyplot().close(result.figure)
    print(json.dumps(doc, indent=2, default=str) if args.json else text)
    return 0


#: an inf or NaN as Python or NumPy print it
NON_FINITE = re.compile(r"(?<![\w.])[-+]?(?:nan|inf)(?!\w)", re.IGNORECASE)


def _check_finite(ds, src: Path) -> None:
    """A dataset holding NaN or inf (which a sweep never writes) is refused, read with
    --no-verify or not: nothing is drawn."""
    for name, da in {**ds.coords, **ds.data_vars}.items():
        if da.dtype.kind in "fc":
            bad = int(np.count_nonzero(~np.isfinite(da.values)))
            if bad:
                raise ActivemountError(f"FILE: {src.name!r}: {name} holds {bad} non-finite "
                                       f"value(s) (NaN/inf), which a sweep never writes; the "
                                       f"dataset is damaged")


def _plot_text(drawn: dict, out: Path) -> str:
    """The text report of ``plot``."""
    axes = [a for a in (drawn["x"], drawn["y"]) if a]
    logs = [n for n, flag in ((drawn["x"], drawn["log_x"]), (drawn["y"], drawn["log_y"]))
            if n and flag]
    return (f"{drawn['kind']} of {drawn['variable']}" + (f" over {' x '.join(axes)}" if axes else "")
            + f", {len(drawn['panels'])} curve(s)/panel(s)"
            + (f", log axis: {', '.join(logs)}" if logs else "")
            + (f", fixed {', '.join(f'{k}={v}' for k, v in drawn['selected'].items())}"
               if drawn["selected"] else "")
            + f"\nwrote plot to {out}")


def _open_dataset(src, verify: bool = True):
    """A finished sweep dataset (.nc or .zarr), verified (:func:`open_dataset`), loaded."""
    ds = open_dataset(src, verify=verify)
    with ds:
        try:
            return ds.load()
        except Exception as exc:  # untrusted file (read unverified): one line
            raise ActivemountError(f"FILE: cannot read {src.name!r}: "
                                   f"{first_line(exc) or type(exc).__name__}") from None


COMMANDS = {"sweep": cmd_sweep, "plot": cmd_plot}
