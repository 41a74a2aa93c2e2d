"""activemount.model.statespace: the state space of Eq. 33-36 against numpy, public and explicit
about quadratic outputs."""

import warnings

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.timedomain import simulate as timesim


# --- the state space in public ----------------------------------------------------------------
def test_state_space_is_public_and_explicit_about_quadratic_outputs():
    m = am.Model()
    with pytest.warns(UserWarning, match=r"^quadratic: P3, P5_horiz are quadratic"):
        ss = am.state_space(m)
    assert ss.quadratic_outputs == ("P3", "P5_horiz")
    j = ss.outputs.index("P5_horiz")
    assert np.all(ss.C[j] == 0) and np.any(ss.Q[j] != 0)  # its value is all in q^T Q q
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lin = am.state_space(m, "linear")
        drop = am.state_space(m, quadratic="drop")
    assert np.array_equal(lin.C, ss.C)
    assert drop.outputs == m.linear_outputs and drop.quadratic_outputs == ()
    keep = [ss.outputs.index(n) for n in drop.outputs]
    assert np.array_equal(drop.C, ss.C[keep]) and drop.Q.shape == (4, m.kernels.NDOF,
                                                                     m.kernels.NDOF)
    # the linear outputs' state space gives the frequency response
    w = 2 * np.pi * 400.0
    H = drop.C @ np.linalg.solve(1j * w * np.eye(drop.A.shape[0]) - drop.A, drop.B[:, 0])
    fr = m.frequency_response(freq=[400.0], force=1.0)
    assert np.allclose(H, [fr[n][0] for n in drop.outputs], rtol=1e-9, atol=0)
    with pytest.raises(ActivemountError, match="^quadratic: 'x' is not one of linear, drop"):
        am.state_space(m, "x")
    assert am.StateSpace is type(ss)


@pytest.mark.parametrize("topology", ["paper", "paper-5dof", "both-active"])
def test_generated_state_space_matches_numpy(topology):
    model = am.Model(topology)
    ss = timesim.state_space(model, "linear")
    M, C, K, B, L = model.M, model.C, model.K, model.B, model.L
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    assert np.allclose(ss.A, A, rtol=1e-13, atol=1e-13 * np.abs(A).max())
    assert np.allclose(ss.B[n:], np.linalg.solve(M, B), rtol=1e-13)
    assert np.all(ss.B[:n] == 0) and np.array_equal(ss.C[:, :n], L) and np.all(ss.C[:, n:] == 0)
