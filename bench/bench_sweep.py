"""A 10^7-point sweep written to its store, whole command, against a plain numpy loop.

Run with ``make bench``.  `activemount sweep` over 1000 values of k_m2z x 10000 frequencies
(response at P1 and P4), each run a fresh process timed from outside with its own peak RSS
(``os.wait4``):

- the numpy compute-only loop: per k_m2z value, the matrices from the generated coefficients
  and one batched ``np.linalg.solve`` over the frequencies, P1/P4 phasors and RMS, nothing
  written (the issue's baseline);
- the command writing its zarr store (``--out big.zarr``), its netCDF4 file (``--out big.nc``),
  nothing (in memory), and the finished store again (verification only);
- the command on a Dask LocalCluster of 2 workers, writing the same store (workers in the
  process, the default: ``--pairs`` rounds of it and of the in-process command, in turn first,
  its ratio the ratio of the medians; and worker processes once, for what spawning them
  costs);
- a 2-point sweep into a store: the fixed cost of a command (interpreter, imports, JIT cache).

Where the stored run spends its time comes from its own ``timing_s``: ``kernel`` (the batched
kernels), ``check_write`` (non-finite check, checksums, compression, chunk files fsynced),
``open``/``finish`` (store metadata, consolidation), the rest is start-up.

Warm JIT cache (a tiny sweep runs first).  One run, ratios from the same run; JSON in
bench/results/sweep.json.  A 10^8-point sweep runs in process and on the LocalCluster once
each (``--no-large`` skips it): Dask's cost per chunk, without the fixed cost that dominates
at 10^7 points.  ``--huge`` adds a 10^9-point sweep (float32, P1) to show that memory stays
bounded (it writes a ~10 GB store, then deletes it).  Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import write_results

BIG = ["--vary", "k_m2z=1e5:2e6:1000", "--freq", "10:2000:10000", "--positions", "P1,P4",
       "--no-progress", "--json", "--table", "none"]
TINY = ["--vary", "k_m2z=1e5:2e6:2", "--freq", "400", "--no-progress", "--json"]
#: ten times BIG (10^8 points, a 4.8 GB store): Dask's fixed cost against its cost per chunk
LARGE = ["--vary", "k_m2z=1e5:2e6:10000", *BIG[2:]]
HUGE = ["--vary", "k_m2z=1e5:2e6:100000", "--freq", "10:2000:10000", "--positions", "P1",
        "--dtype", "float32", "--no-progress", "--json", "--table", "none"]


def measure(cmd, env=None):
    """(wall seconds, peak RSS MB, stdout) of one child process (CPU seconds in CPU[-1])."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, env=env)
        _, status, usage = os.wait4(proc.pid, 0)  # the child's own rusage
        dt = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if proc.returncode:
            raise SystemExit(f"{' '.join(map(str, cmd))} failed:\n{err.read().decode()}")
        CPU.append(usage.ru_utime + usage.ru_stime)
        return dt, usage.ru_maxrss / 1024, out.read().decode()


CPU: list = []


def _load() -> float:
    return os.getloadavg()[0]


def sweep_cmd(topology, args, out=None):
    cmd = [sys.executable, "-m", "activemount", "sweep", "-t", topology, *args]
    if out:
        cmd += ["--out", str(out), "--overwrite"]
    return cmd


def _dask(topology, out, reference, processes: bool, compare: bool = True) -> dict:
    """The stored sweep on a LocalCluster of 2 workers, compared bit for bit with ``reference``
    (unless not ``compare``: then only its content hash is there to compare)."""
    args = BIG + ["--scheduler", "local", "--workers", "2"]
    cmd = sweep_cmd(topology, args, out)
    if processes:  # the library's switch; the command has no flag for it
        cmd = [sys.executable, "-c", "import sys; import activemount.sweep.dask as sd; "
               "sd.LOCAL_PROCESSES = True; from activemount.cli import main; "
               "sys.exit(main(sys.argv[1:]))", *cmd[3:]]
    dt, rss, text = measure(cmd)
    doc = json.loads(text)
    same = "" if not compare else subprocess.run([sys.executable, "-c", (
        "import sys, xarray as xr; a = xr.open_zarr(sys.argv[1]); "
        "b = xr.open_zarr(sys.argv[2]); "
        "print(all(a[v].values.tobytes() == b[v].values.tobytes() "
        "for v in a.data_vars))"), str(reference), str(out)],
        capture_output=True, text=True).stdout.strip()
    shutil.rmtree(out, ignore_errors=True)
    return {"wall_s": dt, "rss_mb_client": rss, "cpu_s": CPU[-1], "load_avg": _load(),
            "timing_s": doc["timing_s"], "content_sha256": doc["content_sha256"],
            "bit_identical_to_in_process": same == "True" if compare else None}


