"""activemount.model.export: the state space as python-control / scipy objects and .mat / .json
files.

Tolerances: python-control evaluates C (sI - A)^-1 B + D by a dense solve of the first-order
form, a path independent of the generated frequency-response kernel.  Measured worst
relative difference over 1-2000 Hz: 8e-12 (paper-5dof), 4e-11 (paper), 1.7e-10 (both-active,
where f_ac2's response at P5_vert cancels towards 0 Hz), so 1e-9.  scipy.signal.freqresp
cannot do that: for a StateSpace it converts to a transfer function first (ss2tf:
characteristic polynomials from eigenvalues, the numerator as a difference of two of them),
which on these 10-12-state models loses digits -- measured worst 8.6e-6 relative for
paper-5dof, 1.5e-5 for paper, 1e-3 for both-active (scipy itself warns "Badly conditioned
filter coefficients").  The exported scipy system is therefore checked to 1e-9 by
evaluating its own A, B, C, D (the resolvent, what freqresp computes in exact arithmetic)
and, through scipy.signal.freqresp itself, to 1e-4 on paper-5dof (about 10x the loss
measured): a looser bound forced by scipy's algorithm, not by the export."""

import warnings

import numpy as np
import pytest
import scipy.io
import scipy.signal

import activemount as am
from activemount.errors import ActivemountError
from activemount.model.export import export_model, to_statespace

FREQ = np.geomspace(1.0, 2000.0, 200)
W = 2 * np.pi * FREQ


def kernel_fundamentals(model):
    """(NINPUT, NW, NOUT): the fundamental of every output per unit input (kernel path)."""
    return np.stack([model.frequency_response(freq=FREQ, force=0.0, controls={i: 1.0}).y1
                     for i in model.inputs])


def max_rel(h, ref):
    """Largest |h - ref| / |ref| over the non-zero entries; zero entries must stay zero."""
    nz = np.abs(ref) > 0
    assert np.all(np.abs(h[~nz]) <= 1e-12 * np.abs(ref).max())
    return np.max(np.abs(h[nz] - ref[nz]) / np.abs(ref[nz]))


@pytest.mark.parametrize("topology", ["paper", "paper-5dof", "both-active"])
def test_python_control_reproduces_the_frequency_response(topology):
    control = pytest.importorskip("control")
    model = am.Model(topology)
    with pytest.warns(UserWarning, match="P3, P5_horiz are quadratic .* linear part only"):
        sys = model.to_statespace()  # Model method delegates to activemount.export
    assert isinstance(sys, control.StateSpace)
    assert sys.input_labels == list(model.inputs)
    assert sys.output_labels == list(model.outputs)
    assert sys.state_labels == list(model.dofs) + [f"{d}_dot" for d in model.dofs]
    resp = control.frequency_response(sys, W).complex  # (NOUT, NIN, NW)
    ref = kernel_fundamentals(model)  # (NIN, NW, NOUT)
    # the quadratic outputs too: their fundamental is exactly their linear part (C row)
    assert max_rel(np.transpose(resp, (1, 2, 0)), ref) < 1e-9


@pytest.mark.parametrize("topology", ["paper", "paper-5dof", "both-active"])
def test_scipy_statespace_reproduces_the_frequency_response(topology):
    model = am.Model(topology)
    with pytest.warns(UserWarning, match="quadratic"):
        named = to_statespace(model, kind="scipy")
    s = named.system
    assert isinstance(s, scipy.signal.StateSpace)
    assert named.inputs == model.inputs and named.outputs == model.outputs
    assert named.quadratic_outputs == ("P3", "P5_horiz") and len(named.states) == s.A.shape[0]
    n = s.A.shape[0]
    resolvent = np.stack([np.stack([s.C @ np.linalg.solve(1j * w * np.eye(n) - s.A, s.B[:, i])
                                    + s.D[:, i] for w in W]) for i in range(s.B.shape[1])])
    assert max_rel(resolvent, kernel_fundamentals(model)) < 1e-9


@pytest.mark.filterwarnings("ignore:Badly conditioned filter coefficients")  # scipy's own
def test_scipy_freqresp_within_its_conversion_accuracy():
    model = am.Model("paper-5dof")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = to_statespace(model, kind="scipy").system
    ref = kernel_fundamentals(model)
    worst = 0.0
    for i in range(s.B.shape[1]):
        for o in range(s.C.shape[0]):
            if not np.any(ref[i, :, o]):
                continue  # P5_horiz has no fundamental
            siso = scipy.signal.StateSpace(s.A, s.B[:, [i]], s.C[[o], :], s.D[[o]][:, [i]])
            _, h = scipy.signal.freqresp(siso, W)
            worst = max(worst, max_rel(h, ref[i, :, o]))
    assert worst < 1e-4


def test_control_missing_is_one_line(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "control", None)  # import control -> ImportError
    with pytest.raises(ActivemountError, match=r"python-control .*`pip install control`"):
        to_statespace(am.Model("paper-5dof"), kind="control")
    with pytest.raises(ActivemountError, match="kind: 'matlab' is not one of control, scipy"):
        to_statespace(am.Model("paper-5dof"), kind="matlab")


def test_export_refuses_non_finite(monkeypatch, tmp_path):
    from activemount.model import export as export_module

    real = export_module.state_space

    def broken(model, quadratic=None):
        ss = real(model, quadratic)
        ss.A[0, 0] = np.nan
        return ss

    monkeypatch.setattr(export_module, "state_space", broken)
    with pytest.raises(ActivemountError, match="state-space matrix A is not finite"):
        export_model(am.Model("paper-5dof"), tmp_path / "x.mat")
    assert list(tmp_path.iterdir()) == []
