"""``activemount fit | identify-mount``: measured data (issue 13)."""

from __future__ import annotations

import math

from ..errors import ActivemountError
from ..measured.fit import LOSSES, FitSettings, fit, parse_bounds
from ..measured.frf import load_measurement, read_dataset
from ..measured.identify import IdentifySettings, identify_mount
from ..measured.measurement import QUANTITIES
from ..measured.mount_models import comparison_table
from .common import (
    add_command,
    check_output,
    finite_float,
    load_model,
    model_args,
    plot_step,
    print_written,
    printed_json,
    seed_int,
    write_outputs,
)

PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def add_parsers(sub) -> None:
    for add in (_add_fit, _add_identify_mount):
        add(sub)


def parse_band(text: str | None) -> tuple[float, float] | None:
    """``--band LO:HI`` [Hz] (None: no band)."""
    if text is None:
        return None
    a, sep, b = text.partition(":")
    try:
        lo, hi = float(a), float(b)
    except ValueError:
        lo = hi = math.nan
    if not sep or not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise ActivemountError(f"--band: expected LO:HI [Hz] with 0 <= LO < HI, got {text!r}")
    return lo, hi


def _add_fit(sub) -> None:
    p = add_command(sub, "fit", cmd_fit)
    model_args(p)
    p.add_argument("--measured", action="append", required=True, metavar="FILE",
                   help="measurement file (repeatable): .csv (freq_hz + <out>_re/_im or "
                        "_mag/_phase_deg; or a time record), .npy, .uff/.unv, .nc/.zarr")
    p.add_argument("--vary", required=True, metavar="NAME,NAME,...",
                   help="parameters to identify, e.g. k_m1z,c_m1z")
    p.add_argument("--bounds", action="append", default=[], metavar="NAME=LO:HI",
                   help="bounds (SI or units; default p0/100..100 p0 for positive kinds)")
    p.add_argument("--weights", default=None, metavar="relative|uniform|coherence[,OUT=W]",
                   help="residual weighting (default relative: 1/|H_measured|)")
    p.add_argument("--loss", default="linear", choices=LOSSES,
                   help="robust loss of scipy.optimize.least_squares (default linear)")
    p.add_argument("--loss-scale", type=finite_float("--loss-scale", positive=True),
                   default=0.02, help="f_scale of the robust loss (default 0.02)")
    p.add_argument("--starts", type=int, default=3, help="multi-start count (default 3)")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the extra starts (0)")
    p.add_argument("--input", default=None,
                   help="input of the FRFs (default the excitation; an actuator for a "
                        "measured secondary path)")
    p.add_argument("--quantity", default="receptance", choices=QUANTITIES,
                   help="what the FRF columns hold (converted to receptance m/N)")
    p.add_argument("--mapping", default=None, metavar="FILE|NODE:DIR=OUT,...",
                   help="UFF: node:direction -> position (and @NODE:DIR=INPUT)")
    p.add_argument("--fs", type=finite_float("--fs", positive=True), default=None,
                   metavar="HZ", help="time records without time_s: sampling frequency")
    p.add_argument("--channels", default=None, metavar="force,POS,...",
                   help="time records: column names (.npy) or the columns to use")
    p.add_argument("--nperseg", type=int, default=None, help="Welch segment length")
    p.add_argument("--band", default=None, metavar="LO:HI", help="fit only LO..HI Hz")
    p.add_argument("--out", default=None, metavar="FILE.toml",
                   help="write the fitted parameters as a --params file")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="measured and fitted Bode curves")
    p.add_argument("--no-verify", action="store_true",
                   help="read a dataset (sweep .nc/.zarr, frf .nc) whose checksums or content "
                        "hash fail, with a warning")


def cmd_fit(args) -> int:
    """identify parameters from measured FRFs (least squares)

    Weighted nonlinear least squares of chosen parameters on measured complex FRFs (CSV,
    UFF 58, sweep netCDF/zarr, or time records -> H1), with the Jacobian from the derived
    sensitivities; prints values, standard errors, correlations and the residual; --out
    writes a --params file of the fitted model."""

    check_output(args.out, (".toml",), "--out")
    check_output(args.plot, PLOT_SUFFIXES, "--plot")
    model = load_model(args)
    band = parse_band(args.band)
    vary = [v.strip() for v in args.vary.split(",") if v.strip()]
    meas = [read_dataset(f, False, args.input, args.quantity).validate(model)
            if args.no_verify and f.lower().endswith((".nc", ".zarr")) else
            load_measurement(f, model, input=args.input, quantity=args.quantity,
                             mapping=args.mapping, fs=args.fs, channels=args.channels,
                             nperseg=args.nperseg) for f in args.measured]
    settings = FitSettings(bounds=parse_bounds(args.bounds, model.params), weights=args.weights,
                           loss=args.loss, loss_scale=args.loss_scale, starts=args.starts,
                           seed=args.seed, band=band)
    r = fit(model, meas, vary, settings)
    # the results first (printed, --out written); the figure last, so that it costs only itself
    write_outputs((args.out, r.write_params))
    code = 3 if r.suspect else 0  # exit 3: at a bound or not matching (as nlms for "worse")
    if not printed_json(args, r.to_dict()):  # the document only when asked for
        print(_fit_text(r))
        print_written(("parameters", args.out))
    plot_step(args.plot, lambda p: r.plot(save=p))
    if not args.json:
        print_written(("plot", args.plot))
    return code


