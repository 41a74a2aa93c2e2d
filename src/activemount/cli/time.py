"""``activemount simulate | nlms | runup``."""

from __future__ import annotations

import warnings

from ..adaptive.base import ALGORITHMS, build_algorithm
from ..adaptive.results import TIMESERIES_SUFFIXES, bands_of, describe_bands, spectra_range
from ..adaptive.results import write_timeseries as write_adaptive_timeseries
from ..adaptive.run import run_adaptive
from ..adaptive.secondary import MeasuredPath, OnlinePath
from ..control.zeroing import case_of_control
from ..errors import ActivemountError
from ..extensions import note
from ..measured.secondary import MeasuredSecondaryPath
from ..orders.control import controller_class
from ..orders.profiles import OrderExcitation, RpmProfile, order_label
from ..orders.results import write_netcdf
from ..orders.runup import run_runup
from ..plotting.base import savefig
from ..plotting.orders import (
    CampbellOptions,
    campbell_plot,
    force_orders_plot,
    order_cuts_plot,
)
from ..timedomain.scenarios import run_scenario, write_timeseries
from ..timedomain.settings import RunSettings
from ..timedomain.signals import SIGNALS, drive_signals
from ..units import display_unit
from ..validation import number_list
from .common import (
    add_command,
    change_cell,
    check_output,
    excitation_args,
    excitation_freq,
    finite_doc,
    finite_float,
    load_model,
    model_args,
    num_cell,
    order_args,
    parse_window,
    phase_args,
    plot_step,
    print_written,
    printed_json,
    run_args,
    run_loads,
    saturation_args,
    saturation_options,
    secondary_path_args,
    signal_freq,
    text_table,
    update_args,
    write_outputs,
)
from .flags import to_flags


def add_parsers(sub) -> None:
    for add in (_add_simulate, _add_nlms, _add_runup):
        add(sub)


def _add_simulate(sub) -> None:
    p = add_command(sub, "simulate", cmd_simulate)
    model_args(p)
    excitation_args(p)
    p.add_argument("--signal", default="sine", metavar="sine|am|fm|noise|FILE",
                   help="excitation: sine (Eq. 40), am (Eq. 41), fm (Eq. 45), seeded noise "
                        "(--force is its RMS), or a .csv/.npy file of forces [N] (default sine)")
    p.add_argument("--control", default="none", metavar="none|caseN",
                   help="the control force of the topology's zeroing case N ([[cases]] in its "
                        "file; Eq. 32) at the (carrier) frequency")
    p.add_argument("--actuator", default=None,
                   help="actuator for the control (default: the topology's first)")
    p.add_argument("--hold", default="quadratic", choices=("quadratic", "zoh"),
                   help="input hold of the exact discretisation (default quadratic)")
    phase_args(p)
    run_args(p, "control starts at this time [s]; > 0 reports settling times")
    p.add_argument("--out", metavar="FILE.csv|.npz", help="write the time series")
    p.add_argument("--plot", metavar="FILE.png",
                   help="plot the traces: the steady state over --window, or with "
                        "--switch-on the transient around the (marked) switch-on time")


def cmd_simulate(args) -> int:
    """state-space time simulation, optionally with a Case

    Time simulation from rest of the excitation alone and, with --control caseN, with the
    control force of the topology's zeroing case N; prints the steady-state RMS per position
    over --window (a model with a zero-stiffness mode drifts in time)."""
    check_output(args.out, (".csv", ".npz"), "--out")
    check_output(args.plot, (".png", ".pdf", ".svg"), "--plot")
    model = load_model(args)
    case = case_of_control(model, args.control)
    settings = RunSettings(actuator=args.actuator, duration=args.duration, fs=args.fs,
                           window=parse_window(args.window), switch_on=args.switch_on,
                           seed=args.seed)
    loads = run_loads(args, model)
    signal = drive_signals(args.signal, loads, settings,
                           freq_hz=signal_freq(args, model, loads) or 1.0, phase=args.phase)
    sc = run_scenario(model, signal, settings, target=None if case is None else case.target,
                      control_name=args.control, hold=args.hold)
    doc = finite_doc(sc.to_dict())
    title = (f"{sc.topology}: {sc.signal} excitation"
             + (f", {sc.control_name} control" if sc.control else ""))
    # the results first (printed, --out written); the figure last, so that it costs only itself
    write_outputs((args.out, lambda p: write_timeseries(sc, p)))
    if not printed_json(args, doc):
        _print_scenario(sc, doc)
        print_written(("time series", args.out))
    plot_step(args.plot, lambda p: sc.plot(title=title, save=p))
    if not args.json:
        print_written(("plot", args.plot))
    return 0


