"""activemount.orders.analysis: order cuts by a tracked DFT, the window, Campbell diagrams."""

import numpy as np
import pytest

from activemount.orders.analysis import campbell, default_window_revs, tracked_dft
from activemount.orders.profiles import OrderExcitation, RpmProfile


# --- order analysis ----------------------------------------------------------------------
def test_default_window_revs():
    assert default_window_revs((2, 4)) == 4.0
    assert default_window_revs((1.5, 3)) == 4.0  # common period 2 rev
    assert default_window_revs((0.5,), min_revs=5) == 6.0
    assert default_window_revs((2.37,)) == 4.0  # no common period: the minimum


def test_tracked_dft_recovers_amplitude_and_phase_and_rejects_other_orders():
    """Constant speed: a_o cos(o theta + phi_o) + offset; the Hann window over whole cycles of
    every order nulls the others.  Measured error 1.2e-9 of the largest amplitude (trapezoid and
    window ends interpolated in angle); 1e-7 leaves a margin."""
    rng = np.random.default_rng(5)
    prof = RpmProfile.constant(3300, 1.5)
    t = np.arange(int(1.5 * 15000) + 1) / 15000
    th = prof.crank_angle(t)
    orders, amps = (1.5, 2.0, 4.0, 6.0), rng.uniform(0.5, 10, 4)
    phases = rng.uniform(-np.pi, np.pi, 4)
    y = 0.3 + sum(a * np.cos(o * th + p) for o, a, p in zip(orders, amps, phases, strict=True))
    win = default_window_revs(orders)
    for o, a, p in zip(orders, amps, phases, strict=True):
        A = tracked_dft(y, th, o, win)
        ok = np.isfinite(A)
        half = win / 2 / 55.0  # half a window [s] at 3300 rpm = 55 rev/s: out at each end
        assert abs(ok.sum() - np.sum((t >= half) & (t <= 1.5 - half))) <= 2
        assert np.abs(A[ok] - a * np.exp(1j * p)).max() < 1e-7 * amps.max()
    assert np.abs(tracked_dft(y, th, 3.0, win)[ok]).max() < 1e-7 * amps.max()  # absent order


def test_tracked_dft_follows_a_run_up():
    """a(t) cos(2 theta) with a linear amplitude ramp during a run-up: the Hann average
    of a linear ramp in a window symmetric in angle is close to the centre value (measured
    7e-5 of the largest amplitude: the window is symmetric in angle, not in time)."""
    prof = RpmProfile.linear(1500, 5000, 3.0)
    t = np.arange(int(3 * 15000) + 1) / 15000
    th = prof.crank_angle(t)
    a = 1 + t
    A = tracked_dft(np.column_stack([a * np.cos(2 * th), 2 * a * np.sin(2 * th)]), th, 2.0, 4)
    ok = np.isfinite(A[:, 0])
    assert np.abs(np.abs(A[ok, 0]) - a[ok]).max() < 5e-4 * a.max()
    assert np.allclose(A[ok, 1] / A[ok, 0], -2j, rtol=1e-4)  # sin = cos delayed 90 deg


def test_campbell_peaks_sit_on_the_order_lines():
    prof = RpmProfile.linear(1200, 6000, 4.0)
    exc = OrderExcitation(prof, (2, 4), (1e-5, 1e-6))  # [m]: a 10 um and a 1 um order
    fs = 5000.0
    t = np.arange(int(4 * fs) + 1) / fs
    c = campbell(exc(t), fs, prof.rpm_at(t))
    df = c["f"][1] - c["f"][0]
    for i in range(c["t"].size):
        fo2 = 2 * c["rpm"][i] / 60
        lo = c["f"] < 1.5 * fo2
        peak = c["f"][lo][np.argmax(c["db"][lo, i])]
        # the order sweeps ~6.7 Hz/frame-length; the peak bin stays within two bins of it
        assert abs(peak - fo2) <= 2 * df + 1e-9
    mid = c["t"].size // 2
    assert c["db"][:, mid].max() == pytest.approx(20.0, abs=2.0)  # 10 um = 20 dB re 1 um
