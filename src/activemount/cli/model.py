"""``activemount info | response | frf | export | derive``."""

from __future__ import annotations

import json
import math

from ..errors import ActivemountError
from ..model.export import FORMATS, export_model
from ..model.frf import format_table, frequency_response_function
from ..params import DISPLAY_UNITS, KIND_UNITS, unit_registry
from ..topologies.cache import Entry, read_record
from ..topologies.files import derive_file, module_name
from .common import (
    add_command,
    check_output,
    excitation_args,
    excitation_freq,
    load_model,
    model_args,
    print_written,
    printed_json,
    write_outputs,
)


def add_parsers(sub) -> None:
    for add in (_add_info, _add_response, _add_frf, _add_export, _add_derive):
        add(sub)


def _add_info(sub) -> None:
    model_args(add_command(sub, "info", cmd_info))


def cmd_info(args) -> int:
    """DOFs, inputs, positions, parameters with units, modes

    Show a topology: DOFs, inputs, named positions, parameters (SI and paper units) and
    its modes, with zero-stiffness modes flagged."""

    model = load_model(args)
    k = model.kernels
    modal = model.modal
    params = model.params
    if args.json:  # the document only when asked for
        print(json.dumps(model.to_dict(), indent=2))
        return 0
    ureg = unit_registry()
    print(f"topology {model.topology}: {k.DESCRIPTION}")
    print(f"derivation hash {k.DERIVATION_HASH[:16]}")
    print(f"DOFs (q): {', '.join(model.dofs)}")
    print(f"mount coordinates (q'): {', '.join(model.mount_coordinates)}")
    inputs = ", ".join(f"{n} ({kind})" for n, kind in zip(k.INPUT_NAMES, k.INPUT_KINDS,
                                                          strict=True))
    print(f"inputs: {inputs}")
    print(f"positions: {', '.join(model.outputs)}")
    print("\nparameters")
    for n in params:
        kind = params.kinds[n]
        si = KIND_UNITS[kind]
        disp = DISPLAY_UNITS.get(kind, si)
        shown = ureg.Quantity(params[n], si).to(disp).magnitude
        print(f"  {n:<8} {params[n]:>12.6g} {si:<8} = {shown:>10.6g} {disp:<7} ({kind})")
    print("\nmodes (undamped natural frequency, modal damping estimate; damped frequency and "
          "damping ratio of the paired pole)")
    for i, m in enumerate(modal.modes, 1):
        flag = "  ZERO-STIFFNESS MODE" if m.zero_stiffness else ""
        zeta = "    -" if not math.isfinite(m.damping_ratio) else f"{m.damping_ratio:.4f}"
        pole = ("" if not math.isfinite(m.pole_damping_ratio) else
                f"  damped {m.damped_freq_hz:10.3f} Hz  zeta {m.pole_damping_ratio:.4f}")
        print(f"  {i}: {m.freq_hz:10.3f} Hz  zeta {zeta}{pole}{flag}")
    _print_rigid_bodies(model)
    if modal.zero_stiffness:
        fix = (f"; a non-zero {' or '.join(modal.remedies)} removes it" if modal.remedies
               else "")
        print(f"\nwarning: {len(modal.zero_stiffness)} zero-stiffness mode(s): the structure "
              f"can move with no restoring force, so a time simulation from rest drifts{fix} "
              f"(see ERRATA.md)")
    return 0


def _add_response(sub) -> None:
    p = add_command(sub, "response", cmd_response)
    model_args(p)
    excitation_args(p)


