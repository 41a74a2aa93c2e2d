"""Reproduce the paper's Sections 3.1-3.2 (Tables 2-9, Figures 8, 10-21) and write the report."""

from __future__ import annotations

import csv
import io
import json
import math
import warnings
from pathlib import Path

import numpy as np

from ...adaptive.run import run_adaptive
from ...atomic import write_text
from ...control.zeroing import FORCE_KEYS
from ...model.core import Model
from ...timedomain import signals as sg
from ...timedomain.scenarios import run_scenario
from ...timedomain.settings import RunSettings
from ...timedomain.simulate import simulate
from ...units import change_pct
from ...views import json_float
from . import HEALTHY_TOPOLOGY, SIX_DOF_TOPOLOGY, TIME_DOMAIN_TOPOLOGY, paper_tables
from .adaptive import adaptive_algorithm
from .cases import CASE_LABELS, CASES, run_cases
from .failure import DEFAULT_POSITIONS, failure_analysis

FREQ_HZ, FORCE_N = 400.0, 10.0
WINDOW = (4.0, 4.05)
DURATION = 4.05
#: The time-domain runs of Sections 3.1-3.2: 4.05 s at 15 kHz, RMS over 4.0-4.05 s.
RUN = RunSettings(duration=DURATION, window=WINDOW)


def _pct(before, after):
    """% change (:func:`activemount.units.change_pct`), None where there is none."""
    return json_float(change_pct(before, after))


def _fmt(x, digits=4):
    if x is None:
        return "—"
    if x == 0:
        return "0"
    if abs(x) < 1e-3:
        return f"{x:.3g}"
    return f"{x:.{digits}g}"


def _fmt_pct(x):
    return "—" if x is None or not np.isfinite(x) else f"{x:+.2f}%"