def _dask_pairs(topology, tmp, reference, first_in: float, pairs: int) -> dict:
    """:func:`_dask` (workers in the process) against the same command in process, in
    ``pairs`` rounds of the two whole commands, in turn first (the in-process run just before
    is the first round's), each into a fresh store: the ratio of the medians, and the spread.
    The first Dask run is compared bit for bit, every one by its content hash (in ``main``)."""
    ins, walls, runs = [first_in], [], []
    for r in range(pairs):
        order = ("dask",) if r == 0 else ("dask", "in") if r % 2 else ("in", "dask")
        for what in order:
            if what == "in":
                out = tmp / f"in{r}.zarr"
                ins.append(measure(sweep_cmd(topology, BIG, out))[0])
                shutil.rmtree(out, ignore_errors=True)
            else:
                run = _dask(topology, tmp / "dask.zarr", reference, False, compare=(r == 0))
                walls.append(run["wall_s"])
                runs.append(run)
    med_d, med_i = statistics.median(walls), statistics.median(ins)
    return {**runs[0], "wall_s": med_d, "wall_s_runs": walls, "in_process_wall_s_runs": ins,
            "in_process_wall_s": med_i, "ratio_to_in_process": med_d / med_i,
            "content_sha256_runs": [r["content_sha256"] for r in runs]}


def _large(topology, tmp) -> dict:
    """The 10^8-point sweep in process, then on the LocalCluster of 2 workers (one run each,
    each store deleted after): where Dask's fixed cost (import, cluster) no longer dominates."""
    walls, hashes, rss = {}, {}, {}
    for what, extra in (("in_process", []), ("dask", ["--scheduler", "local", "--workers", "2"])):
        out = tmp / f"large_{what}.zarr"
        dt, rss[what], text = measure(sweep_cmd(topology, LARGE + extra, out))
        walls[what], hashes[what] = dt, json.loads(text)["content_sha256"]
        shutil.rmtree(out, ignore_errors=True)
    return {"points": 10**8, "in_process_wall_s": walls["in_process"], "wall_s": walls["dask"],
            "rss_mb_client": rss["dask"], "in_process_rss_mb": rss["in_process"],
            "ratio_to_in_process": walls["dask"] / walls["in_process"],
            "same_content_hash": hashes["dask"] == hashes["in_process"]}


def numpy_loop(topology: str) -> None:
    """The baseline: same 10^7 points, plain numpy, nothing written (run as a child)."""
    import numpy as np

    import activemount as am

    model = am.Model(topology)
    k = model.kernels
    n = k.NDOF
    u = model.input_vector(10.0)
    omega = 2 * np.pi * np.linspace(10.0, 2000.0, 10000)
    out_idx = [k.OUTPUT_NAMES.index(p) for p in ("P1", "P4")]
    c = np.empty(k.NCOEF)
    base = model.params.array()
    j = k.PARAM_NAMES.index("k_m2z")
    t0 = time.perf_counter()
    acc = 0.0
    for kv in np.linspace(1e5, 2e6, 1000):
        p = base.copy()
        p[j] = kv
        k.coefficients(p, c)
        M = c[k.OFF_M:k.OFF_M + n * n].reshape(n, n)
        C = c[k.OFF_C:k.OFF_C + n * n].reshape(n, n)
        K = c[k.OFF_K:k.OFF_K + n * n].reshape(n, n)
        b = c[k.OFF_B:k.OFF_B + n * k.NINPUT].reshape(n, k.NINPUT) @ u
        L = c[k.OFF_L:k.OFF_L + k.NOUTPUT * n].reshape(k.NOUTPUT, n)[out_idx]
        w = omega[:, None, None]
        kap = K - w**2 * M + 1j * w * C
        x = np.linalg.solve(kap, np.broadcast_to(b[:, None], (omega.size, n, 1)))[..., 0]
        y = x @ L.T
        re, im, rms = y.real, y.imag, np.abs(y) / np.sqrt(2)
        acc += float(re[0, 0] + im[0, 0] + rms[0, 0])
    print(json.dumps({"seconds": time.perf_counter() - t0, "check": acc}))


