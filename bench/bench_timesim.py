"""Time-simulation speed: generated stepping kernels vs scipy.signal.lsim and python-control.

Run with ``make bench``.  A 4 s, 15 kHz simulation of ``paper-5dof`` driven by the paper's
sine excitation and a Case 3 control force, the same system and input for every method;
ratios from one run, JSON in bench/results/timesim.json.  Not a test.
"""

from __future__ import annotations

import subprocess
import sys
import time
import warnings

import numpy as np
from _common import best, parser, write_results

import activemount as am
from activemount.control.zeroing import zeroing_force
from activemount.timedomain import signals
from activemount.timedomain import simulate as timesim

#: the target of issue 12: the whole simulate() within this factor of its bare stepping kernel
OVERHEAD_TARGET = 3.0


def _timed(fn, repeat: int = 3):
    """(best wall time [s] of ``repeat`` calls, the last call's result)."""
    out = []
    return best(lambda: out.append(fn()), repeat), out[-1]


def _cpu(fn) -> float:
    """This thread's CPU time [s] of one call of ``fn``."""
    t0 = time.thread_time()
    fn()
    return time.thread_time() - t0


def main(argv=None):
    # ZOH is timed on purpose; its hold-error warning is not news here
    warnings.filterwarnings("ignore", message="fs: at", category=RuntimeWarning)
    args = parser(__doc__, "timesim", topology="paper-5dof", duration=4.0,
                  fs=15000.0).parse_args(argv)

    model = am.Model(args.topology)
    fs, T = args.fs, args.duration
    ctl = zeroing_force(model, "P2", 400.0, 10.0)
    inputs = {"W": signals.sine(10.0, 400.0),
              ctl.actuator: signals.sine(abs(ctl.force), 400.0, float(np.angle(ctl.force)))}
    ss = timesim.state_space(model, "linear")  # the simulation adds q^T Q q itself
    nt = int(round(T * fs)) + 1
    t = np.arange(nt) / fs
    U = np.column_stack([inputs.get(n, lambda t: 0 * t)(t) for n in model.inputs])

    res = {}
    discs = {h: timesim.discretize(ss, fs, h) for h in ("zoh", "quadratic")}
    k = model.kernels
    c = model.coefficients
    # kernel alone on the same sampled input as lsim (the like-for-like comparison)
    d = discs["zoh"]
    Ab, Gb, Vb, _ = d.blocks
    y_ours = np.empty((nt, k.NOUTPUT))
    s_end = np.empty(2 * k.NDOF)
    Uc = np.ascontiguousarray(U)
    k.simulate_blocks_zoh(Ab, Gb, Vb, c, Uc, np.zeros(2 * k.NDOF), y_ours, s_end)
    res["ours_kernel_blocks_zoh"], _ = _timed(
        lambda: k.simulate_blocks_zoh(Ab, Gb, Vb, c, Uc, np.zeros(2 * k.NDOF), y_ours, s_end),
        repeat=10)
    # the quadratic-hold kernel alone on its own input samples: what simulate() adds to it
    # (discretisation, eigen-decomposition, sampling the inputs, allocating the outputs,
    # the finite check)
    dq = discs["quadratic"]
    rows = dq.stride * (nt - 1) + dq.G.shape[0]
    t_rows = np.arange(rows) / (fs * dq.stride)
    Uq = np.ascontiguousarray(np.column_stack([inputs.get(n, lambda t: 0 * t)(t_rows)
                                               for n in model.inputs]))
    Abq, Gbq, Vbq, _ = dq.blocks
    y_q = np.empty_like(y_ours)  # y_ours stays the ZOH run compared with lsim below
    k.simulate_blocks_quadratic(Abq, Gbq, Vbq, c, Uq, np.zeros(2 * k.NDOF), y_q, s_end)
    res["ours_kernel_blocks_quadratic"], _ = _timed(
        lambda: k.simulate_blocks_quadratic(Abq, Gbq, Vbq, c, Uq, np.zeros(2 * k.NDOF), y_q,
                                            s_end), repeat=10)
    for hold in ("zoh", "quadratic"):
        for method in ("blocks", "modal", "dense"):
            def run(hold=hold, method=method):
                return timesim.simulate(model, inputs, T, fs, hold, method, disc=discs[hold])
            run()  # compile / load cache
            res[f"ours_{method}_{hold}"], out = _timed(run)

    def whole(hold, clock=time.perf_counter):
        t0 = clock()
        timesim.simulate(model, inputs, T, fs, hold)
        return clock() - t0
    res["ours_quadratic_incl_discretize"] = min(whole("quadratic") for _ in range(10))
    # the same ratio in this thread's CPU time: not inflated by other processes preempting
    # the longer of the two calls on a shared machine
    cpu = {"kernel": min(_cpu(lambda: k.simulate_blocks_quadratic(
        Abq, Gbq, Vbq, c, Uq, np.zeros(2 * k.NDOF), y_q, s_end)) for _ in range(10)),
        "whole": min(whole("quadratic", time.thread_time) for _ in range(10))}

    import scipy.signal as sig

    lin = [i for i, q in enumerate(model.kernels.OUTPUT_IS_QUADRATIC) if not q]
    sys_c = sig.StateSpace(ss.A, ss.B, ss.C[lin], ss.D[lin])
    res["scipy_lsim"], (_, y_lsim, _) = _timed(lambda: sig.lsim(sys_c, U, t, interp=False),
                                              repeat=1)
    err_lsim = float(np.abs(y_lsim - y_ours[:, lin]).max() / np.abs(y_ours[:, lin]).max())

    try:
        import control

        sys_ct = control.ss(ss.A, ss.B, ss.C[lin], ss.D[lin])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res["python_control_forced_response"], r = _timed(
                lambda: control.forced_response(sys_ct, t, U.T), repeat=1)
        err_ctrl = float(np.abs(r.outputs.T - y_ours[:, lin]).max()
                         / np.abs(y_ours[:, lin]).max())
    except ImportError:
        res["python_control_forced_response"], err_ctrl = None, None

    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "activemount", "cases", "-t", args.topology,
                           "--json"], capture_output=True, text=True)
    res["cli_cases_whole_command_s"] = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr

    base = res["ours_kernel_blocks_zoh"]
    doc = {"topology": args.topology, "duration_s": T, "fs_hz": fs, "steps": nt,
           "times_s": res, "speedup_vs_lsim": res["scipy_lsim"] / base,
           "simulate_overhead_ratio": (res["ours_quadratic_incl_discretize"]
                                       / res["ours_kernel_blocks_quadratic"]),
           "simulate_overhead_target": OVERHEAD_TARGET,
           "thread_cpu_s": cpu, "simulate_overhead_ratio_cpu": cpu["whole"] / cpu["kernel"],
           "speedup_vs_python_control": (res["python_control_forced_response"] / base
                                         if res["python_control_forced_response"] else None),
           "max_rel_diff_vs_lsim": err_lsim, "max_rel_diff_vs_python_control": err_ctrl}
    write_results(args.out, doc)
    print(f"time simulation, topology {args.topology}: {T:g} s at {fs:g} Hz = {nt:,} steps, "
          f"{len(model.inputs)} inputs, ZOH unless said")
    print(f"  {'method':<44}{'time [s]':>10}{'vs ours':>10}")
    for key, label in [("ours_kernel_blocks_zoh", "generated block kernel, same U as lsim"),
                       ("ours_kernel_blocks_quadratic", "generated block kernel, quadratic"),
                       ("ours_blocks_zoh", "simulate(): blocks (incl. signal synthesis)"),
                       ("ours_modal_zoh", "simulate(): complex modal"),
                       ("ours_dense_zoh", "simulate(): dense Phi"),
                       ("ours_blocks_quadratic", "simulate(): blocks, quadratic hold"),
                       ("ours_dense_quadratic", "simulate(): dense, quadratic hold"),
                       ("ours_quadratic_incl_discretize",
                        "simulate(): default, incl. expm discretisation"),
                       ("scipy_lsim", "scipy.signal.lsim (interp=False)"),
                       ("python_control_forced_response", "python-control forced_response")]:
        v = res[key]
        if v is None:
            print(f"  {label:<44}{'n/a':>10}")
        else:
            print(f"  {label:<44}{v:>10.4f}{v / base:>9.1f}x")
    print(f"  max rel. diff vs lsim {err_lsim:.1e}, vs python-control "
          f"{err_ctrl if err_ctrl is None else f'{err_ctrl:.1e}'} (python-control holds the "
          f"input first-order, ours and lsim's zero-order: a half-sample shift)")
    ratio = doc["simulate_overhead_ratio"]
    print(f"  whole simulate() (default, incl. discretisation) / its bare quadratic kernel: "
          f"{ratio:.2f}x (target <= {OVERHEAD_TARGET:g}x: "
          f"{'met' if ratio <= OVERHEAD_TARGET else 'NOT met'}); in thread CPU time "
          f"{cpu['whole'] * 1e3:.2f} ms / {cpu['kernel'] * 1e3:.2f} ms = "
          f"{doc['simulate_overhead_ratio_cpu']:.2f}x "
          f"({'met' if doc['simulate_overhead_ratio_cpu'] <= OVERHEAD_TARGET else 'NOT met'})")
    print(f"  `activemount cases --json` whole command: {res['cli_cases_whole_command_s']:.2f} s")


if __name__ == "__main__":
    main()
