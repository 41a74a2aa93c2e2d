"""The figure of a design run: kinetic-energy tables before and after, mode frequencies, and
the Pareto front.

The result is duck-typed: ``dofs``, ``modes_before`` and ``modes_after`` (frequencies [Hz],
fractions (NMODE, NDOF)), ``topology``, ``pareto`` (None or points with ``objectives``).
"""

from __future__ import annotations

import numpy as np

from .base import Layout


def design_plot(result, ax=None, title="", save=None):
    """Kinetic-energy fractions per mode and DOF before and after, the natural frequencies
    before and after, and (with several objectives) the Pareto front of the first two.

    Parameters
    ----------
    result : DesignResult
    ax : array of Axes, optional
        Three Axes (four with a Pareto front).
    title : str, optional
        Default: the topology and "design".
    save : str or Path, optional
        Write the figure there; a figure created here is then closed.

    Returns
    -------
    PlotResult
        ``info["images"]``: the two colour images of the tables.
    """
    pareto = bool(result.pareto)
    n = 4 if pareto else 3
    lay = Layout(ax, (1, n), (4.2 * n, 4.2), "tables before/after, frequencies"
                 + (", Pareto front" if pareto else ""))
    axes = lay.axes.flat
    dofs = list(result.dofs)
    images = []
    for a, (freq, ke), what in ((axes[0], result.modes_before, "before"),
                                (axes[1], result.modes_after, "after")):
        im = a.imshow(ke, vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
        images.append(im)
        a.set_xticks(range(len(dofs)), dofs, rotation=90, fontsize=7)
        a.set_yticks(range(len(freq)), [f"{i + 1}: {f:.3g} Hz" for i, f in enumerate(freq)],
                     fontsize=7)
        for (r, c), v in np.ndenumerate(ke):
            if v >= 0.1:
                a.text(c, r, f"{v:.2f}", ha="center", va="center", fontsize=6,
                       color="black" if v > 0.6 else "white")
        a.set_title(f"kinetic-energy fraction, {what}", fontsize=9)
    a = axes[2]
    f0, f1 = result.modes_before[0], result.modes_after[0]
    idx = np.arange(1, len(f0) + 1)
    a.plot(idx, f0, "o--", label="before")
    a.plot(idx, f1, "s-", label="after")
    a.set_xlabel("mode")
    a.set_ylabel("natural frequency [Hz]")
    a.set_yscale("log")
    a.grid(alpha=0.3)
    lay.legend(a, fontsize=8)
    a.set_title("natural frequencies", fontsize=9)
    if pareto:
        a = axes[3]
        names = list(result.pareto[0]["objectives"])[:2]
        pts = np.array([[p["objectives"][k] for k in names] for p in result.pareto])
        a.plot(pts[:, 0], pts[:, 1], "o", ms=4, label="Pareto front")
        a.set_xlabel(names[0], fontsize=8)
        a.set_ylabel(names[1], fontsize=8)
        a.grid(alpha=0.3)
        a.set_title("Pareto front", fontsize=9)
    lay.suptitle(title, f"{result.topology}: design")
    return lay.finish(save, {"images": images})


__all__ = ["design_plot"]
