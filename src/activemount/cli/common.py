"""What every command shares: the parser, option groups, output checks, model loading."""

from __future__ import annotations

import argparse
import inspect
import json
import math

from ..errors import ActivemountError
from ..extensions import run_default
from ..model.core import Model
from ..model.loads import Loads, resolve_loads, run_frequency
from ..topologies import DEFAULT_TOPOLOGY
from ..units import format_change
from .flags import flag
from .parsing import Parser, PlotFailed, fail  # noqa: F401  (the commands' names for them)


def add_command(sub, name: str, handler, **fields) -> argparse.ArgumentParser:
    """The parser of command ``name`` from the docstring of ``handler``, the function that
    runs it: its first line is the command's line in ``activemount --help``, the paragraphs
    after it the description of ``activemount NAME --help`` (argparse reflows them), with
    ``{field}`` placeholders filled from ``fields`` (constants of other modules, named once)."""
    doc = inspect.cleandoc(handler.__doc__ or "").format(**fields)  # no docstring: python -OO
    summary, _, description = doc.partition("\n\n")
    return sub.add_parser(name, help=summary or None, description=description or None)


#: What every --help says about the default topology (one default for every command).
TOPOLOGY_HELP = (f"shipped topology name (default: {DEFAULT_TOPOLOGY}, the default of every "
                 f"command, no zero-stiffness mode; see derivation/topologies/) or the path "
                 f"of a topology .toml file (derived on first use, then cached)")


def model_args(p: argparse.ArgumentParser, note: str = "") -> None:
    """--topology (the one default, :data:`DEFAULT_TOPOLOGY`), --params, --set, --json;
    ``note`` is added to the --topology help (e.g. what the command needs of it)."""
    p.add_argument("--topology", "-t", default=DEFAULT_TOPOLOGY,
                   help=TOPOLOGY_HELP + (f"; {note}" if note else ""))
    p.add_argument("--params", metavar="FILE",
                   help="TOML file of NAME = VALUE overrides (numbers in SI or unit strings)")
    p.add_argument("--set", dest="overrides", metavar="NAME=VALUE", action="append",
                   default=[], help="override one parameter, e.g. --set k_m1z='5 kN/mm' or "
                                    "--set m_1=1.8 (SI); repeatable, applied after --params")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


#: what every --help says about the default loads (one rule: activemount.model.loads)
DRIVE_HELP = ("drive an excitation at AMPLITUDE (a value with units, e.g. '50 N*m'; a number "
              "is in the input's SI unit, N or N*m; NAME alone: its declared amplitude) and "
              "PHASE_DEG relative to cos(wt); repeatable, every other excitation stays at "
              "zero (default: the topology's first excitation alone, at its declared "
              "amplitude)")


def excitation_args(p: argparse.ArgumentParser, freq: bool = True) -> None:
    """--freq (default the topology's declared frequency), --force, --drive."""
    if freq:
        p.add_argument("--freq", type=finite_float("--freq", positive=True), default=None,
                       metavar="HZ", help="excitation frequency [Hz] (default: the one the "
                                          "topology declares on the driven excitation; "
                                          "required where it declares none)")
    drive_args(p)


def drive_args(p: argparse.ArgumentParser) -> None:
    """--force (the default input's amplitude) and --drive NAME=AMPLITUDE[@PHASE_DEG]."""
    p.add_argument("--force", type=finite_float("--force"), default=None, metavar="A",
                   help="amplitude of the default input, the topology's first excitation, "
                        "in its unit (default: its declared amplitude, 1 where it declares "
                        "none); not with --drive")
    p.add_argument("--drive", dest="drives", action="append", default=[],
                   metavar="NAME=AMPLITUDE[@PHASE_DEG]", help=DRIVE_HELP)


def run_loads(args, model) -> Loads:
    """The loads of a run from --drive / --force (:func:`activemount.model.loads.resolve_loads`)."""
    drives = getattr(args, "drives", None) or None
    return resolve_loads(model, Loads.parse(drives) if drives else None,
                         getattr(args, "force", None))


def run_freq(args, model, loads: Loads) -> float:
    """--freq, or the frequency the topology declares on the driven excitation (a one-line
    error naming --freq where it declares none)."""
    freq = getattr(args, "freq", None)
    if freq is None and model.declared_frequency(loads) is None:
        registered = run_default(model.topology, "freq_hz")  # a study's default
        if registered is not None:
            return float(registered)
    return run_frequency(model, freq, loads)