def run(out_dir, topology: str = TIME_DOMAIN_TOPOLOGY, plots: bool = True, echo=print) -> dict:
    """Run Section 3.1 on Table 1 and write tables (CSV/JSON/Markdown), figures and the
    report ``reproduction.md`` into ``out_dir``.

    Frequency domain (phasors) and time domain (15 kHz, 4.05 s, RMS over 4.0-4.05 s as in
    the paper) for ``topology``; the 6-DOF ``paper`` topology is reported in the frequency
    domain only (its zero-stiffness mode makes the time response drift, ERRATA.md).
    """
    out_dir = Path(out_dir)
    ref = paper_tables()
    names = ref["positions"]
    model = Model(topology)
    rows, doc_cases = [], []
    echo(f"reproducing Sections 3.1-3.2: topology {topology}, Table 1, W = {FORCE_N:g} N at "
         f"{FREQ_HZ:g} Hz, fs 15 kHz, RMS over {WINDOW[0]}-{WINDOW[1]} s")
    fd = {r.case: r for r in run_cases(model, FREQ_HZ, FORCE_N)}
    fd6 = {r.case: r for r in run_cases(Model(SIX_DOF_TOPOLOGY), FREQ_HZ, FORCE_N)}
    before_sc = None
    checks = {"max_target_residual_time": 0.0, "max_time_vs_phasor_rel": 0.0,
              "max_superposition_rel": 0.0, "p3_over_p2": None}
    for case in sorted(CASES):
        echo(f"  Case {case}/4 (Table {ref[f'case{case}']['table']}): zero {CASES[case]}, "
             f"{CASE_LABELS[case]}")
        sc = run_scenario(model, sg.sine(FORCE_N, FREQ_HZ), RUN, target=CASES[case],
                          control_name=f"case{case}")
        before_sc = before_sc or sc
        r = fd[case]
        c = sc.control
        j = names.index(CASES[case])
        checks["max_target_residual_time"] = max(checks["max_target_residual_time"],
                                                 float(sc.rms_after[j] / sc.rms_before[j]))
        # compare where the phasor RMS is not itself round-off (zeroed targets and their
        # quadratic trends are compared above as residuals)
        keep = r.rms_after > 1e-6 * r.rms_after.max()
        rel = max(np.abs(sc.rms_before / r.rms_before - 1).max(),
                  np.abs(sc.rms_after[keep] / r.rms_after[keep] - 1).max())
        checks["max_time_vs_phasor_rel"] = max(checks["max_time_vs_phasor_rel"], float(rel))
        # superposition in the time domain: after = before + control alone (linear positions)
        lin = [i for i, q in enumerate(model.kernels.OUTPUT_IS_QUADRATIC) if not q]
        ctl_only = run_scenario_control_only(model, sc)
        sup = np.abs(sc.after.y[:, lin] - sc.before.y[:, lin] - ctl_only[:, lin]).max()
        checks["max_superposition_rel"] = max(checks["max_superposition_rel"],
                                              float(sup / np.abs(sc.after.y[:, lin]).max()))
        paper = ref[f"case{case}"]
        td, fdd, six, cf = sc.to_dict(), r.to_dict(), fd6[case].to_dict(), c.to_dict()
        entry = {"case": case, "table": paper["table"], "target": CASES[case],
                 "label": CASE_LABELS[case],
                 "control_force": {**{k: cf[k] for k in FORCE_KEYS},
                                   "paper_signed_amplitude_n": paper["force_n"],
                                   "six_dof_signed_amplitude_n":
                                       six["control_force"]["signed_amplitude_n"]},
                 "positions": {}}
        for i, n in enumerate(names):
            e = {"rms_before_um": td["rms_before_um"][n], "rms_after_um": td["rms_after_um"][n],
                 "change_pct": td["change_pct"][n],
                 "rms_before_phasor_um": fdd["rms_before_um"][n],
                 "rms_after_phasor_um": fdd["rms_after_um"][n],
                 "six_dof_rms_before_um": six["rms_before_um"][n],
                 "six_dof_rms_after_um": six["rms_after_um"][n],
                 "paper_before_um": ref["before"][i], "paper_after_um": paper["after"][i],
                 "paper_change_pct": _pct(ref["before"][i], paper["after"][i])}
            entry["positions"][n] = e
            rows.append({"case": case, "position": n, **e})
        doc_cases.append(entry)
        if plots:
            sc.plot(title=f"Case {case}: zero {CASES[case]} ({CASE_LABELS[case]}), {topology}",
                    save=out_dir / "figures" / f"case{case}.png")
        echo(_case_text(entry, names))
    if plots:
        before_sc.before.plot(window=WINDOW, save=out_dir / "figures" / "before.png",
                              title=f"Steady state, excitation only ({topology}) — cf. Figure 8")
    nlms_doc = _section_3_2(model, ref, names, out_dir, plots, echo)
    echo(f"  failure analysis: {HEALTHY_TOPOLOGY}, least squares over "
         f"{', '.join(DEFAULT_POSITIONS)}")
    failure = failure_analysis(FREQ_HZ, FORCE_N)
    echo("    " + failure.to_markdown().replace("\n", "\n    ").rstrip())
    fr = model.frequency_response(freq=[FREQ_HZ], force=FORCE_N)
    checks["p3_over_p2"] = float(abs(fr["P3"][0] / fr["P2"][0]))
    checks["l_s3_over_l_s2"] = model.params["l_s3"] / model.params["l_s2"]
    doc = {"topology": topology, "freq_hz": FREQ_HZ, "force_n": FORCE_N,
           "window_s": list(WINDOW), "fs_hz": 15000.0, "hold": "quadratic",
           "derivation_hash": model.kernels.DERIVATION_HASH, "cases": doc_cases,
           "checks": checks,
           "failure": {"table": failure.to_table(),
                       "objective_m2": {"uncontrolled": failure.healthy.objective_before,
                                        "healthy": failure.healthy.objective_after,
                                        "damaged": failure.damaged.objective_after}},
           "failure_markdown": failure.to_markdown(), "nlms": nlms_doc}
    write_text(out_dir / "tables" / "cases.json", json.dumps(doc, indent=2) + "\n")
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    write_text(out_dir / "tables" / "cases.csv", buf.getvalue())
    md = report_markdown(doc, names)
    write_text(out_dir / "tables" / "cases.md", "\n\n".join(_case_md(c, names)
                                                             for c in doc_cases) + "\n")
    write_text(out_dir / "reproduction.md", md)
    echo(f"wrote {out_dir / 'reproduction.md'}, tables/ (csv, json, md)"
         + (" and figures/ (png)" if plots else ""))
    return doc


#: Section 3.2: excitation -> adaptive algorithm (as ``activemount nlms --algorithm``)
NLMS_SIGNALS = (("sine", "nlms"), ("am", "multi-nlms"), ("fm", "multi-nlms"))


