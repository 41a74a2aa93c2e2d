"""dB and relative-change helpers (activemount.units): one rule, one place."""

import math

import numpy as np
import pytest

from activemount.units import change_db, change_pct, db, db20, format_change


def test_db_and_db20():
    assert db(10.0) == pytest.approx(10.0, rel=1e-15) and db(100.0) == pytest.approx(20.0)
    assert db20(10.0) == pytest.approx(20.0, rel=1e-15) and db20(0.5) == pytest.approx(-6.0206,
                                                                                      abs=1e-4)
    assert db20(2.0) == pytest.approx(2 * db(2.0), rel=1e-15)  # amplitude vs power
    assert db(0.0) == -math.inf and db20(0.0) == -math.inf
    assert isinstance(db20(3.0), float)
    arr = db20(np.array([1.0, 10.0, 0.0]))
    assert isinstance(arr, np.ndarray) and arr.tolist() == [0.0, 20.0, -math.inf]
    for bad in (-1.0, math.nan, [1.0, -2.0]):
        with pytest.raises(ValueError, match="must be >= 0"):
            db20(bad)
        with pytest.raises(ValueError, match="must be >= 0"):
            db(bad)


def test_change_pct():
    assert change_pct(2.0, 3.0) == pytest.approx(50.0, rel=1e-15)
    assert change_pct(2.0, 0.0) == -100.0
    assert math.isnan(change_pct(0.0, 1.0))
    out = change_pct(np.array([1.0, 0.0, 4.0]), np.array([2.0, 1.0, 1.0]))
    assert out[0] == 100.0 and math.isnan(out[1]) and out[2] == -75.0
    # the same numbers as the copies in control/optimize/scenarios: 100 (a - b) / b
    b, a = np.array([0.5709, 0.2827]), np.array([1e-9, 0.9])
    with np.errstate(divide="ignore", invalid="ignore"):
        np.testing.assert_array_equal(change_pct(b, a), 100.0 * (a - b) / b)


def test_format_change():
    assert format_change(1.0, 1.123) == "+12.3 % (+1.0 dB)"
    assert format_change(1.0, 0.5) == "-50.0 % (-6.0 dB)"
    assert format_change(2.0, 0.0) == "-100.0 % (-inf dB)"
    assert format_change(0.0, 1.0) == "—" and format_change(1.0, math.nan) == "—"
    assert format_change(1.0, 10.0, digits=2) == "+900.00 % (+20.00 dB)"
    assert format_change(1.0, -1.0) == "-200.0 %"  # a sign change has no dB
    assert format_change(0.5709, 14.67) == "+2469.6 % (+28.2 dB)"  # the issue's +2469 %


def test_change_db_rules():
    assert change_db(1.0, 10.0) == pytest.approx(20.0)
    assert change_db(2.0, 0.0) == -math.inf
    assert math.isnan(change_db(0.0, 1.0)) and math.isnan(change_db(1.0, -1.0))
    assert np.allclose(change_db([1.0, 4.0], [2.0, 1.0]), [20 * math.log10(2), -20 * math.log10(4)])


def test_display_and_ascii_units_and_db_references():
    from activemount.errors import ActivemountError
    from activemount.units import ascii_unit, db_reference, display_unit

    assert display_unit("m/s^2/N") == "m/s²/N" and display_unit("um") == "µm"
    assert display_unit("um/N") == "µm/N" and display_unit("N*m") == "N·m"
    assert display_unit("mum/N") == "mum/N"  # "um" inside a word is not a prefix
    assert ascii_unit("m/s²/N") == "m/s^2/N" and ascii_unit("µm") == "um"
    assert ascii_unit(display_unit("m/s^2/N")) == "m/s^2/N"
    assert db_reference(True, "m/N") == (1.0, "re 1 m/N")
    assert db_reference(True, "m/s^2/N") == (1.0, "re 1 (m/s²)/N")
    v, text = db_reference("1 um/N", "m/N")
    assert v == pytest.approx(1e-6, rel=1e-15) and text == "re 1 µm/N"
    assert db_reference(2.0, "N/m") == (2.0, "re 2 N/m")
    assert db_reference("1 (mm/s^2)/N", "m/s^2/N")[0] == pytest.approx(1e-3, rel=1e-15)
    for bad in ("1 m/s", "-1", "0", "nan", "bogus", False):
        with pytest.raises(ActivemountError, match="^db: "):
            db_reference(bad, "m/N")
