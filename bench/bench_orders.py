"""Order-tracking FxLMS speed: the fused Numba kernel against a numpy per-sample loop.

Run with ``make bench``.  ``both-active``, a 10 s run-up 1200 -> 6000 rpm at 15 kHz
(150,001 steps), orders 2 and 4 (10 N and 2 N), narrowband FxLMS with 2 actuators (f_ac1,
f_ac2) x 2 error sensors (P1, P4): the same discretised plant (ZOH) and the same update in
both.  The kernel is timed warm (compiled and cached first), best of 5.  The numpy loop runs
the first ``--numpy-seconds`` (default 1 s) of the same run and its time is scaled linearly to
the full duration (a per-sample loop costs the same per step); both are compared on that
stretch.  Ratios from one run; JSON in bench/results/orders.json.  Not a test.
"""

from __future__ import annotations

import time
import timeit

import numpy as np
from _common import parser, write_results

import activemount as am
from activemount.model.statespace import state_space
from activemount.orders.control import OrderFxLMS
from activemount.orders.kernel import OrderPlant, order_fxlms_reference, order_fxlms_zoh
from activemount.orders.profiles import OrderExcitation, RpmProfile
from activemount.orders.steady import path_table
from activemount.timedomain.simulate import discretize

SENSORS, ACTUATORS = ("P1", "P4"), ("f_ac1", "f_ac2")


def main(argv=None):
    args = parser(__doc__, "orders", duration=10.0, fs=15000.0,
                  numpy_seconds=1.0).parse_args(argv)
    model = am.Model("both-active")
    fs, T = args.fs, args.duration
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, T), (2.0, 4.0), (10.0, 2.0))
    s = OrderFxLMS(update="normalized")  # the kernel call below is the normalised update
    ss = state_space(model, "linear")
    disc = discretize(ss, fs, "zoh")
    plant = OrderPlant(model, disc, SENSORS, ACTUATORS)
    nt = int(round(T * fs)) + 1
    t = np.arange(nt) / fs
    rps = exc.profile.rpm_at(t) / 60
    theta = exc.profile.crank_angle(t)
    cols, weights, w_exc = exc.track(t).input_columns(model)
    g_exc = np.ascontiguousarray(plant.Gb0[:, cols] @ weights)
    orders = np.array(exc.orders)
    table = path_table(model, exc.min_freq_hz, exc.max_freq_hz, SENSORS, ACTUATORS, fs)
    S_re, S_im = np.ascontiguousarray(table.S.real), np.ascontiguousarray(table.S.imag)
    ns, na, ne = 2 * model.kernels.NDOF, len(ACTUATORS), len(SENSORS)
    # output buffers allocated once: the timing is the closed loop, not the allocator
    buf = {"s": np.zeros(ns), "s_out": np.empty((nt, ns)), "e": np.empty((nt, ne)),
           "f": np.empty((nt, na)), "w": np.zeros((na, orders.size, 2))}
    f_ff = np.zeros((nt, na))
    w_hist = np.zeros((nt // 8 + 1, na, orders.size, 2))

    def kernel():
        buf["s"][:] = 0.0
        buf["w"][:] = 0.0
        return order_fxlms_zoh(plant.Ab, g_exc, plant.G_act, plant.Ce, w_exc, theta, rps,
                               orders, S_re, S_im, table.f0, 1 / table.df, s.step_size, 0.0,
                               1.0, True, 0, f_ff, s.force_limit, *plant.saturation_args(),
                               buf["s"], buf["s_out"], buf["e"], buf["f"], buf["w"], w_hist, 8,
                               plant.D_err[:, cols] @ weights, plant.feed_act)

    t0 = time.perf_counter()
    done, cause = kernel()
    t_first = time.perf_counter() - t0
    assert done == nt and cause == 0
    t_kernel = min(timeit.repeat(kernel, number=1, repeat=5))
    e_kernel, f_kernel = buf["e"].copy(), buf["f"].copy()

    n_np = min(nt, int(round(args.numpy_seconds * fs)) + 1)
    C = ss.C[[model.outputs.index(x) for x in SENSORS]]
    acts = [model.inputs.index(a) for a in ACTUATORS]
    t0 = time.perf_counter()
    part = exc.track(t[:n_np])
    e_np, f_np, _ = order_fxlms_reference(disc.Phi, disc.G[0], C, (model, acts), part, table, s)
    t_np_part = time.perf_counter() - t0
    t_np = t_np_part * (nt / n_np)
    err_e = float(np.abs(e_np - e_kernel[:n_np]).max() / np.abs(e_kernel[:n_np]).max())
    err_f = float(np.abs(f_np - f_kernel[:n_np]).max() / np.abs(f_kernel[:n_np]).max())
    doc = {"topology": model.topology, "duration_s": T, "fs_hz": fs, "steps": nt,
           "orders": list(exc.orders), "actuators": list(ACTUATORS), "sensors": list(SENSORS),
           "kernel_warm_s": t_kernel, "kernel_first_call_s": t_first,
           "numpy_loop_seconds_run": (n_np - 1) / fs, "numpy_loop_measured_s": t_np_part,
           "numpy_loop_scaled_s": t_np, "speedup_vs_numpy_loop": t_np / t_kernel,
           "max_rel_diff_error": err_e, "max_rel_diff_force": err_f}
    write_results(args.out, doc)
    print(f"order-tracking FxLMS, {model.topology}: {T:g} s run-up at {fs:g} Hz = {nt:,} steps, "
          f"orders 2 and 4, {na} actuators x {ne} sensors")
    print(f"  {'method':<50}{'time [s]':>10}{'vs ours':>10}")
    print(f"  {'fused Numba kernel (warm, best of 5)':<50}{t_kernel:>10.4f}{1:>9.1f}x")
    label = f"numpy per-sample loop ({(n_np - 1) / fs:g} s run, x{nt / n_np:.1f})"
    print(f"  {label:<50}{t_np:>10.4f}{t_np / t_kernel:>9.1f}x")
    print(f"  max rel. diff over the numpy stretch: error {err_e:.1e}, force {err_f:.1e}")


if __name__ == "__main__":
    main()
