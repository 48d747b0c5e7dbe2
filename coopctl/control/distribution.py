"""QP torque distribution between the object's motion and its internal wrenches.

At a state of a redundantly held rigid object (a > d) the torques ``tau`` (a,)
must give the object the commanded acceleration (``W_s tau = M_sys a* + b_sys``,
a hard equality) and, with what is left, track a demanded internal wrench in
the named basis of :mod:`coopctl.model.internal`, under torque limits and bounds on
every grasp-wrench component:

    min_tau  w_int |Y_t tau + y_0 - y*|^2 + w_eff |tau|^2 + w_rate |tau - tau_prev|^2
    s.t.     W_s tau = F_motion,  tau_min <= tau <= tau_max,
             f_min <= J_a^-T tau + f_0 <= f_max,

where ``y = Y_t tau + y_0`` is the internal wrench the torques produce and
``f = J_a^-T tau + f_0`` the grasp wrenches (arm on object, world axes, about the
grasp points).  The problem is built as plain arrays (:func:`build_distribution`,
exportable as a ``qpsolvers.Problem`` for any other solver qpsolvers knows) and
solved by a :class:`TorqueDistributor` that keeps one solver object, updated and
warm-started every tick: OSQP (``"osqp"``) or ProxSuite's dense ProxQP
(``"proxqp"``), the two backends whose solves coopctl can stop within a control
period (run in short chunks of iterations, the time cap checked between them).  When the
motion cannot be met within the limits, the motion equality becomes a heavily
weighted term (``status="relaxed"``); if that fails too, the last safe torque
is returned (``status="fallback"``).  Never NaN.

Every value of a problem is checked finite before it reaches a solver: a NaN or an
infinity (other than an absent bound) is the failure ``"non_finite"``, and no solver
is called.  Every solve is capped at ``max_iter`` iterations, and a tick's solves
together at ``time_limit`` seconds of the thread's CPU time (default: one control
period; :class:`DistributionSettings`): hitting a cap is the failure
``"iteration_limit"`` or ``"time_limit"``.  Failures go down the same chain
(relaxed, then fallback); :attr:`DistributionResult.failure` names them and
:attr:`TorqueDistributor.failure_counts` counts them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp
from numpy.typing import NDArray

from coopctl.control.tick import TickResult, TickStatus
from coopctl.errors import ConfigError, DimensionError
from coopctl.model.spatial import Array
from coopctl.model.system import ClosedChainTerms, CooperativeSystem, SystemState

_INF = 1e20

#: Failure names of :attr:`DistributionResult.failure` (joined with ``+`` when the
#: relaxed attempt failed too).
FAILURES = ("non_finite", "iteration_limit", "time_limit", "infeasible", "solver_error")

#: ProxQP outer iterations per call between two checks of the time cap, and its
#: inner iterations per outer one; OSQP's ADMM iterations per call.  A ProxQP call
#: restarts its proximal parameters, so shorter chunks stop it converging (the
#: friction-cone test problem: not solved in 1000 outer iterations in chunks of 1 or
#: 2, solved in 0.5 ms in chunks of 5).
_PROXQP_CHUNK, _PROXQP_INNER, _OSQP_CHUNK = 10, 200, 100

#: The solvers a :class:`TorqueDistributor` runs (persistent, warm-started, capped).
SOLVERS = ("proxqp", "osqp")


def _check_ordered(lo_name: str, lo: float | Array | None, hi_name: str,
                   hi: float | Array | None) -> None:
    """Raise a ConfigError naming ``lo_name`` for limits that do not pair up.

    That is, shapes that do not broadcast, or a lower limit above its upper one.
    """
    if lo is None or hi is None:
        return
    lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    try:
        lo_b, hi_b = (np.ravel(v) for v in np.broadcast_arrays(lo_a, hi_a))
    except ValueError:
        raise ConfigError(f"distribution.{lo_name}",
                          f"shape {lo_a.shape} does not match {hi_name}'s "
                          f"{hi_a.shape}") from None
    bad = np.flatnonzero(lo_b > hi_b)
    if bad.size:
        raise ConfigError(
            f"distribution.{lo_name}",
            f"lower limit above upper limit at index {int(bad[0])} "
            f"({lo_b[bad[0]]} > {hi_b[bad[0]]}); swap them")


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
        Torque limits, shape (a,), or one number for every actuated joint (as the
        config's ``tau_limit``; ``tau_min=-200.0, tau_max=200.0``); None: unbounded.
    wrench_min, wrench_max
        Bounds on each grasp-wrench component, shape (c,) or one number for every
        component (None: unbounded).
    solver
        ``"proxqp"`` or ``"osqp"`` (:data:`SOLVERS`: persistent, warm-started, and
        stopped at the caps).  Another qpsolvers backend cannot be stopped inside
        a solve, so it cannot hold a control period: it solves a tick's problem
        offline through :meth:`DistributionProblem.to_qpsolvers`.
    tolerance
        Absolute and relative tolerance given to the solver.
    rate_limit
        Torque-rate limits [N m/s], shape (a,) or one number for every joint,
        applied over ``period`` [s] around the previous torque (intersected with the
        torque limits).
    friction
        Coulomb coefficient of grasps held by friction (planar and point grasps):
        a linearised cone around the grasp frame's x axis (the normal, pointing
        into the object), ``|f_t| <= friction f_n``, and ``f_n >= min_normal`` [N].
    max_iter
        Iteration cap of one solve: OSQP's ``max_iter`` (ADMM iterations), ProxQP's
        outer iterations (``max_iter``; inner ones at most 200 each).
    time_limit
        Time cap of one tick's solves [s] (the motion-constrained attempt and, if it
        fails, the relaxed one share it); None: one control period ``period``
        (:attr:`solve_time_limit`).  It is the thread's CPU time: the load of other
        processes does not count (on a real-time controller the two are the same),
        but a slower CPU can reach it where a faster one does not, and then the
        tick's result differs.  ProxQP runs in chunks of 10 outer iterations, OSQP in
        calls sized to what fits before the cap (all the iterations when they fit,
        else at least 100), each warm-started from the one before, and both stop at
        the first check past the cap: a tick overshoots it by at most one chunk
        (:attr:`TorqueDistributor.chunk_cost`; at kp = 1e9 on paper_rigid, the worst
        case found, up to 0.25 ms for OSQP and 10 ms for ProxQP, whose call cannot
        be stopped inside).  The first solve of each solver object also sets it up,
        and that one-time set-up does not count.  A cap hit is a failure of
        that attempt (and the relaxed attempt, with no time left, fails at once).
    """

    w_internal: float = 1.0
    w_effort: float = 1e-6
    w_rate: float = 0.0
    w_motion_slack: float = 1e6
    tau_min: float | Array | None = None
    tau_max: float | Array | None = None
    wrench_min: float | Array | None = None
    wrench_max: float | Array | None = None
    solver: str = "proxqp"
    tolerance: float = 1e-9
    rate_limit: float | Array | None = None
    period: float = 1e-3
    friction: float | None = None
    min_normal: float = 0.0
    max_iter: int = 1000
    time_limit: float | None = None

    def __post_init__(self) -> None:
        """Check the settings: limits, period, tolerance, caps, weights and solver."""
        self._check_limits()
        self._check_scalars()
        for lo_name, hi_name in (("tau_min", "tau_max"), ("wrench_min", "wrench_max")):
            _check_ordered(lo_name, getattr(self, lo_name), hi_name, getattr(self, hi_name))
        if self.solver not in SOLVERS:
            raise ConfigError(
                "distribution.solver",
                f"'{self.solver}' cannot run in the loop: use one of {list(SOLVERS)}, the "
                "backends whose solves coopctl stops at the caps within a control period "
                "(any qpsolvers backend can solve a tick's problem offline through "
                "DistributionProblem.to_qpsolvers())")

    def _check_limits(self) -> None:
        for name in ("tau_min", "tau_max", "wrench_min", "wrench_max", "rate_limit"):
            value = getattr(self, name)
            if value is not None and np.any(np.isnan(np.asarray(value, dtype=float))):
                raise ConfigError(f"distribution.{name}",
                                  f"NaN in {value!r}: give a number (None: no limit)")
        if self.rate_limit is not None and np.any(np.asarray(self.rate_limit) <= 0):
            raise ConfigError("distribution.rate_limit", "torque-rate limits must be > 0 N m/s")

    def _check_scalars(self) -> None:
        if not (np.isfinite(self.period) and self.period > 0):
            raise ConfigError("distribution.period", f"must be positive, got {self.period}")
        if not (np.isfinite(self.tolerance) and self.tolerance > 0):
            raise ConfigError("distribution.tolerance",
                              f"must be finite and > 0, got {self.tolerance}")
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int | np.integer) \
                or self.max_iter < 1:
            raise ConfigError("distribution.max_iter",
                              f"must be a whole number >= 1, got {self.max_iter!r}")
        if self.time_limit is not None and not (np.isfinite(self.time_limit)
                                                and self.time_limit > 0):
            raise ConfigError("distribution.time_limit",
                              f"must be finite and > 0 s (None: one control period), got "
                              f"{self.time_limit}")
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

    @property
    def solve_time_limit(self) -> float:
        """The CPU-time cap of one tick's solves [s].

        That is ``time_limit``, or one control period.
        """
        return float(self.time_limit) if self.time_limit is not None else float(self.period)

    def for_system(self, system: CooperativeSystem) -> DistributionSettings:
        """Return these settings with every limit an array of ``system``'s size.

        A number holds for every actuated joint (``tau_min``, ``tau_max``, ``rate_limit``,
        shape (a,)) or every grasp-wrench component (``wrench_min``, ``wrench_max``, (c,)).

        Raises
        ------
        ConfigError
            For a limit of another shape, naming it and the expected shape.
        """
        a, c = system.n_actuated, system.n_components
        out: dict[str, Any] = {}
        for name, size in (("tau_min", a), ("tau_max", a), ("rate_limit", a),
                           ("wrench_min", c), ("wrench_max", c)):
            v = getattr(self, name)
            if v is None:
                continue
            arr = np.asarray(v, dtype=float)
            if arr.ndim == 0:
                arr = np.full(size, float(arr))
            if arr.shape != (size,):
                raise ConfigError(f"distribution.{name}",
                                  f"shape {arr.shape}, expected ({size},) or one number")
            out[name] = arr
        return replace(self, **out)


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
        """Return the problem as a ``qpsolvers.Problem`` (inequalities split in two)."""
        finite_u, finite_l = self.upper < _INF / 2, self.lower > -_INF / 2
        g = np.vstack([self.C[finite_u], -self.C[finite_l]])
        h = np.concatenate([self.upper[finite_u], -self.lower[finite_l]])
        return qpsolvers.Problem(self.P, self.q, g if h.size else None,
                                 h if h.size else None, self.E, self.b)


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
    tm = system.terms(state) if terms is None else terms
    a, c = system.n_actuated, system.n_components
    acc = np.asarray(acceleration, dtype=float)
    if acc.shape != (system.dim,):  # no broadcasting of a wrong length
        raise DimensionError("acceleration", (system.dim,), acc.shape)
    f_motion = tm.M_sys @ acc + tm.b_sys
    y_map = system.internal_projector(state, tm)
    f0 = -(tm.A_x @ (tm.W_L.T @ acc + tm.h_L) + tm.c_x)
    y_tau, y0 = y_map @ tm.Ja_invT, y_map @ f0
    y_star = np.asarray(internal_demand, dtype=float)
    if y_star.shape != (y_map.shape[0],):
        raise DimensionError("internal_demand", (y_map.shape[0],), y_star.shape)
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


