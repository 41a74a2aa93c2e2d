"""activemount.orders.profiles: rpm profiles, crank angle, order excitation (phase, force law),
rpm files and their one-line errors."""

import numpy as np
import pytest
from conftest import run

from activemount.errors import ActivemountError
from activemount.orders.profiles import OrderExcitation, RpmProfile


# --- rpm profiles and the crank angle ----------------------------------------------------
def test_crank_angle_is_the_exact_integral_of_piecewise_linear_rpm():
    """revolutions(t) against scipy's adaptive quadrature of rpm(t)/60, seeded knots."""
    from scipy.integrate import quad

    rng = np.random.default_rng(11)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 1.0, 12))])
    r = rng.uniform(800, 7000, t.size)
    prof = RpmProfile(t, r, "random")
    probe = np.concatenate([rng.uniform(0, t[-1], 40), t, [t[-1] + 0.5]])
    got = prof.revolutions(probe)
    for x, g in zip(probe, got, strict=True):
        want = quad(lambda s: prof.rpm_at(s) / 60.0, 0.0, x, points=t[t < x], limit=200,
                    epsabs=1e-12, epsrel=1e-13)[0]
        # exact formula vs adaptive quadrature of a piecewise-linear integrand: round-off
        assert g == pytest.approx(want, rel=1e-11, abs=1e-11)
    assert np.allclose(prof.crank_angle(probe), 2 * np.pi * got, rtol=1e-15)


def test_constant_and_linear_profiles():
    c = RpmProfile.constant(3000, 2.0)
    t = np.linspace(0, 2, 7)
    assert np.allclose(c.revolutions(t), 50.0 * t, rtol=1e-14)
    lin = RpmProfile.linear(1200, 6000, 8.0)
    # rpm(t) = 1200 + 600 t: revolutions = (1200 t + 300 t^2) / 60
    assert np.allclose(lin.revolutions(t * 4), (1200 * 4 * t + 300 * (4 * t) ** 2) / 60,
                       rtol=1e-14)
    assert lin.rpm_at(4.0) == pytest.approx(3600.0)
    assert lin.duration == 8.0 and lin.min_rpm == 1200 and lin.max_rpm == 6000
    down = RpmProfile.parse("5000:2000", 3.0)
    assert down.source.startswith("run-down") and down.rpm_at(3.0) == pytest.approx(2000)
    assert RpmProfile.parse("3000", 1.0).rpm_at(0.5) == 3000.0


@pytest.mark.parametrize("text,duration,match", [
    ("1200:", 2.0, "START:STOP"), ("a:b", 2.0, "START:STOP"), ("1:2:3", 2.0, "START:STOP"),
    ("-100", 2.0, "rpm must be"), ("0:3000", 2.0, "rpm must be"), ("nan", 2.0, "rpm must be"),
    ("3000", None, "^duration: needed with `rpm`"), ("3000", -1.0, "^duration: "),
])
def test_rpm_spec_errors(text, duration, match):
    with pytest.raises(ActivemountError, match=match):
        RpmProfile.parse(text, duration)


# --- order excitation --------------------------------------------------------------------
def test_excitation_phase_follows_the_crank_angle():
    prof = RpmProfile.linear(1000, 5000, 4.0)
    exc = OrderExcitation(prof, (2, 4.5), (10, 3))
    t = np.linspace(0, 4, 2001)
    th = prof.crank_angle(t)
    want = 10 * np.cos(2 * th) + 3 * np.cos(4.5 * th)
    assert np.allclose(exc(t), want, rtol=0, atol=1e-12)
    assert np.allclose(exc.phasors(t).real.sum(axis=1), want, atol=1e-12)
    assert exc.max_freq_hz == pytest.approx(4.5 * 5000 / 60)
    assert np.allclose(exc.order_frequencies(prof.rpm_at(t))[:, 0], 2 * prof.rpm_at(t) / 60)


def test_rpm2_law_scales_with_speed_squared():
    prof = RpmProfile.linear(1000, 4000, 2.0)
    exc = OrderExcitation(prof, (2,), (5.0,), "rpm2", 2000)
    assert exc.order_amplitudes([1000, 2000, 4000])[:, 0] == pytest.approx([1.25, 5.0, 20.0])
    t = np.linspace(0, 2, 501)
    amp = 5.0 * (prof.rpm_at(t) / 2000) ** 2
    assert np.allclose(exc(t), amp * np.cos(2 * prof.crank_angle(t)), atol=1e-12)