def _print_scenario(sc, doc) -> None:
    """The text report of ``simulate``: the run, the control, RMS per position."""
    window = sc.window
    print(f"topology {sc.topology}: {sc.signal} excitation {sc.excitation}"
          + (f" (--phase {sc.phase})" if sc.phase else "")
          + f", {sc.before.timepts[-1]:g} s at {sc.before.fs:g} Hz ({sc.before.hold} hold, "
          f"{sc.before.method} stepping); {_rms_label(bool(doc.get('units')))} over "
          f"{window[0]:g}-{window[1]:g} s")
    if sc.hold_note:
        print(f"  {sc.hold_note}")
    if sc.control is not None:
        c = sc.control
        print(f"control {sc.control_name}: zero {c.target} with {c.actuator}, "
              f"{c.amplitude_n:.4f} N at {c.phase_deg:.2f} deg, {c.freq_hz:g} Hz"
              + (f", on from {sc.switch_on:g} s" if sc.switch_on > 0 else ""))
    units = doc.get("units", {})  # outputs that are not lengths, in their SI unit
    um = "" if units else " [µm]"
    header, rows = ["position", *(["unit"] if units else []), f"before{um}"], []
    if sc.control is not None:
        header += [f"after{um}", "change"] + (["settle [s]"] if sc.settling_time else [])
    for n in sc.outputs:
        key = "" if n in units else "_um"
        b = doc[f"rms_before{key}"][n]
        row = [n, *([display_unit(units.get(n, "µm"))] if units else []), f"{b:.4g}"]
        if sc.control is not None:
            a = doc[f"rms_after{key}"][n]
            row += [f"{a:.4g}", change_cell(b, a)]
            if sc.settling_time:
                row.append(num_cell(sc.settling_time[n], ".4f"))
        rows.append(row)
    print(text_table(header, rows))