def _section_3_2(model, ref, names, out_dir, plots, echo) -> list:
    """Tables 6-9: the paper's adaptive runs with our default settings."""
    sigs = {"sine": sg.sine(FORCE_N, FREQ_HZ, -math.pi / 2), "am": sg.am(carrier_hz=FREQ_HZ),
            "fm": sg.fm(carrier_hz=FREQ_HZ)}
    out = []
    for name, algorithm in NLMS_SIGNALS:
        echo(f"  Section 3.2: {algorithm} on {name} excitation, error sensor P1")
        r = run_adaptive(model, sigs[name], adaptive_algorithm(algorithm), RUN)
        d = r.to_dict((350.0, 450.0))
        paper = ref["nlms"][name]
        entry = {"signal": name, "table": paper["table"], "algorithm": algorithm,
                 "step_size": d["settings"]["step_size"], "error_sensor": d["error_sensor"],
                 "reference_hz": d["settings"]["reference_hz"],
                 # the tables keep the paper's quantities (the optimum is in `nlms --json`)
                 "convergence": {k: d["convergence"][k] for k in
                                 ("final_attenuation_db", "time_to_90pct_s", "diverged_at_s")},
                 "positions": {}}
        for i, n in enumerate(names):
            q = d["positions"][n]  # band RMS only for displacements (None for a trend)
            entry["positions"][n] = {
                **{k: q.get(k) for k in ("rms_before_um", "rms_after_um", "change_pct",
                                         "band_rms_before_um", "band_rms_after_um")},
                "paper_before_um": paper["before"][i], "paper_after_um": paper["after"][i],
                "paper_change_pct": _pct(paper["before"][i], paper["after"][i])}
        if name == "sine":
            band = ref["nlms"]["sine_band"]
            for i, n in enumerate(band["positions"]):
                entry["positions"][n].update({"paper_band_before": band["before"][i],
                                              "paper_band_after": band["after"][i]})
        out.append(entry)
        echo("    " + "  ".join(f"{n} {entry['positions'][n]['change_pct']:+.1f}% (paper "
                                f"{entry['positions'][n]['paper_change_pct']:+.1f}%)"
                                for n in names[:5]))
        if plots:
            r.plot(title=f"{algorithm}, {name} excitation, error sensor P1 ({model.topology})",
                   save=out_dir / "figures" / f"nlms_{name}_error.png")
            r.plot(kind="spectra", band=(300.0, 500.0),
                   save=out_dir / "figures" / f"nlms_{name}_spectra.png",
                   title=f"{algorithm}, {name} excitation: spectra before/after ({model.topology})")
    return out


def _nlms_md(e, names) -> str:
    cv = e["convergence"]
    t90 = cv["time_to_90pct_s"]
    head = (f"### Table {e['table']}: {e['algorithm']} on {e['signal']} excitation\n\n"
            f"Error sensor {e['error_sensor']}, references "
            f"{', '.join(f'{f:g}' for f in e['reference_hz'])} Hz, step size "
            f"{e['step_size']:g}; final attenuation at the error sensor "
            f"{cv['final_attenuation_db']:.1f} dB, 90 % reached "
            + ("never" if t90 is None else f"{t90:.2f} s") + " after switch-on.\n\n")
    cols = "| [µm] | " + " | ".join(names) + " |\n|---|" + "---|" * len(names) + "\n"
    body = ""
    rows = [("before (ours)", "rms_before_um", _fmt), ("after (ours)", "rms_after_um", _fmt),
            ("change (ours)", "change_pct", _fmt_pct),
            ("before (paper)", "paper_before_um", _fmt), ("after (paper)", "paper_after_um", _fmt),
            ("change (paper)", "paper_change_pct", _fmt_pct)]
    if e["signal"] == "sine":
        rows += [("band 350–450 Hz before (ours)", "band_rms_before_um", _fmt),
                 ("band 350–450 Hz after (ours)", "band_rms_after_um", _fmt),
                 ("Table 7 before (paper)", "paper_band_before", _fmt),
                 ("Table 7 after (paper)", "paper_band_after", _fmt)]
    for label, key, fmt in rows:
        body += f"| {label} | " + " | ".join(fmt(e["positions"][n].get(key)) for n in names)
        body += " |\n"
    return head + cols + body + (f"\n![error](figures/nlms_{e['signal']}_error.png)\n"
                                 f"![spectra](figures/nlms_{e['signal']}_spectra.png)\n")


