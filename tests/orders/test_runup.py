"""activemount.orders.runup: run-ups without and with order control, behavioural and seeded
(order 2 at P1, multichannel on both-active and on both active mounts of powertrain-3d, the
reported causes of a failed run).

The cause measured on powertrain-3d: the two mounts' secondary paths are nearly collinear
(subframe side, 70..200 Hz: cond(S) 2.9..4.3), so with the per-actuator normalised update the
two modes of the weights run at (mu/2) x 1.90 and (mu/2) x 0.10 (80 Hz; 1.78 / 0.22 at
200 Hz): the fast mode sets the stable step, the slow one takes 8..18x longer.  The
preconditioned update (S^^H S^ + beta I)^-1 S^^H gives both modes the rate mu/2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import ACTS, MOUNTS, P3D, SENSORS, TR4CYL

import activemount as am
from activemount.cli import main
from activemount.orders import (
    BroadbandFxLMS,
    NoControl,
    OrderExcitation,
    OrderFxLMS,
    RpmProfile,
    order_optimum,
    run_runup,
)
from activemount.timedomain.settings import RunSettings
from activemount.timedomain.simulate import simulate


def test_runup_both_active_mounts_of_powertrain_3d(cli, p3d):
    """The issue's check: 8 s, 1200 -> 6000 rpm, order 2, both active mounts, two error
    sensors: >= 20 dB at each sensor after the first second (CLI).  Measured 31.5 dB (each
    sensor 31.7 / 31.3); the normalised update reaches 10.0 dB at mu 1e-3 and 18.0 at 3e-3."""
    code, out, err = cli("runup", "--topology", P3D, "--rpm", "1200:6000", "--duration", "8",
                         "--orders", "2", "--error-sensor", ",".join(SENSORS), "--actuator",
                         ",".join(ACTS), "--update", "preconditioned", "--mu", "3e-3", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["orders"]["2"]["attenuation_db"] >= 20.0
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0,), (10.0,))
    r = run_runup(p3d, exc, OrderFxLMS(3e-3, update="preconditioned"), MOUNTS)
    for p in SENSORS:
        assert r.attenuation_db(2.0, positions=[p]) >= 20.0
        # no out-of-band growth: the broadband RMS falls too
        assert doc["positions"][p]["rms_after_um"] < 0.5 * doc["positions"][p]["rms_before_um"]


@pytest.mark.parametrize("phase_deg", [60.0, -60.0])
def test_preconditioned_with_a_60_deg_mistuned_estimate_converges(p3d, phase_deg):
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0,), (10.0,))
    r = run_runup(p3d, exc, OrderFxLMS(3e-3, secondary_path_phase_deg=phase_deg,
                                       update="preconditioned"), MOUNTS)
    assert r.divergence_cause is None
    assert r.attenuation_db(2.0) > 20.0  # measured 31.6 / 26.8 dB


def test_preconditioned_beyond_90_deg_is_the_reported_cause(p3d):
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0,), (10.0,))
    r = run_runup(p3d, exc, OrderFxLMS(3e-3, secondary_path_phase_deg=-120.0,
                                       update="preconditioned"), MOUNTS)
    assert r.diverged_at is not None
    assert r.divergence_cause.startswith("secondary_path_phase_deg:")
    assert "phase error is 120 deg" in r.divergence_cause


MIMO = RunSettings(("P1", "P4"), ("f_ac1", "f_ac2"))


@pytest.fixture(scope="module")
def runup():
    """The issue's run-up: 8 s, 1200 -> 6000 rpm, order 2 at 10 N."""
    return OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0,), (10.0,))


# --- the run-ups ----------------------------------------------------------------------
def test_runup_attenuates_order_2_at_p1(m5, runup):
    r = run_runup(m5, runup, OrderFxLMS())
    assert r.divergence_cause is None
    doc = r.to_dict()
    assert doc["orders"]["2"]["attenuation_db"] >= 20.0  # measured 25.4 dB
    assert doc["positions"]["P1"]["rms_after_um"] < 0.1 * doc["positions"]["P1"]["rms_before_um"]
    # the controller's force per order follows the per-rpm least-squares force (after 1 s)
    idx = r.cut_index()
    late = r.timepts[idx] >= 2.0
    F = np.abs(r.force_amplitudes(2.0)[idx, 0])[late]
    F_ls = np.abs(r.optimum().forces[late, 0, 0])
    assert np.median(np.abs(F - F_ls) / F_ls) < 0.05


