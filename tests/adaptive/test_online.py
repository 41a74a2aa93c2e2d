"""activemount.adaptive.online: FxLMS with online secondary-path identification (Eriksson's
method), no model of the path."""

import json
import subprocess
import sys

import numpy as np
import pytest

import activemount as am
from activemount.adaptive import FxLMS, OnlinePath, run_adaptive
from activemount.timedomain import signals
from activemount.timedomain.settings import RunSettings


@pytest.fixture(scope="module")
def model():
    return am.Model("paper-5dof")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "activemount", *args], capture_output=True,
                          text=True)


def test_online_identification_reaches_20_db_at_p4(model):
    """No model of the path: FxLMS with Eriksson's online identification (band-limited
    auxiliary noise, disturbance canceller) at P4, where plain NLMS diverges."""
    r = run_adaptive(model, signals.sine(10.0, 400.0), FxLMS(secondary_path=OnlinePath()),
                     RunSettings(error_sensor="P4"))
    assert r.diverged_at is None
    cv = r.convergence()
    assert cv["final_attenuation_db"] > 20
    b, a = r.rms()
    j = model.outputs.index("P4")
    assert 20 * np.log10(b[j] / a[j]) > 20
    out = _cli("nlms", "--algorithm", "fxlms", "--error-sensor", "P4", "--secondary-path",
               "online", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["convergence"]["final_attenuation_db"] > 20
    assert d["settings"]["secondary_path"] == "online"
