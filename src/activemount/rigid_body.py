"""Rigid-body views of a model's modes: damped poles per mode, torque roll axis, decoupling.

Powertrain engineers read three things off the modes of a body on mounts:

- the **damped** natural frequency and damping ratio of every mode, from the eigenvalues
  lambda of the state matrix (zeta = -Re lambda / |lambda|), each paired with the undamped mode
  whose shape it resembles most (mass-weighted modal assurance, one-to-one);
- for a body with all six DOFs that a torque input drives (an excitation that is a pure
  moment on it, e.g. the engine torque), its **torque roll axis** (TRA): the direction
  J^-1 t / |J^-1 t| in which the body rotates, free of its mounts, under a moment about the
  torque axis t, the direction of that moment; a body no torque acts on has none;
- the **modal kinetic-energy fractions** per DOF, e_ri = phi_ri (M phi_r)_i / (phi_r^T M phi_r)
  (summing to 1 over the DOFs; a mode is decoupled when one DOF holds nearly all of it).

And where a topology's bodies, points, elements and loads are, for drawing it
(:func:`sketch_geometry`, used by :mod:`activemount.plotting.sketch`): the generated
``geometry`` kernel at the model's parameters, the motion of every point per unit DOF, and the
local stiffness and damping of every element, read off the generated sensitivities.  Pure
numpy on a duck-typed model (its ``kernels`` and ``params``); no matplotlib.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ActivemountError

ROTATIONS = ("roll", "pitch", "yaw")
TRANSLATIONS = ("x", "y", "z")


def kinetic_energy_fractions(M: np.ndarray, shapes: np.ndarray) -> np.ndarray:
    """(NMODE, NDOF) kinetic-energy fraction of every DOF in every mode (rows sum to 1).

    ``shapes`` holds one real mode shape per row.
    """
    shapes = np.asarray(shapes, float)
    Mphi = shapes @ M  # row r: (M phi_r)^T (M symmetric)
    return shapes * Mphi / np.sum(shapes * Mphi, axis=1, keepdims=True)


def damped_modes(M, C, K, shapes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The damped pole of every undamped mode: (pole, damped frequency [Hz], zeta).

    Poles are the eigenvalues of [[0, I], [-M^-1 K, -M^-1 C]] with Im >= 0 (an overdamped
    mode gives two real ones); each undamped mode r (row of ``shapes``) takes the pole whose
    displacement eigenvector has the largest mass-weighted modal assurance with phi_r, one pole
    per mode (``scipy.optimize.linear_sum_assignment``).  zeta = -Re(lambda) / |lambda| (nan
    for a zero pole), damped frequency |Im lambda| / 2 pi.
    """
    from scipy.optimize import linear_sum_assignment

    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam, vec = np.linalg.eig(A)
    keep = lam.imag >= -1e-12 * max(np.abs(lam).max(), 1e-300)
    lam, psi = lam[keep], vec[:n, keep]
    phi = np.asarray(shapes, float).T  # (n, NMODE)
    num = np.abs(phi.T @ M @ psi) ** 2
    den = np.outer(np.einsum("ir,ij,jr->r", phi, M, phi),
                   np.real(np.einsum("ir,ij,jr->r", psi.conj(), M, psi)))
    mac = num / np.maximum(den, 1e-300)
    rows, cols = linear_sum_assignment(-mac)
    pole = np.empty(phi.shape[1], complex)
    pole[rows] = lam[cols]
    mag = np.abs(pole)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(mag > 0, -pole.real / mag, np.nan)
    return pole, np.abs(pole.imag) / (2 * np.pi), zeta


@dataclass(frozen=True)
class RigidBody:
    """A body with all six DOFs: its inertia tensor, torque axis and torque roll axis.

    Attributes
    ----------
    body : str
    dofs : tuple of str
        Its DOFs in x, y, z, roll, pitch, yaw order.
    inertia : ndarray (3, 3)
        Inertia tensor about the centre of gravity [kg m^2] (from M).
    torque_axis : ndarray (3,) or None
        Unit direction of the torque; None when no torque input drives the body.
    torque_source : str or None
        The excitation whose moment gave it (the first that is a pure moment on the body).
    torque_roll_axis : ndarray (3,) or None
        J^-1 t / |J^-1 t|, signed so that it points along t (t . TRA > 0); None without a
        torque input.
    """

    body: str
    dofs: tuple
    inertia: np.ndarray
    torque_axis: np.ndarray | None
    torque_source: str | None
    torque_roll_axis: np.ndarray | None

    def to_dict(self) -> dict:
        """The body of ``activemount info --json`` (``rigid_bodies``): inertia [kg m^2] and
        the torque axis, its source and the torque roll axis (null without a torque input)."""
        def vec(v):
            return None if v is None else v.tolist()

        return {"body": self.body, "dofs": list(self.dofs),
                "inertia_kg_m2": self.inertia.tolist(),
                "torque_axis": vec(self.torque_axis), "torque_source": self.torque_source,
                "torque_roll_axis": vec(self.torque_roll_axis)}