def cmd_response(args) -> int:
    """steady-state response of every position to a harmonic force

    Steady-state response of every named position to the topology's harmonic
    excitation F cos(omega t) (no control)."""
    model = load_model(args)
    out = model.frequency_response(freq=[excitation_freq(args, model)],
                                   force=args.force).to_dict()
    if printed_json(args, out):
        return 0
    excitations = [n for n, kind in zip(model.inputs, model.kernels.INPUT_KINDS, strict=True)
                   if kind == "excitation"]
    each = " each" if len(excitations) > 1 else ""
    print(f"topology {model.topology}: steady-state response to {', '.join(excitations)} = "
          f"{args.force:g} N{each} at {args.freq:g} Hz (phase relative to {excitations[0]})")
    print(f"  {'position':<10}{'amplitude [m]':>15}{'phase [deg]':>13}{'RMS [um]':>13}")
    for name, e in out["positions"].items():
        if "kind" in e:  # a velocity, acceleration, force or deflection: its own unit
            db = "" if e["rms_db"] is None else f"   {e['rms_db']:.2f} dB re {e['db_re']} (RMS)"
            print(f"  {name:<10}{e['amplitude']:>15.4e}{e['phase_deg']:>13.2f}"
                  f"{'':>13}   {e['kind']} [{e['unit']}], RMS {e['rms']:.4e}{db}")
            continue
        note = ""
        if e.get("quadratic"):
            note = (f"   quadratic: mean {e['mean_m']:.3e} m, "
                    f"2f amplitude {e['amplitude_2f_m']:.3e} m")
        print(f"  {name:<10}{e['amplitude_m']:>15.4e}{e['phase_deg']:>13.2f}"
              f"{e['rms_um']:>13.5g}{note}")
    return 0


def _add_frf(sub) -> None:
    p = add_command(sub, "frf", cmd_frf)
    model_args(p)
    p.add_argument("--input", default=None, metavar="INPUT",
                   help="the driven input (default: the topology's first, its excitation)")
    p.add_argument("--outputs", default=None, metavar="POS,POS,...",
                   help="linear output positions (default all of them; for a "
                        "transmissibility all but the reference)")
    p.add_argument("--freq", default="1:2000:500:log", metavar="START:STOP:N[:log]",
                   help="frequencies [Hz] (default 1:2000:500:log)")
    p.add_argument("--quantity", default="receptance",
                   metavar="QUANTITY",
                   help="receptance [m/N] (default), mobility [m/s/N], accelerance [m/s^2/N], "
                        "dynamic-stiffness [N/m] = 1/receptance, transmissibility [m/m] = "
                        "output / --reference")
    p.add_argument("--reference", default=None, metavar="POS",
                   help="reference output of a transmissibility (required for it)")
    p.add_argument("--db", action="store_true",
                   help="table and plot magnitudes in dB re 1 unit (JSON/CSV/netCDF stay linear)")
    p.add_argument("--plot", metavar="FILE.png", help="write a Bode plot")
    p.add_argument("--out", metavar="FILE.csv|.nc", help="write magnitude and phase per output")


def cmd_frf(args) -> int:
    """frequency-response function of one input: table, Bode, dB, CSV/netCDF

    Frequency-response function of one input (the excitation W or an actuator,
    1 N cos(omega t), every other input zero) to linear output positions: magnitude and
    phase (unwrapped, relative to the input's cos(omega t)) over a frequency grid.
    Quadratic positions (P3, P5_horiz) have no FRF and are refused. --plot draws a Bode
    plot with the modes marked and, for an actuator, the phase band where plain NLMS
    converges."""

    check_output(args.out, (".csv", ".nc"), "--out")
    check_output(args.plot, (".png", ".pdf", ".svg"), "--plot")
    model = load_model(args)
    r = frequency_response_function(model, args.input, args.outputs or None, args.freq,
                                    args.quantity, args.reference)
    write_outputs((args.plot, lambda p: r.plot(db=args.db, save=p)), (args.out, r.save))
    if args.json:
        print(json.dumps(r.to_dict()))
        return 0
    ref = f" over {r.reference}" if r.reference else ""
    print(f"topology {r.topology}: {r.quantity}{ref} [{r.unit}] of {r.input} ({r.input_kind}, "
          f"1 N cos(wt)); phase [deg] unwrapped, relative to the input's cos(wt)")
    print(format_table(r, db=args.db))
    print_written(("plot", args.plot), ("FRF", args.out))
    return 0


def _add_export(sub) -> None:
    p = add_command(sub, "export", cmd_export)
    model_args(p)
    p.add_argument("--format", default=None, metavar="mat|json",
                   help="file format (default: from the --out suffix)")
    p.add_argument("--out", required=True, metavar="FILE.mat|.json", help="the file to write")


