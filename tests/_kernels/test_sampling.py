"""activemount._kernels.sampling: the one-pass sine sampling against 30-digit cosines."""

import numpy as np

FS = 15000.0


def test_sampled_sines_within_roundoff_of_exact():
    """The block-anchored rotation of ``sample_sines`` against 30-digit mpmath cosines.

    4 s at 15 kHz with the quadratic hold's rows (30 kHz, 120 003 rows), frequencies up to the
    15 kHz Nyquist limit, seeded random amplitudes and phases: every row of the first and last
    blocks and 1500 random rows.  Tolerance 4e-15 of the amplitude: each sample is a product
    of an anchor and a table entry, each cos/sin of an angle reduced to [-pi, pi] in
    double-double (<= ~4e-16 rad), plus 3 roundings (measured: <= 1e-15).  ``np.cos(omega t
    + phase)`` misses it by up to ~3e-11 at 7 kHz late in the run (its argument's rounding).
    """
    import mpmath

    from activemount._kernels.sampling import BLOCK, sample_sines

    rng = np.random.default_rng(12)
    freqs = np.array([0.37, 120.0, 400.0, 1234.5, 7321.0, 7499.9, 7500.0])
    amp = rng.uniform(0.1, 20.0, freqs.size)
    phase = rng.uniform(-np.pi, np.pi, freqs.size)
    omega = 2 * np.pi * freqs
    for rate, rows in ((2 * FS, 2 * 60000 + 3), (FS, 7), (FS, BLOCK + 1)):
        u = np.full((rows, freqs.size + 1), np.nan)
        nt = (rows + 1) // 2
        timepts = np.empty(nt)
        cols = np.arange(freqs.size)[::-1] + 1  # not the identity: the columns are honoured
        sample_sines(rate, amp, omega, phase, cols, u, FS, timepts)
        assert np.array_equal(timepts, np.arange(nt) / FS)
        assert np.all(np.isnan(u[:, 0]))  # other columns untouched
        idx = np.unique(np.concatenate([np.arange(min(rows, 2 * BLOCK)),
                                        np.arange(max(rows - 2 * BLOCK, 0), rows),
                                        rng.integers(0, rows, 1500)]))
        with mpmath.workdps(30):
            for j in range(freqs.size):
                w, r, ph = mpmath.mpf(omega[j]), mpmath.mpf(rate), mpmath.mpf(phase[j])
                ref = np.array([float(amp[j] * mpmath.cos(w * int(i) / r + ph)) for i in idx])
                err = np.abs(u[idx, cols[j]] - ref).max()
                assert err <= 4e-15 * amp[j], (rate, rows, freqs[j], err / amp[j])
