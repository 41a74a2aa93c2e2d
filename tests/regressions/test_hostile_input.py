"""Hostile input, property-based: every numeric option of every command and every parameter
file gives exit 0 with finite numbers, or exit 2 with one line on stderr (no traceback, no
partial output, nothing written).  In-process (``activemount.cli.main``), short runs, modest
example counts; ``HOSTILE_EXAMPLES=1000 HOSTILE_RANDOM=1`` explores further."""

import json
import math
import os
import re

import pytest
from conftest import run
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as hs

#: option values a demanding user (or a fuzzer) types: edges, junk and any float at all
EDGES = ["0", "-0", "1", "-1", "0.5", "2", "10", "400", "1e-300", "5e-324", "1e-20", "1e20",
         "1e160", "1e300", "1e308", "-1e308", "1.8e308", "nan", "-nan", "inf", "-inf",
         "Infinity", "", " ", "x", "1e5 N", "0x10", "1_000", "--", "1,2"]
NUMBER = hs.one_of(hs.sampled_from(EDGES),
                   hs.floats(allow_nan=True, allow_infinity=True).map(repr),
                   hs.floats(-1e4, 1e4).map(repr),
                   hs.integers(-10**6, 10**6).map(str))


def _f(lo, hi, log=False):
    """Plausible values of an option (so exit 0 is exercised too, with random numbers)."""
    if log:
        return hs.floats(math.log10(lo), math.log10(hi)).map(lambda x: repr(10.0 ** x))
    return hs.floats(lo, hi).map(repr)


def _pair(a, b):
    return hs.builds(lambda x, y: f"{x}:{y}", a, b)


PLAUSIBLE = {
    "--freq": _f(1, 2000, log=True), "--force": _f(-100, 100), "--authority": _f(0, 1),
    "--force-limit": _f(0.01, 100, log=True), "--fs": _f(2000, 50000, log=True),
    "--switch-on": _f(0, 0.02), "--mu": _f(1e-6, 1e5, log=True), "--snr-db": _f(-20, 200),
    "--leakage": _f(0.9, 1), "--offset": _f(0, 1e-3), "--sp-gain": _f(0.1, 10, log=True),
    "--sp-phase-deg": _f(-180, 180), "--ref-rpm": _f(500, 6000),
    "--rpm": hs.one_of(_f(600, 6000), _pair(_f(600, 3000), _f(3000, 6000))),
    "--orders": hs.lists(_f(0.5, 6), min_size=1, max_size=2).map(",".join),
    "--order-amplitudes": _f(0.1, 50), "--taps": hs.integers(1, 64).map(str),
    "--length": hs.integers(1, 8).map(str),
    "--ref-freqs": hs.lists(_f(50, 1000), min_size=1, max_size=3).map(",".join),
    "--band": _pair(_f(0, 400), _f(400, 2000)),
}


def value(opt, plausible=None):
    """Anything (half the time) or a plausible value of ``opt``."""
    good = plausible if plausible is not None else PLAUSIBLE.get(opt, NUMBER)
    if opt in ("--window", "--band"):
        anything = _pair(NUMBER, NUMBER)
    elif opt in ("--orders", "--order-amplitudes", "--ref-freqs"):
        anything = hs.lists(NUMBER, min_size=1, max_size=3).map(",".join)
    elif opt in ("--length", "--taps"):
        anything = hs.sampled_from(["0", "-1", "1", "3", "x", "1.5", "4097", "99999999999"])
    else:
        anything = NUMBER
    return hs.one_of(good, anything, good)  # two in three plausible: results get checked too


