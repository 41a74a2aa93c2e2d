"""activemount._kernels.filters: the plant-independent (N)LMS identification filter against numpy."""

from __future__ import annotations

import numpy as np
from conftest import rel_err


def test_nlms_filter_vs_numpy_loop():
    """The plant-independent identification filter (NLMS and LMS, leakage) against numpy;
    1e-12 relative (same operations); a diverging step size stops at the non-finite sample."""
    from activemount._kernels.filters import nlms_filter

    rng = np.random.default_rng(78)
    x = rng.normal(size=500)
    d = np.convolve(x, [0.5, -0.2, 0.1])[:500]
    for normalized, mu in ((True, 0.5), (False, 0.02)):
        w, y, e = np.zeros(4), np.empty(500), np.empty(500)
        assert nlms_filter(x, d, 4, mu, 1e-6, 0.9999, normalized, w, y, e) == 500
        wr, yr = np.zeros(4), np.empty(500)
        for i in range(500):
            taps = np.array([x[i - lag] if i - lag >= 0 else 0.0 for lag in range(4)])
            yr[i] = wr @ taps
            g = mu / (1e-6 + taps @ taps) if normalized else mu
            wr = 0.9999 * wr + g * (d[i] - yr[i]) * taps
        assert rel_err(y, yr) < 1e-12 and rel_err(w, wr) < 1e-12
        np.testing.assert_allclose(e, d - y, rtol=0, atol=1e-15)
    w, y, e = np.zeros(4), np.empty(500), np.empty(500)
    n = nlms_filter(x * 1e3, d, 4, 5.0, 0.0, 1.0, False, w, y, e)
    assert n < 500 and not np.isfinite(e[n])
