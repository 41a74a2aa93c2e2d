"""activemount.sweep.table: the flat table beside a sweep's output, never replacing a foreign one."""

import pytest

from activemount.cli import main


def test_table_none_and_foreign_table_are_left_alone(m5, tmp_path, capsys):
    mine = tmp_path / "x.csv"
    mine.write_text("my own data\n")
    base = ["sweep", "--vary", "k_m2z=1e5:2e6:3", "--no-progress", "--out",
            str(tmp_path / "x.nc")]
    assert main(base + ["--table", "none"]) == 0
    out = capsys.readouterr().out
    assert mine.read_text() == "my own data\n" and "table: no table (--table none)" in out
    # a fresh sweep next to an unrelated table refuses to replace it
    base[-1] = str(tmp_path / "y.zarr")
    (tmp_path / "y.csv").write_text("keep\n")
    assert main(base) == 2
    err = capsys.readouterr().err
    assert "--table" in err and "y.csv exists" in err and err.count("\n") == 1
    assert (tmp_path / "y.csv").read_text() == "keep\n" and not (tmp_path / "y.zarr").exists()
    assert main(base + ["--overwrite"]) == 0
    assert "table: y.csv (18 rows)" in capsys.readouterr().out
    assert (tmp_path / "y.csv").read_text().startswith("k_m2z,freq_hz,position")


def test_parquet_without_pyarrow_is_an_error_before_any_work(tmp_path, capsys):
    try:
        import pyarrow  # noqa: F401
        pytest.skip("pyarrow is installed")
    except ImportError:
        pass
    code = main(["sweep", "--vary", "k_m2z=1e5:2e6:3", "--no-progress", "--table", "parquet",
                 "--out", str(tmp_path / "p.nc")])
    err = capsys.readouterr().err
    assert code == 2 and "pyarrow" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []
