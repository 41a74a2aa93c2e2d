"""Design optimisation speed: exact gradients against finite differences on numpy eigensolves.

A 12-parameter decoupling design of ``powertrain-3d``: the nine engine-mount rates and the
torque rod's position, the roll mode decoupled (``decoupling:e_roll``) with the engine's six
modes in 6..18 Hz (``band:6:18:1-6``), SLSQP from the default parameters (one start).
``exact``: :func:`activemount.design.optimize` (eigenvalue/eigenvector derivatives from the
derived dK/dp, dM/dp).  ``finite differences``: the same problem, the same unit-box variables
and SLSQP, the objective and constraints from ``numpy.linalg.eigh`` on the generated M, K,
gradients by scipy's forward differences.  Warm (kernels compiled and cached first).  Ratios
from one run; JSON in bench/results/design.json.  Not a test.
"""

from __future__ import annotations

import time

import numpy as np
from _common import parser, write_results

from activemount import Model
from activemount.design import DesignSettings, optimize
from activemount.design.variables import design_variables, expand_vary, parameter_vector

VARY = "k_em*,x_em3,y_em3,z_em3"
BOUNDS = {"x_em3": (-0.1, 0.1), "y_em3": (-0.35, -0.2), "z_em3": (-0.2, 0.0)}
OBJECTIVE, BAND = "decoupling:e_roll", (6.0, 18.0, 6)


def exact(model):
    t0 = time.perf_counter()
    r = optimize(model, DesignSettings(vary=VARY, bounds=BOUNDS, objectives=OBJECTIVE,
                                       constraints=("band:6:18:1-6",), starts=1))
    return time.perf_counter() - t0, r


def finite_differences(model):
    """SLSQP with scipy's finite-difference gradients of numpy eigensolves."""
    from scipy.optimize import minimize

    k = model.kernels
    n = k.NDOF
    variables = design_variables(model.params, expand_vary(VARY, model.params), BOUNDS, 4.0)
    roll = model.dofs.index("e_roll")
    count = [0]

    def modes(u):
        count[0] += 1
        c = k.coefficient_vector(parameter_vector(model.params, variables, np.clip(u, 0, 1)))
        M = c[k.OFF_M:k.OFF_M + n * n].reshape(n, n)
        K = c[k.OFF_K:k.OFF_K + n * n].reshape(n, n)
        Lc = np.linalg.cholesky(M)
        Li = np.linalg.inv(Lc)
        lam, y = np.linalg.eigh(Li @ K @ Li.T)
        phi = Li.T @ y
        ke = (phi * (M @ phi)).T / np.einsum("ir,ir->r", phi, M @ phi)[:, None]
        return np.sqrt(lam) / (2 * np.pi), ke

    def objective(u):
        _, ke = modes(u)
        return abs(1.0 - ke[:, roll].max())

    def margins(u):
        f, _ = modes(u)
        lo, hi, m = BAND
        return np.concatenate([f[:m] - lo, hi - f[:m]])

    u0 = np.array([v.coordinate(v.initial) for v in variables])
    f0 = objective(u0)
    t0 = time.perf_counter()
    res = minimize(lambda u: objective(u) / f0, u0, method="SLSQP", bounds=[(0, 1)] * len(u0),
                   constraints=[{"type": "ineq", "fun": margins}],
                   options={"maxiter": 200, "ftol": 1e-10})
    seconds = time.perf_counter() - t0
    return seconds, res, objective(res.x), count[0], margins(res.x).min()


def main():
    args = parser(__doc__, "design").parse_args()
    model = Model("powertrain-3d")
    exact(model)  # warm: compile / load every kernel once
    t_exact, r = min((exact(model) for _ in range(2)), key=lambda x: x[0])
    finite_differences(model)
    t_fd, res, f_fd, n_fd, margin_fd = finite_differences(model)
    after = r.objectives[0].values_after[0]
    doc = {"problem": {"topology": "powertrain-3d", "vary": VARY, "parameters": len(r.values),
                       "objective": OBJECTIVE, "constraint": "band:6:18:1-6"},
           "exact": {"seconds": t_exact, "iterations": r.iterations,
                     "evaluations": r.evaluations, "roll_fraction": float(after),
                     "constraints_met": r.satisfied},
           "finite_differences": {"seconds": t_fd, "iterations": int(res.nit),
                                  "evaluations": n_fd, "roll_fraction": float(1 - f_fd),
                                  "worst_margin_hz": float(margin_fd)},
           "ratio_fd_over_exact": t_fd / t_exact}
    write_results(args.out, doc)
    print(f"exact gradients:      {t_exact:7.3f} s, {r.iterations} iterations, "
          f"{r.evaluations} evaluations, roll fraction {after:.6f}, constraints met "
          f"{r.satisfied}")
    print(f"finite differences:   {t_fd:7.3f} s, {res.nit} iterations, {n_fd} evaluations, "
          f"roll fraction {1 - f_fd:.6f}, worst band margin {margin_fd:.3g} Hz")
    print(f"ratio (fd / exact):   {t_fd / t_exact:.2f}")


if __name__ == "__main__":
    main()
