"""Pole-residue (modal) sweeps against the direct solve and numpy, in one run.

Run with ``make bench``.  A point is one (parameter set, frequency) response at the
positions (Re, Im, RMS).  In process, warm JIT cache, for ``paper`` (6 DOF, P1 and P4) and
``powertrain-3d`` (12 DOF, three subframe outputs), parameter sets varying one stiffness:

- numpy: the matrices from the generated coefficients and one batched ``np.linalg.solve``
  per set over the frequencies (what a user would write otherwise);
- ``solve``: the sweep's direct kernel ``response_batch`` (every frequency solved);
- ``modal``: :func:`activemount.sweep.modal.response` (one eigen-decomposition per set, the
  check against the direct solve, the evaluation of every frequency from the poles);

each the median of ``--repeat`` (3) calls, the ratios from those medians.  Then the
frequencies per set at which ``modal`` overtakes ``solve`` (what ``auto`` uses,
:data:`~activemount.sweep.modal.MODAL_MIN_FREQS`), and the whole command
``activemount sweep --out FILE.zarr`` with ``--method solve`` and ``--method modal``
(medians of 3 fresh processes).  The machine is shared: compare ratios within one run.
JSON in bench/results/modal.json.  Not a test.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from _common import parser, write_results

import activemount as am
from activemount.sweep import modal

CASES = {"paper": ("k_m2z", ("P1", "P4"), 200, 10000),
         "powertrain-3d": (None, ("b1_subframe_z", "b2_subframe_z", "b3_subframe_z"), 100,
                           10000)}
COMMAND = ["--vary", "k_m2z=1e5:2e6:1000", "--freq", "10:2000:10000", "--positions", "P1,P4",
           "--no-progress", "--json", "--table", "none"]


def median_time(fn, repeat: int) -> float:
    """Median wall time [s] of ``repeat`` calls of ``fn`` (after one call to warm up)."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def setup(topology: str, n_sets: int, n_freq: int):
    """Model, parameter sets, frequencies, input and position indices of one case."""
    model = am.Model(topology)
    k = model.kernels
    name, positions, _, _ = CASES[topology]
    base = model.params.array()
    if name is None:  # the first stiffness parameter
        name = next(n for n, kind in model.params.kinds.items() if kind == "stiffness")
    j = k.PARAM_NAMES.index(name)
    P = np.tile(base, (n_sets, 1))
    P[:, j] = base[j] * np.linspace(0.5, 2.0, n_sets)
    omega = 2 * np.pi * np.linspace(10.0, 2000.0, n_freq)
    pidx = np.array([k.OUTPUT_NAMES.index(p) for p in positions], np.int64)
    return model, k, P, omega, model.input_vector(), pidx


def numpy_solve(k, P, omega, u, pidx) -> None:
    """The baseline: per set, one batched numpy solve over the frequencies."""
    n = k.NDOF
    c = np.empty(k.NCOEF)
    for p in P:
        k.coefficients(p, c)
        M = c[k.OFF_M:k.OFF_M + n * n].reshape(n, n)
        C = c[k.OFF_C:k.OFF_C + n * n].reshape(n, n)
        K = c[k.OFF_K:k.OFF_K + n * n].reshape(n, n)
        b = c[k.OFF_B:k.OFF_B + n * k.NINPUT].reshape(n, k.NINPUT) @ u
        L = c[k.OFF_L:k.OFF_L + k.NOUTPUT * n].reshape(k.NOUTPUT, n)[pidx]
        w = omega[:, None, None]
        x = np.linalg.solve(K - w**2 * M + 1j * w * C,
                            np.broadcast_to(b[:, None], (omega.size, n, 1)))[..., 0]
        y = x @ L.T
        _ = y.real, y.imag, np.abs(y) / np.sqrt(2)


