"""activemount.model.results: frequency responses and modes carry their own views: to_dict() is
the CLI's JSON, to_xarray() is labelled; the RMS of harmonics is scale-free."""

import numpy as np
import pytest
from conftest import as_json, cli_json

import activemount as am


def test_rms_of_harmonics_is_scale_free():
    from activemount.model.results import rms_of_harmonics

    rng = np.random.default_rng(3)
    y0, y1, y2 = rng.normal(size=4), rng.normal(size=4) + 1j * rng.normal(size=4), \
        rng.normal(size=4) + 1j * rng.normal(size=4)
    ref = np.sqrt(y0**2 + 0.5 * abs(y1) ** 2 + 0.5 * abs(y2) ** 2)
    assert np.array_equal(rms_of_harmonics(y0, y1, y2), ref)  # unchanged where it fits
    for s in (1e-200, 1e-160, 1e160, 1e200):
        np.testing.assert_allclose(rms_of_harmonics(s * y0, s * y1, s * y2) / s, ref,
                                   rtol=1e-14)


def test_modal_to_dict_is_the_modes_of_info(capsys):
    doc = cli_json(capsys, "info", "-t", "paper")
    modal = am.Model("paper").modes().to_dict()
    assert as_json(modal) == {k: doc[k] for k in ("modes", "zero_stiffness_remedies")}
    assert modal["zero_stiffness_remedies"] and doc["modes"][0]["damping_ratio"] is None


@pytest.mark.parametrize("topology, freq, force", [("paper", 400.0, 10.0),
                                                   ("both-active", 123.4, -3.0)])
def test_frequency_response_to_dict_is_response_json(capsys, topology, freq, force):
    fr = am.Model(topology).frequency_response(freq=[freq], force=force)
    doc = cli_json(capsys, "response", "-t", topology, "--freq", str(freq), f"--force={force}")
    assert as_json(fr.to_dict()) == doc
    assert doc["freq_hz"] == freq and doc["force_n"] == force


def test_frequency_response_to_dict_over_several_frequencies(m5):
    many = m5.frequency_response(freq=[100.0, 400.0], force=10.0).to_dict()
    one = m5.frequency_response(freq=[400.0], force=10.0).to_dict()
    assert many["freq_hz"] == [100.0, 400.0]
    for name, entry in one["positions"].items():
        for key, value in entry.items():
            # the kernel evaluates each frequency on its own: same arithmetic
            assert many["positions"][name][key][1] == pytest.approx(value, rel=1e-14, abs=0)


# --- to_xarray / to_pandas -----------------------------------------------------------------------
def test_frequency_response_to_xarray(m5):
    freqs = [50.0, 123.4, 400.0]
    fr = m5.frequency_response(freq=freqs, force=10.0)
    ds = fr.to_xarray()
    assert ds["rms"].dims == ("freq_hz", "output")
    assert ds["freq_hz"].values.tolist() == freqs  # exactly as requested
    assert list(ds["output"].values) == list(fr.outputs)
    assert ds["freq_hz"].attrs["units"] == "Hz" and ds["omega"].attrs["units"] == "rad/s"
    assert all(ds[v].attrs["units"] == "m" for v in ("y1", "y0", "y2", "rms"))
    assert ds["y1"].sel(freq_hz=123.4, output="P2").item() == fr["P2"][1]
    assert np.array_equal(ds["rms"].values, fr.rms)
    assert ds["quadratic"].sel(output="P3").item()
    assert ds["input_amplitude"].sel(input="W").item() == 10.0
    assert ds.attrs["derivation_hash"] == m5.kernels.DERIVATION_HASH
    df = fr.to_pandas()
    assert df.index.names == ["freq_hz", "output"] and len(df) == 3 * len(fr.outputs)
    assert df.loc[(400.0, "P1"), "rms"] == fr.rms[2, 0]


def test_modal_to_xarray(m5):
    modal = m5.modes()
    ds = modal.to_xarray()
    assert ds["shape"].dims == ("mode", "dof") and list(ds["dof"].values) == list(m5.dofs)
    assert ds["mode"].values.tolist() == list(range(1, len(modal.modes) + 1))
    assert np.array_equal(ds["freq_hz"].values, modal.freq_hz)
    assert ds["freq_hz"].attrs["units"] == "Hz" and ds["poles"].attrs["units"] == "rad/s"