@pytest.mark.parametrize("kw,match", [
    ({"orders": (2, 2)}, "distinct"), ({"orders": (0,)}, "^orders: "),
    ({"orders": (2, 4), "amplitudes": (1, 2, 3)}, "one amplitude per order"),
    ({"amplitudes": (-1,)}, "^amplitudes: "), ({"force_law": "rpm3"}, "^force_law: "),
    ({"force_law": "rpm2"}, "^ref_rpm: needed"), ({"ref_rpm": 3000}, "only with"),
])
def test_excitation_errors(kw, match):
    args = {"orders": (2,), "amplitudes": (10,)} | kw
    with pytest.raises(ActivemountError, match=match):
        OrderExcitation(RpmProfile.constant(3000, 1.0), **args)


# --- rpm files (untrusted input) ---------------------------------------------------------
def test_rpm_file_with_header_and_comments(tmp_path):
    f = tmp_path / "speed.csv"
    f.write_text("# measured tacho\ntime_s,rpm\n0,1000\n0.5,1500\n\n2.0,3000\n", encoding="utf-8")
    prof = RpmProfile.from_csv(f)
    assert prof.duration == 2.0 and prof.time_s.tolist() == [0, 0.5, 2.0]
    short = RpmProfile.from_csv(f, 1.0)
    assert short.duration == 1.0 and short.rpm_at(1.0) == pytest.approx(2000.0)
    assert short.revolutions(1.0) == pytest.approx(prof.revolutions(1.0), rel=1e-14)
    with pytest.raises(ActivemountError, match="longer than speed.csv"):
        RpmProfile.from_csv(f, 3.0)


BAD_FILES = {
    "not_monotonic": ("0,1000\n1,2000\n0.5,3000\n", "not after the previous row"),
    "duplicate_time": ("0,1000\n1,2000\n1,3000\n", "not after the previous row"),
    "nan": ("0,1000\n1,nan\n", "finite"),
    "inf_time": ("0,1000\ninf,2000\n", "finite"),
    "negative_rpm": ("0,1000\n1,-5\n", "rpm -5 must be in"),
    "zero_rpm": ("0,0\n1,1000\n", "rpm 0 must be in"),
    "huge_rpm": ("0,1000\n1,1e9\n", "must be in"),
    "late_start": ("0.5,1000\n1,2000\n", "first time must be 0"),
    "one_row": ("0,1000\n", "at least two rows"),
    "empty": ("", "at least two rows"),
    "three_columns": ("0,1000,5\n1,2000,5\n", "expected 2 columns"),
    "text_in_data": ("0,1000\n1,fast\n", "expected two numbers"),
    "two_headers": ("time,rpm\ntime,rpm\n0,1000\n1,2000\n", "expected two numbers"),
    "huge_field": ("0,1000\n1," + "9" * 200_000 + "\n", "not a CSV row"),
    "nul_byte": ("0,1000\n1,20\x0000\n", "row 2"),
    "python": ("0,1000\n__import__('os').system('echo hi'),1\n", "expected two numbers"),
}


@pytest.mark.parametrize("name", list(BAD_FILES))
def test_bad_rpm_files_are_one_line_errors(tmp_path, capsys, name):
    text, match = BAD_FILES[name]
    f = tmp_path / f"{name}.csv"
    f.write_text(text, encoding="utf-8")
    out = tmp_path / "never.nc"
    code, stdout, err = run(capsys, "runup", "--rpm-file", str(f), "--out", str(out))
    assert code == 2 and stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("activemount: error: --rpm-file"), err
    assert match in lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == [f]


def test_rpm_file_size_row_and_encoding_limits(tmp_path, capsys, monkeypatch):
    from activemount.orders import profiles as orders

    f = tmp_path / "big.csv"
    f.write_text("0,1000\n" + "".join(f"{i},1000\n" for i in range(1, 50)), encoding="utf-8")
    monkeypatch.setattr(orders, "MAX_RPM_FILE_BYTES", 100)
    code, _, err = run(capsys, "runup", "--rpm-file", str(f))
    assert code == 2 and "above the 100-byte limit" in err
    monkeypatch.setattr(orders, "MAX_RPM_FILE_BYTES", 10**6)
    monkeypatch.setattr(orders, "MAX_RPM_ROWS", 20)
    code, _, err = run(capsys, "runup", "--rpm-file", str(f))
    assert code == 2 and "more than 20 rows" in err
    b = tmp_path / "binary.csv"
    b.write_bytes(b"\xff\xfe\x00\x01")
    code, _, err = run(capsys, "runup", "--rpm-file", str(b))
    assert code == 2 and "not UTF-8" in err
    for missing in (tmp_path / "missing.csv", tmp_path):
        code, _, err = run(capsys, "runup", "--rpm-file", str(missing))
        assert code == 2 and len(err.strip().splitlines()) == 1 and "--rpm-file" in err
