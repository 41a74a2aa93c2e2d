"""Closed-loop multi-NLMS speed: fused generated kernel vs padasip and a numpy loop.

Run with ``make bench``.  4 s at 15 kHz of ``paper-5dof`` under the paper's AM excitation
(Eq. 41), multi-NLMS with references 380/400/420 Hz (Eq. 42-44), 2 taps each, error sensor
P1, actuator f_ac1 — the same discretised plant (ZOH) and the same update in every method.
Ratios from one run; JSON in bench/results/adaptive.json.  Not a test.
"""

from __future__ import annotations

import time

import numpy as np
from _common import parser, write_results

import activemount as am
from activemount.adaptive import MultiNLMS, run_adaptive
from activemount.adaptive.base import reference_signals
from activemount.model.statespace import state_space
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.simulate import discretize


def plant_arrays(model, fs, nt):
    ss = state_space(model, "linear")
    d = discretize(ss, fs, "zoh")
    t = np.arange(nt) / fs
    w_exc = signals.am(carrier_hz=400.0)(t)
    return ss, d, t, w_exc


def python_loop(model, fs, nt, mu, use_padasip):
    """Per-sample Python loop: numpy plant step + (padasip or numpy) NLMS per component."""
    ss, d, t, w_exc = plant_arrays(model, fs, nt)
    Phi, G = d.Phi, d.G[0]
    L = ss.C[model.outputs.index("P1")]
    act = model.inputs.index("f_ac1")
    exc = 0
    refs = reference_signals((380.0, 400.0, 420.0), t)
    xf = -refs
    x = np.zeros(Phi.shape[0])
    e_out = np.empty(nt)
    ntap = 2
    if use_padasip:
        import padasip as pa

        # eps: padasip divides by eps + |x|^2, zero on the first sample
        filters = [pa.filters.FilterNLMS(ntap, mu=mu, eps=1e-300, w="zeros") for _ in range(3)]
    else:
        W = np.zeros((3, ntap))
    uvec = np.zeros(G.shape[1])
    for k in range(nt):
        e = L @ x
        e_out[k] = e
        f = 0.0
        for c in range(3):
            taps_f = np.array([xf[k - i, c] if k - i >= 0 else 0.0 for i in range(ntap)])
            taps_r = np.array([refs[k - i, c] if k - i >= 0 else 0.0 for i in range(ntap)])
            if use_padasip:
                flt = filters[c]
                flt.adapt(flt.predict(taps_f) - e, taps_f)  # padasip's e = d - y = -e
                f += flt.w @ taps_r
            else:
                pw = taps_f @ taps_f
                if pw > 0:
                    W[c] -= mu / pw * e * taps_f
                f += W[c] @ taps_r
        uvec[exc] = w_exc[k]
        uvec[act] = f
        x = Phi @ x + G @ uvec
    return e_out


def main(argv=None):
    args = parser(__doc__, "adaptive", duration=4.0, fs=15000.0).parse_args(argv)
    model = am.Model("paper-5dof")
    fs, T = args.fs, args.duration
    nt = int(round(T * fs)) + 1
    s = MultiNLMS(frequencies_hz=(380.0, 400.0, 420.0))
    mu = s.step_size
    run = RunSettings(duration=T, fs=fs, window=(T - 0.05, T))
    run_adaptive(model, signals.am(carrier_hz=400.0), s, run)  # compile
    t0 = time.perf_counter()
    r = run_adaptive(model, signals.am(carrier_hz=400.0), s, run)
    t_whole = time.perf_counter() - t0

    # the fused kernel alone (one closed-loop run), same inputs as the loops
    k = model.kernels
    ss, d, t, w_exc = plant_arrays(model, fs, nt)
    Ab, Gb, Vb, _ = d.blocks
    refs = reference_signals((380.0, 400.0, 420.0), t)
    xf = np.ascontiguousarray(-refs[:, None, None, :])
    u = np.zeros((nt, k.NINPUT))
    u[:, 0] = w_exc
    buf = [np.empty((nt, k.NOUTPUT)), np.zeros((nt, 1)), np.zeros((nt, 1)),
           np.zeros((1, 3, 2)), np.empty(2 * k.NDOF)]
    acts, errs = np.array([1]), np.array([0])
    coef = model.coefficients

    def kernel():
        buf[3][:] = 0
        return k.adaptive_blocks_zoh(Ab, Gb, Vb, coef, u.copy(), acts, errs, refs, xf,
                                     2, mu, 0.0, 1.0, True, 0, np.zeros((nt, 1)), 1e4,
                                     np.full(1, np.inf), 0, 0.0, buf[0],
                                     buf[1], buf[2], buf[3], np.zeros(2 * k.NDOF), buf[4],
                                     np.zeros((len(errs), k.NINPUT)))
    kernel()
    t_kernel = min(_time(kernel) for _ in range(5))
    e_kernel = buf[2][:, 0].copy()

    t0 = time.perf_counter()
    e_numpy = python_loop(model, fs, nt, mu, use_padasip=False)
    t_numpy = time.perf_counter() - t0
    try:
        t0 = time.perf_counter()
        e_pada = python_loop(model, fs, nt, mu, use_padasip=True)
        t_pada = time.perf_counter() - t0
        err_pada = float(np.abs(e_pada - e_kernel).max() / np.abs(e_kernel).max())
    except ImportError:
        t_pada, err_pada = None, None
    err_np = float(np.abs(e_numpy - e_kernel).max() / np.abs(e_kernel).max())
    doc = {"duration_s": T, "fs_hz": fs, "steps": nt, "kernel_s": t_kernel,
           "run_adaptive_both_runs_s": t_whole, "numpy_loop_s": t_numpy, "padasip_loop_s": t_pada,
           "speedup_vs_padasip": None if t_pada is None else t_pada / t_kernel,
           "speedup_vs_numpy_loop": t_numpy / t_kernel,
           "max_rel_diff_numpy": err_np, "max_rel_diff_padasip": err_pada,
           "final_attenuation_db": r.convergence()["final_attenuation_db"]}
    write_results(args.out, doc)
    print(f"closed-loop multi-NLMS (3 x 2 taps), paper-5dof, AM excitation: {T:g} s at "
          f"{fs:g} Hz = {nt:,} steps")
    print(f"  {'method':<46}{'time [s]':>10}{'vs ours':>10}")
    rows = [("generated fused kernel (one closed-loop run)", t_kernel),
            ("run_adaptive(): with and without control", t_whole),
            ("numpy per-sample loop", t_numpy), ("padasip FilterNLMS per-sample loop", t_pada)]
    for name, v in rows:
        print(f"  {name:<46}" + ("       n/a" if v is None else f"{v:>10.4f}{v / t_kernel:>9.1f}x"))
    print(f"  max rel. diff of the error signal: numpy loop {err_np:.1e}, padasip "
          f"{'n/a' if err_pada is None else f'{err_pada:.1e}'}")


def _time(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
