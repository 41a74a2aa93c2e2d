"""activemount.orders.kernel: the fused order-control kernel against its per-sample numpy
reference loop on seeded random models (2 orders, 2 actuators x 2 sensors, mistuned)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import activemount as am
from activemount.model.outputs import state_maps
from activemount.model.statespace import state_space
from activemount.orders import OrderExcitation, OrderFxLMS, RpmProfile, run_runup
from activemount.orders.kernel import order_fxlms_reference
from activemount.orders.steady import path_tables
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.simulate import discretize

FS = 15000.0
#: an engine on a passive and an active mount on a subframe, load cells under the mounts
LOAD_CELL = Path(__file__).parents[1] / "data" / "load_cell.toml"


@pytest.mark.parametrize("seed", [3])
def test_preconditioned_kernel_matches_the_numpy_reference_loop(seed):
    """The fused kernel with the preconditioned table (step not normalised) against the
    per-sample numpy loop on a seeded random both-active model, 2 orders, 2 x 2, mistuned.
    Tolerance as test_kernel_matches_the_numpy_reference_loop's (different rounding of blocks and dense
    stepping inside a closed loop)."""
    rng = np.random.default_rng(seed)
    base = am.Model("both-active")
    m = base.with_params(**{n: base.params[n] * rng.uniform(0.7, 1.3) for n in base.params.names
                            if n[:2] in ("m_", "I_", "k_", "c_")})
    exc = OrderExcitation(RpmProfile.linear(1500, 4000, 0.3), (2.0, 4.0), (10.0, 3.0))
    c = OrderFxLMS(0.003, leakage=0.9999, secondary_path_phase_deg=20.0,
                   update="preconditioned")
    r = run_runup(m, exc, c, RunSettings(("P1", "P4"), ("f_ac1", "f_ac2")), skip_s=0.0)
    assert r.divergence_cause is None
    _, est = path_tables(m, exc.min_freq_hz, exc.max_freq_hz, r.sensors, r.actuators, FS,
                         transform=r.controller.estimate)
    ss = state_space(m, "linear")
    disc = discretize(ss, FS, "zoh")
    C = ss.C[[m.outputs.index("P1"), m.outputs.index("P4")]]
    acts = [m.inputs.index(a) for a in r.actuators]
    e_ref, f_ref, w_ref = order_fxlms_reference(disc.Phi, disc.G[0], C, (m, acts), r.track,
                                                est, c)
    assert np.abs(r.forces - f_ref).max() < 1e-10 * np.abs(f_ref).max()
    w = np.stack([r.weights.real, -r.weights.imag], -1)
    assert np.abs(w - w_ref).max() < 1e-10 * np.abs(w_ref).max()


MIMO = RunSettings(("P1", "P4"), ("f_ac1", "f_ac2"))


def _random_model(name, seed):
    rng = np.random.default_rng(seed)
    base = am.Model(name)
    over = {n: base.params[n] * rng.uniform(0.7, 1.3) for n in base.params.names
            if n[:2] in ("m_", "I_", "k_", "c_")}
    return base.with_params(**over)


# --- the kernel against an independent numpy loop ------------------------------------------
@pytest.mark.filterwarnings("ignore:update. the secondary paths have:RuntimeWarning")
@pytest.mark.parametrize("seed", [1, 2])
def test_kernel_matches_the_numpy_reference_loop(seed):
    """Seeded random masses/stiffnesses/dampings (x0.7-1.3), 2 orders, 2 actuators x 2
    sensors, leakage and offset on: the fused kernel (modal blocks) against a per-sample numpy
    loop (dense Phi, complex filtered references).  Measured 2e-13 relative; 1e-10 allows for
    the different rounding of block and dense stepping inside a closed loop."""
    m = _random_model("both-active", seed)
    exc = OrderExcitation(RpmProfile.linear(1500, 4000, 0.3), (2.0, 4.0), (10.0, 3.0))
    c = OrderFxLMS(step_size=0.003, leakage=0.9999, offset=1e-14, update="normalized")
    r = run_runup(m, exc, c, MIMO, skip_s=0.0)
    assert r.divergence_cause is None
    ss = state_space(m, "linear")
    disc = discretize(ss, FS, "zoh")
    C = ss.C[[m.outputs.index("P1"), m.outputs.index("P4")]]
    acts = [m.inputs.index(a) for a in MIMO.actuator]
    e_ref, f_ref, w_ref = order_fxlms_reference(disc.Phi, disc.G[0], C, (m, acts), r.track,
                                                r.path_table, c)
    assert np.abs(r.forces - f_ref).max() < 1e-10 * np.abs(f_ref).max()
    e = r.y_after[:, [0, 3]]
    assert np.abs(e - e_ref).max() < 1e-10 * np.abs(e_ref).max()
    w = np.stack([r.weights.real, -r.weights.imag], -1)
    assert np.abs(w - w_ref).max() < 1e-10 * np.abs(w_ref).max()


@pytest.mark.filterwarnings("ignore:update. the secondary paths have:RuntimeWarning")
def test_kernel_with_a_load_cell_error_sensor_matches_the_numpy_loop():
    """A load cell under the active mount as the error sensor (a force output with the
    actuator's own force as feedthrough): the kernel's full state map and feedthrough (the
    forces held over the step before the sample) against the dense numpy loop with the state
    space's C rows and D_err.  Measured 4e-15 relative; 1e-10 as above."""
    m = am.Model(str(LOAD_CELL))
    exc = OrderExcitation(RpmProfile.linear(1500, 3000, 0.3), (2.0,), (10.0,))
    c = OrderFxLMS(step_size=0.003, update="normalized")
    r = run_runup(m, exc, c, RunSettings(("lc_rear",), ("f_act",)), skip_s=0.0)
    assert r.divergence_cause is None
    ss = state_space(m, "linear")
    disc = discretize(ss, FS, "zoh")
    j = m.outputs.index("lc_rear")
    D = state_maps(m)[3][[j]]
    assert np.abs(D[0, m.inputs.index("f_act")]) > 0  # the sensor does read its actuator
    acts = [m.inputs.index("f_act")]
    e_ref, f_ref, _ = order_fxlms_reference(disc.Phi, disc.G[0], ss.C[[j]], (m, acts, D),
                                            r.track, r.path_table, c)
    assert np.abs(r.forces - f_ref).max() < 1e-10 * np.abs(f_ref).max()
