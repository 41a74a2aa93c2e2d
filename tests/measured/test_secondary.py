"""activemount.measured.secondary: FxLMS with measured secondary paths (FRF files, FIR taps)
converges like the model's; bad paths are one-line errors."""

import numpy as np
import pytest

from activemount import measured
from activemount.adaptive import NLMS, FxLMS, MeasuredPath, OnlinePath, run_adaptive
from activemount.errors import ActivemountError
from activemount.measured import Measurement
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings

from .conftest import _cli, frf

# --- measured secondary paths ----------------------------------------------------------

def _fxlms(model, sensor, source=None):
    path = {} if source is None else {"secondary_path": MeasuredPath(source)}
    r = run_adaptive(model, signals.sine(10.0, 400.0), FxLMS(**path),
                     RunSettings(error_sensor=sensor, duration=2.0, window=(1.95, 2.0)))
    return r.convergence()["final_attenuation_db"], r


@pytest.mark.parametrize("sensor", ["P1", "P4"])
def test_fxlms_with_measured_frf_converges_like_the_model(tmp_path, model, sensor):
    """S^ from a measured FRF file (actuator -> sensor, 5 Hz grid around the reference,
    interpolated) converges where the model-based FxLMS does, to a comparable depth."""
    f = np.arange(300.0, 505.0, 5.0)
    p = tmp_path / "s.csv"
    Measurement(f, frf(model, (sensor,), "f_ac1", f), (sensor,), ("f_ac1",)).to_csv(p)
    att_model, _ = _fxlms(model, sensor)
    src = measured.load_secondary_paths(str(p), model, ("f_ac1",), (sensor,))
    att_meas, r = _fxlms(model, sensor, lambda s, a, fr, fs:
                         measured.secondary_path_estimate(src, s, a, fr, fs))
    assert att_model > 20 and att_meas > 20 and abs(att_meas - att_model) < 3
    out = _cli("nlms", "--algorithm", "fxlms", "--error-sensor", sensor, "--duration", "2",
               "--window", "1.95:2", "--secondary-path", str(p), "--json")
    assert out.returncode == 0, out.stderr
    assert '"secondary_path"' in out.stdout


def test_fxlms_with_measured_fir(tmp_path, model):
    """FIR taps of the discretised path (what a rig's system identification returns)."""
    from activemount.model.statespace import state_space
    from activemount.timedomain.simulate import discretize

    ss = state_space(model, "linear")
    d = discretize(ss, 15000.0, "zoh")
    x = d.G[0][:, model.inputs.index("f_ac1")].copy()
    h = [0.0]
    for _ in range(6000):
        h.append(ss.C[model.outputs.index("P4")] @ x)
        x = d.Phi @ x
    p = tmp_path / "s.fir.csv"
    p.write_text("tap,P4\n" + "\n".join(f"{i},{float(v):.17g}" for i, v in enumerate(h)))
    src = measured.load_secondary_paths(f"f_ac1={p}", model, ("f_ac1",), ("P4",))
    S_fir = measured.secondary_path_estimate(src, ("P4",), ("f_ac1",), [400.0], 15000.0)
    from activemount.adaptive.secondary import secondary_path

    S_mod = secondary_path(model, "f_ac1", "P4", [400.0], 15000.0)
    assert abs(S_fir[0, 0, 0] / S_mod[0] - 1) < 0.01
    att, r = _fxlms(model, "P4", measured.MeasuredSecondaryPath(src))
    assert att > 20
    assert np.allclose(r.secondary_path_estimate, S_fir, rtol=1e-12)


def test_measured_path_errors(tmp_path, model):
    f = np.arange(300.0, 505.0, 5.0)
    p = tmp_path / "s.csv"
    Measurement(f, frf(model, ("P1",), "f_ac1", f), ("P1",), ("f_ac1",)).to_csv(p)
    src = measured.load_secondary_paths(str(p), model, ("f_ac1",), ("P1",))
    with pytest.raises(ActivemountError, match="outside the measured 300-500 Hz"):
        measured.secondary_path_estimate(src, ("P1",), ("f_ac1",), [600.0], 15000.0)
    with pytest.raises(ActivemountError, match="no channel 'P4'"):
        measured.secondary_path_estimate(src, ("P4",), ("f_ac1",), [400.0], 15000.0)
    out = _cli("nlms", "--algorithm", "nlms", "--secondary-path", str(p))
    assert out.returncode == 2 and "needs --algorithm fxlms" in out.stderr
    out = _cli("nlms", "--algorithm", "fxlms", "--secondary-path",
               f"f_ac1={tmp_path / 'none.csv'}")
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1
    assert "--secondary-path: file" in lines[0] and "does not exist" in lines[0], lines
    # the FxLMS secondary path: a callable returning S^ (NE, NA, NC), checked
    with pytest.raises(ActivemountError, match="secondary_path: a measured path must be a "
                                               "callable"):
        MeasuredPath(np.ones(3))
    with pytest.raises(ActivemountError, match="secondary_path: must be ModelPath()"):
        FxLMS(secondary_path=lambda s, a, fr, fs: np.ones(2))
    with pytest.raises(ActivemountError,
                       match=r"secondary_path: the measured path returned \(2,\) values"):
        _fxlms(model, "P1", lambda s, a, fr, fs: np.ones(2))
    with pytest.raises(TypeError):  # the path is a field of the filtered-x algorithms only
        NLMS(secondary_path=OnlinePath())
    with pytest.raises(ActivemountError, match="sp_mu: the normalised step size"):
        OnlinePath(sp_mu=2.0)
