"""activemount.measured.records: time records from a rig and the H1 estimate of their receptances."""

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.measured import load_measurement
from activemount.timedomain import signals

from .conftest import frf


def test_h1_from_simulated_chirp_recovers_the_frf(tmp_path, model):
    """A periodic chirp test simulated on the model (the DAQ's force samples held by a ZOH,
    so the reference is H times the hold's sinc e^{-i w T/2}), 1e-3 measurement noise: where
    the coherence exceeds 0.999, the Welch H1 estimate matches the model's receptance within
    2 % (H1's random error is about sqrt((1 - g^2) / (2 n g^2)) ~ 0.6 % for ~15 averages;
    at coherence 0.99 it reaches 3 %)."""
    from activemount.timedomain.simulate import simulate

    fs, dur = 4000.0, 16.0
    t = np.arange(int(dur * fs) + 1) / fs
    period = 2.0
    tau = t % period
    chirp = 10 * np.sin(2 * np.pi * (10 * tau + (900 - 10) * tau**2 / (2 * period)))
    sig = signals.Sampled("file", fs / 2, chirp, fs)
    res = simulate(model, {"W": sig}, dur, fs=fs, hold="zoh")
    rng = np.random.default_rng(0)
    cols = {"time_s": t, "W": chirp}
    for o in ("P1", "P4"):
        y = res[o]
        cols[o] = y + 1e-3 * np.std(y) * rng.standard_normal(y.size)
    p = tmp_path / "rec.csv"
    p.write_text(",".join(cols) + "\n" + "\n".join(
        ",".join(f"{v:.12g}" for v in row) for row in zip(*cols.values(), strict=True)))
    m = load_measurement(p, model, nperseg=4096)
    assert m.inputs == ("W", "W") and m.coherence is not None
    # ZOH: the staircase force's sampled response = H(omega) sinc e^{-i omega T/2} applied
    # to the held samples; compare with the model times that factor
    ref = frf(model, freq=m.freq_hz) * (np.sinc(m.freq_hz / fs)
                                        * np.exp(-1j * np.pi * m.freq_hz / fs))[:, None]
    good = (m.coherence > 0.999) & ((m.freq_hz > 15) & (m.freq_hz < 850))[:, None]
    assert good.sum() > 500
    err = np.abs(m.frf - ref) / np.abs(ref)
    i = np.unravel_index(np.argmax(np.where(good, err, 0)), err.shape)
    assert np.max(err[good]) < 0.02, (np.max(err[good]), m.freq_hz[i[0]], i, m.coherence[i])


def test_time_record_errors(tmp_path, model):
    p = tmp_path / "r.csv"
    p.write_text("time_s,force,P1\n" + "\n".join(f"{i / 100},{i % 3},{i % 5}" for i in range(40)))
    with pytest.raises(ActivemountError, match="nperseg: 64 must be in"):
        load_measurement(p, model, nperseg=64)
    p.write_text("time_s,force,P9\n" + "\n".join(f"{i / 100},{i % 3},{i % 5}" for i in range(40)))
    with pytest.raises(ActivemountError, match="'P9' is not a position"):
        load_measurement(p, model)
    p.write_text("time_s,P1\n" + "\n".join(f"{i / 100},{i % 5}" for i in range(40)))
    with pytest.raises(ActivemountError, match="exactly one force column"):
        load_measurement(p, model)
    p.write_text("time_s,force,P1\n" + "\n".join(f"{(i * i) / 100},{i % 3},{i}" for i in range(40)))
    with pytest.raises(ActivemountError, match="not uniformly increasing"):
        load_measurement(p, model)
    np.save(tmp_path / "r.npy", np.ones((40, 2)))
    with pytest.raises(ActivemountError, match="give `channels`"):
        load_measurement(tmp_path / "r.npy", model)
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object))
    with pytest.raises(ActivemountError, match="o.npy: not a numeric"):
        load_measurement(tmp_path / "o.npy", model, channels="force,P1", fs=100.0)