def rigid_bodies(model) -> list[RigidBody]:
    """Every body of ``model`` with all six DOFs (topologies whose kernels name DOF_BODY and
    DOF_AXIS), in DOF order; the torque roll axis of those a torque input drives.

    Parameters
    ----------
    model : Model
        Duck-typed: ``kernels`` (``DOF_BODY``, ``DOF_AXIS``, ``INPUT_NAMES``,
        ``INPUT_KINDS``), ``M`` and ``B``.

    Returns
    -------
    list of RigidBody
        A body is driven by a torque when an excitation's column of B loads its rotations
        and none of its translations (a pure moment on it); the first such excitation gives
        its torque axis.  Other bodies have ``torque_axis`` and ``torque_roll_axis`` None.
    """
    k = model.kernels
    body_of, axis_of = getattr(k, "DOF_BODY", ()), getattr(k, "DOF_AXIS", ())
    if len(body_of) != k.NDOF:
        return []
    M, B = model.M, model.B
    out = []
    for body in dict.fromkeys(body_of):
        idx = {a: i for i, (b, a) in enumerate(zip(body_of, axis_of, strict=True)) if b == body}
        if set(idx) != set(TRANSLATIONS + ROTATIONS):
            continue
        rot = [idx[a] for a in ROTATIONS]
        tr = [idx[a] for a in TRANSLATIONS]
        J = M[np.ix_(rot, rot)]
        t = source = tra = None
        for j, (name, kind) in enumerate(zip(k.INPUT_NAMES, k.INPUT_KINDS, strict=True)):
            col = B[:, j]
            moment = col[rot]
            if kind == "excitation" and not col[tr].any() and np.linalg.norm(moment) > 0:
                t, source = moment / np.linalg.norm(moment), name
                break
        if t is not None:
            tra = np.linalg.solve(J, t)
            tra = tra / np.linalg.norm(tra)
            tra = tra if tra @ t >= 0 else -tra
        out.append(RigidBody(body, tuple(k.DOF_NAMES[idx[a]] for a in TRANSLATIONS + ROTATIONS),
                             J, t, source, tra))
    return out


# --- geometry of a topology, for drawing it ---------------------------------------------------
#: rotation DOF axis -> index of the rotation vector
_ROTATION_INDEX = {a: i for i, a in enumerate(ROTATIONS)}


def is_rotation(axis: str) -> bool:
    """Whether a DOF axis is a rotation (roll, pitch, yaw).

    Parameters
    ----------
    axis : str
        A ``DOF_AXIS`` entry of a generated module.

    Returns
    -------
    bool
    """
    return axis in _ROTATION_INDEX


def dof_motion(model, offsets) -> dict:
    """Point -> (3, NDOF) displacement per unit DOF (rotations about the body's centre of
    gravity: u = t + theta x r).

    Parameters
    ----------
    model : Model
        Duck-typed: its ``kernels`` (``POINT_NAMES``, ``POINT_BODY``, ``DOF_BODY``,
        ``DOF_AXIS``, ``NDOF``).
    offsets : mapping of str to ndarray (3,)
        Point -> offset r from its body's centre of gravity [m] (:func:`geometry_arrays`).

    Returns
    -------
    dict of str to ndarray (3, NDOF)
    """
    k = model.kernels
    out = {}
    for p, body in zip(k.POINT_NAMES, k.POINT_BODY, strict=True):
        U = np.zeros((3, k.NDOF))
        r = offsets[p]
        for i, (b, axis) in enumerate(zip(k.DOF_BODY, k.DOF_AXIS, strict=True)):
            if b != body:
                continue
            if is_rotation(axis):
                e = np.zeros(3)
                e[_ROTATION_INDEX[axis]] = 1.0
                U[:, i] = np.cross(e, r)
            else:
                U["xyz".index(axis), i] = 1.0
        out[p] = U
    return out