def test_runup_multichannel_both_active(mb, runup):
    """Two actuators x two sensors (P1, P4) on both-active."""
    r = run_runup(mb, runup, OrderFxLMS(), MIMO)
    assert r.divergence_cause is None
    doc = r.to_dict()
    assert doc["orders"]["2"]["attenuation_db"] >= 20.0  # measured 24.6 dB
    for p in ("P1", "P4"):
        assert r.attenuation_db(2.0, positions=[p]) > 15.0


def test_narrowband_beats_broadband_on_two_orders(m5):
    exc = OrderExcitation(RpmProfile.linear(1200, 6000, 8.0), (2.0, 4.0), (10.0, 2.0))
    nb = run_runup(m5, exc, "fxlms").to_dict()["orders"]
    bb = run_runup(m5, exc, BroadbandFxLMS).to_dict()["orders"]
    # measured: narrowband 25.4 / 29.4 dB, broadband (32 taps on W) 26.0 / 1.2 dB
    assert bb["2"]["attenuation_db"] > 15.0
    assert nb["4"]["attenuation_db"] > bb["4"]["attenuation_db"] + 15.0


def test_none_reports_zero_db(m5, runup):
    r = run_runup(m5, runup, NoControl())
    doc = r.to_dict()
    assert doc["orders"]["2"]["attenuation_db"] == 0.0 and doc["actuator_force_max_n"] == 0.0
    assert np.array_equal(r.y_after, r.y_before)


# --- mistuned estimates and the divergence guard ---------------------------------------------
@pytest.mark.parametrize("phase_deg", [60.0, -60.0])
def test_runup_with_a_60_deg_mistuned_estimate_still_converges(m5, runup, phase_deg):
    r = run_runup(m5, runup, OrderFxLMS(secondary_path_phase_deg=phase_deg))
    assert r.divergence_cause is None
    assert r.to_dict()["orders"]["2"]["attenuation_db"] > 15.0  # measured 27.8 / 18.1 dB


@pytest.mark.parametrize("phase_deg,setup", [(100.0, "siso"), (-120.0, "siso"),
                                              (150.0, "mimo"), (-95.0, "mimo")])
def test_phase_error_beyond_90_deg_is_reported_as_the_cause(m5, mb, runup, phase_deg, setup):
    model, channels = (m5, None) if setup == "siso" else (mb, MIMO)
    r = run_runup(model, runup, OrderFxLMS(secondary_path_phase_deg=phase_deg), channels)
    assert r.diverged_at is not None
    msg = r.divergence_cause
    assert msg.startswith("secondary_path_phase_deg:") and "beyond +-90 deg" in msg
    assert f"phase error is {abs(phase_deg):.0f} deg" in msg
    assert not np.any(np.isnan(r.forces[:r.n_done]))  # never NaN: stopped at the limit
    with pytest.raises(am.ActivemountError, match="beyond"):
        r.to_dict()


def test_force_limit_and_step_size_causes(m5):
    exc = OrderExcitation(RpmProfile.constant(3000, 2.0), (2.0,), (10.0,))
    r = run_runup(m5, exc, OrderFxLMS(force_limit=5.0))
    assert r.divergence_cause.startswith("force_limit:") and "needs up to" in r.divergence_cause
    r = run_runup(m5, exc, OrderFxLMS(step_size=0.5))
    assert (r.divergence_cause.startswith("step_size:")
            and "lower `step_size`" in r.divergence_cause)