def signal_freq(args, model, loads: Loads) -> float | None:
    """The (carrier) frequency of a time-domain run: :func:`run_freq` for a tonal signal
    (sine, am, fm), else --freq or the declared one (noise and files have no carrier)."""
    if getattr(args, "signal", "sine") in ("sine", "am", "fm"):
        return run_freq(args, model, loads)
    return args.freq if args.freq is not None else model.declared_frequency(loads)


def phase_reference(loads: Loads) -> str:
    """What the phases of a run are relative to: the one driven input (at phase 0), else
    ``cos(wt)``."""
    if len(loads) == 1 and not loads.drives[0].phase_deg:
        return loads.inputs[0]
    return "cos(wt)"


def loads_line(loads: Loads) -> str:
    """``"F_2nd = 10 N"``, ``"F_2nd = 10 N, T_roll = 50 N·m at 90°"``: what a run drives."""
    return loads.text()


def excitation_freq(args, model) -> float:
    """``--freq``, else the default a study registered for ``model``'s topology
    (:func:`activemount.extensions.run_default`); none: a one-line error asking for it."""
    if args.freq is not None:
        return args.freq
    freq = run_default(model.topology, "freq_hz")
    if freq is None:
        raise ActivemountError(f"--freq: give the excitation frequency [Hz]; topology "
                               f"{model.topology!r} has no default one")
    args.freq = float(freq)
    return args.freq


def seed_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"--seed must be an integer >= 0, got {text!r}")
    return v


def check_output(path, suffixes, flag: str):
    """Validate an output file path before any work: suffix, folder, writability."""
    import os
    from pathlib import Path

    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ActivemountError(f"{flag}: {p.name!r} must end in {' or '.join(suffixes)}")
    if p.is_dir():
        raise ActivemountError(f"{flag}: {str(p)!r} is a folder; give a file name")
    parent = p.parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ActivemountError(f"{flag}: {str(probe)!r} is a file, not a folder; choose another "
                               f"path")
    if not os.access(probe, os.W_OK | os.X_OK) or not _can_create(probe):
        raise ActivemountError(f"{flag}: cannot write in {str(probe)!r}; choose a writable folder")
    return p


def _can_create(folder) -> bool:
    """Try to create (and remove) a file in ``folder``: the only reliable writability test."""
    import tempfile

    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".activemount-probe-"):
            pass
    except OSError:
        return False
    return True


def finite_float(name: str, positive: bool = False):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        if positive and value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text!r}")
        return value

    return parse


def load_model(args):

    model = Model(args.topology)
    args.topology_identity = model.topology_file  # what printed_json adds for a file
    params = model.params
    if args.params:
        params = params.with_file(args.params)
    overrides = {}
    for item in args.overrides:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ActivemountError(f"--set: expected NAME=VALUE, got {item!r}")
        overrides[name.strip()] = value.strip()
    if overrides:
        params = params.replace(overrides, source=flag("overrides"))
    return model.with_params(params)


def parse_window(text: str) -> tuple[float, float]:
    a, sep, b = text.partition(":")
    try:
        t0, t1 = float(a), float(b)
    except ValueError:
        raise ActivemountError(f"--window: expected START:STOP in seconds, got {text!r}") from None
    if not sep or not (math.isfinite(t0) and math.isfinite(t1)):
        raise ActivemountError(f"--window: expected START:STOP in seconds, got {text!r}")
    return t0, t1


def finite_doc(doc, where: str = "result") -> dict:
    """``doc`` (a command's JSON document), or a one-line error naming the first non-finite
    number in it: checked before any file is written or anything printed."""
    stack = [(where, doc)]
    while stack:
        path, v = stack.pop()
        if isinstance(v, dict):
            stack += [(f"{path}.{k}", x) for k, x in reversed(v.items())]
        elif isinstance(v, list | tuple):
            stack += [(f"{path}[{i}]", x) for i, x in reversed(list(enumerate(v)))]
        elif isinstance(v, float) and not math.isfinite(v):
            raise ActivemountError(f"{path} is {v} (floating-point overflow): the inputs are "
                                   f"outside the range this model can compute; give realistic "
                                   f"values (excitation, frequency, parameters)")
    return doc


def printed_json(args, doc) -> bool:
    """With ``--json``: print ``doc``, the command's JSON document, indented as every command
    prints it, and return True (the command prints nothing else); else False."""
    if not args.json:
        return False
    print(json.dumps(with_topology_file(args, doc), indent=2))
    return True