def _add_nlms(sub) -> None:
    p = add_command(sub, "nlms", cmd_nlms)
    model_args(p)
    excitation_args(p)
    p.add_argument("--signal", default="sine", metavar="sine|am|fm|FILE",
                   help="excitation (default sine); noise is not a tonal reference; a .csv/.npy "
                        "file needs --ref-freqs")
    phase_args(p)

    p.add_argument("--algorithm", default="auto",
                   help=f"{' | '.join(ALGORITHMS)} (default: nlms for sine, multi-nlms for "
                        "am/fm)")
    step = p.add_mutually_exclusive_group()
    step.add_argument("--mu", type=finite_float("--mu", positive=True), default=None,
                      help="step size (default: 2e4 N/m for (multi-)NLMS, 2e-3 for FxLMS, 1e4 "
                           "LMS)")
    step.add_argument("--mu-normalized", type=finite_float("--mu-normalized"), default=None,
                      metavar="MU",
                      help="normalised step in (0, 2) as MATLAB's dsp.LMSFilter: the loop gain "
                           "per sample; --mu = MU for FxLMS, MU / |S| for NLMS (|S| the "
                           "model's secondary path [m/N] at the reference), MU / (|S| length/2) "
                           "for LMS. The default topology keeps the loop stable only up to about "
                           "0.03 at its first position (less elsewhere with FxLMS): start "
                           "near 0.003")
    p.add_argument("--length", type=int, default=2, help="taps per reference component (2)")
    p.add_argument("--leakage", type=finite_float("--leakage"), default=1.0,
                   help="LeakageFactor in (0, 1], 1 = none (default)")
    p.add_argument("--offset", type=finite_float("--offset"), default=0.0,
                   help="regularisation delta of Eq. 39 (default 0)")
    p.add_argument("--ref-freqs", default=None, metavar="F1,F2,...",
                   help="reference components [Hz] (default: the carrier --freq; for multi-: "
                        "the excitation's tones, the carrier and its sidebands fc-fm,fc,fc+fm "
                        "for am/fm); required with a file excitation")
    p.add_argument("--error-sensor", default=None, metavar="POS[,POS,...]",
                   help="position(s) used as error (default: the topology's first linear "
                        "position); several: multi-channel FxLMS")
    p.add_argument("--actuator", default=None, metavar="A[,B]",
                   help="actuator(s) driven (default: the topology's first); several: "
                        "multi-channel FxLMS")
    p.add_argument("--snr-db", type=finite_float("--snr-db"), default=None,
                   help="measurement noise on the error sensor at this SNR [dB] (default none)")
    secondary_path_args(p)
    update_args(p)
    saturation_args(p)
    p.add_argument("--secondary-path", default=None, metavar="FILE|A=FILE,...|online",
                   help="FxLMS: a measured S^ (FRF file, interpolated; or FIR taps *.fir.csv/"
                        ".npy at --fs) instead of the model's, or 'online': identified with "
                        "auxiliary noise (Eriksson), no model of the path")
    p.add_argument("--aux-noise", type=finite_float("--aux-noise", positive=True),
                   default=0.5, metavar="N", help="online: auxiliary noise RMS [N] (0.5)")
    p.add_argument("--sp-length", type=int, default=256,
                   help="online: FIR taps of the identified path (256)")
    p.add_argument("--sp-mu", type=finite_float("--sp-mu", positive=True), default=0.01,
                   help="online: normalised identification step (0.01)")
    p.add_argument("--sp-warmup", type=finite_float("--sp-warmup"), default=1.0,
                   metavar="S", help="online: identification time before the control starts "
                                     "[s] (1)")
    p.add_argument("--band", default=None, metavar="LO:HI[,LO:HI...]",
                   help="band of the FFT-based RMS [Hz] over the last 1 s (default: each "
                        "reference frequency +-12.5 %%, their union with several; a band RMS "
                        "before control below 1e-6 of the position's RMS is at the noise "
                        "floor: no change reported)")
    run_args(p, "controller start [s] (default 0)")
    p.add_argument("--plot", metavar="FILE.png",
                   help="error signal and its moving RMS (also for a diverged run, the "
                        "divergence marked)")
    p.add_argument("--spectra", metavar="FILE.png",
                   help="amplitude spectra before/after per position in dB re 1 µm (Hann "
                        "window, last 1 s) around the band (widened by half its width each "
                        "side, every reference frequency inside), the reference frequencies "
                        "marked, the quadratic positions at 2f")
    p.add_argument("--out", metavar="FILE.nc|.csv|.npz",
                   help="write the time series (excitation, error, forces, every position "
                        "before/after), atomically")


def cmd_nlms(args) -> int:
    """adaptive control: LMS, NLMS, multi-NLMS, FxLMS

    Closed-loop adaptive control (Section 3.2) of sine (Eq. 40), AM (Eq. 41) or FM
    (Eq. 45) excitation, against the same run without control: steady-state and band RMS
    per position, and the convergence of the error sensor."""
    check_output(args.plot, (".png", ".pdf", ".svg"), "--plot")
    check_output(args.spectra, (".png", ".pdf", ".svg"), "--spectra")
    check_output(args.out, TIMESERIES_SUFFIXES, "--out")
    model = load_model(args)
    band = _parse_bands(args.band)
    settings = RunSettings(args.error_sensor, args.actuator or None, args.duration, args.fs,
                           parse_window(args.window), args.switch_on, args.snr_db, args.seed,
                           **saturation_options(args))
    loads = run_loads(args, model)
    drives = drive_signals(args.signal, loads, settings,
                           freq_hz=signal_freq(args, model, loads) or 1.0, phase=args.phase)
    signal = drives[model.inputs[0]] if list(drives) == [model.inputs[0]] else drives
    first = next(iter(drives.values()))  # the reference tones: the drives share the carrier
    alg = build_algorithm(args.algorithm, first, model=model, settings=settings,
                          step_size_normalized=args.mu_normalized,
                          **_algorithm_options(args, model))
    r = run_adaptive(model, signal, alg, settings)
    band = bands_of(band, r.algorithm.frequencies_hz)
    title = (f"{model.topology}: {alg.name}, {args.signal} excitation, error sensor "
             f"{','.join(r.sensors)}")
    if r.diverged_at is not None:
        msg = r.divergence_message()
        if args.plot:  # the diverged run's convergence, the divergence marked
            r.plot(title=title, save=args.plot)
            msg += f"; wrote the convergence plot (divergence marked) to {args.plot}"
        raise ActivemountError(msg)
    doc = finite_doc(r.to_dict(band))
    write_outputs((args.out, lambda p: write_adaptive_timeseries(r, p)))  # figures last
    code = 0
    if r.worse:  # exit 3: the controller made the error sensor worse
        warnings.warn(r.worse_message(), RuntimeWarning, stacklevel=1)
        code = 3
    elif (msg := r.not_converged_message()) is not None:
        warnings.warn(msg, RuntimeWarning, stacklevel=1)
    if not printed_json(args, doc):
        _print_adaptive(args, r, doc, band)
    plot_step(args.plot, lambda p: r.plot(title=title, save=p))
    plot_step(args.spectra, lambda p: r.plot(
        kind="spectra", band=spectra_range(band, r.algorithm.frequencies_hz), save=p,
        title=f"{model.topology}: {alg.name}, {args.signal} excitation"), "--spectra")
    if not args.json:
        print_written(("plot", args.plot), ("spectra", args.spectra))
    return code


