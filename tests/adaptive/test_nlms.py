"""activemount.adaptive.nlms: NLMS and multi-NLMS on the paper's excitations (Section 3.2), and
nlms_identify, an FIR identified from input and output."""

import numpy as np
import pytest

from activemount.adaptive import NLMS, MultiNLMS, nlms_identify, run_adaptive
from activemount.errors import ActivemountError
from activemount.studies.hong2024 import REFERENCE_COMPONENTS_HZ
from activemount.timedomain import signals

from .conftest import SINE, _att_db


@pytest.mark.parametrize("normalized,mu", [(True, 0.5), (False, 0.05)])
def test_identifies_known_fir(normalized, mu):
    rng = np.random.default_rng(7)
    h = rng.normal(size=8)
    x = rng.normal(size=20000)
    d = np.convolve(x, h)[: x.size]
    w, y, e = nlms_identify(x, d, 8, mu, normalized=normalized)
    # noise-free data: the error decays geometrically; 1e-6 leaves a wide margin
    assert np.abs(w - h).max() < 1e-6 * np.abs(h).max()
    assert np.sqrt(np.mean(e[-1000:] ** 2)) < 1e-6 * np.sqrt(np.mean(d**2))


def test_identification_divergence_is_reported():
    rng = np.random.default_rng(1)
    x = rng.normal(size=5000)
    with pytest.raises(ActivemountError, match="diverged"):
        nlms_identify(x, x, 4, 50.0, normalized=False)


def test_single_tone_nlms_attenuates_error_sensor(m5):
    r = run_adaptive(m5, SINE, NLMS())
    assert r.diverged_at is None
    assert _att_db(r) > 40.0  # stated: at least 40 dB at P1 in the 4.0-4.05 s window
    # it converges to the Case 1 solution (P1 zeroed), so the other positions follow it
    from activemount.studies.hong2024.cases import run_cases

    case1 = run_cases(m5, 400.0, 10.0, cases=[1])[0]
    b, a = r.rms()
    assert a[1] / b[1] == pytest.approx(case1.rms_after[1] / case1.rms_before[1], rel=1e-3)
    cv = r.convergence()
    assert cv["final_attenuation_db"] > 40 and 0 < cv["time_to_90pct_s"] < 2.0


def test_sine_attenuated_more_than_am_and_fm(m5):
    """The paper's finding, with one NLMS filter at the carrier (same settings for all)."""
    s = NLMS()
    att = {name: _att_db(run_adaptive(m5, sig, s)) for name, sig in
           (("sine", SINE), ("am", signals.am(carrier_hz=400.0)), ("fm", signals.fm(carrier_hz=400.0)))}
    assert att["sine"] > att["am"] > 0 and att["sine"] > att["fm"] > 0


def test_multi_nlms_cancels_am_completely_unlike_the_paper(m5):
    """Eq. 41 is exactly the three reference tones 380/400/420 Hz: multi-NLMS removes it.
    The paper's weaker AM result (17.67 %) is not reproduced; FM (infinitely many
    components) stays partly uncancelled.  The tones come from the signal: the paper's."""
    s = MultiNLMS()
    r = run_adaptive(m5, signals.am(carrier_hz=400.0), s)
    assert r.algorithm.frequencies_hz == REFERENCE_COMPONENTS_HZ
    assert _att_db(r) > 40.0
    assert 0 < _att_db(run_adaptive(m5, signals.fm(carrier_hz=400.0), s)) < 20.0
