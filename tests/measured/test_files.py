"""activemount.measured.files: untrusted files, an absurd size and a missing file refused in one line."""

import pytest

from activemount import measured
from activemount.errors import ActivemountError
from activemount.measured import load_measurement

GOOD = "freq_hz,P1_re,P1_im\n10,1e-6,2e-7\n20,2e-6,1e-7\n30,1e-6,-1e-7\n"


def test_absurd_size_and_missing_file(tmp_path, monkeypatch, model):
    p = tmp_path / "big.csv"
    p.write_text(GOOD)
    monkeypatch.setattr(measured.files, "MAX_FILE_BYTES", 10)
    with pytest.raises(ActivemountError, match="big.csv: .* exceed the 10-byte limit"):
        load_measurement(p, model)
    with pytest.raises(ActivemountError, match="does not exist"):
        load_measurement(tmp_path / "none.csv", model)
    with pytest.raises(ActivemountError, match="unknown format"):
        (tmp_path / "x.xlsx").write_text("x")
        load_measurement(tmp_path / "x.xlsx", model)
