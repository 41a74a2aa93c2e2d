"""Parameter sweeps: agreement with point evaluations, resume, Dask, metadata, bad input."""

import json

import numpy as np
import pytest
import xarray as xr
from conftest import interrupt_at_chunk

import activemount as am
from activemount.cli import main
from activemount.errors import ActivemountError
from activemount.ranges import parse_range
from activemount.studies.hong2024.cases import run_cases
from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, run_sweep, sweep
from activemount.sweep import compute as sweep_compute
from activemount.sweep import dask as sweep_dask
from activemount.sweep import plan as sweep_plan
from activemount.sweep import run as sweep_run

QUIET = ComputeOptions(progress=False)


@pytest.fixture(scope="module")
def m5():
    return am.Model("paper-5dof")


def test_response_equals_point_evaluations(m5):
    ds = sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:4", "m_1": "1.5 kg:2 kg:3"}, "50:1500:7:log"),
               compute=QUIET)
    assert ds["response_re_m"].dims == ("k_m2z", "m_1", "freq", "position")
    for kv in ds.k_m2z.values[[0, 3]]:
        for mv in ds.m_1.values[[0, 2]]:
            fr = m5.with_params(k_m2z=float(kv), m_1=float(mv)).frequency_response(
                freq=ds.freq.values, force=10.0)
            sel = ds.sel(k_m2z=kv, m_1=mv)
            z = sel["response_re_m"].values + 1j * sel["response_im_m"].values
            assert np.all(np.abs(z - fr.y1) <= 1e-12 * np.abs(fr.y1).max(axis=1)[:, None])
            assert np.allclose(sel["rms_m"].values, fr.rms, rtol=1e-12, atol=0)


def test_cases_equal_run_cases(m5):
    ds = sweep(m5, SweepSpec(["c_m1z=10:40:3"], "400", quantity="cases"), compute=QUIET)
    for cv in ds.c_m1z.values:
        ref = run_cases(m5.with_params(c_m1z=float(cv)), 400.0, 10.0)
        sel = ds.sel(c_m1z=cv, freq=400.0)
        for r in ref:
            row = sel.sel(case=r.case)
            assert row["force_amplitude_n"].item() == pytest.approx(r.control.amplitude_n,
                                                                   rel=1e-12)
            assert row["force_phase_deg"].item() == pytest.approx(r.control.phase_deg,
                                                                 abs=1e-9)
            assert np.allclose(row["rms_after_m"].values, r.rms_after, rtol=1e-9,
                               atol=1e-12 * r.rms_before.max())
        assert np.allclose(sel["rms_before_m"].values, ref[0].rms_before, rtol=1e-12)


def test_modes_equal_modal_analysis(m5):
    ds = sweep(m5, SweepSpec({"k_m1z": "2e6:8e6:3"}, quantity="modes"), compute=QUIET)
    for kv in ds.k_m1z.values:
        ref = m5.with_params(k_m1z=float(kv)).modes().freq_hz
        assert np.allclose(ds["natural_frequency_hz"].sel(k_m1z=kv).values, ref, rtol=1e-10)


def test_sampling_is_seeded_and_lhs_stratified(m5):
    spec = SweepSpec({"k_m2z": "1e5:1e6", "d": "0.01:0.1"}, "400", sample="lhs", count=16,
                     seed=5)
    a = sweep(m5, spec, compute=QUIET)
    b = sweep(m5, spec, compute=QUIET)
    assert a.identical(b) and a["rms_m"].dims[0] == "sample"
    u = (a.k_m2z.values - 1e5) / 9e5
    assert sorted(np.floor(u * 16).astype(int)) == list(range(16))  # one per stratum
    r = sweep(m5, SweepSpec({"k_m2z": "1e5:1e6:log"}, "400", sample="random", count=50,
                            seed=1), compute=QUIET)
    assert r.k_m2z.min() >= 1e5 and r.k_m2z.max() <= 1e6