def _fit_text(r) -> str:
    """The text report of ``activemount fit``: the problem, a table of the parameters and
    (for several) their correlations; an undeterminable value prints as a dash."""
    npts = sum(m.frf.size for m in r.measurements)
    lines = [f"topology {r.topology}: fit of {', '.join(r.names)} to {npts} complex FRF points "
             f"({', '.join(f'{o}/{i}' for m in r.measurements for o, i in m.channels)}); "
             f"{r.starts} start(s), {r.iterations} iterations, residual "
             f"{100 * r.residual_rms_rel:.3g} % relative RMS",
             f"  {'parameter':<10}{'initial':>14}{'fitted':>14}{'stderr':>12}{'stderr %':>10}  unit"]
    for n, i, v, e, u in zip(r.names, r.initial, r.values, r.stderr, r.units, strict=True):
        rel = f"{100 * e / abs(v):>10.3g}" if math.isfinite(e) and v else f"{'—':>10}"
        err = f"{e:>12.4g}" if math.isfinite(e) else f"{'—':>12}"
        lines.append(f"  {n:<10}{i:>14.6g}{v:>14.6g}{err}{rel}  {u}")
    if len(r.names) > 1:
        lines.append("  correlation")
        for a, row in zip(r.names, r.correlation, strict=True):
            lines.append(f"  {a:<10}" + "".join(f"{x:>9.3f}" if math.isfinite(x) else f"{'—':>9}"
                                                for x in row))  # undeterminable (rank-deficient)
    return "\n".join(lines)


def _add_identify_mount(sub) -> None:
    p = add_command(sub, "identify-mount", cmd_identify_mount)
    p.add_argument("file", help="record: .csv (time_s, force, displacement|velocity|"
                                "acceleration) or .npy (force, displacement columns)")
    p.add_argument("--mass", type=finite_float("--mass"), default=None, metavar="KG",
                   help="moving mass on the mount [kg], required (0 only for a massless "
                        "fixture at the response sensor; > 0 for the half-power method)")
    p.add_argument("--fs", type=finite_float("--fs", positive=True), default=None,
                   metavar="HZ", help="sampling frequency when there is no time_s column")
    p.add_argument("--nperseg", type=int, default=None, help="Welch segment length")
    p.add_argument("--band", default=None, metavar="LO:HI",
                   help="identification band [Hz] (default: where coherence is high)")
    p.add_argument("--coherence-min", type=finite_float("--coherence-min"), default=0.9,
                   help="coherence threshold (default 0.9)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="k', k'', loss factor")


def cmd_identify_mount(args) -> int:
    """one mount's k*, loss factor, half-power k, c

    Single-mount identification from a chirp test record (force and
    displacement/velocity/acceleration of the mass on the mount, as the paper's rig):
    dynamic stiffness k* = k' + i k'', loss factor, and k, c by least squares and by the
    half-power method; and the Kelvin-Voigt, hysteretic and fractional element models
    fitted to k* (parameters, standard errors, residual, parameter count, AIC)."""

    check_output(args.plot, PLOT_SUFFIXES, "--plot")
    settings = IdentifySettings(band=parse_band(args.band), coherence_min=args.coherence_min,
                                nperseg=args.nperseg)
    r = identify_mount(args.file, args.mass, args.fs, settings)
    doc = r.to_dict()
    if not printed_json(args, doc):
        print(_mount_text(r, doc))
    plot_step(args.plot, lambda p: r.plot(save=p))
    if not args.json:
        print_written(("plot", args.plot))
    return 0


def _mount_text(r, doc: dict) -> str:
    """The text report of ``activemount identify-mount``."""
    d, hp = doc["direct"], doc["half_power"]
    lines = [f"{doc['file']}: {doc['frequencies']} frequencies in {r.band_hz[0]:g}-"
             f"{r.band_hz[1]:g} Hz at {r.fs:g} Hz sampling, moving mass {r.mass:g} kg; "
             f"coherence >= {doc['coherence_min']:.3f}",
             f"  dynamic stiffness (least squares of k' = k, k'' = c w): k = {d['k']:.6g} N/m, "
             f"c = {d['c']:.6g} N s/m; mean loss factor {doc['loss_factor_mean']:.4g}"]
    if hp:
        lines.append(f"  half-power: f_n = {hp['natural_frequency_hz']:.5g} Hz (f1 "
                     f"{hp['f1_hz']:.5g}, f2 {hp['f2_hz']:.5g} Hz), zeta = "
                     f"{hp['damping_ratio']:.5g}, k = {hp['k']:.6g} N/m, c = {hp['c']:.6g} N s/m")
    else:
        lines.append("  half-power: needs --mass (the moving mass) for a resonance")
    if r.models:
        lines.append(f"  element models fitted to k* over the band (best AIC first: "
                     f"{r.models[0].model}):")
        lines.append(comparison_table(r.models))
    return "\n".join(lines)


COMMANDS = {"fit": cmd_fit, "identify-mount": cmd_identify_mount}