def _row(label: str, r: dict, ratio: float | None = None, note: str = "") -> None:
    """One line of the table: wall time, peak RSS (the client's for Dask), the ratio to the
    numpy loop and the CPU time where known, then ``note``."""
    rss = r.get("rss_mb_client", r.get("rss_mb"))
    cells = f"{'':>10}" if ratio is None else f"{ratio:>9.1f}x"
    cpu = f"{r['cpu_s']:>9.2f}" if "cpu_s" in r else ""
    print(f"  {label:<44}{r['wall_s']:>9.2f}{rss:>7.0f} MB{cells}{cpu}   {note}".rstrip())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--topology", default="paper-5dof",
                    help="paper-5dof (the issue's measurement) or paper")
    ap.add_argument("--child-numpy", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--huge", action="store_true", help="also a 10^9-point sweep")
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--no-large", action="store_true",
                    help="skip the 10^8-point sweep in process and on Dask (~12 s, 4.8 GB)")
    ap.add_argument("--pairs", type=int, default=3,
                    help="rounds of the in-process and the Dask command, in turn first, for "
                         "the Dask ratio (default 3; medians)")
    ap.add_argument("--out", default=str(Path(__file__).with_name("results") / "sweep.json"))
    args = ap.parse_args(argv)
    if args.child_numpy:
        return numpy_loop(args.topology)
    t = args.topology
    res = {"topology": t, "cpu_count": os.cpu_count()}
    measure(sweep_cmd(t, TINY))  # warm the JIT cache
    with tempfile.TemporaryDirectory(dir=os.environ.get("BENCH_TMP")) as tmp:
        tmp = Path(tmp)
        dt, rss, out = measure(sweep_cmd(t, TINY, tmp / "tiny.zarr"))
        res["fixed_cost"] = {"wall_s": dt, "rss_mb": rss, "cpu_s": CPU[-1]}
        dt, rss, out = measure([sys.executable, __file__, "--child-numpy", "--topology", t])
        res["numpy_loop"] = {"wall_s": dt, "loop_s": json.loads(out)["seconds"], "rss_mb": rss,
                             "cpu_s": CPU[-1], "load_avg": _load()}
        for name, target in (("zarr", tmp / "big.zarr"), ("netcdf", tmp / "big.nc"),
                             ("in_memory", None)):
            if name == "netcdf" and not args.no_dask:  # right after the in-process run
                res["dask_local_2"] = _dask_pairs(t, tmp, tmp / "big.zarr",
                                                  res["zarr"]["wall_s"], args.pairs)
            dt, rss, out = measure(sweep_cmd(t, BIG, target))
            doc = json.loads(out)
            res[name] = {"wall_s": dt, "rss_mb": rss, "timing_s": doc["timing_s"],
                         "content_sha256": doc["content_sha256"],
                         "stored_mb": (doc["stored_bytes"] or 0) / 1e6, "points": doc["points"],
                         "cpu_s": CPU[-1], "load_avg": _load()}
        dt, rss, out = measure(sweep_cmd(t, BIG, None) + ["--out", str(tmp / "big.zarr")])
        res["zarr_again_verified"] = {"wall_s": dt, "rss_mb": rss,
                                      "points_computed": json.loads(out)["points_computed"]}
        if not args.no_dask:
            res["dask_local_2_processes"] = _dask(t, tmp / "daskp.zarr", tmp / "big.zarr", True)
        if not args.no_dask and not args.no_large:
            res["dask_local_2_1e8"] = _large(t, tmp)
        if args.huge:
            dt, rss, out = measure(sweep_cmd(t, HUGE, tmp / "huge.zarr"))
            doc = json.loads(out)
            res["huge_1e9"] = {"wall_s": dt, "rss_mb": rss, "points": doc["points"],
                               "stored_gb": (doc["stored_bytes"] or 0) / 1e9,
                               "timing_s": doc["timing_s"]}
            shutil.rmtree(tmp / "huge.zarr", ignore_errors=True)
    base = res["numpy_loop"]["wall_s"]
    for name in ("zarr", "netcdf", "in_memory"):
        res[name]["speedup_vs_numpy_loop"] = base / res[name]["wall_s"]
    if "dask_local_2_processes" in res:
        r = res["dask_local_2_processes"]
        r["ratio_to_in_process"] = r["wall_s"] / res["zarr"]["wall_s"]
    if "dask_local_2" in res:  # every Dask run gave the in-process run's content hash
        r = res["dask_local_2"]
        r["same_content_hash_every_run"] = all(h == res["zarr"]["content_sha256"]
                                               for h in r.pop("content_sha256_runs"))
    write_results(args.out, res)
    print(f"sweep of {t}: 1000 k_m2z x 10000 frequencies = 10^7 points, P1 and P4, "
          f"whole command (fresh process, warm JIT cache), {os.cpu_count()} cores")
    print(f"  {'job':<44}{'wall [s]':>9}{'peak RSS':>10}{'vs numpy':>10}{'CPU [s]':>9}")
    nl = res["numpy_loop"]
    _row("numpy loop, compute only (nothing written)", nl, 1.0, f"(loop {nl['loop_s']:.2f} s)")
    _row("2-point sweep --out (fixed cost of a command)", res["fixed_cost"])
    for name, label in (("zarr", "activemount sweep --out big.zarr"),
                        ("netcdf", "activemount sweep --out big.nc"),
                        ("in_memory", "activemount sweep (no --out, in memory)")):
        r = res[name]
        ts = r["timing_s"]
        steps = ", ".join(f"{k} {v:.2f}" + (f" [kernel {ts['kernel']:.2f}, check+write "
                                             f"{ts['check_write']:.2f}]"
                                             if k == "compute" and "kernel" in ts else "")
                          for k, v in ts.items()
                          if k not in ("total", "kernel", "check_write"))
        size = f"; {r['stored_mb']:.0f} MB" if r["stored_mb"] else ""
        _row(label, r, r["speedup_vs_numpy_loop"], f"({steps}{size})")
    r = res["zarr_again_verified"]
    _row("same again (finished store verified)", r, note=f"{r['points_computed']} points computed")
    for name, label in (("dask_local_2", "--scheduler local --workers 2 --out"),
                        ("dask_local_2_processes", "  same, worker processes")):
        if name in res:
            r = res[name]
            ts = r["timing_s"]
            runs = ""
            if "wall_s_runs" in r:
                d, i = r["wall_s_runs"], r["in_process_wall_s_runs"]
                runs = (f"; medians of {len(d)} runs each, in turn first: Dask {min(d):.2f}.."
                        f"{max(d):.2f} s, in process {min(i):.2f}..{max(i):.2f} s; same "
                        f"content hash every run: {r['same_content_hash_every_run']}")
            _row(label, r, note=f"{r['ratio_to_in_process']:.2f}x the "
                 f"in-process time (import dask {ts.get('dask_import', 0):.2f}, cluster "
                 f"start {ts.get('cluster_start', 0):.2f}, compute {ts.get('compute', 0):.2f}); "
                 f"bit-identical: {r['bit_identical_to_in_process']}{runs}")
    if "dask_local_2_1e8" in res:
        r = res["dask_local_2_1e8"]
        _row("10^8 points --scheduler local --workers 2", r,
             note=f"{r['ratio_to_in_process']:.2f}x the in-process time "
                  f"({r['in_process_wall_s']:.2f} s, one run each); same content hash: "
                  f"{r['same_content_hash']}")
    if "huge_1e9" in res:
        r = res["huge_1e9"]
        _row("10^9 points (float32, P1) --out huge.zarr", r,
             note=f"({r['stored_gb']:.1f} GB store)")
    print(f"  load average during the runs: {nl['load_avg']:.1f} .. {res['zarr']['load_avg']:.1f} "
          f"on {os.cpu_count()} cores (other jobs slow every number); results in {args.out}")


if __name__ == "__main__":
    main()
