"""QP torque distribution between the object's motion and its internal wrenches.

At a state of a redundantly held rigid object (a > d) the torques ``tau`` (a,)
must give the object the commanded acceleration (``W_s tau = M_sys a* + b_sys``,
a hard equality) and, with what is left, track a demanded internal wrench in
the named basis of :mod:`coopctl.internal`, under torque limits and bounds on
every grasp-wrench component:

    min_tau  w_int |Y_t tau + y_0 - y*|^2 + w_eff |tau|^2 + w_rate |tau - tau_prev|^2
    s.t.     W_s tau = F_motion,  tau_min <= tau <= tau_max,
             f_min <= J_a^-T tau + f_0 <= f_max,

where ``y = Y_t tau + y_0`` is the internal wrench the torques produce and
``f = J_a^-T tau + f_0`` the grasp wrenches (arm on object, world axes, about the
grasp points).  The problem is built as plain arrays (:func:`build_distribution`,
exportable as a ``qpsolvers.Problem``) and solved by a :class:`TorqueDistributor`
that keeps one solver object, updated and warm-started every tick: OSQP
(``"osqp"``) or ProxSuite's dense ProxQP (``"proxqp"``); any other solver
qpsolvers knows runs one-shot through ``qpsolvers.solve_problem``.  When the
motion cannot be met within the limits, the motion equality becomes a heavily
weighted term (``status="relaxed"``); if that fails too, the last safe torque
is returned (``status="fallback"``).  Never NaN.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import qpsolvers
import scipy.sparse as sp
from numpy.typing import NDArray

from ._spatial import Array
from .errors import ConfigError
from .system import ClosedChainTerms, CooperativeSystem, SystemState

_INF = 1e20


@dataclass(frozen=True)
class DistributionSettings:
    """Weights [-], limits [N m, N or N m] and the solver of the distribution QP.

    Attributes
    ----------
    w_internal, w_effort, w_rate
        Weights of internal-wrench tracking, torque effort and torque change.
    w_motion_slack
        Weight of the motion error when the equality has to be relaxed.
    tau_min, tau_max
        Torque limits, shape (a,) (None: unbounded).
    wrench_min, wrench_max
        Bounds on each grasp-wrench component, shape (c,) (None: unbounded).
    solver
        ``"proxqp"`` or ``"osqp"`` (persistent, warm-started), or another
        qpsolvers name (one-shot).
    tolerance
        Absolute and relative tolerance given to the solver.
    rate_limit
        Torque-rate limits [N m/s], shape (a,), applied over ``period`` [s]
        around the previous torque (intersected with the torque limits).
    friction
        Coulomb coefficient of grasps held by friction (planar and point grasps):
        a linearised cone around the grasp frame's x axis (the normal, pointing
        into the object), ``|f_t| <= friction f_n``, and ``f_n >= min_normal`` [N].
    """

    w_internal: float = 1.0
    w_effort: float = 1e-6
    w_rate: float = 0.0
    w_motion_slack: float = 1e6
    tau_min: Array | None = None
    tau_max: Array | None = None
    wrench_min: Array | None = None
    wrench_max: Array | None = None
    solver: str = "proxqp"
    tolerance: float = 1e-9
    rate_limit: Array | None = None
    period: float = 1e-3
    friction: float | None = None
    min_normal: float = 0.0

    def __post_init__(self) -> None:
        if self.rate_limit is not None and np.any(np.asarray(self.rate_limit) <= 0):
            raise ConfigError("distribution.rate_limit", "torque-rate limits must be > 0 N m/s")
        if not self.period > 0:
            raise ConfigError("distribution.period", f"must be positive, got {self.period}")
        if self.friction is not None and not self.friction > 0:
            raise ConfigError("distribution.friction", f"must be > 0, got {self.friction}")
        if self.min_normal < 0:
            raise ConfigError("distribution.min_normal", "must be >= 0 N")
        for name in ("w_internal", "w_effort", "w_rate", "w_motion_slack"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ConfigError(f"distribution.{name}",
                                  f"weights must be finite and >= 0, got {value}")
        if self.w_effort + self.w_rate <= 0:
            raise ConfigError("distribution.w_effort",
                              "w_effort + w_rate must be positive so the QP is strictly convex")
        for lo_name, hi_name in (("tau_min", "tau_max"), ("wrench_min", "wrench_max")):
            lo, hi = getattr(self, lo_name), getattr(self, hi_name)
            if lo is not None and hi is not None:
                bad = np.flatnonzero(np.asarray(lo) > np.asarray(hi))
                if bad.size:
                    raise ConfigError(
                        f"distribution.{lo_name}",
                        f"lower limit above upper limit at index {int(bad[0])} "
                        f"({np.asarray(lo)[bad[0]]} > {np.asarray(hi)[bad[0]]}); swap them")
        if self.solver not in ("proxqp", "osqp") and self.solver not in \
                qpsolvers.available_solvers:
            raise ConfigError("distribution.solver",
                              f"unknown or uninstalled solver '{self.solver}'; available: "
                              f"{sorted(set(qpsolvers.available_solvers) | {'proxqp', 'osqp'})}")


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

    def to_qpsolvers(self) -> qpsolvers.Problem:
        """The problem as a ``qpsolvers.Problem`` (inequalities split in two)."""
        finite_u, finite_l = self.upper < _INF / 2, self.lower > -_INF / 2
        g = np.vstack([self.C[finite_u], -self.C[finite_l]])
        h = np.concatenate([self.upper[finite_u], -self.lower[finite_l]])
        return qpsolvers.Problem(self.P, self.q, g if h.size else None,
                                 h if h.size else None, self.E, self.b)


def _bounds(v: Array | None, size: int, sign: float) -> Array:
    if v is None:
        return np.full(size, sign * _INF)
    return np.asarray(v, dtype=float)


def build_distribution(system: CooperativeSystem, state: SystemState, acceleration: Array,
                       internal_demand: Array, settings: DistributionSettings,
                       tau_prev: Array | None = None,
                       terms: ClosedChainTerms | None = None) -> DistributionProblem:
    """The distribution QP at ``state`` for a commanded object acceleration (d,) and an
    internal-wrench demand (k,) in the system's named basis."""
    tm = system.terms(state) if terms is None else terms
    a, c = system.n_actuated, system.n_components
    acc = np.asarray(acceleration, dtype=float)
    f_motion = tm.M_sys @ acc + tm.b_sys
    y_map = system._internal_projector(state, tm)
    f0 = -(tm.A_x @ (tm.W_L.T @ acc + tm.h_L) + tm.c_x)
    y_tau, y0 = y_map @ tm.Ja_invT, y_map @ f0
    y_star = np.asarray(internal_demand, dtype=float)
    prev = np.zeros(a) if tau_prev is None else np.asarray(tau_prev, dtype=float)
    s = settings
    p_mat = 2.0 * (s.w_internal * y_tau.T @ y_tau + (s.w_effort + s.w_rate) * np.eye(a))
    q_vec = 2.0 * (s.w_internal * y_tau.T @ (y0 - y_star) - s.w_rate * prev)
    c_mat = np.vstack([np.eye(a), tm.Ja_invT])
    tau_lo, tau_hi = _bounds(s.tau_min, a, -1.0), _bounds(s.tau_max, a, 1.0)
    if s.rate_limit is not None:
        step = np.asarray(s.rate_limit, dtype=float) * s.period
        tau_lo, tau_hi = np.maximum(tau_lo, prev - step), np.minimum(tau_hi, prev + step)
        # A previous torque outside the box cannot be left faster than the rate allows.
        tau_lo = np.minimum(tau_lo, tau_hi)
    lower = np.concatenate([tau_lo, _bounds(s.wrench_min, c, -1.0) - f0])
    upper = np.concatenate([tau_hi, _bounds(s.wrench_max, c, 1.0) - f0])
    if s.friction is not None:
        rows, lo_f, hi_f = _friction_rows(system, state, s.friction, s.min_normal)
        if rows.shape[0]:
            c_mat = np.vstack([c_mat, rows @ tm.Ja_invT])
            lower = np.concatenate([lower, lo_f - rows @ f0])
            upper = np.concatenate([upper, hi_f - rows @ f0])
    lower = np.maximum(lower, -_INF)
    upper = np.minimum(upper, _INF)
    return DistributionProblem(0.5 * (p_mat + p_mat.T), q_vec, tm.W_s, f_motion, c_mat, lower,
                               upper, y_tau, y0, y_star, f0)