def cmd_export(args) -> int:
    """the state space (A, B, C, D, Q, names) as .mat or .json

    Write the continuous state space x' = A x + B u, y = C x + D u of a topology
    (x = [q, q_dot]) with its state, input and output names, the quadratic parts Q and the
    parameters to a MATLAB .mat file (scipy.io.savemat) or JSON. The quadratic positions
    (P3, P5_horiz) are not linear: their C row is the linear part only (a warning says
    so)."""
    from pathlib import Path


    out = check_output(args.out, (".mat", ".json"), "--out")
    fmt = args.format or out.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ActivemountError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    if out.suffix.lower() != f".{fmt}":
        raise ActivemountError(f"--out: {out.name!r} must end in .{fmt} for --format {fmt}")
    model = load_model(args)
    export_model(model, out, fmt)
    k = model.kernels
    quad = [n for n, q in zip(k.OUTPUT_NAMES, k.OUTPUT_IS_QUADRATIC, strict=True) if q]
    ns = 2 * k.NDOF
    doc = {"topology": model.topology, "out": str(Path(out)), "format": fmt,
           "states": list(model.dofs) + [f"{d}_dot" for d in model.dofs],
           "inputs": list(model.inputs), "outputs": list(model.outputs),
           "quadratic_outputs": quad,
           "shapes": {"A": [ns, ns], "B": [ns, k.NINPUT], "C": [k.NOUTPUT, ns],
                      "D": [k.NOUTPUT, k.NINPUT], "Q": [k.NOUTPUT, k.NDOF, k.NDOF]}}
    if printed_json(args, doc):
        return 0
    print(f"topology {model.topology}: state space x' = A x + B u, y = C x + D u with x = "
          f"[q, q_dot], {ns} states, inputs {', '.join(model.inputs)}, outputs "
          f"{', '.join(model.outputs)}")
    print("  " + ", ".join(f"{n} {'x'.join(map(str, s))}" for n, s in doc["shapes"].items())
          + (f"; {', '.join(quad)}: C is the linear part, Q the quadratic one" if quad else ""))
    print(f"wrote {fmt} to {out}")
    return 0


def _print_rigid_bodies(model) -> None:
    """Torque roll axis and the kinetic-energy decoupling table of every 6-DOF body."""
    modal = model.modal
    for rb in model.rigid_bodies():
        t = ", ".join(f"{v:.4f}" for v in rb.torque_axis)
        tra = ", ".join(f"{v:.4f}" for v in rb.torque_roll_axis)
        print(f"\nbody {rb.body}: torque axis ({t}) from {rb.torque_source}; torque roll axis "
              f"J^-1 t / |J^-1 t| = ({tra})")
        cols = [model.dofs.index(d) for d in rb.dofs]
        print(f"  modal kinetic energy [%] in {rb.body}'s DOFs (rows: modes)")
        print("  mode   freq [Hz] " + "".join(f"{d:>10}" for d in rb.dofs) + "     total")
        for i, m in enumerate(modal.modes, 1):
            e = m.kinetic_energy_fraction[cols] * 100
            print(f"  {i:>4} {m.freq_hz:10.3f} " + "".join(f"{v:10.1f}" for v in e)
                  + f"{e.sum():10.1f}")


def _add_derive(sub) -> None:
    p = add_command(sub, "derive", cmd_derive)
    p.add_argument("file", metavar="FILE.toml", help="the topology file")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="folder to write the module to (default: the user cache, "
                        "$ACTIVEMOUNT_CACHE overrides it)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")


def cmd_derive(args) -> int:
    """derive a topology .toml into a generated kernel module

    Derive the equations of motion of a topology file and render its generated kernel
    module (needs the derive extra: pip install activemount[derive]). Without --out the
    module goes to the user cache, where --topology FILE.toml finds it; an up-to-date
    module is kept if it verifies (its record: sha256, name, derivation hash), else it is
    derived again. The cache must be yours and writable by no one else."""
    import time


    t0 = time.perf_counter()
    target = derive_file(args.file, args.out)
    elapsed = time.perf_counter() - t0
    entry = Entry(target.parent, target.stem)
    doc = {"file": args.file, "module": module_name(args.file), "path": str(target),
           "sha256": read_record(entry)["sha256"], "record": str(entry.record),
           "seconds": elapsed}
    if not printed_json(args, doc):
        print(f"derived {args.file} -> {target} ({elapsed:.1f} s)")
    return 0


COMMANDS = {"info": cmd_info, "response": cmd_response, "frf": cmd_frf, "export": cmd_export,
            "derive": cmd_derive}