#: modest and reproducible by default
SETTINGS = settings(max_examples=int(os.environ.get("HOSTILE_EXAMPLES", 100)), deadline=None,
                    derandomize=not os.environ.get("HOSTILE_RANDOM"),
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

#: an inf or NaN as Python, NumPy or JSON print it (the test's own copy of the rule)
_NONFINITE = re.compile(r"(?<![\w.])[-+]?(?:nan|inf|infinity)(?!\w)", re.IGNORECASE)


def _finite_json(text: str):
    """The JSON document; fails on NaN/Infinity anywhere in it."""
    def bad(name):
        raise AssertionError(f"non-finite {name} in the JSON output")

    return json.loads(text, parse_constant=bad)


def check_outcome(code, out, err, argv, folder=None, results=(0,)):
    """Exit 0 with finite numbers, or exit 2 with one line on stderr and nothing else.

    ``results``: the exit codes that print a result (``nlms`` exits 3, with its result and a
    warning, when control made the error sensor worse): finite too.
    """
    assert "Traceback" not in err, (argv, err)
    event(f"exit {code}")
    if os.environ.get("HOSTILE_TALLY"):  # one line per case: the closing note's table
        with open(os.environ["HOSTILE_TALLY"], "a", encoding="utf-8") as fh:
            test = os.environ.get("PYTEST_CURRENT_TEST", "?").split("::")[-1].split(" ")[0]
            fh.write(f"{test} {argv[0]} {code}\n")
    if code in results:
        if "--json" in argv:
            _finite_json(out)
        # "(-inf dB)" is how a table reads a perfect cancellation (units.format_change)
        assert not _NONFINITE.search(out.replace("(-inf dB)", "")), (argv, out)
        for line in err.splitlines():  # warnings only, each one line
            assert line.startswith("activemount: warning: "), (argv, err)
        return
    assert code == 2, (argv, code, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("activemount"), (argv, err)
    assert out == "", (argv, out)
    if folder is not None:
        assert list(folder.iterdir()) == [], (argv, list(folder.iterdir()))


def _float(text):
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def _fuzz(data, options, base, plausible=None, max_size=3):
    """``base`` with 1..max_size of ``options`` set to drawn values (``--opt=value``)."""
    opts = dict(base)
    for opt in data.draw(hs.lists(hs.sampled_from(options), min_size=1,
                                  max_size=min(max_size, len(options)),
                                  unique=True), label="fuzzed"):
        opts[opt] = data.draw(value(opt, (plausible or {}).get(opt)), label=opt)
    return opts


def _argv(head, opts, data):
    argv = list(head) + [f"{k}={v}" for k, v in opts.items()]
    if data.draw(hs.booleans(), label="--json"):
        argv.append("--json")
    return argv


# --- frequency-domain commands -----------------------------------------------------------------
HARMONIC = [("response", ["--freq", "--force"]), ("cases", ["--freq", "--force"]),
            ("failure", ["--freq", "--force", "--authority", "--force-limit"])]
TOPOLOGY = {"failure": "both-active"}


@pytest.mark.parametrize("command,options", HARMONIC, ids=[c for c, _ in HARMONIC])
@given(data=hs.data())
@SETTINGS
def test_harmonic_commands(capsys, command, options, data):
    head = [command, "-t", TOPOLOGY.get(command, "paper-5dof")]
    argv = _argv(head, _fuzz(data, options, {}), data)
    check_outcome(*run(capsys, *argv), argv)


FREQ_RANGE = hs.one_of(
    hs.builds(lambda a, b, n, s: f"{a}:{b}:{n}{s}", NUMBER, NUMBER,
              hs.sampled_from(["1", "3", "0", "-2", "1.5", "x", "10000000000", ""]),
              hs.sampled_from(["", ":log", ":lin", ":x"])),
    hs.builds(lambda a, b, n, s: f"{a}:{b}:{n}{s}", _f(0.01, 100, log=True),
              _f(100, 1e5, log=True), hs.integers(1, 50), hs.sampled_from(["", ":log"])),
    NUMBER, hs.text(alphabet=":0123456789.eE-+ log", max_size=12))


@given(data=hs.data(), freq=FREQ_RANGE, inp=hs.sampled_from(["W", "f_ac1"]),
       quantity=hs.sampled_from(["receptance", "mobility", "accelerance", "dynamic-stiffness"]),
       db=hs.booleans())
@SETTINGS
def test_frf(capsys, data, freq, inp, quantity, db):
    argv = _argv(["frf", "-t", "paper-5dof", "--outputs", "P1,P4", f"--freq={freq}", "--input",
                  inp, "--quantity", quantity] + (["--db"] if db else []), {}, data)
    check_outcome(*run(capsys, *argv), argv)


# --- time-domain commands: short runs; the fuzzed values never ask for a long one -------------
def _short_enough(duration, fs, limit):
    """True unless duration x fs is a long run that is not refused (a slow test, no finding)."""
    steps = (duration or 0.0) * (fs or 15000.0)
    return steps < limit or steps > 5.1e7


def _time_run(capsys, data, head, options, base, plausible, limit, results=(0,)):
    """A short time-domain run with some of ``options`` fuzzed (never a long one)."""
    opts = _fuzz(data, options, base, plausible)
    assume(_short_enough(_float(opts["--duration"]), _float(opts.get("--fs", "15000")), limit))
    argv = _argv(head, opts, data)
    check_outcome(*run(capsys, *argv), argv, results=results)


SIMULATE = ["--freq", "--force", "--fs", "--duration", "--switch-on", "--window"]


@given(data=hs.data(), signal=hs.sampled_from(["sine", "am", "fm", "noise"]),
       control=hs.sampled_from(["none", "case1", "case4"]))
@SETTINGS
def test_simulate(capsys, data, signal, control):
    options = SIMULATE if control != "none" else [o for o in SIMULATE if o != "--switch-on"]
    _time_run(capsys, data, ["simulate", "-t", "paper-5dof", "--signal", signal, "--control",
                             control], options,
              {"--duration": "0.02", "--window": "0:0.005"},
              {"--duration": _f(0.005, 0.05), "--window": _pair(_f(0, 0.002), _f(0.003, 0.005))},
              2e5)


NLMS = ["--freq", "--force", "--fs", "--duration", "--switch-on", "--window", "--mu",
        "--snr-db", "--leakage", "--offset", "--sp-gain", "--sp-phase-deg", "--length",
        "--ref-freqs", "--band"]


@given(data=hs.data(), algorithm=hs.sampled_from(["auto", "nlms", "lms", "fxlms", "multi-nlms",
                                                  "multi-fxlms"]),
       signal=hs.sampled_from(["sine", "am", "fm"]))
@SETTINGS
def test_nlms(capsys, data, algorithm, signal):
    """Exit 3 (control made the error sensor worse) prints a result too: finite as well."""
    _time_run(capsys, data, ["nlms", "-t", "paper-5dof", "--algorithm", algorithm, "--signal",
                             signal], NLMS,
              {"--duration": "0.05", "--window": "0:0.02"},
              {"--duration": _f(0.02, 0.08), "--window": _pair(_f(0, 0.01), _f(0.01, 0.02))},
              3e4, results=(0, 3))


RUNUP = ["--rpm", "--duration", "--fs", "--mu", "--orders", "--order-amplitudes", "--ref-rpm",
         "--force-limit", "--sp-gain", "--sp-phase-deg", "--taps"]


@given(data=hs.data(), algorithm=hs.sampled_from(["fxlms", "broadband", "none", "optimal"]),
       law=hs.sampled_from(["constant", "rpm2"]))
@SETTINGS
def test_runup(capsys, data, algorithm, law):
    base = {"--rpm": "2000:3000", "--duration": "1.1", "--fs": "5000"}
    if law == "rpm2":
        base["--ref-rpm"] = "2500"
    options = RUNUP if law == "rpm2" else [o for o in RUNUP if o != "--ref-rpm"]
    _time_run(capsys, data, ["runup", "--algorithm", algorithm, "--force-law", law], options,
              base, {"--duration": _f(1.02, 1.3), "--fs": _f(3000, 8000),
                     "--mu": _f(1e-4, 1e-2, log=True), "--force-limit": _f(50, 500),
                     "--sp-phase-deg": _f(-60, 60), "--sp-gain": _f(0.5, 2),
                     "--rpm": _pair(_f(1500, 2500), _f(2600, 4000)),
                     "--orders": hs.lists(_f(1, 4), min_size=1, max_size=2).map(",".join)},
              1.2e4)


# --- parameters: --set values and parameter files ---------------------------------------------
UNITS = ["", "kg", "g", "N/m", "kN/mm", "N*s/m", "m", "mm", "g*m**2", "kg*m^2", "parsec", "Hz",
         "degC", "1/0", "**10**10", "kN/mm**-400"]
PARAM_VALUE = hs.one_of(
    NUMBER, hs.builds(lambda v, u: f"{v} {u}", NUMBER, hs.sampled_from(UNITS)),
    hs.builds(lambda v, u: f"{v} {u}", _f(1e-3, 1e7, log=True), hs.sampled_from(UNITS)),
    _f(1e-3, 1e7, log=True), hs.text(max_size=20))
NAMES = ["m_1", "m_2", "I_1", "k_m1z", "k_m2z", "c_m1z", "l_s2", "d", "k_m1x"]


@given(data=hs.data(), name=hs.sampled_from(NAMES + ["foo", "", "M_1"]), val=PARAM_VALUE,
       command=hs.sampled_from(["info", "response", "cases", "export"]))
@SETTINGS
def test_set_values(capsys, tmp_path_factory, data, name, val, command):
    folder = tmp_path_factory.mktemp("export")
    head = [command, "-t", "paper-5dof", f"--set={name}={val}"]
    if command == "export":
        head += ["--out", str(folder / "ss.json")]
    argv = _argv(head, {}, data)
    code, out, err = run(capsys, *argv)
    check_outcome(code, out, err, argv, folder if command == "export" else None)
    if command == "export" and code == 0:
        _finite_json((folder / "ss.json").read_text())


def _toml_value(v):
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string (JSON escapes are TOML escapes)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) \
            else repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


TOML_VALUE = hs.one_of(hs.floats(allow_nan=True, allow_infinity=True),
                       hs.floats(1e-3, 1e7), hs.integers(-10**30, 10**30), hs.booleans(),
                       PARAM_VALUE, hs.lists(hs.floats(-10, 10), max_size=2))
TOML_LINE = hs.one_of(
    hs.builds(lambda n, v: f"{n} = {_toml_value(v)}", hs.sampled_from(NAMES), TOML_VALUE),
    hs.builds(lambda n, v: f"{n} = {v}", hs.sampled_from(NAMES), _f(1e-3, 1e7, log=True)),
    hs.builds(lambda n, v: f"{json.dumps(n)} = {_toml_value(v)}", hs.text(max_size=12),
              TOML_VALUE),
    hs.sampled_from(["[parameters]", "[other]", "x = {a = 1}", "= 1", "m_1 = ", "# comment"]),
    hs.text(max_size=30))


@given(data=hs.data(), lines=hs.lists(TOML_LINE, max_size=5),
       command=hs.sampled_from(["info", "response"]))
@SETTINGS
def test_parameter_files(capsys, tmp_path_factory, data, lines, command):
    path = tmp_path_factory.mktemp("params") / "p.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8", errors="surrogatepass")
    argv = _argv([command, "-t", "paper-5dof", "--params", str(path)], {}, data)
    check_outcome(*run(capsys, *argv), argv)


