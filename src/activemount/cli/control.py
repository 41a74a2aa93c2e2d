"""``activemount control``: zeroing or weighted least squares on any topology."""

from __future__ import annotations

from ..control.problem import ControlSettings, ControlSweep, control
from ..ranges import parse_range
from ..validation import number_list
from .common import (
    add_command,
    change_cell,
    check_output,
    drive_args,
    load_model,
    loads_line,
    model_args,
    print_written,
    printed_json,
    run_freq,
    run_loads,
    text_table,
    write_outputs,
)


def add_parsers(sub) -> None:
    p = add_command(sub, "control", cmd_control)
    model_args(p)
    p.add_argument("--targets", required=True, metavar="POS[,POS]",
                   help="linear position(s) to cancel")
    p.add_argument("--actuators", default=None, metavar="A[,B]",
                   help="actuator(s) that act (default: the topology's first for one target, "
                        "every actuator for several)")
    p.add_argument("--freq", default=None, metavar="HZ|START:STOP:N[:log]",
                   help="one frequency [Hz] or a grid (default: the frequency the topology "
                        "declares on the driven excitation)")
    p.add_argument("--weights", default=None, metavar="W1,W2,...",
                   help="weight of each target, >= 0 (least squares; default all 1)")
    p.add_argument("--force-limit", default=None, metavar="N",
                   help="maximum |force| of each actuator [N] (least squares)")
    drive_args(p)
    p.add_argument("--plot", metavar="FILE.png",
                   help="RMS before/after per position (one frequency), or the force of each "
                        "actuator vs frequency (a grid)")
    p.add_argument("--out", metavar="FILE.csv|.nc", help="write the result, atomically")


def cmd_control(args) -> int:
    """zeroing or least-squares control forces on any topology

    The actuator forces that cancel --targets under the driven loads: the zeroing force
    (one target, one actuator: Eq. 32 for any loads) or the weighted least squares (several
    targets or actuators, --weights, --force-limit), at one frequency or over a grid; the
    force of each actuator (amplitude, phase relative to cos(wt)), the residual over the
    targets and every position's steady-state RMS before and after, in % and dB."""
    check_output(args.plot, (".png", ".pdf", ".svg"), "--plot")
    check_output(args.out, (".csv", ".nc"), "--out")
    model = load_model(args)
    loads = run_loads(args, model)
    freq = _freq(args, model, loads)
    settings = ControlSettings(
        targets=tuple(t.strip() for t in args.targets.split(",") if t.strip()),
        actuators=None if args.actuators is None else
        tuple(a.strip() for a in args.actuators.split(",") if a.strip()),
        weights=None if args.weights is None else tuple(number_list(args.weights, "weights")),
        force_limit=None if args.force_limit is None else
        float(number_list(args.force_limit, "force_limit")[0]),
        loads=loads)
    r = control(model, freq, settings)
    doc = r.to_dict()
    sweep = isinstance(r, ControlSweep)
    write_outputs((args.out, r.write))
    if printed_json(args, doc):
        write_outputs((args.plot, lambda p: r.plot(save=p)))
        return 0
    if sweep:
        _print_sweep(r, doc)
    else:
        _print_one(r, doc)
    write_outputs((args.plot, lambda p: r.plot(save=p)))
    print_written(("result", args.out), ("plot", args.plot))
    return 0


def _freq(args, model, loads):
    """One frequency (a float) or a grid (an array) from --freq, else the declared one."""
    if args.freq is None:
        return run_freq(args, model, loads)
    rng = parse_range(args.freq, "freq_hz")
    return rng.values() if rng.n > 1 else rng.values()[0]


def _print_one(r, doc) -> None:
    print(f"topology {r.topology}: {r.method} of {', '.join(r.targets)} with "
          f"{', '.join(r.actuators)} at {r.freq_hz:g} Hz; loads {loads_line(r.loads)}; "
          f"phases relative to cos(wt)")
    print(text_table(["actuator", "amplitude [N]", "phase [deg]"],
                     [[a, f"{e['amplitude_n']:.6g}", f"{e['phase_deg']:.2f}"]
                      for a, e in doc["actuators"].items()]))
    res, unit = doc["residual_m"], doc["residual_unit"]
    print(f"  residual over the targets: {res['before']:.4g} {unit} -> {res['after']:.4g} "
          f"{unit} ({change_cell(res['before'], res['after'])})")
    rows = []
    for n, e in doc["positions"].items():
        b, a = (e["rms_before_um"], e["rms_after_um"]) if "rms_before_um" in e else \
            (e["rms_before"], e["rms_after"])
        rows.append([n, e.get("unit", "µm"), f"{b:.4g}", f"{a:.4g}", change_cell(b, a)])
    print(text_table(["position", "unit", "RMS before", "RMS after", "change"], rows))


def _print_sweep(r, doc) -> None:
    print(f"topology {r.topology}: {r.method} of {', '.join(r.targets)} with "
          f"{', '.join(r.actuators)} over {r.freq_hz.size} frequencies "
          f"{r.freq_hz[0]:g}-{r.freq_hz[-1]:g} Hz; loads {loads_line(r.loads)}")
    header = ["freq [Hz]"] + [f"|{a}| [N]" for a in r.actuators] \
        + [f"{a} phase" for a in r.actuators] \
        + [f"residual before [{doc['residual_unit']}]", f"after [{doc['residual_unit']}]"]
    rows = []
    for i, f in enumerate(r.freq_hz):
        amps = [doc["actuators"][a]["amplitude_n"][i] for a in r.actuators]
        phs = [doc["actuators"][a]["phase_deg"][i] for a in r.actuators]
        rb, ra = doc["residual_m"]["before"][i], doc["residual_m"]["after"][i]
        rows.append([f"{f:g}"] + ["—" if v is None else f"{v:.4g}" for v in amps]
                    + ["—" if v is None else f"{v:.1f}" for v in phs]
                    + ["—" if v is None else f"{v:.4g}" for v in (rb, ra)])
    print(text_table(header, rows))


COMMANDS = {"control": cmd_control}
