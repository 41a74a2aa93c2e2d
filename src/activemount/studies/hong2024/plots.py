"""The failure study's figures (:mod:`.failure`), drawn as the general
:mod:`activemount.plotting` figures are: ``ax=`` in, a
:class:`~activemount.plotting.base.PlotResult` out.
"""

from __future__ import annotations

import numpy as np

from ...errors import ActivemountError
from ...plotting.base import LINESTYLES, Layout


def failure_bars_plot(report, ax=None, title="", save=None):
    """RMS per position [µm]: uncontrolled, healthy control and damaged control (log scale).

    Parameters
    ----------
    report : FailureReport
        From :func:`~activemount.studies.hong2024.failure.failure_analysis`.
    ax : Axes, optional
    title : str, optional
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.

    Returns
    -------
    PlotResult
    """
    rows = report.to_table()
    names = [r["position"] for r in rows]
    x = np.arange(len(names))
    lay = Layout(ax, (1, 1), (8, 3.6), "one")
    a = lay.axes[0, 0]
    for off, key, label, color in ((-0.27, "rms_uncontrolled_um", "uncontrolled", "0.6"),
                                   (0.0, "rms_healthy_um", "healthy (both actuators)", "C2"),
                                   (0.27, "rms_damaged_um", "damaged (vertical off)", "C3")):
        a.bar(x + off, [max(r[key], 1e-12) for r in rows], 0.27, label=label, color=color)
    a.set_xticks(x, names)
    a.set_yscale("log")
    a.set_xlabel("position")
    a.set_ylabel("steady-state RMS [µm]")
    a.set_title(title or f"least-squares control at {report.freq_hz:g} Hz", fontsize=10)
    lay.legend(a, fontsize=8)
    a.grid(alpha=0.3, axis="y")
    return lay.finish(save)


def failure_frequency_plot(reports, ax=None, title="", save=None):
    """Forces [N] and objective ratio [-] of healthy vs damaged control over frequency.

    Parameters
    ----------
    reports : sequence of FailureReport
        One per frequency (:func:`~activemount.studies.hong2024.failure.failure_analysis`),
        same objective.
    ax : array of 2 Axes, optional
        Forces, objective ratio.
    title : str, optional
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    reports = list(reports)
    if not reports:
        raise ActivemountError("reports: give one FailureReport per frequency")
    freqs = np.array([r.freq_hz for r in reports])
    h0, d0 = reports[0].healthy, reports[0].damaged
    lay = Layout(ax, (2, 1), (8, 5.5), "forces, objective ratio", sharex=True)
    ax1, ax2 = lay.axes[:, 0]
    for i, act in enumerate(h0.actuators):
        ax1.loglog(freqs, [abs(r.healthy.forces[act]) for r in reports], color="C2",
                   ls=LINESTYLES[i % len(LINESTYLES)], label=f"healthy: {act}")
    live = [a for a in d0.actuators if d0.authority[a] > 0]
    for i, act in enumerate(live):
        note = " alone" if len(live) == 1 else ""
        ax1.loglog(freqs, [abs(r.damaged.forces[act]) for r in reports], color="C3",
                   ls=LINESTYLES[i % len(LINESTYLES)], label=f"damaged: {act}{note}")
    ax1.set_ylabel("force amplitude [N]")
    lay.legend(ax1, fontsize=8)
    ax2.loglog(freqs, [r.healthy.objective_ratio for r in reports], color="C2", label="healthy")
    ax2.loglog(freqs, [r.damaged.objective_ratio for r in reports], color="C3", label="damaged")
    ax2.set_ylabel("J(controlled) / J(uncontrolled) [-]")
    ax2.set_xlabel("frequency [Hz]")
    lay.legend(ax2, fontsize=8)
    for a in (ax1, ax2):
        a.grid(alpha=0.3, which="both")
    lay.suptitle(title, f"least-squares control over {', '.join(h0.positions)}, "
                        f"W = {h0.excitation_n:g} N", fontsize=11)
    return lay.finish(save)


def authority_curve_plot(sweep_result, ax=None, title="", save=None):
    """Objective of the damaged model relative to the healthy one vs vertical authority.

    Parameters
    ----------
    sweep_result : AuthoritySweep
        From :func:`~activemount.studies.hong2024.failure.authority_sweep`.
    ax : Axes, optional
    title : str, optional
    save : str or Path, optional

    Returns
    -------
    PlotResult
    """
    rows = sweep_result.to_table()
    auth = [r["authority"] for r in rows]
    ratio = [r["objective_over_healthy"] for r in rows]
    lay = Layout(ax, (1, 1), (7, 3.4), "one")
    a = lay.axes[0, 0]
    a.semilogy(auth, ratio, "o-", color="C3", label="J(damaged) / J(healthy)")
    a.axhline(1.0, color="k", lw=0.8, ls="--", label="healthy")
    a.set_xlabel("vertical actuator authority [-] (0 = failed, 1 = healthy)")
    a.set_ylabel("objective ratio [-]")
    a.set_title(title or f"force-limited control at {sweep_result.freq_hz:g} Hz", fontsize=10)
    lay.legend(a, fontsize=8)
    a.grid(alpha=0.3, which="both")
    return lay.finish(save)


__all__ = ["authority_curve_plot", "failure_bars_plot", "failure_frequency_plot"]