def test_resume_after_interruption_equals_uninterrupted(m5, tmp_path, monkeypatch):
    spec = SweepSpec({"k_m2z": "1e5:2e6:12"}, "100:900:5")
    out = tmp_path / "run.nc"
    ref = sweep(m5, spec, StoreOptions(tmp_path / "ref.nc", chunk_points=10), QUIET, "test")
    real = interrupt_at_chunk(monkeypatch, 3)
    store = StoreOptions(out, chunk_points=10)
    with pytest.raises(KeyboardInterrupt, match="resume"):
        sweep(m5, spec, store, QUIET, "test")
    assert not out.exists()  # no partial output file
    lines = (tmp_path / "run.nc.parts.zarr/activemount/manifest.jsonl").read_text().splitlines()
    assert [json.loads(ln)["chunk"] for ln in lines[1:]] == [0, 1]  # finished chunks are kept
    monkeypatch.setattr(sweep_compute, "evaluate_chunk", real)
    run = run_sweep(m5, spec, store, QUIET, "test")
    assert (run.chunks, run.chunks_verified, run.points_computed) == (6, 2, 40)
    ds = run.dataset
    assert ds.identical(ref.assign_attrs(ds.attrs))
    assert xr.load_dataset(out, engine="h5netcdf")["rms_m"].equals(ref["rms_m"])
    assert not (tmp_path / "run.nc.parts.zarr").exists()
    assert not (tmp_path / "run.nc.lock").exists()


def test_metadata_round_trips(m5, tmp_path):
    out = tmp_path / "s.nc"
    ds = sweep(m5.with_params(c_m1z=30.0), SweepSpec({"k_m2z": "1e5:2e6:3"}, "400:500:2"),
               StoreOptions(out), QUIET, command="activemount sweep ...")
    back = xr.load_dataset(out, engine="h5netcdf")
    assert back.attrs["topology"] == "paper-5dof"
    assert back.attrs["derivation_hash"] == m5.kernels.DERIVATION_HASH
    assert back.attrs["command"] == "activemount sweep ..."
    assert json.loads(back.attrs["fixed_parameters_si"])["c_m1z"] == 30.0
    assert back.attrs["activemount_version"] == am.__version__
    assert back["response_re_m"].attrs["units"] == "m"
    assert back.attrs["Conventions"].startswith("CF-") and back["rms_m"].attrs["long_name"]
    assert np.array_equal(back["rms_m"].values, ds["rms_m"].values)
    assert (tmp_path / "s.csv").read_text().splitlines()[0].startswith("k_m2z,freq,position")


@pytest.mark.parametrize("processes", [False, True])  # in-process workers (the default) and
def test_dask_local_cluster_equals_in_process(m5, tmp_path, monkeypatch, processes):  # spawned
    pytest.importorskip("distributed")
    monkeypatch.setattr(sweep_dask, "LOCAL_PROCESSES", processes)
    spec = SweepSpec({"k_m2z": "1e5:2e6:6"}, "100:900:4", quantity="cases")
    a = sweep(m5, spec, StoreOptions(chunk_points=8), QUIET, "test")
    local = run_sweep(m5, spec, StoreOptions(tmp_path / "a.zarr", chunk_points=8), QUIET,
                      "test")
    b = run_sweep(m5, spec, StoreOptions(tmp_path / "b.zarr", chunk_points=8),
                  ComputeOptions("local", 2, progress=False), "test")
    assert b.points_computed == 24 and b.chunks == 3
    assert b.dataset.identical(a.assign_attrs(b.dataset.attrs))
    for name in a.data_vars:  # bit for bit, streamed from the workers into the store
        assert b.dataset[name].values.tobytes() == a[name].values.tobytes()
    assert b.content_sha256 == local.content_sha256


def test_dask_tasks_group_chunks_in_order_with_single_ends():
    from activemount.sweep.layout import Layout, Var

    var = Var("x", ("position",), (2,), {})  # 3 variables x 50 x 10000 x 2 float64: 24 MB
    lay = Layout(("k", "freq"), (1000, 10000), (50, 10000), [var] * 3, [])
    assert lay.chunk_nbytes == 24_000_000
    for n in (0, 1, 3, 4, 5, 7, 20, 21, 200):
        tasks = sweep_dask._dask_tasks(lay.chunk_nbytes, list(range(n)), 2)
        assert [i for t in tasks for i in t] == list(range(n))  # every chunk once, in order
        assert all(len(t) == 1 for t in tasks[:2] + tasks[-4:])
        assert max(map(len, tasks), default=1) <= 2  # 64 MiB holds two 24 MB chunks
    assert len(sweep_dask._dask_tasks(lay.chunk_nbytes, list(range(200)), 2)) == 2 + 97 + 4
    lay.dtype = "<f4"  # 12 MB chunks: up to DASK_GROUP_MAX
    assert max(map(len, sweep_dask._dask_tasks(lay.chunk_nbytes, list(range(40)), 2))) \
        == sweep_dask.DASK_GROUP_MAX


