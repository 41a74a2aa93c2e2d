"""Matplotlib figures shared by the CLI, the reproduction report and the notebooks."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

POSITION_LABELS = {
    "P1": "P1: source at vertical mount (z)",
    "P2": "P2: source at horizontal mount (z)",
    "P3": "P3: source at horizontal mount (x trend)",
    "P4": "P4: receiver at vertical mount (z)",
    "P5_vert": "P5_vert: receiver at horizontal path (z)",
    "P5_horiz": "P5_horiz: receiver at horizontal path (x trend)",
}


def _plt():
    import matplotlib

    if os.environ.get("MPLBACKEND") is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_atomic(fig, path) -> Path:
    """Save a figure through a temporary file so a reader never sees a partial PNG."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, dpi=120, format=path.suffix.lstrip(".") or "png")
    os.replace(tmp, path)
    return path


def time_traces(before, after=None, window=(4.0, 4.05), positions=None, title="", path=None):
    """Steady-state time traces per position, before (and after) control (Figures 8, 10-13).

    Parameters
    ----------
    before, after : SimulationResult
    window : (float, float)
        Time window [s].
    positions : sequence of str, optional
        Default: every position.
    """
    plt = _plt()
    positions = list(positions or before.outputs)
    sl = before.window(*window)
    t = before.timepts[sl]
    fig, axes = plt.subplots(len(positions), 1, figsize=(8, 1.9 * len(positions)), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], positions, strict=True):
        scale = 1e6
        ax.plot(t, before[name][sl] * scale, color="0.45", lw=1.2, label="before control")
        if after is not None:
            ax.plot(t, after[name][sl] * scale, color="C3", lw=1.2, label="after control")
        ax.set_ylabel("[µm]")
        ax.set_title(POSITION_LABELS.get(name, name), fontsize=9, loc="left")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    if path is not None:
        save_atomic(fig, path)
        plt.close(fig)
    return fig


def rms_bars(names, before_um, after_um, title="", path=None):
    """Grouped bars of steady-state RMS [µm] before/after control, log scale."""
    plt = _plt()
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.bar(x - 0.2, before_um, 0.4, label="before control", color="0.6")
    ax.bar(x + 0.2, np.maximum(after_um, 1e-12), 0.4, label="after control", color="C3")
    ax.set_xticks(x, names)
    ax.set_yscale("log")
    ax.set_ylabel("steady-state RMS [µm]")
    ax.set_xlabel("position")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    if path is not None:
        save_atomic(fig, path)
        plt.close(fig)
    return fig


def error_convergence(result, title="", path=None):
    """Error-sensor signal before/after control and its moving RMS (cf. Figures 15-16)."""
    plt = _plt()
    t = result.timepts[:result.n_done]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    ax1.plot(t, result.error_before[:result.n_done] * 1e6, color="0.6", lw=0.6,
             label="without control")
    ax1.plot(t, result.error[:result.n_done] * 1e6, color="C3", lw=0.6, label="with control")
    ax1.set_ylabel(f"error {','.join(result.settings.sensors)} [µm]")
    ax1.legend(loc="upper right", fontsize=8)
    te, b, a = result.envelope()
    ax2.semilogy(te, b * 1e6, color="0.45", label="without control")
    ax2.semilogy(te, np.maximum(a, 1e-30) * 1e6, color="C3", label="with control")
    ax2.set_ylabel("moving RMS, 50 ms [µm]")
    ax2.set_xlabel("time [s]")
    for ax in (ax1, ax2):
        if result.switch_on > 0:
            ax.axvline(result.switch_on, color="k", ls="--", lw=0.8)
        ax.grid(alpha=0.3)
    ax2.legend(loc="lower left", fontsize=8)
    fig.suptitle(title or f"{result.settings.algorithm}: error convergence", fontsize=11)
    fig.tight_layout()
    if path is not None:
        save_atomic(fig, path)
        plt.close(fig)
    return fig


def spectra(result, positions=None, band=(300.0, 500.0), seconds=1.0, title="", path=None):
    """Amplitude spectra before/after control per position (cf. Figures 18-21)."""
    plt = _plt()
    positions = list(positions or [p for p, q in zip(result.outputs, _quadratic(result),
                                                     strict=True) if not q])
    t1 = result.window[1]
    sl = result._slice(max(t1 - seconds, 0.0), t1)
    n = sl.stop - sl.start
    win = np.hanning(n)
    f = np.fft.rfftfreq(n, 1 / result.fs)
    sel = (f >= band[0]) & (f <= band[1])
    fig, axes = plt.subplots(len(positions), 1, figsize=(8, 1.9 * len(positions)), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], positions, strict=True):
        j = result.outputs.index(name)
        for y, color, label in ((result.y_before, "0.45", "without control"),
                                (result.y_after, "C3", "with control")):
            amp = 2 * np.abs(np.fft.rfft(y[sl, j] * win)) / win.sum()
            ax.semilogy(f[sel], np.maximum(amp[sel], 1e-30) * 1e6, color=color, lw=1,
                        label=label)
        ax.set_ylabel("[µm]")
        ax.set_title(POSITION_LABELS.get(name, name), fontsize=9, loc="left")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("frequency [Hz]")
    fig.suptitle(title or "amplitude spectra (Hann window, last "
                 f"{seconds:g} s)", fontsize=11)
    fig.tight_layout()
    if path is not None:
        save_atomic(fig, path)
        plt.close(fig)
    return fig


def _quadratic(result):
    from .model import Model

    return Model(result.topology).kernels.OUTPUT_IS_QUADRATIC