@dataclass(frozen=True)
class DistributionResult(TickResult):
    """The torques of one tick and what they achieve.

    A :class:`TickResult` with the motion equality's residual.  ``status`` is
    ``optimal``, ``relaxed`` (motion equality softened) or ``fallback`` (last safe
    torque); ``failure`` names why the solve was not ``optimal``: '' when
    it was, else a name of :data:`FAILURES` per failed attempt, joined by ``+``
    (``"infeasible"`` for a relaxed tick, ``"infeasible+time_limit"`` for a fallback
    whose relaxed attempt hit the time cap, ``"non_finite"`` when no solver was
    called); ``detail`` is a sentence on it (for ``non_finite``, which arrays);
    ``solve_cpu_time`` is the thread's CPU time in the tick's solves [s], what the
    time cap bounds.

    Attributes
    ----------
    motion_residual
        ``|W_s tau - F_motion|`` [N, N m] (world axes).
    """

    motion_residual: float = 0.0


def non_finite_parts(prob: DistributionProblem) -> list[str]:
    """Return the names of the arrays of a problem holding NaN or infinite values.

    A bound may be infinite (an absent one).  Returns [] when every value is finite.
    """
    bad = [name for name in ("P", "q", "E", "b", "C")
           if not np.all(np.isfinite(getattr(prob, name)))]
    bad += [name for name in ("lower", "upper") if np.any(np.isnan(getattr(prob, name)))]
    return bad