def _freq(args, model):
    """The excitation frequency of a tonal signal (``--freq`` or the topology's registered
    default, else a one-line error); a noise or file excitation has none."""
    return excitation_freq(args, model) if args.signal in ("sine", "am", "fm") else args.freq


def _parse_bands(text):
    """``--band LO:HI[,LO:HI...]`` as (lo, hi) pairs [Hz] (None: the run's default); the
    library checks 0 <= LO < HI."""
    if text is None:
        return None
    out = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = (part if ":" in part else part.replace("-", ":", 1)).partition(":")
        try:
            out.append((float(lo), float(hi)))
        except ValueError:
            raise ActivemountError(f"--band: expected LO:HI[,LO:HI...] in Hz, got "
                                   f"{text!r}") from None
        if not sep:
            raise ActivemountError(f"--band: expected LO:HI[,LO:HI...] in Hz, got {text!r}")
    return out


def _algorithm_options(args, model) -> dict:
    """The algorithm's parameters from the flags (None: the algorithm's default)."""
    path = args.secondary_path
    if path == "online":
        path = OnlinePath(aux_noise=args.aux_noise, sp_length=args.sp_length, sp_mu=args.sp_mu,
                          sp_warmup=args.sp_warmup)
    elif path:
        path = MeasuredPath(MeasuredSecondaryPath.load(path, model, args.error_sensor,
                                                       args.actuator or None))
    return {"step_size": args.mu, "length": args.length, "leakage": args.leakage,
            "offset": args.offset,
            "frequencies_hz": (number_list(args.ref_freqs, "frequencies_hz")
                               if args.ref_freqs else None),
            "secondary_path_gain": args.sp_gain, "secondary_path_phase_deg": args.sp_phase_deg,
            "secondary_path": path or None, "update": args.update,
            "regularization": args.regularization}


