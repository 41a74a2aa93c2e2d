"""The topology sketch: bodies, attachment points, elements, loads and named positions of a
model, drawn from its generated module (planar, or in three orthographic views).

The model is duck-typed (:class:`activemount.Model`): its ``kernels`` (the generated
constants and the ``geometry`` and ``jacobian_matrix`` kernels), ``params``, ``with_params``,
``dofs``, ``L``, ``Q`` and ``topology``.  The geometry maths is :mod:`activemount.rigid_body`'s.
"""

from __future__ import annotations

import textwrap

import numpy as np

from ..errors import ActivemountError
from ..rigid_body import body_parameters, element_matrices, geometry_arrays, sketch_geometry
from .base import Layout

#: the DOF axes of a planar (x-z) topology, drawn in the planar sketch by default
PLANAR_AXES = frozenset({"x", "z", "pitch"})
#: the three orthographic views of a topology in space
THREE_VIEWS = ("xz", "yz", "xy")
_VIEW_AXES = {"xz": (0, 2), "yz": (1, 2), "xy": (0, 1), "zx": (2, 0), "zy": (2, 1),
              "yx": (1, 0)}
_VIEW_NAMES = {"xz": "side (x-z)", "yz": "front (y-z)", "xy": "top (x-y)"}


def topology_sketch_plot(model, ax=None, params=None, views=None, title="", save=None):
    """Sketch of a topology: bodies, attachment points, elements, loads and positions.

    A planar model (DOFs along x, z and pitch only) is drawn in the planar sketch by
    default, any other in three orthographic views (side x-z, front y-z, top x-y), to scale.
    Both draw from the model: the generated module's ``geometry`` kernel and constants; no
    expression of a topology file is evaluated here, no SymPy.

    The planar sketch: rigid bodies (with a pitch DOF) are rectangles around their points
    with the centre of gravity marked; point masses are squares at their CG.  Attachment
    points sit at their offsets from the CG at the model's parameters (to scale).  The file
    gives no offsets between bodies, so bodies are stacked by their distance from ground
    (point masses between the bodies they connect) and shifted sideways so that the elements
    are as vertical as possible (least squares).  Bodies are labelled with their mass (and
    inertia) parameters, elements with the directions in which their stiffness or damping
    acts on the model (both read off the generated sensitivities dM/dp, dK/dp, dC/dp; a
    stiffness that no DOF deflects is not shown); excitations (red) and actuators (green)
    are arrows in their positive direction with the tail at the point of application (an
    actuator across two points: +f on ``a``, -f on ``b``); named positions are red diamonds
    at the point whose displacement they measure.

    The views: each body's centre of gravity (circle) joined to its points (dots, one colour
    per body), every element's own z axis through its point (green where an actuator acts
    along the element, blue otherwise) and elements to ground as grey stubs, loads as arrows
    along their direction (excitations red, actuators green; a generalised force is labelled
    at its body's centre), and the points read by named positions as diamonds.

    Parameters
    ----------
    model : Model
        The model to draw (e.g. ``Model("powertrain-3d")`` or ``Model("my-file.toml")``).
    ax : Axes or sequence of Axes, optional
        One Axes (planar), or one per view; default a new figure.
    params : mapping, optional
        Parameter overrides (SI: kg, kg m^2, N/m, N s/m, m) on the model's.
    views : None, "planar" or sequence of {"xz", "yz", "xy", ...}
        None: "planar" for a planar model, else :data:`THREE_VIEWS`.  A sequence: those
        views (horizontal then vertical axis of each).
    title : str, optional
    save : str or Path, optional
        Write the figure there (PNG/PDF/SVG); a figure created here is then closed.

    Returns
    -------
    PlotResult
        Axes in mm.  Planar: one Axes, x to the right, z up.  Views: one row of Axes; each
        point Line2D has gid ``points:<body>``, each centre of gravity ``cg:<body>``.
    """
    if not hasattr(model, "kernels") or not hasattr(model, "with_params"):
        raise ActivemountError(f"model: give a Model (its kernels, parameters and geometry) "
                               f"to sketch; got {type(model).__name__}")
    if params:
        model = model.with_params(**dict(params))
    if views is None:
        views = "planar" if set(model.kernels.DOF_AXIS) <= PLANAR_AXES else THREE_VIEWS
    if isinstance(views, str) and views == "planar":
        return _planar(model, ax, title, save)
    views = (views,) if isinstance(views, str) else tuple(views)
    bad = [v for v in views if v not in _VIEW_AXES]
    if bad or not views:
        raise ActivemountError(f"views: each view is two of x, y, z such as xz, yz, xy (or "
                               f"planar); got {', '.join(map(str, bad)) or 'none'}")
    return _views(model, views, ax, title, save)