@dataclass
class _Backend:
    """One persistent solver object for a fixed problem shape.

    It runs in chunks of iterations until solved, infeasible, ``max_iter`` iterations or
    the CPU-time ``deadline`` (:func:`time.thread_time`) given to :meth:`solve`.
    """

    solver: str
    n: int
    n_eq: int
    n_in: int
    tolerance: float
    max_iter: int = 1000
    setup_calls: int = 0
    #: The longest chunk so far [s of CPU time]: how far a solve can overshoot the
    #: deadline (a chunk, once started, runs to its end).
    chunk_cost: float = 0.0
    #: The recent largest CPU time of one OSQP iteration [s], which sizes its chunks.
    iter_cost: float = 0.0
    #: The CPU time [s] of the set-up in the last call (0 when it only updated).
    setup_cpu: float = 0.0
    _obj: object = None
    _p_idx: tuple[NDArray[np.intp], NDArray[np.intp]] = field(
        default_factory=lambda: (np.zeros(0, np.intp), np.zeros(0, np.intp)))

    def solve(self, p: Array, q: Array, e: Array, b: Array, c: Array, lo: Array,
              hi: Array, deadline: float) -> tuple[Array | None, str]:
        """Return the solution, or None and the failure's name (:data:`FAILURES`).

        The first call sets the solver object up from these arrays (a one-time
        initialisation, whose CPU time extends ``deadline``); later calls update it.
        """
        if self._obj is None:
            start = time.thread_time()
            self.setup(p, q, e, b, c, lo, hi)
            self.setup_cpu = time.thread_time() - start
            deadline += self.setup_cpu
            fresh = True
        else:
            fresh = False
            if not self._time_for_a_chunk(deadline):
                return None, "time_limit"
        if self.solver == "proxqp":
            return self._proxqp(p, q, e, b, c, lo, hi, deadline, fresh)
        return self._osqp(p, q, e, b, c, lo, hi, deadline, fresh)

    def _time_for_a_chunk(self, deadline: float) -> bool:
        return time.thread_time() < deadline

    def _chunk(self, call: Any) -> Any:
        """``call()``, its CPU time kept in :attr:`chunk_cost` when the longest."""
        start = time.thread_time()
        out = call()
        self.chunk_cost = max(self.chunk_cost, time.thread_time() - start)
        return out

    def _proxqp_run(self, qp: Any, deadline: float) -> tuple[Array | None, str]:
        """Solve in chunks of outer iterations, warm-started from the chunk before."""
        import proxsuite

        out = proxsuite.proxqp.QPSolverOutput
        guess = proxsuite.proxqp.InitialGuess
        first_guess, done = qp.settings.initial_guess, 0
        try:
            while True:
                if not self._time_for_a_chunk(deadline):
                    return None, "time_limit"
                qp.settings.max_iter = min(_PROXQP_CHUNK, self.max_iter - done)
                self._chunk(qp.solve)
                info = qp.results.info
                done += max(1, int(info.iter_ext))
                if info.status == out.PROXQP_SOLVED:
                    return np.array(qp.results.x), ""
                if info.status != out.PROXQP_MAX_ITER_REACHED:
                    return None, "infeasible"
                if done >= self.max_iter:
                    return None, "iteration_limit"
                qp.settings.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT
        finally:
            qp.settings.initial_guess = first_guess

    def setup(self, p: Array, q: Array, e: Array, b: Array, c: Array, lo: Array,
              hi: Array) -> None:
        """Create the solver object for these arrays.

        Its scaling is computed from them, so that the loop's ticks only update it.
        """
        self.setup_calls += 1
        if self.solver == "proxqp":
            import proxsuite

            eq, beq = (e, b) if self.n_eq else (None, None)
            qp = proxsuite.proxqp.dense.QP(self.n, self.n_eq, self.n_in)
            qp.settings.eps_abs = self.tolerance
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = min(_PROXQP_CHUNK, self.max_iter)
            qp.settings.max_iter_in = _PROXQP_INNER
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
            qp.init(p, q, eq, beq, c, lo, hi)
            self._obj = qp
            return
        import osqp

        a_mat, lower, upper = self._osqp_rows(e, b, c, lo, hi)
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
                     max_iter=min(_OSQP_CHUNK, self.max_iter), warm_starting=True)
        self._obj = solver

    def _osqp_rows(self, e: Array, b: Array, c: Array, lo: Array,
                   hi: Array) -> tuple[Array, Array, Array]:
        if not self.n_eq:
            return c, lo, hi
        return np.vstack([e, c]), np.concatenate([b, lo]), np.concatenate([b, hi])

    def _proxqp(self, p: Array, q: Array, e: Array, b: Array, c: Array, lo: Array,
                hi: Array, deadline: float, fresh: bool) -> tuple[Array | None, str]:
        import proxsuite

        eq, beq = (e, b) if self.n_eq else (None, None)
        if not fresh:   # a fresh object holds these arrays already
            self._obj.update(p, q, eq, beq, c, lo, hi)  # type: ignore[attr-defined]
        solver: Any = self._obj
        x, why = self._proxqp_run(solver, deadline)
        if why == "infeasible":
            # A warm start from a far previous solution can report a false
            # infeasibility: retry once from the equality-constrained guess.
            guess = proxsuite.proxqp.InitialGuess
            solver.settings.initial_guess = guess.EQUALITY_CONSTRAINED_INITIAL_GUESS
            try:
                x, why = self._proxqp_run(solver, deadline)
            finally:
                solver.settings.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT
        return x, why

    def _osqp(self, p: Array, q: Array, e: Array, b: Array, c: Array, lo: Array,
              hi: Array, deadline: float, fresh: bool) -> tuple[Array | None, str]:
        if not fresh:   # a fresh object holds these arrays already
            a_mat, lower, upper = self._osqp_rows(e, b, c, lo, hi)
            rows_p, cols_p = self._p_idx
            self._obj.update(q=q, l=lower, u=upper,  # type: ignore[attr-defined]
                             Px=p[rows_p, cols_p], Ax=a_mat.T.ravel())
        solver_obj: Any = self._obj
        done = 0
        while True:
            if not self._time_for_a_chunk(deadline):
                return None, "time_limit"
            chunk = self._osqp_chunk(deadline, self.max_iter - done)
            solver_obj.update_settings(max_iter=chunk)
            start = time.thread_time()
            res = self._chunk(lambda: solver_obj.solve(raise_error=False))
            iters = max(1, int(res.info.iter))
            # The largest recent cost: a slow call raises it at once, and it decays
            # by 10 % a call back to the usual one.
            self.iter_cost = max(0.9 * self.iter_cost, (time.thread_time() - start) / iters)
            status = int(res.info.status_val)
            done += chunk
            last = done >= self.max_iter
            if status == 10:  # OSQP caught a Ctrl-C during the solve
                raise KeyboardInterrupt
            # OSQP 1.x: 1 solved, 2 solved inaccurate, 3/5 primal/dual infeasible, 4/6
            # their inaccurate forms, 7 max_iter reached.  At the end of a chunk that is
            # not the last, 2, 4, 6 and 7 only mean "not converged yet": go on.
            if status == 1 or (status == 2 and last):
                if res.x is not None:
                    return np.array(res.x), ""
                return None, "solver_error"
            if status in (3, 5) or (status in (4, 6) and last):
                return None, "infeasible"
            if status not in (2, 4, 6, 7):
                return None, "solver_error"
            if last:
                return None, "iteration_limit"

    def _osqp_chunk(self, deadline: float, left: int) -> int:
        """Return the ADMM iterations of the next call.

        All that are left when the time to the deadline allows them at the cost per
        iteration seen (so a solve that fits runs in one call, as without a cap),
        else what fits, at least :data:`_OSQP_CHUNK`.
        """
        if self.iter_cost <= 0.0:
            return left
        fits = int((deadline - time.thread_time()) / self.iter_cost)
        return max(1, min(left, max(_OSQP_CHUNK, fits)))


