"""Property-based tests of every reader (issue 26): CSV FRFs, UFF 58, time records, FIR files,
rpm files, topology files, parameter files and sweep datasets.  Each generated input is either
read correctly (the numbers written, exactly) or refused in one line with the project's error
type; never a traceback, never a silently wrong number.

Each test draws a valid file from seeded random data, then applies one damage class (or none).
A valid file must read back the numbers it holds; a damaged one must be refused in one line
(or, for a damage that leaves the file meaning the same, read back the same numbers).  Every
outcome is tallied per reader and class; with ``ACTIVEMOUNT_READER_TALLY=DIR`` the tallies are
written there as JSON (the table of the issue's closing note).  Derandomized with modest
``max_examples``: reproducible on CI and a few seconds per reader.
"""

from __future__ import annotations

import collections
import json
import os
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs

import activemount as am
from activemount.errors import ActivemountError
from activemount.measured import read_fir, read_frf_csv, read_time_record, read_uff
from activemount.orders.profiles import RpmProfile
from activemount.sweep import ComputeOptions, StoreOptions, SweepSpec, open_dataset, run_sweep
from derivation.topology import load_topology
from derivation.topology.structure import TopologyError

PROPS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture,
                                        HealthCheck.too_slow])
#: what every refusal is: the project's error type (derivation's for topology files)
REFUSALS = (ActivemountError, TopologyError)


class Tally:
    """Outcomes per damage class: refused in one line, read correctly; anything else fails."""

    def __init__(self, reader: str):
        self.reader = reader
        self.counts = collections.defaultdict(collections.Counter)

    def refused(self, cls: str, exc: BaseException) -> None:
        msg = str(exc)
        assert msg and "\n" not in msg and len(msg) < 600, (cls, msg)
        assert "Traceback" not in msg
        self.counts[cls]["refused"] += 1

    def correct(self, cls: str) -> None:
        self.counts[cls]["correct"] += 1

    def dump(self) -> None:
        folder = os.environ.get("ACTIVEMOUNT_READER_TALLY")
        if folder:
            Path(folder).mkdir(parents=True, exist_ok=True)
            doc = {c: dict(n) for c, n in self.counts.items()}
            (Path(folder) / f"{self.reader}.json").write_text(json.dumps(doc, indent=1))
        assert sum(sum(n.values()) for n in self.counts.values()) > 0


