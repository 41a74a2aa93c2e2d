"""A 12-DOF user topology file: cold derivation + first compile + first answer, warm process,
and the frequency kernel's points/s on the 12-DOF model.

Run with ``make bench``.  The user file is a copy of ``derivation/topologies/powertrain-3d.toml``
under another name (12 DOF, no closed form).  Each run is a fresh process timed from outside:

- cold: empty ``ACTIVEMOUNT_CACHE`` and empty ``NUMBA_CACHE_DIR``: ``activemount response
  --topology FILE.toml`` derives the file (SymPy), renders and writes the module, compiles the
  kernels and answers (issue 10: <= 120 s, aim 30 s);
- warm: the same command again, both caches filled (issue 10: <= 2 s whole process);
- the frequency kernel (``frequency_response_batch``, symmetric block solver, parallel over
  parameter sets) on 64 parameter sets x 2000 frequencies, points (set x frequency) per
  second (best of three calls), against a batched ``numpy.linalg.solve`` of the same systems
  (threads not pinned: both use the machine as they find it);
- the sweep kernel (``response_batch`` at outputs 0 and 3, what ``sweep`` runs and what
  bench_frequency.py times for the 6-DOF figure) on the same grid: the all-outputs kernel
  writes 1.2 kB per point (y1, y0, y2 of 30 outputs), so its figure is mostly the machine's
  memory bandwidth.

One run; JSON in bench/results/topology_file.json.  Not a test.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "derivation" / "topologies" / "powertrain-3d.toml"
CMD = [sys.executable, "-m", "activemount", "response", "--freq", "30", "--json"]


def timed(cmd, env) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"{' '.join(map(str, cmd))} failed:\n{proc.stderr}")
    json.loads(proc.stdout)
    return dt


def kernel_rate() -> dict:
    import numpy as np

    from activemount import Model

    m = Model("powertrain-3d")
    k = m.kernels
    rng = np.random.default_rng(0)
    base = m.params.array()
    ns, nw = 64, 2000
    params = np.repeat(base[None, :], ns, axis=0)
    stiff = [i for i, kind in enumerate(k.PARAM_KINDS) if kind == "stiffness"]
    params[:, stiff] *= rng.uniform(0.8, 1.2, size=(ns, len(stiff)))
    omega = 2 * np.pi * np.linspace(1.0, 500.0, nw)
    u = m.input_vector(10.0)
    y1 = np.empty((ns, nw, k.NOUTPUT), complex)
    y0 = np.empty((ns, nw, k.NOUTPUT))
    y2 = np.empty((ns, nw, k.NOUTPUT), complex)
    # compile first, with the timed call's array layouts (contiguous)
    k.frequency_response_batch(omega[:8].copy(), params[:2].copy(), u, y1[:2, :8].copy(),
                               y0[:2, :8].copy(), y2[:2, :8].copy())
    t_kernel = math.inf
    for _ in range(3):  # best of three: the first touches the output pages
        t0 = time.perf_counter()
        k.frequency_response_batch(omega, params, u, y1, y0, y2)
        t_kernel = min(t_kernel, time.perf_counter() - t0)
    # the sweep kernel as bench_frequency.py times it for the 6-DOF figure: response_batch at
    # two positions (outputs 0 and 3); the all-outputs kernel above writes 40 bytes per output
    # and point (y1, y0, y2), 1.2 kB per point here: that is memory bandwidth on this machine
    pos = np.array([0, 3], np.int64)
    re, im, rms = (np.empty((ns, nw, pos.size)) for _ in range(3))
    k.response_batch(omega[:8].copy(), params[:2].copy(), u, pos, re[:2, :8].copy(),
                     im[:2, :8].copy(), rms[:2, :8].copy())
    t_sweep = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        k.response_batch(omega, params, u, pos, re, im, rms)
        t_sweep = min(t_sweep, time.perf_counter() - t0)
    assert np.array_equal(re + 1j * im, y1[..., pos])
    t0 = time.perf_counter()
    ref = np.empty((ns, nw, k.NOUTPUT), complex)
    for s in range(ns):
        mm = m.with_params(**dict(zip(k.PARAM_NAMES, params[s], strict=True)))
        kappa = (-omega[:, None, None] ** 2 * mm.M + 1j * omega[:, None, None] * mm.C + mm.K)
        x = np.linalg.solve(kappa, np.broadcast_to(mm.B @ u, (nw, k.NDOF))[..., None])[..., 0]
        ref[s] = x @ mm.L.T
    t_numpy = time.perf_counter() - t0
    err = float(np.abs(ref - y1).max() / np.abs(ref).max())
    pts = ns * nw
    return {"points": pts, "kernel_s": t_kernel, "kernel_points_per_s": pts / t_kernel,
            "numpy_s": t_numpy, "numpy_points_per_s": pts / t_numpy,
            "speedup": t_numpy / t_kernel, "max_rel_diff": err,
            "sweep_kernel_s": t_sweep, "sweep_kernel_points_per_s": pts / t_sweep}


def main() -> int:
    work = Path(tempfile.mkdtemp(prefix="am-bench-topo-"))
    try:
        user = work / "my-powertrain.toml"
        shutil.copy(SOURCE, user)
        env = {**os.environ, "ACTIVEMOUNT_CACHE": str(work / "cache"),
               "NUMBA_CACHE_DIR": str(work / "numba")}
        cmd = CMD + ["--topology", str(user)]
        cold = timed(cmd, env)
        warm = timed(cmd, env)
        rate = kernel_rate()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    doc = {"cold_s": cold, "cold_limit_s": 120, "cold_aim_s": 30, "warm_s": warm,
           "warm_limit_s": 2, "frequency_kernel_12dof": rate}
    print(f"12-DOF user topology file: cold (derive + compile + answer) {cold:.1f} s "
          f"(limit 120 s, aim 30 s); warm whole process {warm:.2f} s (limit 2 s)")
    print(f"frequency kernel, 12 DOF: {rate['kernel_points_per_s']:.3g} points/s "
          f"({rate['points']} points in {rate['kernel_s']:.3f} s); numpy batched solve "
          f"{rate['numpy_points_per_s']:.3g} points/s: x{rate['speedup']:.1f}, max rel. "
          f"difference {rate['max_rel_diff']:.1e}")
    print(f"sweep kernel, 12 DOF (response_batch at 2 positions, as the 6-DOF figure): "
          f"{rate['sweep_kernel_points_per_s']:.3g} points/s")
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "topology_file.json").write_text(json.dumps(doc, indent=2) + "\n")
    return 0 if cold <= 120 and warm <= 2 else 1


if __name__ == "__main__":
    sys.exit(main())