# --- fit: a measured FRF, fuzzed bounds, band, loss scale, starts and initial parameters -----
@pytest.fixture(scope="module")
def rig_csv(tmp_path_factory):
    import numpy as np

    import activemount as am
    from activemount.measured import Measurement

    m = am.Model("paper-5dof").with_params(k_m1z=6e6, c_m1z=30.0)
    f = np.geomspace(10, 1000, 60)
    fr = m.frequency_response(freq=f, force=0.0, controls={"W": 1.0})
    meas = Measurement(f, fr.y1[:, [m.outputs.index("P1")]], ("P1",), ("W",), "synthetic")
    return str(meas.to_csv(tmp_path_factory.mktemp("rig") / "rig.csv"))


FIT = ["--band", "--bounds", "--loss-scale", "--starts", "--set"]
FIT_PLAUSIBLE = {"--band": _pair(_f(1, 100, log=True), _f(200, 2000, log=True)),
                 "--bounds": _pair(_f(1e5, 5e6, log=True), _f(6e6, 1e8, log=True)).map(
                     lambda r: f"k_m1z={r}"),
                 "--loss-scale": _f(1e-4, 1, log=True), "--starts": hs.integers(1, 3).map(str),
                 "--set": _f(1e6, 1e7, log=True).map(lambda v: f"k_m1z={v}")}


@given(data=hs.data(), loss=hs.sampled_from(["linear", "soft_l1", "cauchy"]))
@SETTINGS
def test_fit(capsys, rig_csv, data, loss):
    opts = {}
    for opt in data.draw(hs.lists(hs.sampled_from(FIT), min_size=1, max_size=3, unique=True),
                         label="fuzzed"):
        anything = {"--bounds": NUMBER.map(lambda v: f"k_m1z={v}:{v}0"),
                    "--band": _pair(NUMBER, NUMBER),
                    "--set": PARAM_VALUE.map(lambda v: f"k_m1z={v}"),
                    "--starts": hs.sampled_from(["0", "-1", "101", "x", "1.5"])}.get(opt, NUMBER)
        opts[opt] = data.draw(hs.one_of(FIT_PLAUSIBLE[opt], anything), label=opt)
    argv = _argv(["fit", "-t", "paper-5dof", "--measured", rig_csv, "--vary", "k_m1z,c_m1z",
                  "--loss", loss], opts, data)
    # exit 3: a parameter at a bound or a residual above 20 % (a result, with a warning)
    check_outcome(*run(capsys, *argv), argv, results=(0, 3))