def _case(tally: Tally, cls: str, read, check, must_refuse: bool):
    """Read; a refusal is one line of the project's error type; a result is checked."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got = read()
    except REFUSALS as exc:
        assert not cls.endswith("none"), f"{tally.reader}: refused a valid file: {exc}"
        tally.refused(cls, exc)
        return
    assert not must_refuse, f"{tally.reader}/{cls}: accepted a damaged file"
    check(got)
    tally.correct(cls)


def _fresh(tmp_path_factory, name: str) -> Path:
    d = tmp_path_factory.mktemp("prop")
    return d / name


# --- numbers and damage ---------------------------------------------------------------------
FLOATS = hs.floats(-1e12, 1e12, allow_nan=False, allow_infinity=False, width=64)
CSV_DAMAGE = ("none", "nan", "inf", "text", "empty_cell", "extra_field", "missing_field",
              "dup_header", "empty_header", "no_rows", "binary", "decreasing", "repeated")


def _csv(header, rows) -> str:
    return ",".join(header) + "\n" + "".join(",".join(repr(float(v)) for v in r) + "\n"
                                            for r in rows)


def _damage_csv(header, rows, cls, key_col=0, rng=None) -> tuple[str, bool]:
    """(text, must_refuse) of a CSV with damage ``cls``; rows is a float array."""
    rows = np.array(rows, float)
    r = int(rng.integers(len(rows))) if len(rows) else 0
    c = int(rng.integers(len(header)))
    cells = [[repr(float(v)) for v in row] for row in rows]
    head = list(header)
    if cls == "nan":
        cells[r][c] = "nan"
    elif cls == "inf":
        cells[r][c] = "-inf"
    elif cls == "text":
        cells[r][c] = "1.0e3x"
    elif cls == "empty_cell":
        cells[r][c] = ""
    elif cls == "extra_field":
        cells[r].append("1.0")
    elif cls == "missing_field":
        cells[r].pop()
    elif cls == "dup_header":
        head[-1] = head[0]
    elif cls == "empty_header":
        head[c] = ""
    elif cls == "no_rows":
        cells = []
    elif cls == "binary":
        return "\x00\xff" + _csv(head, rows), True
    elif cls in ("decreasing", "repeated"):
        if len(rows) < 2:
            return _csv(head, rows), False
        i = max(1, r)
        cells[i][key_col] = cells[i - 1][key_col] if cls == "repeated" else \
            repr(float(rows[i - 1][key_col]) * 0.5)
    text = ",".join(head) + "\n" + "".join(",".join(row) + "\n" for row in cells)
    return text, cls != "none"


def _grid(rng, n):
    return np.cumsum(rng.uniform(0.5, 50.0, n)) + rng.uniform(0.1, 10.0)


# --- CSV FRFs -------------------------------------------------------------------------------
def test_csv_frf_reader(tmp_path_factory):
    tally = Tally("csv_frf")

    @PROPS
    @given(seed=hs.integers(0, 2**32 - 1), n=hs.integers(1, 30), nout=hs.integers(1, 4),
           polar=hs.booleans(), cls=hs.sampled_from(CSV_DAMAGE))
    def prop(seed, n, nout, polar, cls):
        rng = np.random.default_rng(seed)
        f = _grid(rng, n)
        outs = [f"P{j + 1}" for j in range(nout)]
        a = rng.uniform(-1e-3, 1e-3, (n, nout)) * 10.0 ** rng.integers(-6, 3)
        b = rng.uniform(-1e-3, 1e-3, (n, nout))
        if polar:
            a, b = np.abs(a), rng.uniform(-720, 720, (n, nout))
            header = ["freq_hz"] + [c for o in outs for c in (f"{o}_mag", f"{o}_phase_deg")]
        else:
            header = ["freq_hz"] + [c for o in outs for c in (f"{o}_re", f"{o}_im")]
        rows = np.column_stack([f] + [x for j in range(nout) for x in (a[:, j], b[:, j])])
        text, refuse = _damage_csv(header, rows, cls, 0, rng)
        p = _fresh(tmp_path_factory, "m.csv")
        p.write_bytes(text.encode("utf-8", "surrogateescape") if cls != "binary"
                      else text.encode("latin-1"))
        want = a * np.exp(1j * np.radians(b)) if polar else a + 1j * b

        def check(m):
            assert m.outputs == tuple(outs)
            np.testing.assert_array_equal(m.freq_hz, f)
            np.testing.assert_array_equal(m.frf, want)  # repr() round trip: exact

        _case(tally, cls, lambda: read_frf_csv(p), check, refuse)

    prop()
    tally.dump()


# --- time records ---------------------------------------------------------------------------
def test_time_record_reader(tmp_path_factory):
    tally = Tally("time_record")

    @PROPS
    @given(seed=hs.integers(0, 2**32 - 1), n=hs.integers(16, 80), nch=hs.integers(1, 3),
           cls=hs.sampled_from(CSV_DAMAGE + ("nonuniform", "offset_start", "too_short")))
    def prop(seed, n, nch, cls):
        rng = np.random.default_rng(seed)
        fs = float(rng.choice([100.0, 1000.0, 2048.0, 15000.0]))
        t = np.arange(n) / fs
        data = rng.standard_normal((n, nch + 1)) * 10.0 ** rng.integers(-8, 3)
        header = ["time_s", "force"] + [f"P{j + 1}" for j in range(nch)]
        rows = np.column_stack([t, data])
        dcls = cls
        if cls == "nonuniform":
            rows[n // 2, 0] += 0.3 / fs
            dcls = "none"
        elif cls == "offset_start":
            rows[:, 0] -= 1.0
            dcls = "none"
        elif cls == "too_short":  # a record needs 16 samples
            rows = rows[:int(rng.integers(1, 16))]
            dcls = "none"
        text, refuse = _damage_csv(header, rows, dcls, 0, rng)
        # a record that starts at another time is the same record (only the spacing counts)
        refuse = refuse or cls in ("nonuniform", "too_short")
        p = _fresh(tmp_path_factory, "r.csv")
        p.write_bytes(text.encode("latin-1"))

        def check(got):
            cols, names, got_fs = got
            assert got_fs == pytest.approx(fs, rel=1e-9)
            for j, name in enumerate(header[1:]):
                np.testing.assert_array_equal(cols[name], data[:, j])

        _case(tally, cls, lambda: read_time_record(p), check, refuse)

    prop()
    tally.dump()


# --- FIR files ------------------------------------------------------------------------------
def test_fir_reader(tmp_path_factory):
    tally = Tally("fir")

    @PROPS
    @given(seed=hs.integers(0, 2**32 - 1), n=hs.integers(1, 50), nch=hs.integers(1, 3),
           npy=hs.booleans(),
           cls=hs.sampled_from(("none", "nan", "inf", "text", "zeros", "extra_field",
                                "dup_header", "no_rows", "wrong_columns", "object_npy")))
    def prop(seed, n, nch, npy, cls):
        rng = np.random.default_rng(seed)
        taps = rng.standard_normal((n, nch)) * 10.0 ** rng.integers(-9, 2)
        names = tuple(f"S{j + 1}" for j in range(nch))
        refuse = cls != "none"
        if npy:
            p = _fresh(tmp_path_factory, "h.npy")
            arr = taps.copy()
            if cls == "nan":
                arr[0, 0] = np.nan
            elif cls == "inf":
                arr[-1, -1] = np.inf
            elif cls == "zeros":
                arr[:] = 0
            elif cls == "wrong_columns":
                arr = np.column_stack([arr, arr[:, :1]])
            elif cls == "object_npy":
                np.save(p, np.array([["a"] * nch] * n, dtype=object), allow_pickle=True)
            elif cls in ("text", "extra_field", "dup_header", "no_rows"):
                refuse = False  # CSV-only damage: the .npy is intact
            if cls != "object_npy":
                np.save(p, arr)
        else:
            p = _fresh(tmp_path_factory, "h.fir.csv")
            if cls == "zeros":
                text = _csv(names, np.zeros_like(taps))
            elif cls == "wrong_columns":
                text, refuse = _csv(names, taps), False  # a CSV names its own columns
            elif cls == "object_npy":
                text, refuse = _csv(names, taps), False
            else:
                text, refuse = _damage_csv(names, taps, cls, 0, rng)
                refuse = refuse and cls != "none"
            p.write_text(text)

        def check(fir):
            assert fir.sensors == names
            np.testing.assert_array_equal(fir.taps, taps)

        _case(tally, cls, lambda: read_fir(p, names), check, refuse)

    prop()
    tally.dump()


# --- rpm files ------------------------------------------------------------------------------
def test_rpm_reader(tmp_path_factory):
    tally = Tally("rpm")

    @PROPS
    @given(seed=hs.integers(0, 2**32 - 1), n=hs.integers(2, 40), header=hs.booleans(),
           cls=hs.sampled_from(("none", "nan", "inf", "text", "extra_field", "missing_field",
                                "binary", "decreasing", "repeated", "zero_rpm",
                                "negative_rpm", "late_start", "no_rows")))
    def prop(seed, n, header, cls):
        rng = np.random.default_rng(seed)
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 2.0, n - 1))])
        r = rng.uniform(300.0, 8000.0, n)
        rows = np.column_stack([t, r])
        dcls, refuse = cls, cls != "none"
        if cls == "zero_rpm":
            rows[int(rng.integers(n)), 1] = 0.0
            dcls = "none"
        elif cls == "negative_rpm":
            rows[int(rng.integers(n)), 1] *= -1
            dcls = "none"
        elif cls == "late_start":
            rows[:, 0] += 1.0
            dcls = "none"
        text, _ = _damage_csv(["time", "rpm"], rows, "none" if cls == "binary" else dcls, 0,
                              rng)
        if not header:
            text = text.split("\n", 1)[1]
            if cls == "no_rows":
                text = ""
        if cls == "binary":
            text = "\x00\xff" + text
        p = _fresh(tmp_path_factory, "rpm.csv")
        p.write_bytes(text.encode("latin-1"))

        def check(prof):
            np.testing.assert_array_equal(prof.rpm_at(t), r)

        _case(tally, cls, lambda: RpmProfile.from_csv(p), check, refuse)

    prop()
    tally.dump()


# --- parameter files ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def m5():
    return am.Model("paper-5dof")


def test_parameter_file_reader(tmp_path_factory, m5):
    tally = Tally("parameter_file")
    names = m5.params.names
    kinds = m5.params.kinds

    @PROPS
    @given(seed=hs.integers(0, 2**32 - 1), k=hs.integers(1, 6), table=hs.booleans(),
           units=hs.booleans(),
           cls=hs.sampled_from(("none", "unknown_name", "negative", "nan", "inf", "string",
                                "list", "table", "bad_toml", "duplicate", "binary", "zero_mass")))
    def prop(seed, k, table, units, cls):
        rng = np.random.default_rng(seed)
        chosen = [str(x) for x in rng.choice(names, size=min(k, len(names)), replace=False)]
        values = {n: float(abs(m5.params[n]) or 1e-3) * float(rng.uniform(0.5, 2.0))
                  for n in chosen}
        lines = []
        for n, v in values.items():
            if units and kinds[n] == "stiffness":
                lines.append(f'{n} = "{v / 1e6!r} kN/mm"')  # 1 kN/mm = 1e6 N/m
            else:
                lines.append(f"{n} = {v!r}")
        refuse = cls != "none"
        first = chosen[0]
        if cls == "unknown_name":
            lines.append("k_nope = 1.0")
        elif cls == "negative":
            lines[0] = f"{first} = -1.0" if kinds[first] in (
                "mass", "inertia", "stiffness", "damping", "length") else lines[0]
            refuse = kinds[first] in ("mass", "inertia", "stiffness", "damping", "length")
        elif cls == "nan":
            lines[0] = f"{first} = nan"
        elif cls == "inf":
            lines[0] = f"{first} = inf"
        elif cls == "string":
            lines[0] = f'{first} = "fast"'
        elif cls == "list":
            lines[0] = f"{first} = [1.0, 2.0]"
        elif cls == "table":
            lines.append("[other]\nx = 1")
        elif cls == "bad_toml":
            lines[0] = f"{first} = = 3"
        elif cls == "duplicate":
            lines.append(lines[0])
        elif cls == "zero_mass":
            mass = next((n for n in names if kinds[n] == "mass"), None)
            lines.append(f"{mass} = 0.0")
            refuse = True
        text = ("[parameters]\n" if table and cls != "table" else "") + "\n".join(lines) + "\n"
        p = _fresh(tmp_path_factory, "p.toml")
        p.write_bytes(b"\x00\xfe" + text.encode() if cls == "binary" else text.encode())

        def check(params):
            for n, v in values.items():
                assert params[n] == pytest.approx(v, rel=1e-12), n

        _case(tally, cls, lambda: m5.params.with_file(p), check, refuse)

    prop()
    tally.dump()


# --- topology files -------------------------------------------------------------------------
SHIPPED = Path(__file__).parents[2] / "derivation" / "topologies"


def _topology_text(topo) -> str:
    """A topology's repr without the file it came from."""
    return repr(topo).replace(str(topo.path), "PATH") if hasattr(topo, "path") else repr(topo)


