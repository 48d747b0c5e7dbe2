"""Internal wrenches of a redundantly held object and the non-squeezing load split.

The grasp wrench stack ``f`` (c values, applied by the arms on the object,
world axes, each about its grasp point) moves the object through
``G f`` with ``G = W_pL`` (d x c, the rigid rows of W L).  Internal wrenches
are the part of ``f`` in ``null(G)``; they strain the object without moving
it.  The split of ``f`` into motion and internal parts needs a generalised
inverse ``G^#`` (``f = G^# G f + (I - G^# G) f``).  The Moore-Penrose
``G^+`` mixes forces [N] and moments [N m] with an arbitrary length scale and,
as Erhart and Hirche showed, squeezes the object in general.

coopctl uses the *virtual-body* split: the object is viewed as n scaled
copies of itself (mass share ``mu_i``, same centre of mass and inertia shape),
copy i rigidly attached at grasp i.  Their spatial inertias expressed at the
grasp points, ``M_v,i = mu_i L_i^T S_ip^-T M_p S_ip^-1 L_i``, add up to the
object's ``M_p`` (``G M_v G^T = M_p``), and the dynamically consistent inverse
``G^# = M_v G^T (G M_v G^T)^-1`` makes each grasp carry ``mu_i`` times the
object's motion wrench transported to its own grasp point.  The split is
independent of where R_p is placed and of the unit of length.

The internal basis ``E`` (c x k, k = c - d) has named columns.  For two
full grasps (planar or weld), with ``u`` the unit vector from grasp 1 to
grasp 2 and ``l`` their distance:

* ``squeeze``: force ``+u`` at grasp 1 and ``-u`` at grasp 2 [N] (positive
  compresses the object);
* ``shear`` (planar) / ``shear_1``, ``shear_2`` (spatial): forces ``+t``,
  ``-t`` normal to the grasp line with moments ``l/2 (u x t)`` at both grasps
  so the pair is balanced [N];
* ``bending`` (planar) / ``torsion``, ``bending_1``, ``bending_2``
  (spatial): equal and opposite moments ``+e``, ``-e`` [N m].

Spatial normals: ``t_1`` is the object's y axis made normal to ``u`` (its z
axis if y is along u), ``t_2 = u x t_1``.  Other grasp sets get pairwise
``squeeze_i_j`` columns completed by an orthonormal basis ``internal_k``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

from coopctl.errors import ModelError, SingularSystemError
from coopctl.model import linalg
from coopctl.model.compiled_tick import compiled_projector
from coopctl.model.linalg import canonical_basis
from coopctl.model.spatial import Array, block_diag, cross, task_selection

if TYPE_CHECKING:
    from coopctl.model.state import ClosedChainTerms, SystemState
    from coopctl.model.system import CooperativeSystem


@dataclass(frozen=True)
class InternalBasis:
    """A named basis of internal wrenches at one state.

    Attributes
    ----------
    names
        One name per internal direction (k names).
    grasp_wrenches
        ``E``: grasp wrench stack of each direction, shape (c, k), world
        axes, about the grasp points, per unit coordinate [N or N m].
    torques
        ``Lambda``: joint torques producing each direction, shape (a, k)
        [N m]; ``W_s Lambda = 0``.
    """

    names: tuple[str, ...]
    grasp_wrenches: Array
    torques: Array


def _planar_two(p1: Array, p2: Array) -> tuple[tuple[str, ...], Array]:
    d = p2[:2] - p1[:2]
    ell = float(np.linalg.norm(d))
    u = d / ell
    t = np.array([-u[1], u[0]])
    e = np.zeros((6, 3))
    e[:2, 0], e[3:5, 0] = u, -u
    e[:2, 1], e[2, 1], e[3:5, 1], e[5, 1] = t, ell / 2, -t, ell / 2
    e[2, 2], e[5, 2] = 1.0, -1.0
    return ("squeeze", "shear", "bending"), e


def _spatial_two(p1: Array, p2: Array, rotation: Array) -> tuple[tuple[str, ...], Array]:
    d = p2 - p1
    ell = float(np.linalg.norm(d))
    u = d / ell
    t1 = rotation[:, 1] - (rotation[:, 1] @ u) * u
    if np.linalg.norm(t1) < 1e-6:
        t1 = rotation[:, 2] - (rotation[:, 2] @ u) * u
    t1 /= np.linalg.norm(t1)
    t2 = cross(u, t1)
    cols = []
    cols.append(np.concatenate([u, np.zeros(3), -u, np.zeros(3)]))
    for t in (t1, t2):
        m = 0.5 * ell * cross(u, t)
        cols.append(np.concatenate([t, m, -t, m]))
    for e in (u, t1, t2):
        cols.append(np.concatenate([np.zeros(3), e, np.zeros(3), -e]))
    names = ("squeeze", "shear_1", "shear_2", "torsion", "bending_1", "bending_2")
    return names, np.array(cols).T


def internal_wrench_basis(
    dim: int,
    grasp_matrix: Array,
    points: Sequence[Array],
    selections: Sequence[Array],
    rotation: Array,
) -> tuple[tuple[str, ...], Array]:
    """Return a named basis of ``null(G)`` in grasp-wrench coordinates.

    Parameters
    ----------
    dim
        Task dimension d (3 or 6).
    grasp_matrix
        ``G`` (d x c).
    points
        World positions of the grasp points [m], each shape (3,).
    selections
        ``L_i`` in task coordinates, each (d, c_i).
    rotation
        Object orientation (3, 3), used to orient the spatial shear axes.

    Returns
    -------
    (names, E)
        E has shape (c, k) with ``G E = 0``.
    """
    c = grasp_matrix.shape[1]
    full = all(sel.shape[1] == dim for sel in selections)
    if len(points) == 2 and full and np.linalg.norm(points[1] - points[0]) > 1e-9:
        # Two distinct full grasps: G has full row rank d and k = c - d = d.
        if dim == 3:
            return _planar_two(points[0], points[1])
        return _spatial_two(points[0], points[1], rotation)
    k = c - np.linalg.matrix_rank(grasp_matrix)
    names: list[str] = []
    cols: list[Array] = []
    offsets = np.cumsum([0] + [s.shape[1] for s in selections])
    for i in range(len(points)):
        for j in range(i + 1, len(points)):
            u = points[j] - points[i]
            u = u / np.linalg.norm(u)
            col = np.zeros(c)
            fi = task_selection(dim) @ np.concatenate([u, np.zeros(3)])
            ci = np.linalg.lstsq(selections[i], fi, rcond=None)[0]
            cj = np.linalg.lstsq(selections[j], -fi, rcond=None)[0]
            if (np.linalg.norm(selections[i] @ ci - fi) > 1e-9
                    or np.linalg.norm(selections[j] @ cj + fi) > 1e-9):
                continue
            col[offsets[i]:offsets[i + 1]] = ci
            col[offsets[j]:offsets[j + 1]] = cj
            if np.linalg.norm(grasp_matrix @ col) < 1e-9 * (1 + np.linalg.norm(grasp_matrix)):
                names.append(f"squeeze_{i + 1}_{j + 1}")
                cols.append(col)
    basis = np.array(cols).T if cols else np.zeros((c, 0))
    if basis.shape[1] > 0:
        basis = basis[:, : min(basis.shape[1], k)]
        names = names[:k]
    null = sla.null_space(grasp_matrix)
    if basis.shape[1] > 0:
        null = null - basis @ np.linalg.lstsq(basis, null, rcond=None)[0]
        null = null if np.linalg.norm(null) > 1e-9 else np.zeros((c, 0))
    # The unnamed directions from the subspace alone, not from the SVD's choice
    # within it (which differs between LAPACK kernels).
    null = canonical_basis(null)
    rest = null[:, : k - basis.shape[1]]
    names += [f"internal_{m + 1}" for m in range(rest.shape[1])]
    return tuple(names), np.hstack([basis, rest])


def non_squeezing_inverse(
    rigid_inertia: Array, transports: Sequence[Array], selections: Sequence[Array],
    shares: Sequence[float],
) -> Array:
    """Return the virtual-body generalised inverse ``G^#`` (c x d) of the grasp matrix.

    Parameters
    ----------
    rigid_inertia
        ``M_p``: the object's rigid spatial inertia about R_p's origin, task
        coordinates, world axes, shape (d, d).
    transports
        ``S_ip`` in task coordinates (d, d): ``V_i = S_ip V_p``.
    selections
        ``L_i`` in task coordinates (d, c_i).
    shares
        Mass shares ``mu_i`` (sum 1).

    Raises
    ------
    SingularSystemError
        If the virtual bodies cannot hold the object (``G M_v G^T`` singular).
    """
    blocks = []
    g_cols = []
    for s_ip, sel, mu in zip(transports, selections, shares, strict=True):
        s_inv = np.linalg.inv(s_ip)
        m_i = s_inv.T @ rigid_inertia @ s_inv
        blocks.append(mu * sel.T @ m_i @ sel)
        g_cols.append(s_ip.T @ sel)
    m_v = block_diag(*blocks)
    g = np.hstack(g_cols)
    gmg = g @ m_v @ g.T
    # LAPACK's potrf and potrs, as scipy's cho_factor and cho_solve call them (the same
    # numbers, without their wrappers' cost).
    try:
        chol = linalg.cho_factor(0.5 * (gmg + gmg.T))
    except np.linalg.LinAlgError:
        chol = None
    if chol is None or np.min(np.abs(np.diag(chol))) ** 2 < 1e-12 * np.abs(gmg).max():
        raise SingularSystemError(
            "the grasps cannot carry the object's motion wrench (G M_v G^T is singular): "
            "check the grasp types and that every load share is positive"
        )
    return np.asarray(linalg.cho_solve(chol, g @ m_v).T, dtype=float)


# ------------------------------------------------- a system's internal wrenches
def _grasp_inverse(system: CooperativeSystem, tm: ClosedChainTerms) -> Array:
    """Return the non-squeezing grasp inverse ``G^#`` of the terms ``tm`` (c, d)."""
    d = system.dim
    return non_squeezing_inverse(
        tm.M_o[:d, :d], tm.transports, system.selections,
        [g.load_share for g in system.grasps],
    )


