"""The study's commands: ``activemount cases | failure | reproduce``."""

from __future__ import annotations

import json
from pathlib import Path

from ...cli.common import (
    add_command,
    change_cell,
    check_output,
    excitation_args,
    excitation_freq,
    finite_float,
    load_model,
    loads_line,
    model_args,
    printed_json,
    run_freq,
    run_loads,
    text_table,
)
from ...errors import ActivemountError
from ...model.core import Model
from ...validation import number_list
from . import HEALTHY_TOPOLOGY, TIME_DOMAIN_TOPOLOGY, VERTICAL_ACTUATOR, reproduce
from .cases import CASES, run_cases
from .failure import DEFAULT_POSITIONS, failure_analysis


def add_parsers(sub) -> None:
    for add in (_add_cases, _add_failure, _add_reproduce):
        add(sub)


def _add_cases(sub) -> None:

    targets = [f"{t} (Case {c})" for c, t in CASES.items()]
    p = add_command(sub, "cases", cmd_cases,
                    targets=f"{', '.join(targets[:-1])} or {targets[-1]}")
    model_args(p)
    excitation_args(p)
    p.add_argument("--actuator", default=None,
                   help="actuator that acts (default: the topology's first)")


def cmd_cases(args) -> int:
    """the paper's Cases 1-4: control force zeroing one position

    Secondary-path input (Eq. 24-32) that zeroes {targets} at one frequency, and the
    steady-state RMS of every position before and after control (frequency domain)."""

    model = load_model(args)
    loads = run_loads(args, model)
    freq = run_freq(args, model, loads)
    out = run_cases(model, freq, loads, args.actuator).to_dict()
    if printed_json(args, out):
        return 0
    print(f"topology {model.topology}: {loads_line(loads)} at {freq:g} Hz; steady-state "
          f"RMS [um], frequency domain")
    first = loads.inputs[0] if len(loads) == 1 else "W"
    for c in out["cases"]:
        f = c["control_force"]
        ratio = f["amplitude_n"] / abs(loads.drives[0].amplitude) if len(loads) == 1 else None
        print(f"\nCase {c['case']}: zero {c['target']} ({c['label']}) with {c['actuator']}: "
              f"{f['amplitude_n']:.4f} N"
              + ("" if ratio is None else f" ({ratio:.2f} x {first})")
              + f" at {f['phase_deg']:.2f} deg "
              f"(paper convention {f['signed_amplitude_n']:.4f} N, phase "
              f"{f['paper_phase_deg']:.2f} deg)")
        print(text_table(["position", "before [um]", "after [um]", "change"],
                         [[n, f"{b:.4g}", f"{c['rms_after_um'][n]:.4g}",
                           change_cell(b, c["rms_after_um"][n])]
                          for n, b in c["rms_before_um"].items()]))
    return 0


def _add_failure(sub) -> None:

    failure_positions = ",".join(DEFAULT_POSITIONS)
    p = add_command(sub, "failure", cmd_failure, healthy=HEALTHY_TOPOLOGY,
                    vertical=VERTICAL_ACTUATOR)
    model_args(p, f"the analysis needs actuators on both mounts, e.g. --topology "
                  f"{HEALTHY_TOPOLOGY}")
    excitation_args(p)
    p.add_argument("--positions", default=failure_positions, metavar="POS,POS,...",
                   help=f"positions in the objective sum w |y|^2 (default {failure_positions})")
    p.add_argument("--weights", default=None, metavar="W1,W2,...",
                   help="weights of the positions (default all 1)")
    p.add_argument("--authority", type=finite_float("--authority"), default=0.0,
                   metavar="A", help="damaged vertical actuator authority in [0, 1] (default 0)")
    p.add_argument("--force-limit", type=finite_float("--force-limit", positive=True),
                   default=None, metavar="N", help="maximum |force| of each actuator [N]")


def cmd_failure(args) -> int:
    """healthy vs damaged vertical actuator (least squares)

    Least-squares control of the {healthy} model with both actuators (healthy) and with
    the vertical actuator {vertical} at --authority (damaged; 0 = off, the paper's case):
    RMS per position and the force each actuator needs."""

    model = load_model(args)  # a topology without both actuators is refused in one line
    excitation_freq(args, model)
    positions = [p.strip() for p in args.positions.split(",") if p.strip()]
    weights = None if args.weights is None else list(number_list(args.weights, "weights"))
    loads = run_loads(args, model)
    freq = run_freq(args, model, loads)
    force = loads if not loads.default else loads.drives[0].amplitude
    rep = failure_analysis(freq, force, tuple(positions), weights, args.authority,
                           args.force_limit, model=model)
    if args.json:
        h, d = rep.healthy, rep.damaged
        doc = {"topology": model.topology, "freq_hz": freq,
               "force_n": None if not loads.default else loads.drives[0].amplitude,
               "loads": loads.to_dict(),
               "positions": positions, "authority_vertical": args.authority,
               "force_limit_n": args.force_limit,
               "objective_m2": {"uncontrolled": h.objective_before, "healthy": h.objective_after,
                                "damaged": d.objective_after},
               "table": rep.to_table(), "forces": rep.force_table()}
        print(json.dumps(doc, indent=2, default=_json_default))
        return 0
    print(rep.to_markdown(db=True), end="")
    return 0


def _json_default(x):
    if isinstance(x, complex):
        return {"re": x.real, "im": x.imag}
    if hasattr(x, "item"):
        return x.item()
    raise TypeError(type(x).__name__)


def _add_reproduce(sub) -> None:
    p = add_command(sub, "reproduce", cmd_reproduce)
    p.add_argument("--out", default="reproduction", metavar="DIR",
                   help="output folder (default ./reproduction)")
    p.add_argument("--topology", "-t", default=TIME_DOMAIN_TOPOLOGY,
                   help=f"topology for the time-domain runs (default: "
                        f"{TIME_DOMAIN_TOPOLOGY}, the default of every command; the "
                        f"report pins its other topologies itself)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")


def cmd_reproduce(args) -> int:
    """the paper's Sections 3.1-3.2 on Table 1: tables, figures

    Run the paper's analysis on Table 1 -- Section 3.1 (Cases 1-4, Tables 2-5, Figures 8
    and 10-13), Section 3.2 (NLMS, Tables 6-9, Figures 15-21) and the healthy-vs-damaged
    comparison -- print the tables, and write CSV/JSON/Markdown tables, PNG figures and
    reproduction.md (ours beside the paper's) into --out."""
    model = Model(args.topology)  # validates the name
    if model.modal.zero_stiffness:
        raise ActivemountError(f"--topology: {args.topology} has a zero-stiffness mode, so its "
                               f"time response drifts; use {TIME_DOMAIN_TOPOLOGY} (the "
                               f"paper's Section 3 model) or {HEALTHY_TOPOLOGY}")
    if not args.out.strip():
        raise ActivemountError("--out: an empty folder name would write into the current "
                               "folder; give a folder, e.g. --out reproduction (or --out . "
                               "on purpose)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ActivemountError(f"--out: {args.out!r} exists and is not a folder; give a folder")
    check_output(out / "reproduction.md", (".md",), "--out")
    reproduce.run(out, args.topology, plots=not args.no_plots)
    return 0


COMMANDS = {"cases": cmd_cases, "failure": cmd_failure, "reproduce": cmd_reproduce}
