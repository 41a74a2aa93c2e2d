"""activemount.measured.measurement: the Measurement (channels, band, validation against a
topology, the FRF CSV round trip) and the conversions to receptance."""

import numpy as np
import pytest

import activemount as am
from activemount.errors import ActivemountError
from activemount.measured import Measurement, load_measurement
from activemount.measured.measurement import band_hz, to_receptance

FREQ = np.geomspace(5.0, 2000.0, 41)
#: a mass on a Kelvin-Voigt mount: the closed-form receptance the conversions are checked on
MASS, STIFFNESS, DAMPING = 0.5, 2e5, 20.0


def _sdof(freq):
    w = 2 * np.pi * freq
    return 1.0 / (STIFFNESS - MASS * w**2 + 1j * w * DAMPING)


def _measurement(coherence=None):
    H = np.column_stack([_sdof(FREQ), 2 * _sdof(FREQ)])
    return Measurement(FREQ, H, ("P1", "P4"), ("W", "W"), "rig.csv", coherence)


def test_mobility_and_accelerance_convert_to_the_receptance():
    """v = i w x and a = -w^2 x of the closed form: dividing back gives the receptance to a
    rounding or two, and the receptance passes through unchanged."""
    H = _sdof(FREQ)[:, None]
    w = 2 * np.pi * FREQ[:, None]
    assert to_receptance(H, FREQ, "receptance") is H
    for quantity, Y in (("mobility", 1j * w * H), ("accelerance", -(w**2) * H)):
        back = to_receptance(Y, FREQ, quantity)
        assert np.abs(back - H).max() <= 4 * np.finfo(float).eps * np.abs(H).max(), quantity
    with pytest.raises(ActivemountError, match="^quantity: 'inertance' is not one of receptance"):
        to_receptance(H, FREQ, "inertance")


def test_channels_and_the_column_of_one():
    m = _measurement()
    assert m.channels == [("P1", "W"), ("P4", "W")]
    np.testing.assert_array_equal(m.omega, 2 * np.pi * FREQ)
    assert np.array_equal(m.channel("P4"), 2 * _sdof(FREQ))
    assert np.array_equal(m.channel("P1", "W"), _sdof(FREQ))
    with pytest.raises(ActivemountError, match=r"^rig.csv: no channel 'P2'; channels: P1/W, P4/W"):
        m.channel("P2")
    with pytest.raises(ActivemountError, match="no channel 'P1' from 'f_ac1'"):
        m.channel("P1", "f_ac1")


def test_band_keeps_its_edges_and_the_coherence():
    coh = np.linspace(0.5, 1.0, FREQ.size)[:, None].repeat(2, axis=1)
    m = _measurement(coh)
    lo, hi = FREQ[10], FREQ[20]
    b = m.band(lo, hi)
    assert b.freq_hz[0] == lo and b.freq_hz[-1] == hi and b.freq_hz.size == 11
    assert np.array_equal(b.frf, m.frf[10:21]) and np.array_equal(b.coherence, coh[10:21])
    assert m.band(None, hi).freq_hz.size == 21 and m.band(lo).freq_hz.size == FREQ.size - 10
    assert m.freq_hz.size == FREQ.size  # a copy: the measurement is unchanged
    with pytest.raises(ActivemountError, match="^rig.csv: no frequency within the band 3000-inf"):
        m.band(3000.0)


def test_validate_fills_the_excitation_and_names_what_the_topology_lacks():
    model = am.Model("paper-5dof")
    m = Measurement(FREQ, np.ones((FREQ.size, 2), complex), ("P1", "P4"), (None, "f_ac1"), "r")
    assert m.validate(model).inputs == ("W", "f_ac1") and m.inputs == (None, "f_ac1")
    bad_out = Measurement(FREQ, np.ones((FREQ.size, 1), complex), ("P44",), (None,), "r")
    with pytest.raises(ActivemountError, match=r"output 'P44' is not a position of paper-5dof "
                                               r"\(did you mean 'P4'\?\)"):
        bad_out.validate(model)
    bad_in = Measurement(FREQ, np.ones((FREQ.size, 1), complex), ("P1",), ("f_ac2",), "r")
    with pytest.raises(ActivemountError, match="input 'f_ac2' is not an input of paper-5dof"):
        bad_in.validate(model)
    twice = Measurement(FREQ, np.ones((FREQ.size, 2), complex), ("P1", "P1"), (None, "W"), "r")
    with pytest.raises(ActivemountError, match="appears twice"):
        twice.validate(model)


def test_the_frf_csv_reads_back_bit_for_bit(tmp_path):
    """%.17g round-trips every double: the file read back is the measurement, coherence too."""
    coh = np.random.default_rng(2).uniform(0.8, 1.0, (FREQ.size, 2))
    m = _measurement(coh)
    path = m.to_csv(tmp_path / "sub" / "rig.csv")
    back = load_measurement(path, am.Model("paper-5dof"))
    assert back.outputs == ("P1", "P4") and back.inputs == ("W", "W")
    assert np.array_equal(back.freq_hz, FREQ) and np.array_equal(back.frf, m.frf)
    assert np.array_equal(back.coherence, coh)
    assert [p.name for p in path.parent.iterdir()] == ["rig.csv"]  # written atomically
    mixed = Measurement(FREQ, m.frf, ("P1", "P4"), ("W", "f_ac1"))
    with pytest.raises(ActivemountError, match="^to_csv: the channels come from several inputs"):
        mixed.to_csv(tmp_path / "x.csv")


@pytest.mark.parametrize("band, message", [
    ((5.0, 1.0), "need 0 <= LO < HI"), ((-1.0, 5.0), "need 0 <= LO < HI"),
    ((1.0, float("inf")), "must be finite"), ((1.0,), "expected (LO, HI)"), (3.0, "expected"),
])
def test_band_hz_refusals_name_the_argument(band, message):
    with pytest.raises(ActivemountError, match=r"^band_x: ") as exc:
        band_hz(band, "band_x")
    assert message in str(exc.value)
    assert band_hz((0, 200)) == (0.0, 200.0)