def kernels_row(topology: str, repeat: int) -> dict:
    _, _, n_sets, n_freq = CASES[topology]
    model, k, P, omega, u, pidx = setup(topology, n_sets, n_freq)
    shape = (n_sets, n_freq, pidx.size)
    re, im, rms = np.empty(shape), np.empty(shape), np.empty(shape)

    def solve():
        k.response_batch(omega, P, u, pidx, re, im, rms)

    def run_modal():
        return modal.response(k, P, omega, u, pidx, lambda Ps, a, b, c: k.response_batch(
            omega, Ps, u, pidx, a, b, c))

    t_np = median_time(lambda: numpy_solve(k, P[:max(4, n_sets // 10)], omega, u, pidx),
                       repeat) * n_sets / max(4, n_sets // 10)
    t_solve = median_time(solve, repeat)
    t_modal = median_time(run_modal, repeat)
    solve()
    mr, mi, mm, fallback, worst = run_modal()
    y = np.hypot(re, im)
    err = np.hypot(mr - re, mi - im) / np.where(y > 0, y, 1.0)
    pts = n_sets * n_freq
    return {"topology": topology, "ndof": k.NDOF, "sets": n_sets, "freqs": n_freq,
            "numpy_s": t_np, "solve_s": t_solve, "modal_s": t_modal,
            "solve_mpts_s": pts / t_solve / 1e6, "modal_mpts_s": pts / t_modal / 1e6,
            "solve_vs_numpy": t_np / t_solve, "modal_vs_numpy": t_np / t_modal,
            "modal_vs_solve": t_solve / t_modal, "fallback_sets": fallback,
            "check_worst_rel": worst, "worst_rel_vs_solve_kernel": float(err.max())}


def _pair(topology: str, n_sets: int, n_freq: int, repeat: int) -> tuple:
    """(solve, modal) median times [s] of one case."""
    _, k, P, omega, u, pidx = setup(topology, n_sets, n_freq)
    shape = (n_sets, n_freq, pidx.size)
    re, im, rms = np.empty(shape), np.empty(shape), np.empty(shape)

    def solve(Ps, a, b, c):
        k.response_batch(omega, Ps, u, pidx, a, b, c)

    return (median_time(lambda: solve(P, re, im, rms), repeat),
            median_time(lambda: modal.response(k, P, omega, u, pidx, solve), repeat))


def crossover(repeat: int) -> dict:
    """solve / modal time at a few frequencies per set (about 2e5 points each)."""
    out = {}
    for topology in CASES:
        row = {}
        for nw in (64, 256, 1024, 4096):
            t_s, t_m = _pair(topology, max(20, 200_000 // nw), nw, repeat)
            row[nw] = t_s / t_m
        out[topology] = row
    return out


def command(repeat: int) -> dict:
    res = {}
    with tempfile.TemporaryDirectory(dir=os.environ.get("BENCH_TMP")) as tmp:
        for method in ("solve", "modal"):
            cmd = [sys.executable, "-m", "activemount", "sweep", "-t", "paper", *COMMAND,
                   "--method", method, "--out", f"{tmp}/big.zarr", "--overwrite"]
            subprocess.run(cmd, capture_output=True, check=True)  # warm the JIT cache
            walls, kernel = [], []
            for _ in range(repeat):
                t0 = time.perf_counter()
                doc = json.loads(subprocess.run(cmd, capture_output=True, check=True,
                                                text=True).stdout)
                walls.append(time.perf_counter() - t0)
                kernel.append(doc["timing_s"]["kernel"])
            res[method] = {"wall_s": statistics.median(walls),
                           "kernel_s": statistics.median(kernel)}
    res["modal_vs_solve_wall"] = res["solve"]["wall_s"] / res["modal"]["wall_s"]
    res["modal_vs_solve_kernel"] = res["solve"]["kernel_s"] / res["modal"]["kernel_s"]
    return res


def main(argv=None):
    ap = parser(__doc__.splitlines()[0], "modal", repeat=3)
    ap.add_argument("--no-command", action="store_true", help="skip the whole-command rows")
    args = ap.parse_args(argv)
    res = {"cpu_count": os.cpu_count(), "load_avg": os.getloadavg()[0]}
    res["kernels"] = [kernels_row(t, args.repeat) for t in CASES]
    res["crossover_solve_over_modal"] = crossover(args.repeat)
    if not args.no_command:
        res["command"] = command(args.repeat)
    write_results(args.out, res)
    print(f"modal sweeps (medians of {args.repeat}; load {res['load_avg']:.1f} on "
          f"{os.cpu_count()} cores)")
    print(f"  {'topology':<14}{'points':>10}{'numpy [s]':>11}{'solve [s]':>11}"
          f"{'modal [s]':>11}{'solve/np':>10}{'modal/np':>10}{'modal/solve':>12}"
          f"{'worst rel':>11}")
    for r in res["kernels"]:
        print(f"  {r['topology']:<14}{r['sets'] * r['freqs']:>10,}{r['numpy_s']:>11.3f}"
              f"{r['solve_s']:>11.3f}{r['modal_s']:>11.3f}{r['solve_vs_numpy']:>9.1f}x"
              f"{r['modal_vs_numpy']:>9.1f}x{r['modal_vs_solve']:>11.2f}x"
              f"{r['worst_rel_vs_solve_kernel']:>11.1e}")
    for topology, row in res["crossover_solve_over_modal"].items():
        print(f"  modal speed-up over solve by frequencies per set ({topology}): "
              + ", ".join(f"{nw}: {v:.2f}x" for nw, v in row.items()))
    if "command" in res:
        c = res["command"]
        print(f"  sweep --out big.zarr, paper, 10^7 points: solve {c['solve']['wall_s']:.2f} s "
              f"(kernel {c['solve']['kernel_s']:.2f}), modal {c['modal']['wall_s']:.2f} s "
              f"(kernel {c['modal']['kernel_s']:.2f}): {c['modal_vs_solve_wall']:.2f}x whole "
              f"command, {c['modal_vs_solve_kernel']:.2f}x kernel")


if __name__ == "__main__":
    main()