def internal_basis(system: CooperativeSystem, state: SystemState,
                   terms: ClosedChainTerms | None = None) -> InternalBasis:
    """Return the named internal-wrench basis at ``state`` (:mod:`coopctl.model.internal`).

    Raises
    ------
    ModelError
        If the object is not redundantly held (no internal wrenches).
    """
    tm = system.terms(state) if terms is None else terms
    d = system.dim
    g_mat = tm.W_L[:d]
    names, e = internal_wrench_basis(
        d, g_mat, tm.grasp_points, system.selections, state.rotation
    )
    lam = _internal_torques(system, tm, e)
    return InternalBasis(names, e, lam)


def _internal_torques(system: CooperativeSystem, tm: ClosedChainTerms, e: Array) -> Array:
    """Torques Lambda with W_s Lambda = 0 and J_a^-T Lambda = E (least squares)."""
    null = sla.null_space(tm.W_s, rcond=system.rank_tolerance)
    coef = np.linalg.lstsq(tm.Ja_invT @ null, e, rcond=None)[0]
    return np.asarray(null @ coef, dtype=float)


def internal_projector(system: CooperativeSystem, state: SystemState,
                       tm: ClosedChainTerms, points: Sequence[Array] | None = None) -> Array:
    """Return ``Y = E^+ (I - G^# G)``, the internal coordinates of a grasp-wrench stack.

    Shape (k, c): applied to the stacked grasp wrenches (world axes, about the grasp
    points) it gives their internal part in the named basis [N, N m].

    Parameters
    ----------
    points
        The grasp points' world positions (3,) each [m] to use instead of the model's
        (``tm.grasp_points``): where a cell's arms measure them (their forward
        kinematics from the encoders), so that a grasp offset the model lacks does not
        turn the named directions (a rigid object: the grasp matrix, the transports
        and the basis are evaluated at these points).
    """
    if system.uses_compiled:   # one call to the core (two full grasps of a rigid object)
        fast = compiled_projector(system, state, tm.grasp_points if points is None else points)
        if fast is not None:
            return fast
    d = system.dim
    if points is None:
        g_mat, transports, pts = tm.W_L[:d], tm.transports, tm.grasp_points
    else:
        g_mat, transports = _grasp_matrix_at(system, state, points)
        pts = tuple(np.asarray(p, dtype=float) for p in points)
    g_sharp = non_squeezing_inverse(tm.M_o[:d, :d], transports, system.selections,
                                    [g.load_share for g in system.grasps])
    _, e = internal_wrench_basis(d, g_mat, pts, system.selections, state.rotation)
    proj = np.eye(g_mat.shape[1]) - g_sharp @ g_mat
    # E has full column rank: its pseudo-inverse is (E^T E)^-1 E^T.
    return np.asarray(np.linalg.solve(e.T @ e, e.T @ proj), dtype=float)


