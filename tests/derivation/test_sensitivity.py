"""derivation.sensitivity: the generated dc/dp, distinct segments computed and mirrors copied exactly."""

from __future__ import annotations

import importlib

import numpy as np
import sympy as sp

from derivation.emitters import Layout
from derivation.model import derive
from derivation.render import TOPOLOGY_DIR
from derivation.spec import module_name
from derivation.topology import load_topology


def test_jacobian_segments_and_mirrors_are_exact(models, monkeypatch):
    """The generated dc/dp (distinct segments computed, repeats copied by slices, entries
    below the diagonals mirrored) equals every symbolic derivative, lambdified, at seeded
    random parameters: the copies and mirrors put each value where the derivation says.
    Run as plain Python (``py_func``: the 12-DOF Jacobian takes minutes to compile).
    Tolerance 1e-12 relative to the row's scale: the same expressions, evaluated in another
    order by lambdify."""
    from derivation.sensitivity import coefficient_sensitivities, split_repeated_segments

    rng = np.random.default_rng(11)
    for name in ("paper", "both-active", "powertrain-3d"):
        m = models.get(name) or derive(load_topology(TOPOLOGY_DIR / f"{name}.toml"))
        kern = importlib.import_module(f"activemount.generated.{module_name(name)}")
        monkeypatch.setattr(kern, "coefficient_jacobian_mck",
                            kern.coefficient_jacobian_mck.py_func)
        layout = Layout.of(m)
        entries = coefficient_sensitivities(m, [(i, e) for i, e, _ in layout.entries])
        explicit, copies = split_repeated_segments(entries, layout.blocks)
        assert copies and len(explicit) < len(entries)
        p = np.array([v if v == v and v != 0 else 0.05 for v in kern.PARAM_DEFAULTS])
        p *= rng.uniform(0.5, 1.5, p.size)
        dc = np.full((kern.NPARAM, kern.NCOEF), np.nan)
        kern.coefficient_jacobian.py_func(p, dc)
        ref = np.zeros_like(dc)
        f = sp.lambdify(m.params, [e for _, _, e in entries], "math")
        for (pi, ci, _), v in zip(entries, f(*p), strict=True):
            ref[pi, ci] = v
        scale = np.abs(ref).max(axis=1, keepdims=True) + 1e-300
        assert np.all(np.abs(dc - ref) <= 1e-12 * scale), name