# --- three orthographic views -----------------------------------------------------------------
def _views(model, views, ax, title, save):
    geo = sketch_geometry(model)
    mm = 1e3
    lay = Layout(ax, (1, len(views)), (4.6 * len(views), 4.6), f"{len(views)} views")
    span = np.ptp(np.array(list(geo.points.values()) + list(geo.origin.values())), axis=0)
    stub = 0.1 * max(float(span.max()), 0.1)
    colors = {b: f"C{i + 1}" for i, b in enumerate(geo.origin)}
    for v, axv in zip(views, lay.axes.flat, strict=True):
        h, w = _VIEW_AXES[v]
        for b, o in geo.origin.items():
            own = [p for p, pb in geo.point_body.items() if pb == b]
            for p in own:
                axv.plot([o[h] * mm, geo.points[p][h] * mm], [o[w] * mm, geo.points[p][w] * mm],
                         color=colors[b], lw=0.6, alpha=0.5, zorder=1)
            xy = np.array([geo.points[p] for p in own]).reshape(-1, 3)
            line, = axv.plot(xy[:, h] * mm, xy[:, w] * mm, "o", ms=4, color=colors[b],
                             zorder=4, label=f"{b} points")
            line.set_gid(f"points:{b}")
            cg, = axv.plot(o[h] * mm, o[w] * mm, "o", ms=10, mfc="white", mec=colors[b],
                           mew=1.5, zorder=5, label=f"{b} centre of gravity")
            cg.set_gid(f"cg:{b}")
            axv.text(o[h] * mm, o[w] * mm, f" {b}", fontsize=7, color=colors[b], va="bottom")
        for name, a, b, R, active in geo.elements:
            pa = geo.points[a] if a != "ground" else geo.points[b]
            if "ground" in (a, b):
                end = pa - np.array([0.0, 0.0, stub]) if w == 2 or h == 2 else pa
                axv.plot([pa[h] * mm, end[h] * mm], [pa[w] * mm, end[w] * mm], color="0.45",
                         lw=2.0, zorder=2)
                axv.plot(end[h] * mm, end[w] * mm, marker="_" if w == 2 else "x", ms=10,
                         color="0.45", zorder=2)
                continue
            zax = R[2] * 0.5 * stub
            axv.plot([(pa[h] - zax[h]) * mm, (pa[h] + zax[h]) * mm],
                     [(pa[w] - zax[w]) * mm, (pa[w] + zax[w]) * mm],
                     color="C2" if active else "C0", lw=3.0, alpha=0.8, zorder=3)
            pb = geo.points[b]
            axv.plot([pa[h] * mm, pb[h] * mm], [pa[w] * mm, pb[w] * mm], color="C0", lw=1.0,
                     zorder=3)
            axv.text(pa[h] * mm, pa[w] * mm, f"  {name}", fontsize=7, color="C0", va="top")
        for name, kind, at, d, dof in geo.loads:
            color = "C3" if kind == "excitation" else "C2"
            if at is None:
                o = geo.origin[model.kernels.DOF_BODY[model.dofs.index(dof)]] if dof else None
                if o is not None:
                    axv.text(o[h] * mm, o[w] * mm, f"\n{name} ({dof})", fontsize=7,
                             color=color, va="top", ha="center")
                continue
            p, q = geo.points[at], geo.points[at] + d * stub
            if np.hypot(d[h], d[w]) > 1e-6:
                axv.annotate("", xy=(q[h] * mm, q[w] * mm), xytext=(p[h] * mm, p[w] * mm),
                             arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.6},
                             zorder=6)
            axv.text(q[h] * mm, q[w] * mm, name, fontsize=7, color=color, fontweight="bold")
        out = np.array([geo.points[p] for p in geo.outputs]).reshape(-1, 3)
        axv.plot(out[:, h] * mm, out[:, w] * mm, "D", ms=7, mfc="none", mec="C3", mew=1.0,
                 zorder=6, label="point of a named position")
        axv.set_aspect("equal", adjustable="datalim")
        axv.set_xlabel(f"{'xyz'[h]} [mm]")
        axv.set_ylabel(f"{'xyz'[w]} [mm]")
        axv.set_title(_VIEW_NAMES.get(v, v), fontsize=9)
        axv.grid(alpha=0.2)
    lay.legend(lay.axes.flat[0], fontsize=7, loc="best")
    lay.suptitle(title, f"Topology {model.topology}: offsets from the centres of gravity "
                        f"to scale; element z axes and ground stubs {stub * mm:.0f} mm",
                 fontsize=10)
    return lay.finish(save)