def element_matrices(model, offsets, axes) -> list:
    """Per element, its local (3, 3) stiffness and damping at the model's parameters, on the
    axes the model deflects.

    From the generated ``element_rates`` kernel (the element's own matrices); entries on an
    axis that no DOF deflects (a planar model's y) are left 0.  A module derived before that
    kernel existed falls back to the generated sensitivities: each stiffness (damping)
    parameter is attributed to the element whose deflection map reproduces its dK/dp (dC/dp)
    by least squares (a parameter several elements share: to all of them, fitted together,
    which cannot always tell springs between the same two bodies apart).

    Parameters
    ----------
    model : Model
        Duck-typed: ``kernels`` (``element_rates`` or ``jacobian_matrix``,
        ``ELEMENT_POINTS``, ``PARAM_KINDS``, ``OFF_K``, ``OFF_C`` ...) and ``params.array()``.
    offsets : mapping of str to ndarray (3,)
        Point offsets from their body's centre of gravity [m] (:func:`geometry_arrays`).
    axes : ndarray (NELEMENT, 3, 3)
        Element axes, rows x, y, z (:func:`geometry_arrays`).

    Returns
    -------
    list of ndarray (2, 3, 3)
        Per element: local stiffness [N/m] and damping [N s/m].
    """
    k = model.kernels
    n = k.NDOF
    p = model.params.array()
    motion = dof_motion(model, offsets)
    zero = np.zeros((3, n))
    deflections = [axes[i] @ (motion.get(a, zero) - motion.get(b, zero))
                   for i, (a, b) in enumerate(k.ELEMENT_POINTS)]  # local deflection per DOF
    if hasattr(k, "element_rates"):
        r = np.zeros(18 * len(k.ELEMENT_NAMES))
        k.element_rates(p, r)
        out = []
        for G, rates in zip(deflections, r.reshape(-1, 2, 3, 3), strict=True):
            moved = np.any(G != 0, axis=1).astype(float)
            out.append(rates * np.outer(moved, moved)[None])
        return out
    dc = k.jacobian_matrix(p)
    pairs = [(r, s) for r in range(3) for s in range(r, 3)]
    bases = [np.column_stack([(np.outer(G[r], G[s]) + np.outer(G[s], G[r])).ravel()
                              / (1.0 if r != s else 2.0) for r, s in pairs])
             for G in deflections]
    out = [np.zeros((2, 3, 3)) for _ in k.ELEMENT_NAMES]
    for which, off, kinds in ((0, k.OFF_K, ("stiffness", "coupling_stiffness")),
                              (1, k.OFF_C, ("damping", "coupling_damping"))):
        for j, kind in enumerate(k.PARAM_KINDS):
            D = dc[j, off:off + n * n]
            if kind not in kinds or not np.any(D):
                continue
            fits = [(e, _fit(B, D)) for e, B in enumerate(bases)]
            fits = [(e, c) for e, c in fits if c is not None]
            if len(fits) != 1:  # shared by several elements (or none alone): all together
                coef = _fit(np.hstack(bases), D)
                if coef is None:
                    continue
                fits = list(enumerate(coef.reshape(len(bases), len(pairs))))
            for e, coef in fits:
                for (r, s), c in zip(pairs, coef, strict=True):
                    out[e][which, r, s] += p[j] * c
                    if r != s:
                        out[e][which, s, r] += p[j] * c
    return out


#: relative residual of K (and C) reassembled from the element matrices above which they are
#: not the model's (a generated module at odds with its own assembly)
REASSEMBLY_RTOL = 1e-9


def _fluid_parts(model, G: list) -> tuple:
    """The stiffness and damping of the hydraulic axes' fluid (``HYDRAULIC_AXES``, the Y block
    of c: A_p, C1, C2, A_t, A_d): (A_p g - a)(A_p g - a)^T / C1 + a a^T / C2 and the track
    resistances (the model's own fluid block of C), zeros without hydraulic axes."""
    k = model.kernels
    K = np.zeros((k.NDOF, k.NDOF))
    C = np.zeros((k.NDOF, k.NDOF))
    names = tuple(getattr(k, "ELEMENT_NAMES", ()))
    c = model.coefficients
    for h, (name, dofs) in enumerate(getattr(k, "HYDRAULIC_AXES", ())):
        el, _, ax = name.rpartition(".")
        A_p, C1, C2, A_t, A_d = c[k.OFF_Y + 5 * h:k.OFF_Y + 5 * h + 5]
        idx = [k.DOF_NAMES.index(d) for d in dofs]
        a = np.zeros(k.NDOF)
        a[idx] = [A_t, A_d][:len(idx)]
        v1 = A_p * G[names.index(el)]["xyz".index(ax)] - a
        K += np.outer(v1, v1) / C1 + np.outer(a, a) / C2
        sub = np.ix_(idx, idx)
        C[sub] = model.C[sub]
    return K, C


