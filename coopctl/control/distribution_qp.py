"""The torque-distribution QP of one tick, assembled from its tasks and limits.

At a state of a redundantly held rigid object the QP in the torques ``tau`` (a,) is

    min_tau  w_int |Y_t tau + y_0 - y*|^2 + w_eff |tau|^2 + w_rate |tau - tau_prev|^2
    s.t.     W_s tau = F_motion,  tau_min <= tau <= tau_max,
             f_min <= J_a^-T tau + f_0 <= f_max,

(see :mod:`coopctl.control.distribution`), optionally with linearised friction cones
on the grasp wrenches.  :func:`build_distribution` assembles it from small pieces,
each giving its own matrices: the motion task (the equality), the cost (internal
wrench, effort, rate), and the limit rows (torques with their rate limit, grasp
wrenches, friction cones).  A :class:`DistributionProblem` holds plain arrays,
exportable as a ``qpsolvers.Problem``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import qpsolvers

from coopctl.control.distribution_types import DistributionSettings
from coopctl.errors import DimensionError
from coopctl.model import linalg
from coopctl.model.compiled_tick import compiled_distribution
from coopctl.model.spatial import Array
from coopctl.model.state import ClosedChainTerms, SystemState
from coopctl.model.system import CooperativeSystem

_INF = 1e20

#: Constraint rows ``lower <= C x <= upper`` of one piece of the QP: ``C`` (r, a) and
#: the bounds (r,).
Rows = tuple[Array, Array, Array]


@dataclass(frozen=True)
class DistributionProblem:
    """The QP of one tick, with what is needed to read its solution.

    ``min 1/2 x^T P x + q^T x  s.t.  E x = b,  lower <= C x <= upper`` with x = tau (a,);
    the first a rows of C are the identity (torque limits), the next c the grasp
    wrenches.
    """

    P: Array
    q: Array
    E: Array
    b: Array
    C: Array
    lower: Array
    upper: Array
    Y_tau: Array
    y0: Array
    y_demand: Array
    f0: Array
    #: True when the builder checked every value finite already (the core's problem,
    #: one array): :func:`non_finite_parts` then returns [] at once.
    finite: bool = field(default=False, repr=False, compare=False)

    def to_qpsolvers(self) -> qpsolvers.Problem:
        """Return the problem as a ``qpsolvers.Problem`` (inequalities split in two)."""
        finite_u, finite_l = self.upper < _INF / 2, self.lower > -_INF / 2
        g = np.vstack([self.C[finite_u], -self.C[finite_l]])
        h = np.concatenate([self.upper[finite_u], -self.lower[finite_l]])
        return qpsolvers.Problem(self.P, self.q, g if h.size else None,
                                 h if h.size else None, self.E, self.b)


def non_finite_parts(prob: DistributionProblem) -> list[str]:
    """Return the names of the arrays of a problem holding NaN or infinite values.

    A bound may be infinite (an absent one).  Returns [] when every value is finite.
    """
    if prob.finite or all(linalg.all_finite(np.ravel(getattr(prob, name)))
                          for name in _PARTS):
        return []   # the common case: one exact sum per array (bounds are +-1e20 at most)
    bad = [name for name in ("P", "q", "E", "b", "C")
           if not np.all(np.isfinite(getattr(prob, name)))]
    bad += [name for name in ("lower", "upper") if np.any(np.isnan(getattr(prob, name)))]
    return bad


_PARTS = ("P", "q", "E", "b", "C", "lower", "upper")


def _bounds(v: float | Array | None, size: int, sign: float) -> Array:
    if v is None:
        return np.full(size, sign * _INF)
    return np.broadcast_to(np.asarray(v, dtype=float), (size,))


def build_distribution(system: CooperativeSystem, state: SystemState, acceleration: Array,
                       internal_demand: Array, settings: DistributionSettings,
                       tau_prev: Array | None = None,
                       terms: ClosedChainTerms | None = None) -> DistributionProblem:
    """Build the distribution QP at ``state``.

    The QP is for a commanded object acceleration (d,) and an internal-wrench demand
    (k,) in the system's named basis.
    """
    a, c = system.n_actuated, system.n_components
    acc = np.asarray(acceleration, dtype=float)
    if acc.shape != (system.dim,):  # no broadcasting of a wrong length
        raise DimensionError("acceleration", (system.dim,), acc.shape)
    prev = np.zeros(a) if tau_prev is None else np.asarray(tau_prev, dtype=float)
    if terms is None and settings.friction is None and system.uses_compiled:
        system.check_state(state)   # as the Python build's terms check it
        fast = _compiled(system, state, acc, internal_demand, prev, settings)
        if fast is not None:
            return fast
    tm = system.terms(state) if terms is None else terms
    f_motion = tm.M_sys @ acc + tm.b_sys
    y_map = system.internal_projector(state, tm)
    f0 = -(tm.A_x @ (tm.W_L.T @ acc + tm.h_L) + tm.c_x)
    y_tau, y0 = y_map @ tm.Ja_invT, y_map @ f0
    y_star = np.asarray(internal_demand, dtype=float)
    if y_star.shape != (y_map.shape[0],):
        raise DimensionError("internal_demand", (y_map.shape[0],), y_star.shape)
    p_mat, q_vec = _cost(y_tau, y0 - y_star, prev, settings)
    pieces = [_torque_rows(a, prev, settings), _wrench_rows(tm, f0, c, settings),
              _friction_cone_rows(system, state, tm, f0, settings)]
    c_mat = np.vstack([rows for rows, _, _ in pieces])
    lower = np.maximum(np.concatenate([lo for _, lo, _ in pieces]), -_INF)
    upper = np.minimum(np.concatenate([hi for _, _, hi in pieces]), _INF)
    return DistributionProblem(p_mat, q_vec, tm.W_s, f_motion, c_mat, lower, upper, y_tau,
                               y0, y_star, f0)


def _compiled(system: CooperativeSystem, state: SystemState, acc: Array, demand: Array,
              prev: Array, s: DistributionSettings) -> DistributionProblem | None:
    """Return the problem of :func:`build_distribution` by the core (one call), or None.

    Without friction cones, for the systems the core's projector covers
    (:func:`coopctl.model.compiled_tick.compiled_distribution`).
    """
    y_star = np.asarray(demand, dtype=float)
    if y_star.shape != (system.n_components - system.dim,) or prev.shape != (
            system.n_actuated,):
        return None   # the Python build reports it, after the terms as it does
    out = compiled_distribution(system, state, acc, y_star, prev,
                                packed_limits(s, system.n_actuated, system.n_components))
    if out is None:
        return None
    (p_mat, q_vec, e_mat, b_vec, c_mat, lower, upper, y_tau, y0, f0), finite = out
    return DistributionProblem(p_mat, q_vec, e_mat, b_vec, c_mat, lower, upper, y_tau, y0,
                               y_star, f0, finite)


#: :func:`packed_limits`' cache, per settings object and sizes (the object kept, so that its
#: id is not reused while it is here).
_LIMITS: dict[tuple[int, int, int], tuple[DistributionSettings, Array]] = {}


def packed_limits(s: DistributionSettings, a: int, c: int) -> Array:
    """Return the weights and bounds as the core takes them, in one array.

    ``(w_internal, w_effort, w_rate)``, the torque box (a,) twice, the wrench bounds
    (c,) twice (as :func:`_torque_rows` and :func:`_wrench_rows` read the settings,
    +-1e20 absent) and, with a rate limit, its step over one period (a,) [N m].
    Computed once per settings object (settings are immutable).
    """
    key = (id(s), a, c)
    hit = _LIMITS.get(key)
    if hit is not None and hit[0] is s:
        return hit[1]
    parts = [np.array([s.w_internal, s.w_effort, s.w_rate]), _bounds(s.tau_min, a, -1.0),
             _bounds(s.tau_max, a, 1.0), _bounds(s.wrench_min, c, -1.0),
             _bounds(s.wrench_max, c, 1.0)]
    if s.rate_limit is not None:
        parts.append(np.broadcast_to(np.asarray(s.rate_limit, dtype=float) * s.period, (a,)))
    packed = np.concatenate(parts)
    if len(_LIMITS) > 64:   # a tuning study makes many settings: keep the cache small
        _LIMITS.clear()
    _LIMITS[key] = (s, packed)
    return packed


def _cost(y_tau: Array, y_offset: Array, prev: Array, s: DistributionSettings
          ) -> tuple[Array, Array]:
    """Return the cost's ``P`` (a, a) (symmetric) and ``q`` (a,).

    ``w_int |Y_t tau + y_offset|^2 + w_eff |tau|^2 + w_rate |tau - prev|^2`` up to a
    constant, as ``1/2 tau^T P tau + q^T tau``.

    Parameters
    ----------
    y_tau
        The internal wrench per unit torque ``Y_t`` (k, a) [N/(N m), N m/(N m)].
    y_offset
        ``y_0 - y*``: the internal wrench at zero torque minus the demanded one (k,)
        [N, N m].
    prev
        The previous torque (a,) [N m].
    s
        The weights ``w_internal``, ``w_effort``, ``w_rate``.
    """
    a = prev.size
    p_mat = 2.0 * (s.w_internal * y_tau.T @ y_tau + (s.w_effort + s.w_rate) * np.eye(a))
    q_vec = 2.0 * (s.w_internal * y_tau.T @ y_offset - s.w_rate * prev)
    return 0.5 * (p_mat + p_mat.T), q_vec


def _torque_rows(a: int, prev: Array, s: DistributionSettings) -> Rows:
    """Return the torque limits (identity rows, a) and their bounds [N m].

    The box ``tau_min``, ``tau_max`` intersected with the rate limit over one period
    around the previous torque ``prev`` (a,) [N m].
    """
    tau_lo, tau_hi = _bounds(s.tau_min, a, -1.0), _bounds(s.tau_max, a, 1.0)
    if s.rate_limit is not None:
        step = np.asarray(s.rate_limit, dtype=float) * s.period
        tau_lo, tau_hi = np.maximum(tau_lo, prev - step), np.minimum(tau_hi, prev + step)
        # A previous torque outside the box cannot be left faster than the rate allows.
        tau_lo = np.minimum(tau_lo, tau_hi)
    return np.eye(a), tau_lo, tau_hi


def _wrench_rows(tm: ClosedChainTerms, f0: Array, c: int, s: DistributionSettings) -> Rows:
    """Return the grasp-wrench bounds: rows ``J_a^-T`` (c, a), bounds minus ``f0``.

    ``f0`` (c,) [N, N m] is the grasp wrench at zero torque (world axes, about the grasp
    points).
    """
    return (tm.Ja_invT, _bounds(s.wrench_min, c, -1.0) - f0,
            _bounds(s.wrench_max, c, 1.0) - f0)


def _friction_cone_rows(system: CooperativeSystem, state: SystemState, tm: ClosedChainTerms,
                        f0: Array, s: DistributionSettings) -> Rows:
    """Return the linearised friction cones (:func:`friction_rows`) on the torques.

    No rows without ``s.friction``; ``f0`` (c,) as in :func:`_wrench_rows`.
    """
    a = tm.Ja_invT.shape[1]
    if s.friction is None:
        return np.zeros((0, a)), np.zeros(0), np.zeros(0)
    rows, lo_f, hi_f = friction_rows(system, state, s.friction, s.min_normal)
    if not rows.shape[0]:
        return np.zeros((0, a)), np.zeros(0), np.zeros(0)
    return rows @ tm.Ja_invT, lo_f - rows @ f0, hi_f - rows @ f0


def friction_rows(system: CooperativeSystem, state: SystemState, mu: float,
                  min_normal: float) -> Rows:
    """Linearised friction cones on the grasp wrench stack (c,): rows R, bounds lo, hi.

    Normal n: the grasp frame's x axis in world axes (into the object).  Planar
    grasps: ``n.f >= min_normal`` and ``|t.f| <= mu n.f`` (t = z x n); point grasps:
    the 4-facet pyramid on two tangents.  Moments are not limited.

    Parameters
    ----------
    system, state
        The system and the state whose grasp frames orient the cones.
    mu
        The Coulomb coefficient [-].
    min_normal
        The least normal force [N].

    Returns
    -------
    tuple
        ``R`` (r, c) and the bounds ``lo``, ``hi`` (r,) on ``R f``.
    """
    c = system.n_components
    rows, lo, hi = [], [], []
    off = 0
    for k, g in enumerate(system.grasps):
        ck = g.n_components
        if g.kind in ("planar", "point") or (system.dim == 3 and ck >= 2):
            rot = system.obj_grasp_rotation(state.rotation, state.q_e, g)
            n = rot[:, 0]
            tangents = [rot[:, 1]] if system.dim == 3 else [rot[:, 1], rot[:, 2]]
            sel = system.selections[k]
            # (3, c_k): world force of each component
            force_rows = system.twist_selection[:, :3].T @ sel
            fn = n @ force_rows
            row = np.zeros(c)
            row[off:off + ck] = fn
            rows.append(row)
            lo.append(min_normal)
            hi.append(_INF)
            for t in tangents:
                ft = t @ force_rows
                for sign in (1.0, -1.0):
                    row = np.zeros(c)
                    row[off:off + ck] = sign * ft - mu * fn
                    rows.append(row)
                    lo.append(-_INF)
                    hi.append(0.0)
        off += ck
    if not rows:
        return np.zeros((0, c)), np.zeros(0), np.zeros(0)
    return np.array(rows), np.array(lo), np.array(hi)