def with_topology_file(args, doc):
    """``doc`` with the topology file's path and content sha256 (``topology_file``,
    ``topology_sha256``) after its ``topology`` when the model (:func:`load_model`) came from
    a topology file and ``doc`` does not carry them yet; else ``doc`` as it is."""
    identity = getattr(args, "topology_identity", None)
    if not identity or not isinstance(doc, dict) or "topology" not in doc or "topology_file" in doc:
        return doc
    out = {}
    for key, value in doc.items():
        out[key] = value
        if key == "topology":
            out.update(identity)
    return out


def remove_files(paths) -> None:
    from pathlib import Path

    for p in paths:
        Path(p).unlink(missing_ok=True)


def text_table(header, rows, indent: str = "  ") -> str:
    """A fixed-width text table: each column as wide as its widest cell, two spaces between
    columns (the first left-aligned, the others right-aligned), so cells never run together
    whatever their length (``+1135092.19 % (+81.10 dB)``)."""
    cells = [[str(c) for c in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(cells[0]))]
    return "\n".join(indent + "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                        for i, (c, w) in enumerate(zip(r, widths, strict=True)))
                     .rstrip() for r in cells)


def change_cell(before, after) -> str:
    """The change of one before/after pair in % and dB (:func:`activemount.units.format_change`,
    two decimals); ``—`` where none exists."""

    if before is None or after is None:
        return "—"
    return format_change(before, after, digits=2)


def num_cell(value, fmt: str = ".4g") -> str:
    """A number, or ``—`` for None."""
    return "—" if value is None else format(value, fmt)


def run_args(p: argparse.ArgumentParser, switch_on_help: str, duration: float | None = 4.05,
             duration_help: str = "simulated time [s] (default 4.05)",
             window: bool = True, seed: bool = True) -> None:
    """The options of every time-domain run: --duration, --fs, --window, --switch-on, --seed."""
    p.add_argument("--duration", type=finite_float("--duration", positive=True),
                   default=duration, metavar="S", help=duration_help)
    p.add_argument("--fs", type=finite_float("--fs", positive=True), default=15000.0,
                   metavar="HZ", help="sampling frequency [Hz] (default 15000)")
    if window:
        p.add_argument("--window", default="4.0:4.05", metavar="START:STOP",
                       help="steady-state RMS window [s] (default 4.0:4.05)")
    p.add_argument("--switch-on", type=finite_float("--switch-on"), default=0.0, metavar="S",
                   help=switch_on_help)
    if seed:
        p.add_argument("--seed", type=seed_int, default=0,
                       help="noise seed, an integer >= 0 (default 0)")


def phase_args(p: argparse.ArgumentParser) -> None:
    """--phase sine|cosine: the carrier of a sine, am or fm excitation."""
    p.add_argument("--phase", default=None, choices=("sine", "cosine"),
                   help="carrier sin(wt) or cos(wt) (default: each signal's own: cosine for "
                        "sine, the phasor convention F cos(wt) of response/cases/frf; a sine "
                        "carrier for am; a cosine for fm); the reproduction report's runs "
                        "(`activemount reproduce`) use the sine; the phase changes the "
                        "start-up transient, not the steady state")


def order_args(p: argparse.ArgumentParser, orders_default: str | None = "2",
               orders_help: str = "engine orders (default 2: the inline four's second order)",
               phase_help: str = "another start-up, the same order levels",
               defaults: bool = True, amplitudes_default: str | None = "10",
               amplitudes_help: str = "amplitude of each order [N] (one value: every order; "
                                      "default 10)") -> None:
    """The engine orders of an excitation (``runup``; ``sweep --vary rpm=...``): --orders,
    --order-amplitudes, --force-law, --ref-rpm, --phase.  ``defaults=False``: every flag but
    --orders defaults to None (not given), its documented default applied by the caller."""
    def default(value):
        return value if defaults else None

    p.add_argument("--orders", default=orders_default, metavar="O1,O2,...", help=orders_help)
    p.add_argument("--order-amplitudes", default=default(amplitudes_default),
                   metavar="A1,A2,...", help=amplitudes_help)
    p.add_argument("--force-law", default=default("constant"), choices=("constant", "rpm2"),
                   help="order amplitude constant or growing with rpm^2 from --ref-rpm")
    p.add_argument("--ref-rpm", type=finite_float("--ref-rpm", positive=True), default=None,
                   metavar="R", help="speed at which --order-amplitudes apply (rpm2 law)")
    p.add_argument("--phase", default=default("cosine"), choices=("cosine", "sine"),
                   help=f"each order as A cos(o theta) (default) or A sin(o theta) from crank "
                        f"angle 0: {phase_help}")