def _friction_rows(system: CooperativeSystem, state: SystemState, mu: float,
                   min_normal: float) -> tuple[Array, Array, Array]:
    """Linearised friction cones on the grasp wrench stack (c,): rows R, bounds lo, hi.

    Normal n: the grasp frame's x axis in world axes (into the object).  Planar
    grasps: ``n.f >= min_normal`` and ``|t.f| <= mu n.f`` (t = z x n); point grasps:
    the 4-facet pyramid on two tangents.  Moments are not limited.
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
            sel = system._selections[k]
            force_rows = system._P[:, :3].T @ sel  # (3, c_k): world force of each component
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


@dataclass(frozen=True)
class DistributionResult:
    """The torques of one tick and what they achieve.

    Attributes
    ----------
    tau
        Actuated joint torques [N m], shape (a,).
    status
        ``"optimal"``, ``"relaxed"`` (motion equality softened) or ``"fallback"``
        (last safe torque).
    internal_wrench
        Internal wrench the torques produce (k,), against ``demand``.
    demand
        The internal-wrench demand (k,).
    motion_residual
        ``|W_s tau - F_motion|``.
    active_torque_limits, active_wrench_bounds
        Indices of torques / grasp-wrench components at a limit.
    solve_time
        Wall time of the solver call [s].
    """

    tau: Array
    status: str
    internal_wrench: Array
    demand: Array
    motion_residual: float
    active_torque_limits: tuple[int, ...]
    active_wrench_bounds: tuple[int, ...]
    solve_time: float


@dataclass
class _Backend:
    """One persistent solver object for a fixed problem shape."""

    solver: str
    n: int
    n_eq: int
    n_in: int
    tolerance: float
    setup_calls: int = 0
    _obj: object = None
    _p_idx: tuple[NDArray[np.intp], NDArray[np.intp]] = field(
        default_factory=lambda: (np.zeros(0, np.intp), np.zeros(0, np.intp)))

    def solve(self, p: Array, q: Array, e: Array, b: Array, c: Array, lo: Array,
              hi: Array) -> Array | None:
        if self.solver == "proxqp":
            return self._proxqp(p, q, e, b, c, lo, hi)
        return self._osqp(p, q, e, b, c, lo, hi)

    def _proxqp(self, p: Array, q: Array, e: Array, b: Array, c: Array, lo: Array,
                hi: Array) -> Array | None:
        import proxsuite

        eq = e if self.n_eq else None
        beq = b if self.n_eq else None
        if self._obj is None:
            qp = proxsuite.proxqp.dense.QP(self.n, self.n_eq, self.n_in)
            qp.settings.eps_abs = self.tolerance
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = 10000
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
            qp.init(p, q, eq, beq, c, lo, hi)
            self._obj = qp
            self.setup_calls += 1
        else:
            self._obj.update(p, q, eq, beq, c, lo, hi)  # type: ignore[attr-defined]
        qp = self._obj
        qp.solve()  # type: ignore[attr-defined]
        solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        if qp.results.info.status != solved:  # type: ignore[attr-defined]
            # A warm start from a far previous solution can report a false
            # infeasibility: retry once from the equality-constrained guess.
            guess = proxsuite.proxqp.InitialGuess
            qp.settings.initial_guess = guess.EQUALITY_CONSTRAINED_INITIAL_GUESS  # type: ignore[attr-defined]
            qp.solve()  # type: ignore[attr-defined]
            qp.settings.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT  # type: ignore[attr-defined]
            if qp.results.info.status != solved:  # type: ignore[attr-defined]
                return None
        return np.array(qp.results.x)  # type: ignore[attr-defined]

    def _osqp(self, p: Array, q: Array, e: Array, b: Array, c: Array, lo: Array,
              hi: Array) -> Array | None:
        import osqp

        a_mat = np.vstack([e, c]) if self.n_eq else c
        lower = np.concatenate([b, lo]) if self.n_eq else lo
        upper = np.concatenate([b, hi]) if self.n_eq else hi
        rows_p, cols_p = self._p_idx
        if self._obj is None:
            n, m = self.n, a_mat.shape[0]
            cols_p, rows_p = np.nonzero(np.triu(np.ones((n, n))).T)  # column-major, upper
            self._p_idx = (rows_p, cols_p)
            p_csc = sp.csc_matrix((p[rows_p, cols_p], rows_p,
                                   np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])),
                                  shape=(n, n))
            a_csc = sp.csc_matrix((a_mat.T.ravel(), np.tile(np.arange(m), n),
                                   np.arange(0, (n + 1) * m, m)), shape=(m, n))
            solver = osqp.OSQP()
            solver.setup(P=p_csc, q=q, A=a_csc, l=lower, u=upper, verbose=False,
                         eps_abs=self.tolerance, eps_rel=self.tolerance, polishing=True,
                         max_iter=20000, warm_starting=True)
            self._obj = solver
            self.setup_calls += 1
        else:
            self._obj.update(q=q, l=lower, u=upper,  # type: ignore[attr-defined]
                             Px=p[rows_p, cols_p], Ax=a_mat.T.ravel())
        res = self._obj.solve(raise_error=False)  # type: ignore[attr-defined]
        if res.info.status_val not in (1, 2) or res.x is None:  # solved / solved inaccurate
            return None
        return np.array(res.x)


class TorqueDistributor:
    """Solves the distribution QP tick after tick with one warm-started solver object.

    Parameters
    ----------
    system
        The controller's model (a redundantly held rigid object).
    settings
        Weights, limits and solver.
    """

    def __init__(self, system: CooperativeSystem, settings: DistributionSettings) -> None:
        if system.object_class != "rigid" or system.n_elastic:
            raise ConfigError("distribution", "the torque distribution QP needs a redundantly "
                              f"held rigid object; this one is '{system.object_class}'")
        a, c = system.n_actuated, system.n_components
        for name, size in (("tau_min", a), ("tau_max", a), ("wrench_min", c),
                           ("wrench_max", c)):
            v = getattr(settings, name)
            if v is not None and np.asarray(v).shape != (size,):
                raise ConfigError(f"distribution.{name}",
                                  f"shape {np.asarray(v).shape}, expected ({size},)")
        self.system = system
        self.settings = settings
        self.last_safe = np.zeros(a)
        persistent = settings.solver in ("proxqp", "osqp")
        tol = settings.tolerance
        n_in = a + c + (0 if settings.friction is None else
                        _friction_rows(system, system.nominal_state, 1.0, 0.0)[0].shape[0])
        self._main = _Backend(settings.solver, a, system.dim, n_in, tol) if persistent else None
        self._relaxed = _Backend(settings.solver, a, 0, n_in, tol) if persistent else None
        self.counts = {"optimal": 0, "relaxed": 0, "fallback": 0}

    @property
    def setup_calls(self) -> int:
        """How many times a solver object was set up (once per problem shape)."""
        return sum(b.setup_calls for b in (self._main, self._relaxed) if b is not None)

    def _one_shot(self, p: Array, q: Array, e: Array | None, b: Array | None, c: Array,
                  lo: Array, hi: Array) -> Array | None:
        fin_u, fin_l = hi < _INF / 2, lo > -_INF / 2
        g = np.vstack([c[fin_u], -c[fin_l]])
        h = np.concatenate([hi[fin_u], -lo[fin_l]])
        x = qpsolvers.solve_qp(p, q, g, h, e, b, solver=self.settings.solver)
        return None if x is None else np.asarray(x)

    def solve(self, state: SystemState, acceleration: Array, internal_demand: Array,
              terms: ClosedChainTerms | None = None) -> DistributionResult:
        """Torques for one tick (see the module docstring)."""
        s = self.settings
        prob = build_distribution(self.system, state, acceleration, internal_demand, s,
                                  self.last_safe, terms)
        t0 = time.perf_counter()
        status = "optimal"
        if self._main is not None:
            x = self._main.solve(prob.P, prob.q, prob.E, prob.b, prob.C, prob.lower, prob.upper)
        else:
            x = self._one_shot(prob.P, prob.q, prob.E, prob.b, prob.C, prob.lower, prob.upper)
        if x is None or not np.all(np.isfinite(x)):
            status = "relaxed"
            p2 = prob.P + 2.0 * s.w_motion_slack * prob.E.T @ prob.E
            q2 = prob.q - 2.0 * s.w_motion_slack * prob.E.T @ prob.b
            e0, b0 = np.zeros((0, prob.P.shape[0])), np.zeros(0)
            if self._relaxed is not None:
                x = self._relaxed.solve(p2, q2, e0, b0, prob.C, prob.lower, prob.upper)
            else:
                x = self._one_shot(p2, q2, None, None, prob.C, prob.lower, prob.upper)
        if x is None or not np.all(np.isfinite(x)):
            status = "fallback"
            x = self.last_safe.copy()
        solve_time = time.perf_counter() - t0
        self.last_safe = x.copy()
        self.counts[status] += 1
        tol = 1e-6 * (1.0 + np.abs(x))
        at_tau = np.flatnonzero((np.abs(x - prob.lower[: x.size]) <= tol)
                                | (np.abs(x - prob.upper[: x.size]) <= tol))
        n_w = self.system.n_components
        f_rel = prob.C[x.size:x.size + n_w] @ x
        ftol = 1e-6 * (1.0 + np.abs(f_rel))
        lo_w, hi_w = prob.lower[x.size:x.size + n_w], prob.upper[x.size:x.size + n_w]
        at_f = np.flatnonzero((np.abs(f_rel - lo_w) <= ftol) | (np.abs(f_rel - hi_w) <= ftol))
        return DistributionResult(
            tau=x, status=status, internal_wrench=prob.Y_tau @ x + prob.y0,
            demand=prob.y_demand, motion_residual=float(np.linalg.norm(prob.E @ x - prob.b)),
            active_torque_limits=tuple(int(i) for i in at_tau),
            active_wrench_bounds=tuple(int(i) for i in at_f), solve_time=solve_time)
