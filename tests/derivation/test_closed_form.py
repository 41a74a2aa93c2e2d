"""derivation.closed_form: the determinant and compliance of the closed form against SymPy."""

from __future__ import annotations

import numpy as np
import sympy as sp
from conftest import _random_values

from derivation.closed_form import closed_form, compliance_entry, kappa_values

# --- closed form ------------------------------------------------------------------------------

def test_closed_form_det_and_compliance(models):
    m = models["paper-5dof"]
    cf = closed_form(m)
    omega = sp.Symbol("omega", positive=True)
    kv = kappa_values(m, cf, omega)
    rng = np.random.default_rng(2024)
    vals = _random_values(m, rng)
    M = np.array(m.M.xreplace(vals).evalf(), dtype=float)
    C = np.array(m.C.xreplace(vals).evalf(), dtype=float)
    K = np.array(m.K.xreplace(vals).evalf(), dtype=float)
    T = np.array(m.T.xreplace(vals).evalf(), dtype=float)
    det_expr = cf.expand(cf.det)
    assert det_expr.free_symbols <= set(cf.entries)
    entries = {(j, k): compliance_entry(m, cf, j, k) for j in range(m.n) for k in cf.columns}
    entries = {key: (cf.expand(num), cf.expand(den)) for key, (num, den) in entries.items()}
    for f_hz in (37.0, 400.0, 2100.0):
        w = 2 * np.pi * f_hz
        kap_num = {s: complex(v.xreplace(vals).xreplace({omega: w}).evalf())
                   for s, v in kv.items()}
        kappa = -w**2 * M + 1j * w * C + K
        det_ref = np.linalg.det(kappa)
        det_cf = complex(det_expr.xreplace(kap_num).evalf())
        assert abs(det_cf - det_ref) < 1e-10 * abs(det_ref), (f_hz, det_cf, det_ref)
        H = T @ np.linalg.inv(kappa)
        scale = np.abs(H[:, cf.columns]).max()
        for (j, k), (num, den) in entries.items():
            # The numerator carries T's parameters as well as kap_i_j symbols.
            h = (complex(num.xreplace(vals).xreplace(kap_num).evalf())
                 / complex(den.xreplace(kap_num).evalf()))
            assert abs(h - H[j, k]) < 1e-10 * scale, (f_hz, j, k, h, H[j, k])