def test_the_default_error_sensor_is_the_topologys_first_linear_output(m5, capsys):
    """No ``error_sensor``: ``model.linear_outputs[0]`` (P1 on the paper's topologies, as
    before; the first linear position of any other), in the library and for ``runup``."""
    p3d = am.Model("powertrain-3d")
    assert RunSettings().sensors(m5) == ("P1",)
    first = p3d.linear_outputs[0]
    assert RunSettings().sensors(p3d) == (first,)
    import json

    docs = []
    for extra in ([], ["--error-sensor", first]):
        code = main(["runup", "-t", "powertrain-3d", "--rpm", "1500", "--duration", "1.2",
                     "--fs", "2000", "--algorithm", "optimal", "--json", *extra])
        assert code == 0
        docs.append(json.loads(capsys.readouterr().out))
    # the optimal feedforward is solved for the driven load (F_unb alone, as the time domain
    # drives it): the order is cancelled at the sensor (61 dB measured; before issue 23 the
    # optimum also counted T_eng, which the run never drove, and amplified the order)
    assert docs[0] == docs[1] and docs[0]["orders"]["2"]["attenuation_db"] > 40


# --- drives: which excitations the orders excite (a user file with a force and a moment) -----
LOAD_CELL = str(Path(__file__).parents[1] / "data" / "load_cell.toml")
TR_DRIVES = ("F_2nd=20", "T_roll=0.5 N*m@90")
TR_SETTINGS = RunSettings(("m1_c_z", "m2_c_z"), ("f_m1", "f_m2"))


def _tr_runup(tr4cyl, drives, controller=None, rpm=(1500, 3000), duration=0.6):
    exc = OrderExcitation(RpmProfile.linear(*rpm, duration), (2.0, 4.0), (1.0, 0.4),
                          drives=drives)
    return run_runup(tr4cyl, exc, controller or NoControl(), TR_SETTINGS, skip_s=0.0)


def test_drives_superpose_and_match_a_state_space_simulation(tr4cyl):
    """Two drives (a force and a moment at +90 deg) = the sum of each alone (linearity,
    phases respected), and the order kernel's uncontrolled run = `simulate` of the same input
    signals (dense discretisation, an independent stepping path).  Measured 5e-15 and 5e-15
    relative; 1e-10 allows for the block vs dense rounding."""
    both = _tr_runup(tr4cyl, TR_DRIVES)
    f = _tr_runup(tr4cyl, TR_DRIVES[:1])
    t = _tr_runup(tr4cyl, TR_DRIVES[1:])
    scale = np.abs(both.y_before).max()
    assert np.abs(both.y_before - (f.y_before + t.y_before)).max() < 1e-10 * scale
    u = both.input_signals()
    assert set(u) == {"F_2nd", "T_roll"}
    # T_roll = 0.5 Re(e^{i pi/2} sum_o w_o e^{i o theta}) = -0.5 sum_o w_o sin(o theta)
    w = np.array([1.0, 0.4])
    expect = -0.5 * np.sum(w * np.sin(both.theta[:, None] * np.array([2.0, 4.0])), axis=1)
    assert np.abs(u["T_roll"] - expect).max() < 1e-12
    sim = simulate(tr4cyl, u, both.timepts[-1], both.fs, hold="zoh")
    assert np.abs(sim.y - both.y_before).max() < 1e-10 * scale
    d = both.to_dict()["settings"]["loads"]
    assert [(x["input"], x["unit"], x["amplitude"], x["phase_deg"]) for x in d] == [
        ("F_2nd", "N", 20.0, 0.0), ("T_roll", "N*m", 0.5, 90.0)]