# --- the planar sketch ------------------------------------------------------------------------
def _spring_xy(a, b, coils=5, width=0.006):
    """Polyline of a zigzag spring-damper symbol from a to b (coordinates [m])."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    length = float(np.hypot(*d)) or 1.0
    t = d / length
    n = np.array([-t[1], t[0]])
    s = np.concatenate([[0.0, 0.3], np.linspace(0.3, 0.7, 2 * coils + 1)[1:-1], [0.7, 1.0]])
    off = np.zeros_like(s)
    off[2:-2] = width * np.where(np.arange(s.size - 4) % 2 == 0, 1.0, -1.0)
    pts = a[None, :] + s[:, None] * d[None, :] + off[:, None] * n[None, :]
    return pts[:, 0], pts[:, 1]


class _Planar:
    """Where the planar sketch puts the bodies and points of a model [m]: points at their
    (x, z) offsets, bodies stacked by their distance from ground, shifted sideways so that
    the elements are as vertical as possible."""

    def __init__(self, model):
        k = model.kernels
        offsets, el_axes, load_dirs = geometry_arrays(model)
        self.load_dirs = load_dirs[:, [0, 2]]  # (x, z) of every input
        self.body_params = body_parameters(model)
        self.bodies = bodies = dict.fromkeys(k.BODY_NAMES)
        self.dof_owner = {d: (b, ax) for d, b, ax in zip(k.DOF_NAMES, k.DOF_BODY, k.DOF_AXIS,
                                                          strict=True)}
        self.rigid = {n: any(o == (n, "pitch") for o in self.dof_owner.values()) for n in bodies}
        self.pts = {n: (b, float(offsets[n][0]), float(offsets[n][2]))
                    for n, b in zip(k.POINT_NAMES, k.POINT_BODY, strict=True)}
        self.elements = [{"name": n, "a": a, "b": b, "k": m}
                         for n, (a, b), m in zip(k.ELEMENT_NAMES, k.ELEMENT_POINTS,
                                                 element_matrices(model, offsets, el_axes),
                                                 strict=True)]
        self.body_z = self._stack()
        self.body_x = self._sideways()

    def owner(self, point):
        return "ground" if point == "ground" else self.pts[point][0]

    def _stack(self) -> dict:
        """Vertical order: graph distance from ground; point masses between their neighbours."""
        bodies, pts, rigid = self.bodies, self.pts, self.rigid
        adj = {n: set() for n in [*bodies, "ground"]}
        for e in self.elements:
            a, b = self.owner(e["a"]), self.owner(e["b"])
            if a != b:
                adj[a].add(b)
                adj[b].add(a)
        dist, todo = {"ground": 0}, ["ground"]
        while todo:
            cur = todo.pop(0)
            for nxt in sorted(adj[cur]):
                if nxt not in dist:
                    dist[nxt] = dist[cur] + 1
                    todo.append(nxt)
        level = {n: float(dist.get(n, max(dist.values()) + 1)) for n in bodies}
        level["ground"] = 0.0
        for _ in range(50):
            for n in bodies:
                if not rigid[n] and adj[n]:
                    level[n] = float(np.mean([level[m] for m in adj[n]]))
        rows = sorted({round(v, 6) for v in level.values()})
        self.half = half = {n: (max([abs(z) for b, _, z in pts.values() if b == n] + [0.0]) + 0.016
                                if rigid[n] else 0.008) for n in bodies}
        row_half = {r: max([half[n] for n in bodies if round(level[n], 6) == r] + [0.0])
                    for r in rows}
        row_z, z = {}, 0.0
        for i, r in enumerate(rows):
            z = 0.0 if i == 0 else z + row_half[rows[i - 1]] + 0.07 + row_half[r]
            row_z[r] = z
        return {n: row_z[round(level[n], 6)] for n in bodies}

    def _sideways(self) -> dict:
        """Elements between bodies as vertical as possible (the first body pinned)."""
        names = list(self.bodies)
        eqs, rhs = [], []
        for e in self.elements:
            if "ground" in (e["a"], e["b"]) or self.owner(e["a"]) == self.owner(e["b"]):
                continue
            row = np.zeros(len(names))
            row[names.index(self.owner(e["a"]))] += 1.0
            row[names.index(self.owner(e["b"]))] -= 1.0
            eqs.append(row)
            rhs.append(self.pts[e["b"]][1] - self.pts[e["a"]][1])
        for i in range(len(names)):
            row = np.zeros(len(names))
            row[i] = 1.0 if i == 0 else 1e-3
            eqs.append(row)
            rhs.append(0.0)
        return dict(zip(names, np.linalg.lstsq(np.array(eqs), np.array(rhs), rcond=None)[0],
                        strict=True))

    def xy(self, point):
        b, ox, oz = self.pts[point]
        return np.array([self.body_x[b] + ox, self.body_z[b] + oz])

    def centre(self, body):
        return np.array([self.body_x[body], self.body_z[body]])


_MM = 1e3


def _planar(model, ax, title, save):
    k = model.kernels
    g = _Planar(model)
    lay = Layout(ax, (1, 1), (10, 6.5), "one")
    ax = lay.axes[0, 0]
    all_x = [g.xy(p)[0] for p in g.pts] + list(g.body_x.values())
    x0, x1 = min(all_x) - 0.04, max(all_x) + 0.04
    ax.fill_between([x0 * _MM, x1 * _MM], -12, 0, facecolor="none", hatch="////",
                    edgecolor="0.5", lw=0)
    ax.plot([x0 * _MM, x1 * _MM], [0, 0], color="0.3", lw=1.2)
    _draw_bodies(ax, g)
    _draw_elements(ax, g)
    for p in g.pts:  # attachment points
        ax.plot(*(g.xy(p) * _MM), marker="o", ms=3.5, color="k", zorder=5)
    _draw_loads(ax, g, k)
    _draw_positions(ax, g, model)
    lay.legend(ax, handles=_legend_handles(), loc="upper left", bbox_to_anchor=(1.01, 1.0),
               fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(x0 * _MM, x1 * _MM)
    ax.set_xlabel("x [mm] (offsets from the centres of gravity, to scale)")
    ax.set_ylabel("z [mm] (bodies stacked, gaps not to scale)")
    ax.set_title(title or "\n".join(textwrap.wrap(
        f"Topology {k.TOPOLOGY}: {k.DESCRIPTION}", 90)), fontsize=10)
    ax.grid(alpha=0.2)
    return lay.finish(save)


def _draw_bodies(ax, g):
    from matplotlib.patches import Rectangle

    for n in g.bodies:
        X, Z = g.body_x[n], g.body_z[n]
        mass, inertia = g.body_params[n]
        if g.rigid[n]:
            xs = [X] + [g.xy(p)[0] for p, v in g.pts.items() if v[0] == n]
            left, right = min(xs) - 0.02, max(xs) + 0.02
            ax.add_patch(Rectangle((left * _MM, (Z - g.half[n]) * _MM), (right - left) * _MM,
                                   2 * g.half[n] * _MM, facecolor="0.92", edgecolor="0.2",
                                   lw=1.0, zorder=1))
            ax.plot(X * _MM, Z * _MM, marker="o", ms=9, mfc="white", mec="k", zorder=4)
            ax.plot(X * _MM, Z * _MM, marker="+", ms=9, color="k", zorder=5)
            ax.text((left + 0.04) * _MM, (Z + g.half[n] - 0.002) * _MM,
                    f"{n} ({mass}, {inertia})", fontsize=7, ha="left", va="top", zorder=6)
        else:
            ax.plot(X * _MM, Z * _MM, marker="s", ms=11, color="0.35", zorder=4)
            ax.text((X - 0.012) * _MM, Z * _MM, f"{n}\n{mass}", fontsize=7, ha="right",
                    va="center", zorder=6)


def _draw_elements(ax, g):
    for e in g.elements:
        a = g.xy(e["a"])
        b = np.array([a[0], 0.0]) if e["b"] == "ground" else g.xy(e["b"])
        ax.plot(*(c * _MM for c in _spring_xy(a, b)), color="C0", lw=1.3, zorder=2)
        dirs = [lab for lab, (r, c) in (("z", (2, 2)), ("x", (0, 0)), ("zx", (2, 0)))
                if np.any(e["k"][:, r, c] != 0)]
        mid = (a + b) / 2
        ax.text((mid[0] + 0.012) * _MM, mid[1] * _MM, f"{e['name']} ({', '.join(dirs) or '-'})",
                fontsize=7, color="C0", va="center", zorder=6)


def _draw_loads(ax, g, k):
    """Loads: arrows in the positive direction, tail at the point of application."""
    from matplotlib.patches import FancyArrowPatch

    arrow_len = 0.045
    unit = {"z": np.array([0.0, 1.0]), "x": np.array([1.0, 0.0])}

    def arrow(p, d, color, label):
        q = p + arrow_len * d
        ax.annotate("", xy=q * _MM, xytext=p * _MM, zorder=7,
                    arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.8})
        ax.text(*((q + 0.006 * d + np.array([0.004, 0.0])) * _MM), label, color=color,
                fontsize=8, fontweight="bold", zorder=7)

    for kind, color in (("excitation", "C3"), ("actuator", "C2")):
        for i, (name, (how, pa, pb, dof, _)) in enumerate(zip(k.INPUT_NAMES, k.INPUT_AT,
                                                               strict=True)):
            if k.INPUT_KINDS[i] != kind:
                continue
            d = g.load_dirs[i]
            if how == "dof":
                bname, axis = g.dof_owner[dof]
                p = g.centre(bname)
                if axis == "pitch":
                    ax.add_patch(FancyArrowPatch(((p[0] + 0.02) * _MM, p[1] * _MM),
                                                 (p[0] * _MM, (p[1] + 0.02) * _MM),
                                                 connectionstyle="arc3,rad=0.5",
                                                 arrowstyle="-|>", color=color, lw=1.8,
                                                 mutation_scale=10, zorder=7))
                    ax.text((p[0] + 0.02) * _MM, (p[1] + 0.02) * _MM, name, color=color,
                            fontsize=8, fontweight="bold")
                else:
                    arrow(p, unit[axis], color, name)
            elif how == "point":
                arrow(g.xy(pa), d, color, name)
            else:
                arrow(g.xy(pa), d, color, f"+{name}")
                arrow(g.xy(pb), -d, color, f"-{name}")


def _draw_positions(ax, g, model):
    """Named positions: at the first point each reads, else at the body of its first DOF."""
    k = model.kernels
    at: dict = {}
    L, Q = model.L, model.Q
    for o, (name, used) in enumerate(zip(k.OUTPUT_NAMES, k.OUTPUT_POINTS, strict=True)):
        dofs = np.flatnonzero((L[o] != 0) | np.any(Q[o] != 0, axis=0))
        key = ("point", used[0]) if used else \
            ("body", k.DOF_BODY[dofs[0]]) if dofs.size else None
        if key is not None:
            at.setdefault(key, []).append(name)
    for (kind, ref), labels in at.items():
        p = g.xy(ref) if kind == "point" else g.centre(ref)
        ax.plot(*(p * _MM), marker="D", ms=6, mfc="none", mec="C3", mew=1.5, zorder=6)
        ax.text((p[0] - 0.006) * _MM, (p[1] - 0.006) * _MM, ", ".join(labels), color="C3",
                fontsize=8, ha="right", va="top", zorder=7)


def _legend_handles() -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    return [
        Patch(facecolor="0.92", edgecolor="0.2", label="rigid body (mass, inertia)"),
        Line2D([], [], marker="o", mfc="white", mec="k", ls="none", ms=8,
               label="centre of gravity"),
        Line2D([], [], marker="s", color="0.35", ls="none", ms=8, label="point mass"),
        Line2D([], [], marker="o", color="k", ls="none", ms=4, label="attachment point"),
        Line2D([], [], color="C0", lw=1.3, label="element (spring-damper)"),
        Line2D([], [], color="C3", lw=1.8, marker=">", label="excitation (+ direction)"),
        Line2D([], [], color="C2", lw=1.8, marker=">", label="actuator (+ direction)"),
        Line2D([], [], marker="D", mfc="none", mec="C3", ls="none", ms=6,
               label="named position"),
        Patch(facecolor="none", edgecolor="0.5", hatch="////", label="ground"),
    ]


__all__ = ["PLANAR_AXES", "THREE_VIEWS", "topology_sketch_plot"]
