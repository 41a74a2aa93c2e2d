"""activemount.adaptive.lms: the unnormalised update, a divergence reported not NaN."""

from activemount.adaptive import LMS, run_adaptive

from .conftest import SINE


def test_unstable_step_is_reported_not_nan(m5):
    r = run_adaptive(m5, SINE, LMS(1e9))
    assert r.diverged_at is not None and r.diverged_at < 0.01
    assert r.convergence()["diverged_at_s"] == r.diverged_at