def _print_adaptive(args, r, doc, band) -> None:
    """The text report of ``nlms``: the run, the hold, the update, RMS per position,
    convergence against the least-squares optimum."""
    cv, st = doc["convergence"], doc["settings"]
    window = r.window
    print(f"topology {r.topology}: {r.algorithm.name} on {args.signal} excitation "
          f"{r.excitation}" + (f" (--phase {r.phase})" if r.phase else "")
          + f", error sensor {','.join(r.sensors)}, actuator {','.join(r.actuators)}, "
          f"mu {st['step_size']:g}"
          + ("" if st["step_size_normalized"] is None else
             f" (loop gain {st['step_size_normalized']:.3g} per sample)")
          + ", "
          f"{st['length']} taps x {len(st['reference_hz'])} component(s) "
          f"{', '.join(f'{f:g}' for f in st['reference_hz'])} Hz"
          + (" (from --ref-freqs)" if args.signal not in SIGNALS else ""))
    path = getattr(r.algorithm, "secondary_path", None)
    if path is not None and path.label:
        print(f"  secondary-path estimate: {path.describe()}")
    if st["update"] is not None and (len(r.sensors) > 1 or len(r.actuators) > 1
                                     or st["update"] != "normalized"):
        print(f"  {st['update']} update"
              + (f" ({to_flags(st['update_reason'], 'nlms')})" if st["update_reason"] else
                 "" if r.conditioning is None else f" ({r.conditioning.describe()})"))
    phase_note = note(r.topology, "sine_phase")
    if args.signal == "sine" and r.phase == "cosine" and phase_note:
        print(f"  {to_flags(phase_note, 'nlms')}")
    print(f"  {r.hold_note}")
    units = any("unit" in e for e in doc["positions"].values())  # a force, an acceleration
    print(f"  {_rms_label(units)} over {window[0]:g}-"
          f"{window[1]:g} s; band RMS {describe_bands(band)} over the last 1 s"
          + ("" if args.band else " (each reference +-12.5 %)"))
    rows = []
    for n, e in doc["positions"].items():
        um = "" if "unit" in e else "_um"  # the keys of a length name its unit (µm)
        bb, ba = e.get(f"band_rms_before{um}"), e.get(f"band_rms_after{um}")
        band_change = ("noise floor" if e.get("band_at_noise_floor") else
                       change_cell(bb, ba))
        unit, b, a = _rms_cells(e)
        rows.append([n, *([unit] if units else []), f"{b:.4g}", f"{a:.4g}",
                     change_cell(b, a), num_cell(bb), num_cell(ba), band_change])
    print(text_table(["position", *(["unit"] if units else []), "before", "after", "change",
                      "band before", "band after", "band change"], rows))
    if any(e.get("band_at_noise_floor") for e in doc["positions"].values()):
        print("  noise floor: the band RMS before control is below 1e-6 of the position's "
              "RMS (numerical noise and window leakage, not a signal in the band): no change reported")
    _print_convergence(r, cv)
    for line in [] if r.saturation is None else r.saturation.lines():
        print(line)
    print_written(("time series", args.out))


def _db_text(value, cap_note: str = " (the cap: zero residual)") -> str:
    """An attenuation in dB, the 300 dB cap named."""
    return "—" if value is None else f"{value:.1f} dB" + (cap_note if value >= 300.0 else "")


def _print_convergence(r, cv) -> None:
    """The convergence lines of ``nlms``: the final attenuation against the least-squares
    optimum's, per sensor with several, the times, the slow mode."""
    t90 = cv["time_to_90pct_s"]
    att = cv["final_attenuation_db"]  # None: the run is shorter than the 50 ms envelope
    print(f"  convergence: final attenuation {_db_text(att, '')} at {','.join(r.sensors)}; "
          f"90 % of it reached "
          + ("never" if t90 is None else f"{t90:.3f} s after switch-on"))
    if cv["optimum_attenuation_db"] is None:
        return
    t90o = cv["time_to_90pct_of_optimum_s"]
    print(f"  least-squares optimum at the reference components: "
          f"{_db_text(cv['optimum_attenuation_db'])}; 90 % of the way to it "
          + (f"from {t90o:.3f} s after switch-on: converged" if t90o is not None else
             "not reached by the end: not converged"))
    if len(r.sensors) > 1:
        print("  per sensor, final (optimum) attenuation: " + "; ".join(
            f"{x} {e['final_attenuation_db']:.1f} dB "
            f"({_db_text(e['optimum_attenuation_db'], '')})" for x, e in cv["sensors"].items()))
    slow, fast = cv["slow_mode_time_constant_s"], cv["fast_mode_time_constant_s"]
    if slow is not None:
        print(f"  averaged update: slowest mode time constant {slow:.3g} s, fastest "
              f"{fast:.3g} s")


