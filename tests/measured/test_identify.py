"""activemount.measured.identify: a single-DOF mount's k and c from a chirp record,
IdentifySettings, the mount plots (duck-typed figures), and `activemount identify-mount`."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.measured import (
    FitSettings,
    IdentifySettings,
    Measurement,
    fit,
    identify_mount,
    model_frf,
)
from activemount.plotting.measured import dynamic_stiffness_plot, fit_plot

M, K, C = 0.5, 2e5, 20.0  # fn = 100.7 Hz, zeta = 0.032
FS = 4096.0


def chirp_record(response="displacement", period=7.3, reps=8, seed=0):
    """Periodic chirp 20-400 Hz on a mass on a Kelvin-Voigt mount, the response synthesised
    exactly in the frequency domain (independent of activemount), 1e-3 sensor noise."""
    n1 = int(period * FS)
    t = np.arange(n1) / FS
    x1 = np.sin(2 * np.pi * (20 * t + (400 - 20) * t**2 / (2 * period)))
    f = np.tile(x1, reps)
    w = 2 * np.pi * np.fft.rfftfreq(f.size, 1 / FS)
    H = 1 / (K - M * w**2 + 1j * w * C)
    order = {"displacement": 0, "velocity": 1, "acceleration": 2}[response]
    y = np.fft.irfft(H * (1j * w) ** order * np.fft.rfft(f), f.size)
    y += 1e-3 * np.std(y) * np.random.default_rng(seed).standard_normal(y.size)
    return f, y


@pytest.mark.parametrize("response", ["displacement", "acceleration"])
def test_half_power_and_direct_match_the_mount_within_1pct(tmp_path, response):
    f, y = chirp_record(response)
    p = tmp_path / "rig.csv"
    t = np.arange(f.size) / FS
    np.savetxt(p, np.column_stack([t, f, y]), delimiter=",", fmt="%.12g",
               header=f"time_s,force,{response}", comments="")
    r = identify_mount(p, mass=M)
    hp, d = r.half_power, r.direct
    assert abs(hp["k"] / K - 1) < 0.01 and abs(hp["c"] / C - 1) < 0.01, hp
    # the direct least-squares estimate: within 1 % from displacement; an accelerometer's
    # noise, divided by omega^2 at the low end of the band, costs k'' (c) about 2 %
    tol_c = 0.01 if response == "displacement" else 0.03
    assert abs(d["k"] / K - 1) < 0.01 and abs(d["c"] / C - 1) < tol_c, d
    if response == "displacement":
        assert abs(hp["k"] / d["k"] - 1) < 0.01 and abs(hp["c"] / d["c"] - 1) < 0.01
    assert abs(hp["damping_ratio"] / (C / (2 * np.sqrt(K * M))) - 1) < 0.01
    assert hp["f1_hz"] < hp["natural_frequency_hz"] < hp["f2_hz"]
    # loss factor at resonance: eta = c omega_n / k = 2 zeta
    fn = hp["natural_frequency_hz"]
    i = np.argmin(abs(r.freq_hz - fn))
    assert abs(r.loss_factor[i] / (2 * hp["damping_ratio"]) - 1) < 0.02


def test_cli_identify_mount_json_plot_npy(tmp_path):
    f, y = chirp_record()
    p = tmp_path / "rig.npy"
    np.save(p, np.column_stack([f, y]))
    out = subprocess.run([sys.executable, "-m", "activemount", "identify-mount", str(p),
                          "--mass", str(M), "--fs", str(FS), "--json", "--plot",
                          str(tmp_path / "k.png")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert abs(d["half_power"]["k"] / K - 1) < 0.01
    assert (tmp_path / "k.png").stat().st_size > 1000
    out = subprocess.run([sys.executable, "-m", "activemount", "identify-mount", str(p),
                          "--fs", str(FS), "--json"], capture_output=True, text=True)
    assert out.returncode == 2 and out.stdout == "" and out.stderr.count("\n") == 1
    assert "--mass: required: the moving mass on the mount [kg]" in out.stderr


def test_an_impossible_estimate_is_refused_with_its_cause(tmp_path):
    """The issue's case: without the moving mass (0) the record gave k = -1.16e6 N/m and a
    negative loss factor with exit 0; with it k = 1e5 N/m."""
    f, y = chirp_record()
    p = tmp_path / "rig.npy"
    np.save(p, np.column_stack([f, y]))
    with pytest.raises(ActivemountError, match=r"k = -[\d.e+]+ N/m is not positive: no mount "
                                               r"has a negative stiffness.*`mass` 0 kg"):
        identify_mount(p, 0.0, FS)
    with pytest.raises(ActivemountError, match="mass: required"):
        identify_mount(p, fs=FS)
    flipped = tmp_path / "flipped.npy"  # the response channel's sign wrong: y leads F
    np.save(flipped, np.column_stack([f, -y]))
    with pytest.raises(ActivemountError, match="not positive|loss factor is negative"):
        identify_mount(flipped, M, FS)
    r = identify_mount(p, M, FS)
    assert r.direct["k"] > 0 and r.direct["c"] > 0 and r.to_dict()["loss_factor_mean"] > 0
    # a mount that is damped in reverse (c < 0, k > 0): the loss factor names it
    n = f.size
    w = 2 * np.pi * np.fft.rfftfreq(n, 1 / FS)
    H = 1 / (K - M * w**2 - 1j * w * C)
    y2 = np.fft.irfft(H * np.fft.rfft(f), n)
    np.save(tmp_path / "neg.npy", np.column_stack([f, y2]))
    with pytest.raises(ActivemountError, match=r"loss factor is negative \(mean -"):
        identify_mount(tmp_path / "neg.npy", M, FS)


@pytest.mark.parametrize("text, needle", [
    ("time_s,force\n" + "\n".join(f"{i / 100},{i}" for i in range(40)), "exactly one response"),
    ("time_s,displacement\n" + "\n".join(f"{i / 100},{i}" for i in range(40)), "no 'force'"),
    ("time_s,force,displacement\n0,1,nan\n", "displacement: row 1 is not finite"),
])
def test_bad_records(tmp_path, text, needle):
    p = tmp_path / "bad.csv"
    p.write_text(text + "\n")
    out = subprocess.run([sys.executable, "-m", "activemount", "identify-mount", str(p),
                          "--mass", "0.5"], capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "bad.csv" in lines[0], out.stderr


def test_half_power_needs_a_peak(tmp_path):
    f, y = chirp_record()
    p = tmp_path / "rig.npy"
    np.save(p, np.column_stack([f, y]))
    with pytest.raises(ActivemountError, match="no resonance peak inside the band"):
        identify_mount(p, mass=M, fs=FS, settings=IdentifySettings(band=(150.0, 300.0)))


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """A periodic chirp 20-400 Hz on a mass on a Kelvin-Voigt mount (synthesised exactly in
    the frequency domain), as a .npy of force and displacement."""
    n1 = int(3.7 * FS)
    t = np.arange(n1) / FS
    f = np.tile(np.sin(2 * np.pi * (20 * t + 380 * t**2 / (2 * 3.7))), 6)
    w = 2 * np.pi * np.fft.rfftfreq(f.size, 1 / FS)
    y = np.fft.irfft(np.fft.rfft(f) / (K - M * w**2 + 1j * w * C), f.size)
    y += 1e-4 * np.std(y) * np.random.default_rng(0).standard_normal(y.size)
    p = tmp_path_factory.mktemp("mount") / "rig.npy"
    np.save(p, np.column_stack([f, y]))
    return p


def test_defaults_and_frozen():
    s = IdentifySettings()
    assert (s.band, s.coherence_min, s.nperseg) == (None, 0.9, None)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.coherence_min = 0.5


@pytest.mark.parametrize("kw, needle", [
    ({"coherence_min": 1.0}, "coherence_min: must be < 1"),
    ({"coherence_min": 1.5}, "coherence_min: must be in [0, 1]"),
    ({"band": (300.0, 150.0)}, "band: need 0 <= LO < HI [Hz], got 300:150"),
    ({"band": (float("nan"), 150.0)}, "band: must be finite"),
])
def test_settings_are_checked_on_construction(kw, needle):
    with pytest.raises(ActivemountError) as exc:
        IdentifySettings(**kw)
    assert needle in str(exc.value)


def test_identify_mount_takes_a_settings_object(record):
    with pytest.raises(ActivemountError, match="settings: must be an IdentifySettings"):
        identify_mount(record, M, FS, {"band": (50.0, 200.0)})
    r = identify_mount(record, M, FS, IdentifySettings(band=(50.0, 200.0), coherence_min=0.5))
    assert r.band_hz == (50.0, 200.0)
    assert r.to_dict()["frequencies"] == int(r.in_band.sum()) > 3
    assert abs(r.half_power["k"] / K - 1) < 0.02


def test_cli_identify_mount_matches_the_api(cli, record):
    code, out, err = cli("identify-mount", record, "--mass", M, "--fs", FS, "--band", "50:200",
                         "--coherence-min", "0.5", "--nperseg", "4096")
    assert code == 0, err
    r = identify_mount(record, M, FS, IdentifySettings((50.0, 200.0), 0.5, 4096))
    lines = out.splitlines()
    assert lines[0].startswith(f"rig.npy: {r.to_dict()['frequencies']} frequencies in 50-200 Hz")
    assert f"k = {r.direct['k']:.6g} N/m" in lines[1]
    assert lines[2].startswith("  half-power: f_n = ")


def test_plots_draw_on_given_axes(record, tmp_path):
    """Both figures take one Axes or a pair, and return what they drew."""
    plt = pytest.importorskip("matplotlib.pyplot")
    r = identify_mount(record, M, FS)
    fig, axes = plt.subplots(2, 1)
    res = dynamic_stiffness_plot(r, ax=axes)
    assert res.figure is fig and len(res.artists) >= 5
    res = r.plot(ax=axes[0])
    assert res.axes.shape == (1, 1)
    plt.close(fig)
    model = am.Model("paper-5dof")
    f = np.geomspace(20.0, 500.0, 30)
    H, _ = model_frf(model, Measurement(f, np.ones((f.size, 1), complex), ("P1",), ("W",)))
    fr = fit(model, Measurement(f, H, ("P1",), ("W",), "rig"), ["k_m1z"], FitSettings(starts=1))
    fig, axes = plt.subplots(2, 1)
    res = fit_plot(fr, ax=axes)
    assert res.figure is fig and len(res.artists) == 4
    plt.close(fig)
    out = fr.plot(save=tmp_path / "fit.png")
    assert (tmp_path / "fit.png").stat().st_size > 1000 and out.axes.shape == (2, 1)
