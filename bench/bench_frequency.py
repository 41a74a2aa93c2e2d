"""Frequency-response throughput: generated batched kernel vs numpy / scipy baselines.

Run with ``make bench``.  One run, ratios from the same run; JSON written to
bench/results/frequency.json.  Not a test: nothing here asserts a time.

A point is one (parameter set, frequency) complex response at the requested positions
(``--positions``, default the outputs 0 and 3: P1 and P4 of the planar models): the sweep
kernel ``response_batch`` (Re, Im and RMS there), against numpy's batched solve of the same
points.  The full-output kernel ``frequency_response_batch`` (y1, y0, y2 of every output) is
timed too, with the time of merely writing its output arrays (a memory-bandwidth bound).

Timing: every figure is the best wall time of repeated calls.  numpy's batched solve takes
~0.4 s a call, so its best of ``--repeat`` (5) calls samples ~2 s of the machine; a 7-8 ms
kernel call's best of 5 sampled only 40 ms, and on this shared virtual machine the speed of
a core drifts for seconds at a time (measured: the block solver alone, looping in L1, has
windows of 1-2 s 20-25 % slower; the whole call up to 1.5x), so one run's kernel figure
depended on which phase its 40 ms fell in.  The kernels are therefore timed for at least
``--min-time`` seconds (0.5 s, ~70 calls; at least ``--repeat`` calls): the same kernel,
the same call, its undisturbed time sampled over a window like numpy's (until this session
it was the best of 5).  The median of those calls is printed and written too, and so is the
CPU time other processes took while the kernels were timed (from /proc/stat): the load
that the minimum hides.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np
from _common import best, parser, write_results

import activemount as am


def _cpu_ghz() -> float:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("cpu MHz"):
                    return float(line.split(":")[1]) / 1000
    except OSError:
        pass
    return 3.0


def _busy_cpu_s() -> float:
    """CPU seconds the whole machine has spent busy (not idle or waiting on I/O), from
    /proc/stat; nan where there is none."""
    try:
        with open("/proc/stat") as fh:
            f = [int(x) for x in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return float("nan")
    return (sum(f) - f[3] - f[4]) / os.sysconf("SC_CLK_TCK")  # all but idle and iowait


class _Others:
    """CPU seconds other processes used while inside ``with`` blocks of this (summed)."""

    def __init__(self):
        self.cpu = self.wall = 0.0

    def __enter__(self):
        t = os.times()
        self._start = (_busy_cpu_s(), t.user + t.system, time.perf_counter())
        return self

    def __exit__(self, *exc):
        t = os.times()
        busy, own, wall = self._start
        self.cpu += (_busy_cpu_s() - busy) - (t.user + t.system - own)
        self.wall += time.perf_counter() - wall


def timed(fn, repeat: int, min_time: float) -> tuple[float, float, int]:
    """Best and median wall time [s] of calls of ``fn``, at least ``repeat`` of them and for
    at least ``min_time`` seconds; and the number of calls."""
    ts = []
    start = time.perf_counter()
    while len(ts) < repeat or time.perf_counter() - start < min_time:
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts), float(np.median(ts)), len(ts)


def main(argv=None):
    args = parser(__doc__, "frequency", topology="paper", sets=2000, freqs=200,
                  positions="", repeat=5, min_time=0.5).parse_args(argv)

    model = am.Model(args.topology)
    k = model.kernels
    rng = np.random.default_rng(0)
    base = model.params.array()
    P = base * rng.uniform(0.8, 1.2, size=(args.sets, base.size))
    omega = 2 * np.pi * np.linspace(10.0, 2000.0, args.freqs)
    u = model.input_vector(force=10.0)
    n_pts = args.sets * args.freqs
    names = (args.positions.split(",") if args.positions
             else [k.OUTPUT_NAMES[0], k.OUTPUT_NAMES[min(3, k.NOUTPUT - 1)]])
    pos = np.array([k.OUTPUT_NAMES.index(p) for p in names], np.int64)
    rep = args.repeat

    y1 = np.empty((args.sets, args.freqs, k.NOUTPUT), np.complex128)
    y0 = np.empty((args.sets, args.freqs, k.NOUTPUT))
    y2 = np.empty_like(y1)
    re, im, rms = (np.empty((args.sets, args.freqs, pos.size)) for _ in range(3))
    t0 = time.perf_counter()
    k.response_batch(omega, P[:2], u, pos, re[:2], im[:2], rms[:2])
    first_call = time.perf_counter() - t0  # compile or cache load
    t0 = time.perf_counter()
    k.frequency_response_batch(omega, P[:2], u, y1[:2], y0[:2], y2[:2])
    first_call_full = time.perf_counter() - t0
    others = _Others()
    with others:
        t_kernel, med_kernel, n_kernel = timed(
            lambda: k.response_batch(omega, P, u, pos, re, im, rms), rep, args.min_time)
    t_full = timed(lambda: k.frequency_response_batch(omega, P, u, y1, y0, y2), rep,
                   args.min_time)[0]
    import numba

    @numba.njit(parallel=True, cache=False)
    def write_only(y1, y0, y2):
        for s in numba.prange(y1.shape[0]):
            for w in range(y1.shape[1]):
                for o in range(y1.shape[2]):
                    y1[s, w, o] = complex(w, o)
                    y0[s, w, o] = 1.0
                    y2[s, w, o] = complex(o, w)

    write_only(y1[:1], y0[:1], y2[:1])
    t_write = timed(lambda: write_only(y1, y0, y2), rep, args.min_time)[0]
    k.frequency_response_batch(omega, P, u, y1, y0, y2)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    with others:
        t_kernel_1, med_kernel_1, n_kernel_1 = timed(
            lambda: k.response_batch(omega, P, u, pos, re, im, rms), rep, args.min_time)
    numba.set_num_threads(threads)

    # numpy baseline: matrices per set (from the same generated coefficients, so only the
    # solve is compared), then one batched np.linalg.solve over all points.
    n = k.NDOF
    Ms, Cs, Ks, Bs, Ls = [], [], [], [], []
    c = np.empty(k.NCOEF)
    for p in P:
        k.coefficients(p, c)
        Ms.append(c[k.OFF_M:k.OFF_M + n * n].reshape(n, n).copy())
        Cs.append(c[k.OFF_C:k.OFF_C + n * n].reshape(n, n).copy())
        Ks.append(c[k.OFF_K:k.OFF_K + n * n].reshape(n, n).copy())
        Bs.append(c[k.OFF_B:k.OFF_B + n * k.NINPUT].reshape(n, k.NINPUT) @ u)
        Ls.append(c[k.OFF_L:k.OFF_L + k.NOUTPUT * n].reshape(k.NOUTPUT, n).copy())
    Ms, Cs, Ks, Bs, Ls = map(np.array, (Ms, Cs, Ks, Bs, Ls))

    def numpy_solve(rows=slice(None)):
        w = omega[None, :, None, None]
        kap = Ks[:, None] - w**2 * Ms[:, None] + 1j * w * Cs[:, None]
        rhs = np.broadcast_to(Bs[:, None, :, None], kap.shape[:-1] + (1,))
        x = np.linalg.solve(kap, rhs)[..., 0]
        return np.einsum("soi,swi->swo", Ls[:, rows], x)

    y_np = numpy_solve()
    err = float(np.max(np.abs(y_np - y1)) / np.max(np.abs(y1)))
    y_pos = re + 1j * im
    err_pos = float(np.max(np.abs(y_np[..., pos] - y_pos)) / np.max(np.abs(y_pos)))
    t_numpy = best(lambda: numpy_solve(pos), rep)

    # scipy.signal.freqresp per system (state space), on a subset: it is slow.
    import warnings

    import scipy.signal as sig

    warnings.simplefilter("ignore", sig.BadCoefficients)

    n_sub = max(1, min(50, args.sets))

    def scipy_freqresp():
        for s in range(n_sub):
            Minv = np.linalg.inv(Ms[s])
            A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ Ks[s], -Minv @ Cs[s]]])
            B = np.concatenate([np.zeros(n), Minv @ Bs[s].real])[:, None]
            # freqresp is SISO: one output (P1) per system, so this baseline does less work
            C = np.concatenate([Ls[s, :1], np.zeros((1, n))], axis=1)
            sig.freqresp(sig.StateSpace(A, B, C, np.zeros((1, 1))), w=omega)

    t_scipy = best(scipy_freqresp, repeat=1) * args.sets / n_sub

    t_ctrl = None
    try:
        import control

        def ctrl_freqresp():
            for s in range(n_sub):
                Minv = np.linalg.inv(Ms[s])
                A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ Ks[s], -Minv @ Cs[s]]])
                B = np.concatenate([np.zeros(n), Minv @ Bs[s].real])[:, None]
                C = np.concatenate([Ls[s], np.zeros_like(Ls[s])], axis=1)
                control.frequency_response(control.ss(A, B, C, 0), omega)

        t_ctrl = best(ctrl_freqresp, repeat=1) * args.sets / n_sub
    except ImportError:
        pass

    # arithmetic of one point (the kernel's own loops, counted analytically; real flops):
    # build the upper triangle of kappa 3 n(n+1)/2; symmetric elimination: per pivot k one
    # reciprocal (~7), (n-k-1) multipliers (6 + 3 for the growth check), their updates of
    # the remaining upper triangle and of b, sum over i>k of (n-i+1) complex MACs (8);
    # back substitution n(n-1)/2 MACs (8) + n products (6); outputs ~8 per term.
    flops = 3 * n * (n + 1) // 2 + sum(7 + 9 * (n - kk - 1)
                                      + 8 * sum(n - i + 1 for i in range(kk + 1, n))
                                      for kk in range(n)) + 4 * n * (n - 1) + 6 * n
    flops += 8 * int(np.count_nonzero(Ls[0])) + 16
    ghz = _cpu_ghz()
    peak_scalar = 2 * ghz * 1e9 * 2 * (os.cpu_count() or 1)  # 2 FMA ports, no SIMD
    peak_simd = peak_scalar * 8  # AVX-512: 8 doubles per FMA
    gflops = flops * n_pts / t_kernel

    res = {
        "topology": args.topology, "parameter_sets": args.sets, "frequencies": args.freqs,
        "points": n_pts, "positions": names, "numba_threads": numba.get_num_threads(),
        "cpu_count": os.cpu_count(), "load_average": os.getloadavg(),
        "machine": platform.machine(), "first_call_s": first_call,
        "first_call_full_s": first_call_full, "kernel": "response_batch",
        "kernel_s": t_kernel, "kernel_median_s": med_kernel, "kernel_calls": n_kernel,
        "numpy_batched_solve_s": t_numpy,
        "full_output_kernel_s": t_full, "full_output_points_per_s": n_pts / t_full,
        "write_only_s": t_write, "write_only_points_per_s": n_pts / t_write,
        "scipy_freqresp_s_extrapolated": t_scipy,
        "kernel_points_per_s": n_pts / t_kernel, "numpy_points_per_s": n_pts / t_numpy,
        "speedup_vs_numpy": t_numpy / t_kernel, "speedup_vs_scipy_freqresp": t_scipy / t_kernel,
        "python_control_s_extrapolated": t_ctrl,
        "speedup_vs_python_control": None if t_ctrl is None else t_ctrl / t_kernel,
        "kernel_1_thread_s": t_kernel_1, "kernel_1_thread_median_s": med_kernel_1,
        "kernel_1_thread_calls": n_kernel_1, "thread_speedup": t_kernel_1 / t_kernel,
        "min_time_s": args.min_time, "other_processes_cpu_s": others.cpu,
        "kernel_timing_wall_s": others.wall,
        "flops_per_point": flops, "achieved_gflops": gflops / 1e9,
        "fraction_of_scalar_peak": gflops / peak_scalar,
        "fraction_of_simd_peak": gflops / peak_simd, "cpu_ghz": ghz,
        "max_rel_diff_vs_numpy": err, "max_rel_diff_vs_numpy_positions": err_pos,
    }
    write_results(args.out, res)
    print(f"frequency response, topology {args.topology}: {args.sets} parameter sets x "
          f"{args.freqs} frequencies = {n_pts:,} points at {', '.join(names)}, "
          f"{res['numba_threads']} threads, load average {os.getloadavg()[0]:.1f}")
    print(f"  {'method':<36}{'time [s]':>10}{'points/s':>14}{'ratio':>9}")
    rows = [("sweep kernel (response_batch)", t_kernel),
            ("  same, 1 thread", t_kernel_1),
            ("all outputs (frequency_response_b.)", t_full),
            ("  writing its outputs only", t_write),
            ("numpy batched np.linalg.solve", t_numpy),
            (f"scipy freqresp, P1 only (x{args.sets // n_sub})", t_scipy)]
    if t_ctrl is not None:
        rows.append((f"python-control freq. resp. (x{args.sets // n_sub})", t_ctrl))
    for name, t in rows:
        print(f"  {name:<36}{t:>10.4f}{n_pts / t:>14.3e}{t / t_kernel:>8.1f}x")
    print(f"  kernel: best of {n_kernel} calls (median {med_kernel * 1e3:.2f} ms), 1 thread best "
          f"of {n_kernel_1} (median {med_kernel_1 * 1e3:.2f} ms); other processes used "
          f"{others.cpu:.2f} CPU-s during these {others.wall:.2f} s")
    print(f"  2-thread speed-up {t_kernel_1 / t_kernel:.2f}x; {flops} flops/point -> "
          f"{gflops / 1e9:.2f} GFLOP/s = {100 * gflops / peak_scalar:.0f} % of the scalar "
          f"FMA peak, {100 * gflops / peak_simd:.1f} % of the AVX-512 peak "
          f"({ghz:.2f} GHz x {os.cpu_count()} cores)")
    print(f"  first call (compile/cache load): {first_call:.2f} s, all outputs "
          f"{first_call_full:.2f} s; max rel. diff vs numpy {err:.1e} (positions "
          f"{err_pos:.1e}); results in {args.out}")


if __name__ == "__main__":
    main()
