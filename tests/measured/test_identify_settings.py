"""activemount.measured.identify: IdentifySettings and the mount plots (duck-typed figures)."""

import dataclasses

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

M, K, C, FS = 0.5, 2e5, 20.0, 4096.0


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
