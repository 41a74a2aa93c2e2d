"""Parameter-fit speed: the derived-sensitivity Jacobian against finite differences.

Run with ``make bench``.  A 4-parameter fit (k_m1z, c_m1z, k_m2z, c_m2z of ``paper-5dof``)
to 200 frequencies x 2 outputs (P1, P4) with 0.5 % complex noise, one start from the
defaults, warm (kernels compiled): activemount.measured.fit (generated coefficient_jacobian,
exact dH/dp) against scipy.optimize.least_squares with '2-point' finite differences on
numpy solves (batched numpy.linalg.solve over frequency), the same residual, weights and
tolerances.  Ratios from one run; JSON in bench/results/fit.json.  Not a test.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from _common import write_results
from scipy.optimize import least_squares

import activemount as am
from activemount.measured import FitSettings, Measurement, fit, model_frf

TRUTH = {"k_m1z": 5.46e6 * 1.15, "c_m1z": 22.0 * 0.8, "k_m2z": 5e5 * 0.9, "c_m2z": 140.0 * 1.2}


def numpy_fit(model, meas, names):
    idx = [model.params.names.index(n) for n in names]
    base = model.params.array()
    om = 2 * np.pi * meas.freq_hz
    outs = [model.outputs.index(o) for o in meas.outputs]
    w = 1 / np.abs(meas.frf)

    def resid(theta):
        p = base.copy()
        p[idx] = np.exp(theta)
        m = model.with_params(model.params.replace(dict(zip(model.params.names, p, strict=True))))
        Z = (m.K[None] - om[:, None, None] ** 2 * m.M[None] + 1j * om[:, None, None] * m.C[None])
        X = np.linalg.solve(Z, np.broadcast_to(m.B[:, :1], (om.size,) + m.B[:, :1].shape))
        H = np.einsum("oi,wi->wo", m.L[outs], X[..., 0])
        d = (H - meas.frf) * w
        return np.concatenate([d.real.ravel(), d.imag.ravel()])

    t0 = np.log([model.params[n] for n in names])
    return least_squares(resid, t0, jac="2-point", method="trf", ftol=1e-10, xtol=1e-10,
                         gtol=1e-10, max_nfev=200)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=str(Path(__file__).with_name("results") / "fit.json"))
    args = ap.parse_args(argv)
    model = am.Model("paper-5dof")
    f = np.geomspace(10.0, 1000.0, 200)
    H, _ = model_frf(model.with_params(**TRUTH),
                     Measurement(f, np.ones((200, 2), complex), ("P1", "P4"), ("W", "W")))
    rng = np.random.default_rng(1)
    H = H * (1 + 0.005 * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
             / np.sqrt(2))
    meas = Measurement(f, H, ("P1", "P4"), ("W", "W"), "bench")
    names = list(TRUTH)
    fit(model, meas, names, FitSettings(starts=1))  # warm-up: compile
    t = time.perf_counter()
    r = fit(model, meas, names, FitSettings(starts=1))
    t_am = time.perf_counter() - t
    numpy_fit(model, meas, names)
    t = time.perf_counter()
    ref = numpy_fit(model, meas, names)
    t_np = time.perf_counter() - t
    err = max(abs(v / np.exp(x) - 1) for v, x in zip(r.values, ref.x, strict=True))
    doc = {"problem": "paper-5dof, 4 parameters, 200 frequencies x 2 outputs, 1 start",
           "activemount_s": t_am, "activemount_nfev": r.nfev,
           "scipy_fd_numpy_s": t_np, "scipy_fd_numpy_nfev": int(ref.nfev),
           "ratio": t_np / t_am, "max_rel_difference_of_estimates": err}
    write_results(args.out, doc)
    print(f"fit (4 parameters, 200 freq x 2 outputs, warm): activemount {t_am * 1e3:.1f} ms "
          f"({r.nfev} evaluations) vs scipy least_squares + finite differences on numpy "
          f"solves {t_np * 1e3:.1f} ms ({ref.nfev} evaluations): {t_np / t_am:.1f}x; "
          f"estimates agree to {err:.1e}")


if __name__ == "__main__":
    main()