def _add_runup(sub) -> None:
    p = add_command(sub, "runup", cmd_runup)
    model_args(p)
    p.add_argument("--rpm", default=None, metavar="START:STOP|RPM",
                   help="linear run-up from START to STOP rpm over --duration, or a constant rpm")
    p.add_argument("--rpm-file", default=None, metavar="FILE.csv",
                   help="engine speed from a CSV of time [s] (from 0), rpm (optional header)")
    p.add_argument("--duration", type=finite_float("--duration", positive=True), default=None,
                   metavar="S", help="run length [s] (needed with --rpm; default the file's)")
    order_args(p, amplitudes_default=None,
               amplitudes_help="amplitude of each order in the driven input's unit (one value: "
                               "every order; default 10); with --drive the relative weight "
                               "of each order (default 1), the drive giving the amplitude")
    p.add_argument("--drive", dest="drives", action="append", default=[],
                   metavar="NAME[=AMPLITUDE][@PHASE_DEG]",
                   help="an excitation the orders drive (default: the topology's first), "
                        "at AMPLITUDE times each order's weight (in its unit, e.g. "
                        "T_eng='50 N*m@90'; default 1), every order shifted by PHASE_DEG; "
                        "repeatable")
    p.add_argument("--algorithm", default="fxlms", metavar="fxlms|broadband|none|optimal",
                   help="controller (default fxlms, narrowband per order)")
    p.add_argument("--error-sensor", default=None, metavar="POS[,POS,...]",
                   help="position(s) used as error (default the topology's first linear "
                        "position)")
    p.add_argument("--actuator", default=None, metavar="A[,B]",
                   help="actuator(s) driven (default the topology's first)")
    p.add_argument("--mu", type=finite_float("--mu", positive=True), default=None,
                   help="step size (default 0.001 fxlms, 0.002 broadband; normalised)")
    p.add_argument("--taps", type=int, default=32, help="broadband FIR taps (default 32)")
    secondary_path_args(p, "")
    update_args(p)
    saturation_args(p)
    p.add_argument("--force-limit", type=finite_float("--force-limit", positive=True),
                   default=200.0, metavar="N",
                   help="actuator |force| at which the run stops [N] (default 200)")
    p.add_argument("--fs", type=finite_float("--fs", positive=True), default=15000.0,
                   metavar="HZ", help="sampling and control rate [Hz] (default 15000)")
    p.add_argument("--plot", metavar="FILE.png", help="order cuts, Campbell and force per order")
    p.add_argument("--out", metavar="FILE.nc", help="time series and order cuts (netCDF)")


def cmd_runup(args) -> int:
    """engine orders: rpm run-up, order-tracking control

    Engine-order excitation W = sum_o A_o cos(o theta) driven by an rpm profile (linear
    run-up, constant, or a time,rpm CSV file), simulated without and with control:
    narrowband FxLMS per order (fxlms), broadband FxLMS with a tapped-delay-line reference
    (broadband), the per-rpm least-squares force as feedforward (optimal) or none; order
    attenuation at the error sensors (tracked DFT, after the first second) and RMS per
    position."""
    check_output(args.plot, (".png", ".pdf", ".svg"), "--plot")
    check_output(args.out, (".nc",), "--out")
    if (args.rpm is None) == (args.rpm_file is None):
        raise ActivemountError("--rpm: give exactly one of --rpm START:STOP|RPM or "
                               "--rpm-file FILE.csv")
    model = load_model(args)
    profile = (RpmProfile.parse(args.rpm, args.duration) if args.rpm is not None
               else RpmProfile.from_csv(args.rpm_file, args.duration))
    amps = args.order_amplitudes or ("1" if args.drives else "10")
    exc = OrderExcitation(profile, number_list(args.orders, "orders"),
                          number_list(amps, "amplitudes"), args.force_law, args.ref_rpm,
                          phase=args.phase, drives=tuple(args.drives))
    exc.input_gains(model)  # the drives checked against the model before the run
    controller = controller_class(args.algorithm)(
        args.mu, taps=args.taps, secondary_path_gain=args.sp_gain,
        secondary_path_phase_deg=args.sp_phase_deg, force_limit=args.force_limit,
        update=args.update, regularization=args.regularization)
    settings = RunSettings(args.error_sensor, args.actuator or None, fs=args.fs,
                           **saturation_options(args))
    r = run_runup(model, exc, controller, settings)
    if r.divergence_cause is not None:
        raise ActivemountError(r.divergence_cause)
    doc = finite_doc(r.to_dict())  # refuses a run too short for the metrics, or not finite,
    # before any file is written
    write_outputs((args.out, lambda p: write_netcdf(r, p)))  # the figure last
    if not printed_json(args, doc):
        _print_runup(r, doc)
        print_written(("time series", args.out))
    plot_step(args.plot, lambda p: _runup_figure(r, p))
    if not args.json:
        print_written(("plot", args.plot))
    return 0


def _runup_figure(r, path) -> None:
    """Order cuts at every error sensor, Campbell before and after at the first (one colour
    scale) and force per order."""
    from matplotlib.figure import Figure

    ne = len(r.sensors)
    fig = Figure(figsize=(9, 3.5 * (ne + 3)), layout="constrained")
    ax = fig.subplots(ne + 3, 1)
    order_cuts_plot(r, ax=ax[:ne])
    before = campbell_plot(r, ax=ax[ne], which="before")
    vmax = before.info["mesh"].get_clim()[1]
    campbell_plot(r, ax=ax[ne + 1], which="after", options=CampbellOptions(vmax=vmax))
    force_orders_plot(r, ax=ax[ne + 2])
    savefig(fig, path)