def test_drives_optimum_is_the_least_squares_of_the_summed_loads(tr4cyl):
    """The per-rpm optimum with two drives against an independent least squares: the
    uncontrolled sensor phasors sum_i g_i H_i(f_o) A_o and the 2x2 actuator paths from
    `frequency_response`, F = -G^+ d (numpy lstsq).  Measured 2e-16 and 4e-16; 1e-10
    relative."""
    exc = OrderExcitation(RpmProfile.constant(2400, 0.5), (2.0,), (1.0,), drives=TR_DRIVES)
    opt = order_optimum(tr4cyl, exc, TR_SETTINGS.error_sensor, TR_SETTINGS.actuator, [2400])
    f = 2 * 2400 / 60
    rows = [tr4cyl.outputs.index(s) for s in TR_SETTINGS.error_sensor]
    d = (20 * tr4cyl.frequency_response(freq=f, force=0.0, controls={"F_2nd": 1.0,
                                                                      "T_roll": 0.0}).y1[0]
         + 0.5j * tr4cyl.frequency_response(freq=f, force=0.0,
                                            controls={"F_2nd": 0.0, "T_roll": 1.0}).y1[0])
    G = np.stack([tr4cyl.frequency_response(freq=f, force=0.0, controls={a: 1.0}).y1[0][rows]
                  for a in TR_SETTINGS.actuator], axis=1)
    F = np.linalg.lstsq(G, -d[rows], rcond=None)[0]
    assert np.abs(opt.uncontrolled[0, 0] - d[rows]).max() < 1e-10 * np.abs(d[rows]).max()
    assert np.abs(opt.forces[0, 0] - F).max() < 1e-10 * np.abs(F).max()


def test_runup_cli_drive_names_the_loads(cli):
    code, out, err = cli("runup", "-t", TR4CYL, "--rpm", "1500:3000", "--duration", "1.3",
                         "--algorithm", "none", "--drive", "T_roll=2 N*m@90")
    assert code == 0, err
    assert out.splitlines()[0].count("driving T_roll x 2 N·m at 90°") == 1
    code, out, err = cli("runup", "-t", TR4CYL, "--rpm", "1500:3000", "--duration", "1.3",
                         "--algorithm", "none")
    assert code == 0 and "driving F_2nd [N]" in out.splitlines()[0]


@pytest.mark.parametrize("drive,msg", [
    ("T_roll=3 N", "--drive: 'T_roll' '3 N' is not a moment"),
    ("f_m1", "--drive: f_m1 is an actuator"),
    ("Q", "--drive: 'Q' is not an excitation"),
])
def test_runup_cli_drive_errors(cli, drive, msg):
    code, out, err = cli("runup", "-t", TR4CYL, "--rpm", "1500:3000", "--duration", "1.3",
                         "--drive", drive)
    assert code == 2 and out == "" and msg in err and len(err.strip().splitlines()) == 1


def test_runup_with_a_load_cell_error_sensor(cli):
    """A transmitted force as the error sensor (the load cell under the active mount): the
    narrowband FxLMS attenuates it (> 20 dB; measured 24.7 dB after the first second of a
    1500 -> 3000 rpm run-up) and every output of the run equals `simulate` of the same input
    rows (the excitation and the actuator's force; measured 5e-15 relative, 1e-10 allowed);
    the JSON and the table give forces in N, accelerations in m/s², lengths in µm."""
    m = am.Model(LOAD_CELL)
    exc = OrderExcitation(RpmProfile.linear(1500, 3000, 2.0), (2.0,), (10.0,))
    r = run_runup(m, exc, OrderFxLMS(), RunSettings(("lc_rear",), ("f_act",)))
    assert r.divergence_cause is None and r.attenuation_db(2.0) > 20
    u = r.input_signals()
    u["f_act"] = r.forces[:, 0]
    sim = simulate(m, u, r.timepts[-1], r.fs, hold="zoh")
    assert np.all(np.abs(sim.y - r.y_after) <= 1e-10 * np.abs(sim.y).max(axis=0))
    doc = r.to_dict()
    assert doc["positions"]["lc_rear"]["unit"] == "N" and "rms_before_um" in \
        doc["positions"]["sub_z"]
    assert doc["orders"]["2"]["max_residual_unit"] == "N"
    code, out, err = cli("runup", "-t", LOAD_CELL, "--rpm", "1500:3000", "--duration", "2",
                         "--error-sensor", "lc_rear")
    assert code == 0, err
    assert "largest residual" in out and " N at " in out
    assert [ln.split()[1] for ln in out.splitlines() if ln.strip().startswith(
        ("lc_rear", "eng_az", "sub_z"))] == ["N", "µm", "m/s²"]