def secondary_path_args(p: argparse.ArgumentParser, prefix: str = "FxLMS: ") -> None:
    """Mistuning of the secondary-path estimate: --sp-gain, --sp-phase-deg."""
    p.add_argument("--sp-gain", type=finite_float("--sp-gain", positive=True), default=1.0,
                   help=f"{prefix}secondary-path estimate gain error factor (default 1)")
    p.add_argument("--sp-phase-deg", type=finite_float("--sp-phase-deg"), default=0.0,
                   metavar="D",
                   help=f"{prefix}secondary-path estimate phase error [deg] (default 0)")


def update_args(p: argparse.ArgumentParser) -> None:
    """The narrowband FxLMS weight update: --update, --regularization."""
    p.add_argument("--update", default="auto", choices=("auto", "normalized", "preconditioned"),
                   help="FxLMS weight update: normalised by each actuator's filtered-reference "
                        "power, or preconditioned by (S^H S + beta I)^-1 so that every mode "
                        "of several channels converges in 2/mu samples; auto (default): "
                        "preconditioned where the secondary paths' condition number "
                        "(columns normalised) exceeds 2 at a reference frequency, else "
                        "normalised")
    p.add_argument("--regularization", type=finite_float("--regularization"), default=1e-2,
                   metavar="BETA", help="preconditioned: beta relative to the mean eigenvalue "
                                        "of S^H S (default 0.01)")


def saturation_args(p: argparse.ArgumentParser) -> None:
    """Actuator limits and saturation: --actuator-limit, --saturation, --saturation-leak."""
    p.add_argument("--actuator-limit", action="append", default=None, metavar="NAME=VALUE",
                   help="force limit of an actuator (N, or with units: f_a=150 N), replacing "
                        "its topology's force_limit; repeatable")
    p.add_argument("--saturation", default="rescale", choices=("clip", "leak", "rescale"),
                   help="what a command at its actuator's limit does to the weights: nothing "
                        "(clip: they may wind up), leak them, or rescale them to the limit "
                        "(default)")
    p.add_argument("--saturation-leak", type=finite_float("--saturation-leak"), default=0.01,
                   metavar="G", help="leak: weight leakage per saturated sample, in (0, 1) "
                                     "(default 0.01)")


def saturation_options(args) -> dict:
    """The :class:`~activemount.timedomain.settings.RunSettings` fields of
    :func:`saturation_args`.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    dict
    """
    return {"actuator_limits": tuple(args.actuator_limit or ()),
            "saturation": args.saturation, "saturation_leak": args.saturation_leak}


def print_written(*outputs) -> None:
    """``wrote LABEL to PATH`` for every ``(label, path)`` whose path is set."""
    for label, path in outputs:
        if path:
            print(f"wrote {label} to {path}")


def plot_step(path, draw, option: str = "--plot") -> None:
    """Draw a figure as a command's last step, after its results are printed and its other
    files written (:func:`write_outputs`), so that a figure that cannot be drawn costs only the
    figure: :class:`PlotFailed` (one line, exit 2), and no partial image (``savefig`` writes
    atomically).

    Parameters
    ----------
    path : str or Path or None
        The figure's file (nothing to do when None).
    draw : callable
        ``draw(path)`` draws and saves it.
    option : str
        The flag that asked for it (named in the message of an unexpected failure).
    """
    if not path:
        return
    try:
        draw(path)
    except ActivemountError as exc:
        raise PlotFailed(f"{option}: no figure written ({exc})") from None
    except Exception as exc:  # matplotlib's own refusals: one line, never a traceback
        what = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
        raise PlotFailed(f"{option}: no figure written ({type(exc).__name__}"
                         f"{': ' + what if what else ''})") from None


def write_outputs(*outputs) -> list:
    """Write every ``(path, writer)`` whose path is set, all or none: when one writer fails,
    the files already written are removed and the error propagates.  Returns the paths."""
    written = []
    try:
        for path, writer in outputs:
            if path:
                writer(path)
                written.append(path)
    except BaseException:
        remove_files(written)
        raise
    return written