def _print_runup(r, doc) -> None:
    """The text report of ``runup``: the run, the update, attenuation per order against the
    least-squares optimum, the largest residual, RMS per position."""
    exc, c = r.excitation, r.controller
    profile = exc.profile
    print(f"topology {r.topology}: {profile.source}, {profile.duration:g} s at {r.fs:g} "
          f"Hz; orders {', '.join(order_label(o) for o in exc.orders)} "
          f"({exc.force_law}, A {'sin' if exc.phase == 'sine' else 'cos'}(o theta)) "
          f"{exc.loads_text(r.model)}; "
          f"{c.name}, error sensor {','.join(r.sensors)}, actuator {','.join(r.actuators)}"
          + "".join(f", {d}" for d in c.details()))
    if r.conditioning is not None and (len(r.sensors) > 1 or len(r.actuators) > 1):
        why = to_flags(r.update_reason, "runup") if r.update_reason else \
            r.conditioning.describe()
        tau = doc["slow_mode_time_constant_s"]
        print(f"  {c.update} update: {why}"
              + ("" if tau is None else f"; slowest mode time constant {tau:.3g} s"))
    print(f"  order attenuation at the error sensor(s) after the first {r.skip_s:g} s "
          f"(tracked DFT, {r.window_revs:g} rev), and the per-rpm least-squares optimum's")
    for o, e in doc["orders"].items():
        opt = e["optimum_attenuation_db"]
        where = (f"at {e['rpm_at_max']:,.0f} rpm ({e['time_at_max_s']:.3g} s, "
                 f"{e['sensor_at_max']}"
                 + (f", in the first {r.skip_s:g} s, which the attenuation leaves out)"
                    if e["max_in_startup"]
                    else ")"))
        top, late = _in_unit(e, "max_residual"), _in_unit(e, "max_residual_after_startup")
        print(f"    order {o:<5} {e['attenuation_db']:7.1f} dB (optimum "
              f"{'zero residual' if opt >= 300 else f'{opt:.1f} dB'})   largest residual "
              f"{top} {where}"
              + (f"; after it {late} at {e['rpm_at_max_after_startup']:,.0f} rpm"
                 if e["max_in_startup"] else ""))
    units = any("unit" in e for e in doc["positions"].values())  # a force, an acceleration
    print(f"  {_rms_label(units)} after the first {r.skip_s:g} s")
    rows = []
    for n, e in doc["positions"].items():
        unit, b, a = _rms_cells(e)
        rows.append([n, *([unit] if units else []), f"{b:.4g}", f"{a:.4g}",
                     change_cell(b, a)])
    print(text_table(["position", *(["unit"] if units else []), "before", "after", "change"],
                     rows))
    print(f"  largest actuator force {doc['actuator_force_max_n']:.4g} N "
          f"(divergence guard {c.force_limit:g} N)")
    for line in [] if r.saturation is None else r.saturation.lines():
        print(line)


def _rms_label(other_units: bool) -> str:
    """``RMS [µm]``, or ``RMS [µm; other kinds in their unit]`` beside a unit column."""
    return f"RMS [µm{'; other kinds in their unit' if other_units else ''}]"


def _rms_cells(e: dict) -> tuple:
    """(unit as printed, before, after) of one position's RMS entry
    (:func:`activemount.views.rms_entry`: ``*_um`` keys for a length, else ``unit``)."""
    if "unit" not in e:
        return "µm", e["rms_before_um"], e["rms_after_um"]
    return display_unit(e["unit"]), e["rms_before"], e["rms_after"]


def _in_unit(e: dict, key: str) -> str:
    """``"0.3046 µm"`` (a length's ``KEY_um``) or ``"0.0123 N"`` (``KEY`` in ``KEY_unit``)."""
    if f"{key}_um" in e:
        return f"{e[f'{key}_um']:.4g} µm"
    return f"{e[key]:.4g} {display_unit(e[f'{key}_unit'])}"


COMMANDS = {"simulate": cmd_simulate, "nlms": cmd_nlms, "runup": cmd_runup}