class TorqueDistributor:
    """Solves the distribution QP tick after tick with one warm-started solver object.

    Parameters
    ----------
    system
        The controller's model (a redundantly held rigid object).
    settings
        Weights, limits and solver; a number as a limit holds for every joint or
        component (:meth:`DistributionSettings.for_system`, kept as ``.settings``).
    """

    def __init__(self, system: CooperativeSystem, settings: DistributionSettings) -> None:
        if system.object_class != "rigid" or system.n_elastic:
            raise ConfigError("distribution", "the torque distribution QP needs a redundantly "
                              f"held rigid object; this one is '{system.object_class}'")
        a, c = system.n_actuated, system.n_components
        settings = settings.for_system(system)
        self.system = system
        self.settings = settings
        self.last_safe = np.zeros(a)
        tol = settings.tolerance
        n_in = a + c + (0 if settings.friction is None else
                        _friction_rows(system, system.nominal_state, 1.0, 0.0)[0].shape[0])
        self._main = _Backend(settings.solver, a, system.dim, n_in, tol, settings.max_iter)
        self._relaxed = _Backend(settings.solver, a, 0, n_in, tol, settings.max_iter)
        self.counts = {"optimal": 0, "relaxed": 0, "fallback": 0}
        #: Failed attempts per failure name (:data:`FAILURES`), over every tick.
        self.failure_counts = dict.fromkeys(FAILURES, 0)

    def _relaxed_arrays(self, prob: DistributionProblem) -> tuple[
            Array, Array, Array, Array, Array, Array, Array]:
        """Return the relaxed problem's arrays: the motion equality as a weighted term."""
        w = self.settings.w_motion_slack
        n = prob.P.shape[0]
        return (prob.P + 2.0 * w * prob.E.T @ prob.E, prob.q - 2.0 * w * prob.E.T @ prob.b,
                np.zeros((0, n)), np.zeros(0), prob.C, prob.lower, prob.upper)

    @property
    def chunk_cost(self) -> float:
        """The longest chunk of solver iterations so far [s of CPU time].

        It is how far a tick can go over its time cap (no chunk starts past the cap, and a
        started one runs to its end).
        """
        return max(self._main.chunk_cost, self._relaxed.chunk_cost)

    @property
    def setup_calls(self) -> int:
        """How many times a solver object was set up (once per problem shape)."""
        return self._main.setup_calls + self._relaxed.setup_calls

    def solve(self, state: SystemState, acceleration: Array, internal_demand: Array,
              terms: ClosedChainTerms | None = None) -> DistributionResult:
        """Torques for one tick (see the module docstring)."""
        s = self.settings
        prob = build_distribution(self.system, state, acceleration, internal_demand, s,
                                  self.last_safe, terms)
        t0, cpu0 = time.perf_counter(), time.thread_time()
        deadline = cpu0 + s.solve_time_limit
        self._main.setup_cpu = self._relaxed.setup_cpu = 0.0
        status, failures, detail = "optimal", [], ""
        bad = non_finite_parts(prob)
        x: Array | None = None
        if bad:
            # Never hand NaN to a solver (ProxQP loops forever on it): the relaxed
            # problem is built from the same arrays, so go straight to the fallback.
            status, detail = "fallback", (
                f"the QP's {', '.join(bad)} hold NaN or infinite values (the state, the "
                "commanded acceleration or the internal-wrench demand is not finite)")
            failures.append("non_finite")
        else:
            x, why = self._main.solve(prob.P, prob.q, prob.E, prob.b, prob.C, prob.lower,
                                      prob.upper, deadline)
            deadline += self._main.setup_cpu   # a one-time set-up does not count
            if x is None or not np.all(np.isfinite(x)):
                failures.append(why or "solver_error")
                status = "relaxed"
                p2, q2, e0, b0, c2, lo2, hi2 = self._relaxed_arrays(prob)
                x, why = self._relaxed.solve(p2, q2, e0, b0, c2, lo2, hi2, deadline)
                if x is None or not np.all(np.isfinite(x)):
                    failures.append(why or "solver_error")
                    status = "fallback"
        if status == "fallback" or x is None:
            x = self.last_safe.copy()
        # The one-time set-up of a solver object is not what the cap bounds.
        solve_time = time.perf_counter() - t0
        solve_cpu = time.thread_time() - cpu0 - self._main.setup_cpu - self._relaxed.setup_cpu
        self.last_safe = x.copy()
        self.counts[status] += 1
        for name in failures:
            self.failure_counts[name] += 1
        tol = 1e-6 * (1.0 + np.abs(x))
        at_tau = np.flatnonzero((np.abs(x - prob.lower[: x.size]) <= tol)
                                | (np.abs(x - prob.upper[: x.size]) <= tol))
        n_w = self.system.n_components
        f_rel = prob.C[x.size:x.size + n_w] @ x
        ftol = 1e-6 * (1.0 + np.abs(f_rel))
        lo_w, hi_w = prob.lower[x.size:x.size + n_w], prob.upper[x.size:x.size + n_w]
        at_f = np.flatnonzero((np.abs(f_rel - lo_w) <= ftol) | (np.abs(f_rel - hi_w) <= ftol))
        return DistributionResult(
            tau=x, status=TickStatus(status), internal_wrench=prob.Y_tau @ x + prob.y0,
            demand=prob.y_demand, motion_residual=float(np.linalg.norm(prob.E @ x - prob.b)),
            active_torque_limits=tuple(int(i) for i in at_tau),
            active_wrench_bounds=tuple(int(i) for i in at_f), solve_time=solve_time,
            failure="+".join(failures), detail=detail, solve_cpu_time=solve_cpu)
