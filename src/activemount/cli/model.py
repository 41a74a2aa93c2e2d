"""``activemount info | response | frf | export | derive``."""

from __future__ import annotations

import json
import math

from ..errors import ActivemountError
from ..model.export import FORMATS, export_model
from ..model.frf import PHASES, format_table, frequency_response_function
from ..model.loads import unit_text
from ..params import DISPLAY_UNITS, KIND_UNITS, unit_registry
from ..topologies.cache import Entry, read_record
from ..topologies.files import derive_file, module_name
from ..units import db_reference, display_unit
from .common import (
    add_command,
    check_output,
    excitation_args,
    load_model,
    loads_line,
    model_args,
    phase_reference,
    plot_step,
    print_written,
    printed_json,
    run_freq,
    run_loads,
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
    units = model.input_units
    inputs = ", ".join(f"{n} ({kind}, {unit_text(units[n])})"
                       for n, kind in zip(k.INPUT_NAMES, k.INPUT_KINDS, strict=True))
    print(f"inputs: {inputs}")
    loads = model.default_loads()
    freq = model.declared_frequency(loads)
    print(f"default loads: {loads.text()}"
          + (f" at {freq:g} Hz" if freq is not None else " (no declared frequency: commands "
             "that excite it need --freq)"))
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
    """steady-state response of every position to the harmonic loads

    Steady-state response of every named position to the topology's harmonic excitation
    F cos(omega t) (no control): by default its first excitation alone at its declared
    amplitude and frequency; --drive chooses the excitations, their amplitudes (with units)
    and phases."""
    model = load_model(args)
    loads = run_loads(args, model)
    freq = run_freq(args, model, loads)
    out = model.frequency_response(freq=[freq], force=None, loads=loads).to_dict()
    if printed_json(args, out):
        return 0
    print(f"topology {model.topology}: steady-state response to {loads_line(loads)} at "
          f"{freq:g} Hz (phase relative to {phase_reference(loads)})")
    print(f"  {'position':<10}{'amplitude [m]':>15}{'phase [deg]':>13}{'RMS [µm]':>13}")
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
                   help="receptance [m/N] (default), mobility [m/s/N], accelerance [m/s²/N], "
                        "apparent-stiffness [N/m] = 1/receptance of a path, transmissibility "
                        "[m/m] = output / --reference, or dynamic-stiffness [N/m] of an "
                        "--element: the force across it over its deflection, k + iωc along "
                        "its axes (blocked: its actuator at zero force)")
    p.add_argument("--element", default=None, metavar="NAME",
                   help="the element of --quantity dynamic-stiffness")
    p.add_argument("--reference", default=None, metavar="POS",
                   help="reference output of a transmissibility (required for it)")
    p.add_argument("--phase", default="unwrapped", choices=PHASES,
                   help="phase continuous along the grid (default) or wrapped to ±180°, in "
                        "the table, the plot, JSON and --out")
    p.add_argument("--db", nargs="?", const=True, default=None, metavar="REF",
                   help="table and plot magnitudes in dB, re 1 unit of the quantity, or re "
                        "REF: a value in that unit or with units, e.g. --db '1 um/N' "
                        "(JSON/CSV/netCDF stay linear)")
    p.add_argument("--plot", metavar="FILE.png", help="write a Bode plot")
    p.add_argument("--out", metavar="FILE.csv|.nc", help="write magnitude and phase per output")


def cmd_frf(args) -> int:
    """frequency-response function of one input: table, Bode, dB, CSV/netCDF

    Frequency-response function of one input (an excitation or an actuator,
    1 N cos(omega t), every other input zero) to linear output positions: magnitude and
    phase (unwrapped or wrapped, relative to the input's cos(omega t)) over a frequency
    grid; or the dynamic stiffness of one element (--element). Quadratic positions (P3,
    P5_horiz) have no FRF and are refused. --plot draws a Bode plot with the modes marked
    and, for an actuator, the phase band where plain NLMS converges."""

    check_output(args.out, (".csv", ".nc"), "--out")
    check_output(args.plot, (".png", ".pdf", ".svg"), "--plot")
    model = load_model(args)
    if args.element is not None and args.quantity != "dynamic-stiffness":
        raise ActivemountError("--element: only with --quantity dynamic-stiffness (an "
                               "element's); drop it or add --quantity dynamic-stiffness")
    if args.quantity == "dynamic-stiffness" and args.input is not None:
        raise ActivemountError("--input: a dynamic stiffness is an element's; name it with "
                               "--element (a path's 1/receptance is --quantity "
                               "apparent-stiffness)")
    driven = args.element if args.quantity == "dynamic-stiffness" else args.input
    r = frequency_response_function(model, driven, args.outputs or None, args.freq,
                                    args.quantity, args.reference)
    if args.db is not None:
        db_reference(args.db, r.unit)  # a bad reference is refused before anything is written
    # the results first (--out written, printed); the figure last, costing only itself
    write_outputs((args.out, lambda p: r.save(p, phase=args.phase)))
    if args.json:
        print(json.dumps(r.to_dict(phase=args.phase)))
    else:
        print(_frf_header(r, args.phase))
        print(format_table(r, db=False if args.db is None else args.db, phase=args.phase))
        print_written(("FRF", args.out))
    plot_step(args.plot, lambda p: r.plot(db=False if args.db is None else args.db,
                                          phase=args.phase, save=p))
    if not args.json:
        print_written(("plot", args.plot))
    return 0


def _frf_header(r, phase: str) -> str:
    """The first line of ``activemount frf``: what the table holds, in which unit and phase."""
    unit = display_unit(r.unit)
    how = "unwrapped" if phase == "unwrapped" else "wrapped to ±180°"
    if r.input_kind == "element":
        acts = "".join(f"; {n} acts across it along ({', '.join(f'{v:g}' for v in d)}) of its "
                       f"axes: the blocked stiffness, {n} at zero force" for n, d in r.actuators)
        return (f"topology {r.topology}: dynamic stiffness [{unit}] of element {r.input} "
                f"(force across it / its deflection, k + iωc along its axes{acts}); phase "
                f"[deg] {how}")
    ref = f" over {r.reference}" if r.reference else ""
    return (f"topology {r.topology}: {r.quantity}{ref} [{unit}] of {r.input} ({r.input_kind}, "
            f"1 {display_unit(r.input_unit)} cos(ωt)); phase [deg] {how}, relative to the input's "
            f"cos(ωt)")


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
        if rb.torque_roll_axis is None:  # no torque input acts on it: no torque roll axis
            print(f"\nbody {rb.body}: no torque input acts on it (no torque roll axis)")
        else:
            t = ", ".join(f"{v:.4f}" for v in rb.torque_axis)
            tra = ", ".join(f"{v:.4f}" for v in rb.torque_roll_axis)
            print(f"\nbody {rb.body}: torque axis ({t}) from {rb.torque_source}; torque roll "
                  f"axis J⁻¹t / |J⁻¹t| = ({tra})")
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