def element_rates(model) -> tuple[list, np.ndarray, list]:
    """Every element's own stiffness and damping (the generated ``element_rates`` kernel,
    :func:`element_matrices`), checked against the model: K and C reassembled from them,
    sum_e G_e^T K_e G_e with G_e the element's local deflection per DOF, must be the model's
    own (relative residual <= :data:`REASSEMBLY_RTOL`).

    Parameters
    ----------
    model : Model
        Duck-typed as :func:`element_matrices`, with ``K``, ``C`` and ``topology``.

    Returns
    -------
    rates : list of ndarray (2, 3, 3)
        Per element (``ELEMENT_NAMES`` order): local stiffness [N/m] and damping [N s/m],
        rows and columns the element's own x, y, z axes (0 on an axis no DOF deflects).
    axes : ndarray (NELEMENT, 3, 3)
        The element axes (rows x, y, z in topology coordinates).
    deflection : list of ndarray (3, NDOF)
        Per element, its local deflection u(a) - u(b) per unit DOF.

    Raises
    ------
    ActivemountError
        A generated module without the ``element_rates`` kernel (derived before it existed),
        or element matrices that do not reassemble the model's K or C.
    """
    k = model.kernels
    if not hasattr(k, "element_rates"):
        raise ActivemountError(f"topology {model.topology}: its generated module has no "
                               f"element rates; regenerate it (`make derive`, or delete the "
                               f"cached module of a topology file)")
    offsets, axes, _ = geometry_arrays(model)
    rates = element_matrices(model, offsets, axes)
    motion = dof_motion(model, offsets)
    zero = np.zeros((3, k.NDOF))
    G = [axes[i] @ (motion.get(a, zero) - motion.get(b, zero))
         for i, (a, b) in enumerate(k.ELEMENT_POINTS)]
    fluid = _fluid_parts(model, G)
    for which, full, what in ((0, model.K, "stiffness"), (1, model.C, "damping")):
        again = sum((g.T @ r[which] @ g for g, r in zip(G, rates, strict=True)),
                    fluid[which].copy())
        scale = max(np.abs(full).max(), 1e-300)
        if np.abs(again - full).max() > REASSEMBLY_RTOL * scale:
            raise ActivemountError(
                f"topology {model.topology}: the elements' {what} matrices do not reassemble "
                f"the model's {what} matrix (relative residual "
                f"{np.abs(again - full).max() / scale:.1e}); regenerate its module "
                f"(`make derive`, or delete the cached module of a topology file)")
    return rates, axes, G


def _fit(B, D):
    """Least-squares coefficients of D in the columns of B when they reproduce it (relative
    residual <= 1e-9), else None."""
    coef = np.linalg.lstsq(B, D, rcond=None)[0]
    return coef if np.linalg.norm(B @ coef - D) <= 1e-9 * np.linalg.norm(D) else None


def body_parameters(model) -> dict:
    """Body -> (mass parameter, inertia parameter or "") names: those of kind mass (inertia)
    whose dM/dp has a diagonal entry at the body's translation (rotation) DOF.

    Parameters
    ----------
    model : Model
        Duck-typed: ``kernels`` and ``params.array()``.

    Returns
    -------
    dict of str to (str, str)
    """
    k = model.kernels
    n = k.NDOF
    dc = k.jacobian_matrix(model.params.array())
    diag = dc[:, k.OFF_M:k.OFF_M + n * n][:, ::n + 1]  # (NPARAM, NDOF) of dM/dp
    out = {}
    for body in k.BODY_NAMES:
        found = {}
        for kind, rotation in (("mass", False), ("inertia", True)):
            dofs = [i for i, (b, ax) in enumerate(zip(k.DOF_BODY, k.DOF_AXIS, strict=True))
                    if b == body and is_rotation(ax) == rotation]
            found[kind] = next((nm for j, (nm, kd) in enumerate(zip(k.PARAM_NAMES, k.PARAM_KINDS,
                                                                   strict=True))
                                if kd == kind and any(diag[j, i] != 0 for i in dofs)), "")
        out[body] = (found["mass"], found["inertia"])
    return out