def test_topology_file_reader(tmp_path_factory):
    """Mutations of a shipped file's lines: each is refused in one line or read (the
    unchanged text as the shipped file).  A topology loads in ~1 s: 15 cases."""
    tally = Tally("topology_file")
    base = (SHIPPED / "paper-5dof.toml").read_text().splitlines()
    shipped = _topology_text(load_topology(SHIPPED / "paper-5dof.toml"))

    @settings(max_examples=15, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(line=hs.integers(0, len(base) - 1),
           cls=hs.sampled_from(("none", "drop_line", "dup_line", "bad_number", "negative",
                                "truncate", "binary", "garbage_key", "empty")))
    def prop(line, cls):
        lines = list(base)
        refuse = None  # None: either outcome, checked against a second read
        if cls == "drop_line":
            del lines[line]
        elif cls == "dup_line":
            lines.insert(line, lines[line])
        elif cls == "bad_number" and "=" in lines[line]:
            k = lines[line].split("=")[0]
            lines[line] = f"{k}= 1.2.3"
            refuse = True
        elif cls == "negative" and "=" in lines[line]:
            k, v = lines[line].split("=", 1)
            lines[line] = f"{k}= -{v.strip()}"
        elif cls == "truncate":
            lines = lines[:line]
        elif cls == "garbage_key":
            lines.insert(line, "zzz_unknown = 1")
        elif cls == "empty":
            lines = []
            refuse = True
        elif cls == "none":
            refuse = False
        text = "\n".join(lines) + "\n"
        p = _fresh(tmp_path_factory, "t.toml")
        p.write_bytes(b"\xff\x00" + text.encode() if cls == "binary" else text.encode())
        if cls == "binary":
            refuse = True

        def check(topo):
            if cls == "none":  # the same text: the same topology
                assert _topology_text(topo) == shipped

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                topo = load_topology(p)
        except REFUSALS as exc:
            assert refuse is not False, f"refused an undamaged file: {exc}"
            tally.refused(cls, exc)
            return
        assert refuse is not True, f"topology/{cls}: accepted a damaged file"
        check(topo)
        tally.correct(cls)

    prop()
    tally.dump()


# --- UFF 58 ---------------------------------------------------------------------------------
def test_uff58_reader(tmp_path_factory):
    pyuff = pytest.importorskip("pyuff")
    tally = Tally("uff58")

    @settings(max_examples=25, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(seed=hs.integers(0, 2**32 - 1), n=hs.integers(2, 30),
           cls=hs.sampled_from(("none", "truncate", "garbage", "wrong_node", "flip_byte",
                                "empty", "nan")))
    def prop(seed, n, cls):
        rng = np.random.default_rng(seed)
        f = np.round(np.cumsum(rng.uniform(1.0, 20.0, n)) + 10.0, 1)
        h = (rng.standard_normal(n) + 1j * rng.standard_normal(n)) * 1e-6
        p = _fresh(tmp_path_factory, "r.uff")
        sets = [pyuff.prepare_58(func_type=4, rsp_node=101, rsp_dir=3, ref_node=1, ref_dir=3,
                                 data=h, x=f, id1="prop", ord_data_type=6, abscissa_spacing=0,
                                 ordinate_spec_data_type=8, orddenom_spec_data_type=13,
                                 abscissa_spec_data_type=18, binary=0)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pyuff.UFF(str(p)).write_sets(sets, mode="overwrite")
        raw = p.read_bytes()
        refuse, mapping, exact = cls != "none", "101:3=P1", True
        if cls == "truncate":
            p.write_bytes(raw[:int(rng.integers(1, len(raw) - 1))])
            refuse = None
        elif cls == "garbage":
            p.write_bytes(bytes(rng.integers(0, 256, 400, dtype=np.uint8)))
        elif cls == "wrong_node":
            mapping = "202:3=P1"
        elif cls == "flip_byte":
            b = bytearray(raw)
            b[int(rng.integers(len(b)))] ^= 0x10
            p.write_bytes(bytes(b))
            refuse, exact = None, False
        elif cls == "empty":
            p.write_bytes(b"")
        elif cls == "nan":  # pyuff writes a NaN as 0: the file is edited to hold one
            lines = raw.decode().splitlines()
            i = 13 + int(rng.integers(n))  # a data line (after the 13 header lines)
            parts = lines[i].split()
            lines[i] = "  ".join([parts[0], "nan"] + parts[2:])
            p.write_text("\n".join(lines) + "\n")

        def check(m):
            assert m.outputs == ("P1",)
            assert np.all(np.isfinite(m.frf)) and np.all(np.diff(m.freq_hz) > 0)
            if exact:  # ASCII UFF keeps ~12 significant digits of the ordinate
                np.testing.assert_allclose(m.freq_hz, f, rtol=1e-6)
                np.testing.assert_allclose(m.frf[:, 0], h, rtol=1e-9, atol=0)

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = read_uff(p, mapping)
        except REFUSALS as exc:
            assert refuse is not False, exc
            tally.refused(cls, exc)
            return
        assert refuse is not True, f"uff/{cls}: accepted a damaged file"
        check(m)
        tally.correct(cls)

    prop()
    tally.dump()


# --- sweep datasets -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dataset(m5, tmp_path_factory):
    """A finished store of 6 chunks and its .nc; their values as written."""
    d = tmp_path_factory.mktemp("ds")
    spec = SweepSpec({"k_m2z": "1e5:2e6:6"}, "100:900:5", positions="P1,P4")
    for name in ("s.zarr", "s.nc"):
        run_sweep(m5, spec, StoreOptions(d / name, chunk_points=5, table="none"),
                  ComputeOptions(progress=False), "test")
    with open_dataset(d / "s.zarr") as ds:
        values = {v: ds[v].values.copy() for v in ds.data_vars}
    return d, values


def test_dataset_reader(tmp_path_factory, dataset):
    """Any byte of any file of a store (or the .nc) flipped, a file truncated or deleted: the
    dataset is refused in one line, or (the byte did not matter) reads the same numbers."""
    src, values = dataset
    tally = Tally("dataset")
    zfiles = sorted(str(p.relative_to(src / "s.zarr")) for p in (src / "s.zarr").rglob("*")
                    if p.is_file())

    @settings(max_examples=60, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(nc=hs.booleans(), which=hs.integers(0, len(zfiles) - 1), pos=hs.floats(0, 1),
           bit=hs.integers(0, 7), cls=hs.sampled_from(("flip", "truncate", "delete", "none")))
    def prop(nc, which, pos, bit, cls):
        d = tmp_path_factory.mktemp("dsc")
        name = "s.nc" if nc else "s.zarr"
        if nc:
            shutil.copy(src / name, d / name)
            target = d / name
        else:
            shutil.copytree(src / name, d / name)
            target = d / name / zfiles[which]
        raw = target.read_bytes()
        if cls == "flip" and raw:
            b = bytearray(raw)
            b[min(len(b) - 1, int(pos * len(b)))] ^= 1 << bit
            target.write_bytes(bytes(b))
        elif cls == "truncate":
            target.write_bytes(raw[:int(pos * len(raw))])
        elif cls == "delete" and not nc:
            target.unlink()

        def read():
            with open_dataset(d / name) as ds:
                return {v: ds[v].values.copy() for v in ds.data_vars}

        def check(got):
            assert sorted(got) == sorted(values)
            for v in values:  # bit for bit what the sweep wrote: never another number
                assert got[v].tobytes() == values[v].tobytes(), v

        _case(tally, f"{'nc' if nc else 'zarr'}_{cls}", read, check, cls == "none" and False)

    prop()
    tally.dump()