def _grasp_matrix_at(system: CooperativeSystem, state: SystemState,
                     points: Sequence[Array]) -> tuple[Array, tuple[Array, ...]]:
    """Return the grasp matrix ``G`` (d, c) and the transports with grasps at ``points``."""
    cols, transports = [], []
    zero = np.zeros(6)
    for k, g in enumerate(system.grasps):
        local = state.rotation.T @ (np.asarray(points[k], dtype=float) - state.position)
        w6, _, _ = system.obj.grasp_map(state.rotation, zero, state.q_e, state.qd_e, local,
                                        g.node)
        cols.append(w6[system.layout.grasp_ix[k]])
        transports.append(w6[system.layout.task_ix].T)
    return np.hstack(cols)[:system.dim], tuple(transports)


def _require_internal(system: CooperativeSystem) -> None:
    """Raise a ModelError unless the system holds a rigid object redundantly."""
    if system.n_elastic != 0 or system.object_class != "rigid":
        raise ModelError(
            f"internal wrenches are defined for a redundantly held rigid object; "
            f"this system's object class is '{system.object_class}'"
        )


def internal_wrench(system: CooperativeSystem, state: SystemState, tau: Array,
                    terms: ClosedChainTerms | None = None) -> Array:
    """Return the internal part of the grasp wrenches ``tau`` produces, in the named basis.

    Returns
    -------
    numpy.ndarray
        Coordinates along :meth:`internal_basis` ``.names`` [N or N m], shape (k,).
    """
    _require_internal(system)
    system.check_state(state)
    tm = system.terms(state) if terms is None else terms
    res = system.direct_dynamics(state, tau, tm)
    f = np.concatenate(res.grasp_wrenches)
    return internal_projector(system, state, tm) @ f