@dataclass
class SketchGeometry:
    """Where everything of a topology is, in topology axes [m], from its generated module.

    Bodies are placed so that the elements between them are as short as possible (least
    squares; the first body's centre of gravity at the origin): the file gives offsets from
    each body's centre of gravity only, and a mount joins coincident points.

    Attributes
    ----------
    origin : dict of str to ndarray (3,)
        Body -> centre of gravity.
    points : dict of str to ndarray (3,)
        Point -> position.
    point_body : dict of str to str
    elements : list of (str, str, str, ndarray (3, 3), bool)
        (name, point a, point b, axes, whether an actuator acts along it).
    loads : list of (str, str, str or None, ndarray (3,), str or None)
        (name, kind "excitation"/"actuator", point or None, direction, DOF).
    outputs : dict of str to list of str
        Point -> the named positions read there.
    """

    origin: dict
    points: dict
    point_body: dict
    elements: list
    loads: list
    outputs: dict


def geometry_arrays(model) -> tuple[dict, np.ndarray, np.ndarray]:
    """The generated ``geometry`` kernel at the model's parameters.

    Parameters
    ----------
    model : Model
        Duck-typed: ``kernels`` (``geometry``, ``NGEOMETRY``, ``POINT_NAMES``,
        ``ELEMENT_NAMES``) and ``params.array()``.

    Returns
    -------
    offsets : dict of str to ndarray (3,)
        Point -> offset from its body's centre of gravity [m].
    axes : ndarray (NELEMENT, 3, 3)
        The element axes (rows x, y, z).
    directions : ndarray (NINPUT, 3)
        The load directions (0 for a generalised force).
    """
    k = model.kernels
    g = np.zeros(k.NGEOMETRY)
    k.geometry(model.params.array(), g)
    npt, nel = len(k.POINT_NAMES), len(k.ELEMENT_NAMES)
    offsets = dict(zip(k.POINT_NAMES, g[:3 * npt].reshape(npt, 3), strict=True))
    return (offsets, g[3 * npt:3 * npt + 9 * nel].reshape(nel, 3, 3),
            g[3 * npt + 9 * nel:].reshape(-1, 3))


def sketch_geometry(model) -> SketchGeometry:
    """The :class:`SketchGeometry` of ``model`` (its ``geometry`` kernel at its parameters).

    Parameters
    ----------
    model : Model

    Returns
    -------
    SketchGeometry
    """
    k = model.kernels
    if not hasattr(k, "geometry"):
        raise ActivemountError(f"topology {model.topology}: its generated module has no "
                               f"geometry; regenerate it (`make derive`, or delete the cached "
                               f"module of a topology file)")
    off, axes, dirs = geometry_arrays(model)
    body = dict(zip(k.POINT_NAMES, k.POINT_BODY, strict=True))
    names = list(k.BODY_NAMES)
    rows, rhs = [], []
    for a, b in k.ELEMENT_POINTS:
        if "ground" in (a, b) or body[a] == body[b]:
            continue
        for j in range(3):
            row = np.zeros(3 * len(names))
            row[3 * names.index(body[a]) + j] += 1.0
            row[3 * names.index(body[b]) + j] -= 1.0
            rows.append(row)
            rhs.append(off[b][j] - off[a][j])
    for i in range(3 * len(names)):
        row = np.zeros(3 * len(names))
        row[i] = 1.0 if i < 3 else 1e-6
        rows.append(row)
        rhs.append(0.0)
    sol = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0].reshape(-1, 3)
    origin = {n: sol[i] for i, n in enumerate(names)}
    points = {p: origin[body[p]] + off[p] for p in k.POINT_NAMES}
    active = {(a, b) for kind, a, b, _, _ in k.INPUT_AT if kind == "pair"}
    elements = [(n, a, b, axes[i], (a, b) in active)
                for i, (n, (a, b)) in enumerate(zip(k.ELEMENT_NAMES, k.ELEMENT_POINTS,
                                                    strict=True))]
    loads = [(n, kind, at[1] or None, dirs[i], at[3] or None)
             for i, (n, kind, at) in enumerate(zip(k.INPUT_NAMES, k.INPUT_KINDS, k.INPUT_AT,
                                                   strict=True))]
    outputs: dict = {}
    for name, used in zip(k.OUTPUT_NAMES, k.OUTPUT_POINTS, strict=True):
        for p in used:
            outputs.setdefault(p, []).append(name)
    return SketchGeometry(origin, points, body, elements, loads, outputs)


__all__ = ["RigidBody", "SketchGeometry", "body_parameters", "damped_modes", "dof_motion",
           "element_matrices", "element_rates", "geometry_arrays", "is_rotation", "kinetic_energy_fractions",
           "rigid_bodies", "sketch_geometry"]