def run_scenario_control_only(model, sc) -> np.ndarray:
    """Response to the control force alone (same discretisation) for the superposition check."""
    c = sc.control
    sig = sg.sine(abs(c.force), c.freq_hz, float(np.angle(c.force)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = simulate(model, {c.actuator: sig}, DURATION, sc.before.fs, sc.before.hold)
    return res.y


def _case_text(c, names) -> str:
    f = c["control_force"]
    lines = [f"    control force {f['signed_amplitude_n']:.4f} N (paper convention; paper: "
             f"{f['paper_signed_amplitude_n']} N), phase {f['paper_phase_deg']:.2f} deg",
             "    " + f"{'':<16}" + "".join(f"{n:>11}" for n in names)]
    for label, key in (("before", "rms_before_um"), ("after", "rms_after_um"),
                       ("paper before", "paper_before_um"), ("paper after", "paper_after_um")):
        lines.append("    " + f"{label:<16}" + "".join(f"{_fmt(c['positions'][n][key]):>11}"
                                                       for n in names))
    lines.append("    " + f"{'change':<16}" + "".join(
        f"{_fmt_pct(c['positions'][n]['change_pct']):>11}" for n in names))
    lines.append("    " + f"{'paper change':<16}" + "".join(
        f"{_fmt_pct(c['positions'][n]['paper_change_pct']):>11}" for n in names))
    return "\n".join(lines)


def _case_md(c, names) -> str:
    f = c["control_force"]
    head = (f"### Case {c['case']} (Table {c['table']}): zero {c['target']} — {c['label']}\n\n"
            f"Control force (paper's signed convention, −|f| with the phase of Eq. 30): "
            f"**{f['signed_amplitude_n']:.4f} N** at {f['paper_phase_deg']:.2f}° "
            f"(6-DOF `paper` topology: {f['six_dof_signed_amplitude_n']:.4f} N); "
            f"paper: {f['paper_signed_amplitude_n']} N.\n\n")
    cols = "| [µm] | " + " | ".join(names) + " |\n|---|" + "---|" * len(names) + "\n"
    body = ""
    for label, key, fmt in (
            ("before (ours, time domain)", "rms_before_um", _fmt),
            ("after (ours, time domain)", "rms_after_um", _fmt),
            ("change (ours)", "change_pct", _fmt_pct),
            ("before (ours, 6-DOF phasor)", "six_dof_rms_before_um", _fmt),
            ("after (ours, 6-DOF phasor)", "six_dof_rms_after_um", _fmt),
            ("before (paper)", "paper_before_um", _fmt),
            ("after (paper)", "paper_after_um", _fmt),
            ("change (paper)", "paper_change_pct", _fmt_pct)):
        body += f"| {label} | " + " | ".join(fmt(c["positions"][n][key]) for n in names) + " |\n"
    return head + cols + body


def _check_line(ok: bool, text: str) -> str:
    return f"- {text}." if ok else f"- **DOES NOT HOLD** — {text}."


def _force_sentence(doc) -> str:
    ours = {c["case"]: abs(c["control_force"]["signed_amplitude_n"]) for c in doc["cases"]}
    paper = {c["case"]: abs(c["control_force"]["paper_signed_amplitude_n"])
             for c in doc["cases"]}
    order = lambda d: sorted(d, key=d.get)  # noqa: E731
    o, p = order(ours), order(paper)
    same = "the same" if o == p else "a different"
    return ("- Control-force magnitudes, ours: "
            + ", ".join(f"Case {k} {ours[k]:.2f} N" for k in sorted(ours))
            + "; paper: " + ", ".join(f"Case {k} {paper[k]:g} N" for k in sorted(paper))
            + f". Ranked from smallest, ours {o}, the paper's {p} ({same} order); in both "
            f"the smallest force is Case {o[0]}'s{'' if o[0] == p[0] else ' / ' + str(p[0])}"
            " and all are reported in the paper's signed convention (negative).\n")


def report_markdown(doc, names) -> str:
    ch = doc["checks"]
    parts = [
        "# Reproduction of Sections 3.1–3.2 (Tables 2–9)\n",
        "Generated by `activemount reproduce` — do not edit by hand. Table 1 parameters, "
        f"excitation {doc['force_n']:g} N at {doc['freq_hz']:g} Hz, topology "
        f"`{doc['topology']}`"
        + (" (the 5-coordinate model the paper computes with)" if doc["topology"] == "paper-5dof"
           else "") + ", exact "
        f"discretisation at {doc['fs_hz']:g} Hz ({doc['hold']} hold), steady-state RMS over "
        f"{doc['window_s'][0]}–{doc['window_s'][1]} s as in the paper. Derivation hash "
        f"`{doc['derivation_hash'][:16]}`.\n",
        "## What agrees\n",
        _check_line(ch["max_target_residual_time"] < 1e-6,
                    f"**Zeroing**: each Case drives its target to "
                    f"{ch['max_target_residual_time']:.1e} of its uncontrolled RMS in the time "
                    f"domain (machine precision in the frequency domain)"),
        _check_line(ch["max_time_vs_phasor_rel"] < 1e-4,
                    f"**Time domain = phasors**: every steady-state RMS matches the "
                    f"frequency-domain phasor RMS to {ch['max_time_vs_phasor_rel']:.1e} "
                    f"(relative)"),
        _check_line(ch["max_superposition_rel"] < 1e-9,
                    f"**Superposition**: controlled response = excitation response + control "
                    f"response to {ch['max_superposition_rel']:.1e} (relative), as the paper's "
                    f"tables imply"),
        _check_line(abs(ch["p3_over_p2"] / ch["l_s3_over_l_s2"] - 1) < 1e-9,
                    f"**P3/P2** = {ch['p3_over_p2']:.6f} = l_s3/l_s2 = "
                    f"{ch['l_s3_over_l_s2']:.6f} (the paper's 0.2827 in every table; Eq. 14/15 "
                    f"print the inverse ratio, ERRATA)"),
        _force_sentence(doc),
        "## What does not agree, and why\n",
        "- The **absolute values** do not reproduce. From Table 1 the receiver moves more "
        "than the source (P4/P1 ≈ 2.2 here; the paper has P4/P1 = 0.13). ERRATA.md records "
        "that no plausible reading of units, signs, transforms or RMS windows recovers "
        "Tables 2–5, and that matching them needs about six simultaneous, implausible "
        "parameter changes. No parameter has been tuned here.",
        "- Consequently the control forces and the % changes of the untargeted positions "
        "differ from the paper's. The paper's Case 1 text (23.92 %, 43.34 %) also disagrees "
        "with its own Table 2 (3.54 %, 42.66 %).",
        "- **P5_horiz** is the RMS of the product (θ2y/2)·ζm4z (Eq. 17): quadratic in the "
        "amplitude, so its % change is not a linear reduction; it is ≈1e-7 µm in both works.",
        "- The 6-DOF `paper` topology (εac1x kept) is shown in the frequency domain only: "
        "with Table 1 it has a zero-stiffness mode (k_m3x = 0 removes the restoring force of "
        "εac1x), so a time simulation from rest drifts.\n",
        "## Tables\n",
    ]
    for c in doc["cases"]:
        parts.append(_case_md(c, names))
        parts.append(f"![Case {c['case']}](figures/case{c['case']}.png)\n")
    parts.append("Excitation only (cf. Figure 8):\n\n![before](figures/before.png)\n")
    parts += ["## Section 3.2: adaptive control (Tables 6–9)\n",
              "Our defaults: plain NLMS (Eq. 39 as printed, the secondary path ignored) at the "
              "carrier for the sine, multi-NLMS with 380/400/420 Hz references (Eq. 42–44) for "
              "AM and FM, 2 taps per component, error sensor P1 (the paper monitors the source "
              "next to the vertical mount), controller on from t = 0, steady-state RMS over "
              "4.0–4.05 s. The paper does not give μ, δ, filter lengths or the error sensor "
              "(ERRATA.md).\n",
              "- A single-sensor NLMS converges to the Case 1 solution: P1 is cancelled and "
              "the other positions follow Case 1 — unlike the paper's Table 6, which reduces "
              "P2 most; the paper's run evidently did not drive its error to zero.",
              "- Eq. 41 (AM) is exactly the sum of the three reference tones, so multi-NLMS "
              "cancels AM as completely as the sine; the paper's weaker AM result is not "
              "reproduced. FM (Eq. 45) has components beyond 380/400/420 Hz and stays partly "
              "uncancelled, as in the paper. With one NLMS filter at the carrier and the same "
              "settings, sine is attenuated more than AM and FM (tests/adaptive/test_nlms.py).\n"]
    parts += [_nlms_md(e, names) for e in doc["nlms"]]
    parts += ["## Beyond the paper: healthy against damaged vertical actuator\n",
              "The paper's premise is a failed vertical actuator. `both-active` keeps it "
              "working (f_ac2 across mount 1); both scenarios minimise the same objective, "
              "the sum of squared fundamental amplitudes at P1, P4, P2 and P5_vert, by least "
              "squares (`activemount failure`).\n", doc["failure_markdown"]]
    return "\n".join(parts)