def test_dask_grouped_tasks_equal_in_process_and_malformed_groups_are_refused(m5, tmp_path,
                                                                             monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(sweep_dask, "LOCAL_PROCESSES", False)
    spec = SweepSpec({"k_m2z": "1e5:2e6:6"}, "100:900:4", quantity="response")
    dask2 = ComputeOptions("local", 2, progress=False)

    def store(name):  # 12 chunks of 2 points
        return StoreOptions(tmp_path / name, chunk_points=2)

    seen = []
    real_tasks = sweep_dask._dask_tasks
    monkeypatch.setattr(sweep_dask, "_dask_tasks",
                        lambda *a: seen.append(real_tasks(*a)) or list(seen[-1]))
    local = run_sweep(m5, spec, store("a.zarr"), QUIET, "test")
    b = run_sweep(m5, spec, store("b.zarr"), dask2, "test")
    assert b.chunks == 12 and max(map(len, seen[0])) == sweep_dask.DASK_GROUP_MAX
    assert b.content_sha256 == local.content_sha256
    for name in local.dataset.data_vars:
        assert b.dataset[name].values.tobytes() == local.dataset[name].values.tobytes()

    real = sweep_dask._worker_chunks
    monkeypatch.setattr(sweep_dask, "_worker_chunks",  # a group comes back one chunk short
                        lambda *a: r[:-1] if len(r := real(*a)) > 1 else r)
    # whichever group finishes first is refused, with its chunks named
    with pytest.raises(ActivemountError,
                       match=r"chunks \[(2, 3, 4, 5\] came back malformed \(list of 3"
                             r"|6, 7\] came back malformed \(list of 1)\)"):
        run_sweep(m5, spec, store("c.zarr"), dask2, "test")


@pytest.mark.parametrize("enabled", [True, False])
def test_import_dask_pauses_the_collector_for_the_import_only(enabled):
    pytest.importorskip("distributed")
    import subprocess
    import sys

    code = ("import gc, sys; from activemount import sweep as sw; seen = []; "
            f"gc.enable() if {enabled} else gc.disable(); "
            "gc.callbacks.append(lambda phase, info: seen.append(phase)); sw.import_dask(); "
            "print('distributed' in sys.modules, gc.isenabled(), len(seen))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["True", str(enabled), "0"]  # imported, the collector as it was, no pass


def test_import_dask_reads_the_same_configuration_and_restores_yaml():
    """The import through libyaml gives dask the configuration its own import gives, and
    leaves ``yaml.safe_load`` as it was."""
    pytest.importorskip("distributed")
    import subprocess
    import sys

    dump = "import json, dask; print(json.dumps(dask.config.config, sort_keys=True, default=str))"
    ours = subprocess.run([sys.executable, "-c", (
        "import yaml; saved = yaml.safe_load; from activemount import sweep as sw; "
        "sw.import_dask(); assert yaml.safe_load is saved; " + dump)],
        capture_output=True, text=True, check=True).stdout
    plain = subprocess.run([sys.executable, "-c", "import distributed; " + dump],
                           capture_output=True, text=True, check=True).stdout
    assert len(ours) > 1000 and ours == plain


def test_sweeps_run_on_base_pages_and_restore_numpy_setting(m5, monkeypatch):
    """Huge-page advice is off while any sweep computes (nested or concurrent ones too), back
    as it was after the last, and untouched when NUMPY_MADVISE_HUGEPAGE is the user's."""
    setter = pytest.importorskip("numpy._core.multiarray")._set_madvise_hugepage

    def state():
        prev = setter(False)
        setter(prev)
        return prev

    seen = []
    real = sweep_run.compute_chunk
    monkeypatch.setattr(sweep_run, "compute_chunk", lambda *a: seen.append(state()) or real(*a))
    monkeypatch.delenv("NUMPY_MADVISE_HUGEPAGE", raising=False)
    before = setter(True)
    try:
        with sweep_run.small_pages():
            assert state() is False
            sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:2"}, "400"), compute=QUIET)
            assert state() is False  # the outer one still runs
        assert state() is True and seen == [False]
        monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")
        sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:2"}, "400"), compute=QUIET)
        assert seen == [False, True]
    finally:
        setter(before)


def test_workers_capped_to_the_cores_unless_forced():
    cores = __import__("os").cpu_count()
    def capped(scheduler, workers, forced):
        return ComputeOptions(scheduler, workers, forced).capped_workers()

    with pytest.warns(RuntimeWarning, match=f"capped to the {cores} cores"):
        assert capped("local", cores + 5, False) == cores
    assert capped("local", cores + 5, True) == cores + 5
    assert capped(None, 1, False) == 1
    threads = __import__("numba").config.NUMBA_NUM_THREADS
    for forced in (False, True):  # in process: the kernel threads Numba has, forced or not
        with pytest.warns(RuntimeWarning, match=f"capped to the {threads} kernel threads"):
            assert capped(None, threads + 3, forced) == threads
    assert capped("tcp://10.0.0.1:8786", cores + 5, False) == cores + 5  # remote: its own


@pytest.mark.parametrize("vary,freq,needle", [
    ({"k_m2": "1:2:3"}, "400", "did you mean 'k_m2z'"),
    ({"k_m2z": "2e6:1e5:3"}, "400", "reversed"),
    ({"k_m2z": "1e5:1e5:3"}, "400", "reversed"),
    ({"k_m2z": "1e5:2e6:0"}, "400", "N must be >= 1"),
    ({"k_m2z": "0:2e6:3:log"}, "400", "log scale"),
    ({"k_m2z": "1e5:2e6"}, "400", "START:STOP:N"),
    ({"k_m2z": "1e5:2e6:x"}, "400", "integer"),
    ({"m_1": "-1:2:3"}, "400", "must be > 0"),
    ({"m_1": "1 parsec:2 kg:3"}, "400", "not a mass"),
    ({"k_m2z": "1e5:2e6:3"}, "0:400:3", "> 0 Hz"),
])
def test_bad_ranges(m5, vary, freq, needle):
    with pytest.raises(ActivemountError, match=needle) as exc:
        sweep(m5, SweepSpec(vary, freq), compute=QUIET)
    assert "\n" not in str(exc.value)


def test_memory_guard_and_existing_output(m5, tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_plan, "_available_memory", lambda: 1000)
    with pytest.raises(ActivemountError, match="GiB"):
        sweep(m5, SweepSpec({"k_m2z": "1e5:2e6:10"}, "1:100:10"), compute=QUIET)
    monkeypatch.undo()
    out = tmp_path / "o.nc"
    three, four = SweepSpec({"k_m2z": "1e5:2e6:3"}, "400"), SweepSpec({"k_m2z": "1e5:2e6:4"}, "400")
    sweep(m5, three, StoreOptions(out), QUIET, "a")
    before = out.read_bytes()
    with pytest.raises(ActivemountError, match="`overwrite`"):
        sweep(m5, four, StoreOptions(out), QUIET)
    assert out.read_bytes() == before
    # the same command again returns the finished result without recomputing
    again = sweep(m5, three, StoreOptions(out), QUIET, "a")
    assert again.sizes["k_m2z"] == 3
    sweep(m5, four, StoreOptions(out, overwrite=True), QUIET)


def test_sweep_cli(capsys, tmp_path):
    out = tmp_path / "c.nc"
    code = main(["sweep", "--vary", "k_m2z=0.1 kN/mm:2 kN/mm:4:log", "--freq", "200:600:3",
                 "--quantity", "control-force", "--out", str(out), "--no-progress", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["points"] == 12 and out.exists()
    ds = xr.load_dataset(out, engine="h5netcdf")
    assert ds.attrs["command"].startswith("activemount")
    for argv, needle in ((["--vary", "foo=1:2:3"], "unknown parameter"),
                         (["--vary", "k_m2z"], "NAME=START"),
                         (["--quantity", "power"], "--quantity"),
                         (["--out", "x.txt"], "--out"),
                         (["--workers", "0"], "--workers")):
        code = main(["sweep", "--no-progress", *argv] if "--vary" in argv else
                    ["sweep", "--no-progress", "--vary", "k_m2z=1e5:2e6:3", *argv])
        err = capsys.readouterr().err
        assert code == 2 and needle in err and err.count("\n") == 1, err


# --- property-based: option parsing never reaches a traceback ---------------------------------
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as hs  # noqa: E402

_NUM = hs.one_of(hs.sampled_from(["0", "1", "-1", "1e5", "2e6", "1e308", "-1e308", "1e-300",
                                  "nan", "inf", "-inf", "", " ", "x", "1e5 N/m", "2 kN/mm",
                                  "3 kg", "0x10", "1_000"]),
                 hs.floats(allow_nan=True, allow_infinity=True).map(repr))
_N = hs.sampled_from(["1", "2", "3", "0", "-2", "1.5", "x", "1000000000000", ""])
_RANGE = hs.one_of(
    hs.builds(lambda a, b, n, s: f"{a}:{b}:{n}{s}", _NUM, _NUM, _N,
              hs.sampled_from(["", ":log", ":lin", ":LOG", ":foo", ":"])),
    hs.builds(lambda a, b: f"{a}:{b}", _NUM, _NUM), _NUM,
    hs.text(alphabet=":0123456789.eE-+ logkNm/", max_size=16))


@given(_RANGE)
@settings(max_examples=300, deadline=None)
def test_parse_range_is_a_range_or_one_line_error(text):
    try:
        r = parse_range(text, "vary['k_m2z']", "stiffness")
    except ActivemountError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("vary['k_m2z']: ")
        return
    assert np.isfinite(r.start) and np.isfinite(r.stop)
    assert r.n is None or r.n >= 1
    if r.n and r.n > 1:
        assert r.start < r.stop
    if r.log:
        assert r.start > 0


_PARAM = hs.sampled_from(["k_m2z", "m_1", "l_s2", "c_m1z", "d", "k_m2", "", "K_M2Z"])


_GOOD = hs.sampled_from(["k_m2z=1e5:2e6:3", "m_1=1.5 kg:2 kg:2", "c_m1z=10:40:2:log",
                         "d=0.01:0.1:2", "k_m2z=0.1 kN/mm:2 kN/mm:2:log"])


@given(vary=hs.lists(hs.one_of(_GOOD, _GOOD, hs.builds(lambda p, r: f"{p}={r}", _PARAM, _RANGE)),
                     max_size=3),
       freq=hs.one_of(_RANGE, hs.sampled_from(["400", "100:900:3", "50:1000:4:log"])),
       sample=hs.sampled_from(["grid", "random", "lhs"]),
       count=hs.one_of(hs.none(), hs.none(),
                       hs.sampled_from(["1", "3", "0", "-5", "x", "3000000000"])),
       quantity=hs.sampled_from(["response", "cases", "modes", "control-force", "power"]),
       extra=hs.sampled_from([[], [], [], ["--dtype", "float32"], ["--complex", "magphase"],
                              ["--positions", "P1,P1"], ["--positions", "P9"],
                              ["--workers", "0"], ["--scheduler", "not a url"],
                              ["--table", "parquet"], ["--out", "x.txt"]]))
@settings(max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_sweep_options_give_a_result_or_one_line_error(capsys, vary, freq, sample, count,
                                                       quantity, extra):
    argv = ["sweep", "--no-progress", "--json", "--freq", freq, "--sample", sample,
            "--quantity", quantity, *extra]
    for v in vary:
        argv += ["--vary", v]
    if count is not None:
        argv += ["--count", count]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors (one line, see cli._Parser)
        code = exc.code
    cap = capsys.readouterr()
    event(f"exit {code}")
    assert code in (0, 2), (argv, cap.err)
    if code == 2:
        lines = [ln for ln in cap.err.splitlines() if "warning" not in ln]
        assert len(lines) == 1 and lines[0].startswith("activemount"), (argv, cap.err)
        assert "Traceback" not in cap.err
    else:
        doc = json.loads(cap.out)
        assert doc["points"] >= 1 and doc["out"] is None


@given(vary=hs.lists(_GOOD, max_size=2, unique_by=lambda v: v.split("=")[0]),
       freq=hs.sampled_from(["400", "100:900:3", "50:1000:4:log"]),
       sample=hs.sampled_from(["grid", "random", "lhs"]), count=hs.integers(1, 4),
       quantity=hs.sampled_from(["response", "cases", "modes", "control-force"]),
       dtype=hs.sampled_from(["float64", "float32"]),
       complex_as=hs.sampled_from([None, "reim", "magphase"]))
@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
def test_valid_sweep_options_give_the_requested_dataset(capsys, vary, freq, sample, count,
                                                        quantity, dtype, complex_as):
    argv = ["sweep", "--no-progress", "--json", "--freq", freq, "--sample", sample,
            "--quantity", quantity, "--dtype", dtype, "--positions", "P1,P4"]
    for v in vary:
        argv += ["--vary", v]
    if sample != "grid":
        argv += ["--count", str(count)]
    if complex_as:
        argv += ["--complex", complex_as]
    code = main(argv)
    cap = capsys.readouterr()
    assert code == 0, (argv, cap.err)
    doc = json.loads(cap.out)
    sets = count if sample != "grid" else int(np.prod([int(v.split(":")[2]) for v in vary]))
    nf = 1 if quantity == "modes" else int(freq.split(":")[2]) if ":" in freq else 1
    assert doc["points"] == sets * nf
    names = set(doc["variables"])
    if quantity == "response":
        want = ({"response_amp_m", "response_phase_deg"} if complex_as == "magphase" else
                {"response_re_m", "response_im_m"}) | {"rms_m"}
        assert names == want
    elif quantity != "modes":
        pair = {"force_re_n", "force_im_n"} if complex_as == "reim" else \
            {"force_amplitude_n", "force_phase_deg"}
        assert pair <= names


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
    assert (tmp_path / "y.csv").read_text().startswith("k_m2z,freq,position")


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


@pytest.mark.parametrize("argv,needle", [
    (["--vary", "l_s2=-0.1:0.1:3"], "not finite at l_s2=0, freq=400 Hz"),
    (["--vary", "k_m2z=1e5:1e6:3", "--force", "1e308"], "not finite at k_m2z=100000"),
    (["--vary", "k_m2z=1e5:1e6:3", "--freq", "1e300"], "freq=1e+300 Hz"),
    (["--vary", "k_m2z=1e5:1e6:3", "--force", "1e100", "--dtype", "float32"],
     "not finite in float32"),
])
def test_non_finite_results_are_never_written(tmp_path, capsys, argv, needle):
    out = tmp_path / "n.nc"
    code = main(["sweep", "--no-progress", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []  # no store, no table, no lock


@pytest.mark.parametrize("argv,needle", [
    (["--vary", "k_m2z=1e5:1e6:1000000000000"], "1,000,000,000,000 values need"),
    (["--vary", "k_m2z=1e5:1e6:100000", "--freq", "1:1000:100000"],
     "the result needs 1.34e+03 GiB in memory"),
    (["--sample", "random", "--count", "3000000000", "--quantity", "modes",
      "--vary", "k_m2z=1e5:1e6"], "stream it to a store with --out"),
    (["--sample", "random", "--count", "3000000000", "--quantity", "modes",
      "--vary", "k_m2z=1e5:1e6", "--out", "OUT"], "GiB of disk"),
    (["--vary", "k_m2z=1e5:1e6:3", "--scheduler", "not a url"], "not a Dask scheduler"),
    (["--vary", "k_m2z=1e5:1e6:3", "--count", "5"], "--count: only with --sample"),
    (["--vary", "k_m2z=1e5:1e6:3", "--vary", "k_m2z=1:2:3"], "k_m2z is given twice"),
    (["--vary", "k_m2z=1e5:1e6:3", "--positions", "P1,P1"], "given twice"),
    (["--vary", "k_m2z=1e5:1e6:3", "--out", "OUT.txt"], "must end in .zarr"),
])
def test_requests_refused_before_any_allocation(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.setattr(sweep_plan, "_free_disk", lambda path: 50 * 2**30)
    monkeypatch.setattr(sweep_plan, "_available_memory", lambda: 16 * 2**30)
    argv = [str(tmp_path / "big.zarr") if a == "OUT" else
            str(tmp_path / "big.txt") if a == "OUT.txt" else a for a in argv]
    code = main(["sweep", "--no-progress", *argv])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_cli_reports_resume_and_finished_runs(tmp_path, capsys):
    out = tmp_path / "r.zarr"
    argv = ["sweep", "--vary", "k_m2z=1e5:2e6:6", "--freq", "100:900:5", "--chunk-points",
            "10", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert "resumed" not in first and f"wrote {out}" in first and "compressed" in first
    assert main(argv) == 0
    again = capsys.readouterr().out
    assert "already done" in again and "0 points computed" in again
    (out / "rms_m" / "1.0.0").write_bytes(b"")
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert "resumed: 2 of 3 chunks verified" in cap.out and "10 points computed" in cap.out
    assert cap.err.count("failed verification") == 1
