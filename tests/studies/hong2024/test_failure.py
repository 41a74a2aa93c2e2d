"""activemount.studies.hong2024.failure: healthy against damaged vertical actuator by least
squares (issue 3, beyond the paper), and the authority sweep."""

import numpy as np
import pytest

import activemount as am
from activemount.control.least_squares import least_squares_control
from activemount.errors import ActivemountError
from activemount.studies.hong2024.failure import FailureReport, authority_sweep, failure_analysis

LINEAR = ("P1", "P2", "P4", "P5_vert")


@pytest.fixture(scope="module")
def models():
    return {t: am.Model(t) for t in ("paper", "paper-5dof", "both-active")}


# --- failure analysis ---------------------------------------------------------------------------
def test_failure_analysis_vertical_off(models):
    rep = failure_analysis(400.0, 10.0)
    assert isinstance(rep, FailureReport)
    h, d = rep.healthy, rep.damaged
    assert h.topology == d.topology == "both-active"
    assert d.forces["f_ac2"] == 0 and d.delivered["f_ac2"] == 0
    assert h.objective_before == d.objective_before
    assert h.objective_after <= d.objective_after <= d.objective_before
    # damaged = the remaining actuator alone
    alone = least_squares_control(models["both-active"], 400.0, LINEAR, actuators=["f_ac1"])
    assert d.forces["f_ac1"] == pytest.approx(alone.forces["f_ac1"], rel=1e-10)
    # ... and the paper's damaged model (paper-5dof, f_ac1 only) is the same structure
    p5 = least_squares_control(models["paper-5dof"], 400.0, LINEAR)
    assert d.forces["f_ac1"] == pytest.approx(p5.forces["f_ac1"], rel=1e-10)
    np.testing.assert_allclose(d.rms_after, p5.rms_after, rtol=1e-10)
    rows = rep.to_table()
    assert [r["position"] for r in rows] == list(rep.outputs)
    for i, row in enumerate(rows):
        assert row["rms_uncontrolled_um"] == pytest.approx(1e6 * rep.rms_uncontrolled[i])
        assert row["rms_damaged_um"] == pytest.approx(1e6 * d.rms_after[i])
        assert row["change_healthy_pct"] == pytest.approx(h.change_pct[i])
    forces = rep.force_table()
    assert {(r["scenario"], r["actuator"]) for r in forces} == {
        (s, a) for s in ("healthy", "damaged") for a in ("f_ac1", "f_ac2")}
    md = rep.to_markdown()
    assert "| P5_horiz (not in J) |" in md and "| damaged | f_ac2 | 0 |" in md


def test_partial_authority_without_limit_is_healthy():
    # without a force limit a weakened actuator is simply commanded harder
    rep = failure_analysis(400.0, authority_vertical=0.3)
    h, d = rep.healthy, rep.damaged
    assert d.objective_after == pytest.approx(h.objective_after, rel=1e-9)
    assert d.forces["f_ac2"] == pytest.approx(h.forces["f_ac2"] / 0.3, rel=1e-9)
    assert d.delivered["f_ac2"] == pytest.approx(h.delivered["f_ac2"], rel=1e-9)


def test_authority_sweep_with_limit():
    limit = 2.0
    sw = authority_sweep(np.linspace(0.0, 1.0, 11), 400.0, force_limit=limit)
    jd = sw.objective_damaged
    assert np.all(np.diff(jd) <= 1e-9 * jd[:-1])  # more authority never hurts
    assert jd[-1] == pytest.approx(sw.objective_healthy, rel=1e-9)
    rep = failure_analysis(400.0, force_limit=limit)
    assert jd[0] == pytest.approx(rep.damaged.objective_after, rel=1e-9)
    assert np.all(np.abs(sw.forces["f_ac2"]) <= limit * (1 + 1e-9))
    rows = sw.to_table()
    assert len(rows) == 11 and rows[-1]["objective_over_healthy"] == pytest.approx(1.0)
    # without a limit only a dead actuator costs anything
    free = authority_sweep([0.0, 0.1, 0.5, 1.0], 400.0)
    assert free.objective_damaged[0] > 2 * free.objective_healthy
    assert free.objective_damaged[1:] == pytest.approx([free.objective_healthy] * 3, rel=1e-9)


@pytest.mark.parametrize("call, match", [
    (lambda: failure_analysis(authority_vertical=2.0), r"\[0, 1\]"),
    (lambda: failure_analysis(freq_hz=0.0), "> 0"),
    (lambda: failure_analysis(positions=["P6"]), "unknown position"),
    (lambda: failure_analysis(model=am.Model("paper-5dof")), "both-active"),
    (lambda: authority_sweep([0.5, 1.2]), r"\[0, 1\]"),
])
def test_failure_bad_input(call, match):
    with pytest.raises(ActivemountError, match=match) as exc:
        call()
    assert "\n" not in str(exc.value)
