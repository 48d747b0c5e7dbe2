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
:mod:`coopctl.control.distribution_qp`, exportable as a ``qpsolvers.Problem`` for any
other solver qpsolvers knows) and solved by a :class:`TorqueDistributor` that keeps
one solver object, updated and warm-started every tick: OSQP (``"osqp"``) or
ProxSuite's dense ProxQP (``"proxqp"``), the two backends whose solves coopctl can
stop within a control period (run in short chunks of iterations, the time cap checked
between them; :mod:`coopctl.control.qp_backend`).  When the motion cannot be met
within the limits, the motion equality becomes a heavily weighted term
(``status="relaxed"``); if that fails too, the last safe torque is returned
(``status="fallback"``).  Never NaN.

Every value of a problem is checked finite before it reaches a solver: a NaN or an
infinity (other than an absent bound) is the failure ``"non_finite"``, and no solver
is called.  Every solve is capped at ``max_iter`` iterations, and a tick's solves
together at ``time_limit`` seconds of the thread's CPU time (default: one control
period; :class:`DistributionSettings`, :mod:`coopctl.control.distribution_types`):
hitting a cap is the failure ``"iteration_limit"`` or ``"time_limit"``.  Failures go
down the same chain (relaxed, then fallback); :attr:`DistributionResult.failure` names
them and :attr:`TorqueDistributor.failure_counts` counts them.
"""

from __future__ import annotations

import time
from functools import cached_property

import numpy as np

from coopctl.control.distribution_qp import (
    DistributionProblem,
    build_distribution,
    friction_rows,
    non_finite_parts,
    packed_limits,
)
from coopctl.control.distribution_types import DistributionResult, DistributionSettings
from coopctl.control.qp_backend import QPBackend
from coopctl.control.tick import TickStatus
from coopctl.errors import ConfigError, DimensionError
from coopctl.model import compiled_tick
from coopctl.model.spatial import Array
from coopctl.model.state import ClosedChainTerms, SystemState
from coopctl.model.system import CooperativeSystem

#: Failure names of :attr:`DistributionResult.failure` (joined with ``+`` when the
#: relaxed attempt failed too).
FAILURES = ("non_finite", "iteration_limit", "time_limit", "infeasible", "solver_error")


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
                        friction_rows(system, system.nominal_state, 1.0, 0.0)[0].shape[0])
        self._main = QPBackend(settings.solver, a, system.dim, n_in, tol, settings.max_iter)
        self._relaxed = QPBackend(settings.solver, a, 0, n_in, tol, settings.max_iter)
        #: The QP built and solved by the core in one call a tick (ProxQP compiled in),
        #: where :attr:`builds_in_core`; None otherwise.
        self._core = (compiled_tick.CoreDistribution(system, n_in, tol, settings.max_iter,
                                                     settings.w_motion_slack)
                      if settings.solver == "proxqp" and self.builds_in_core else None)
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

    @cached_property
    def builds_in_core(self) -> bool:
        """Whether the compiled core builds this distributor's QP (one call a tick).

        A rigid object held by two full grasps, no friction cones, the compiled
        backend (:func:`coopctl.model.compiled_tick.compiled_distribution`); the terms
        are then evaluated inside that call.  The system and settings are immutable,
        so it is decided once.
        """
        return (self.system.uses_compiled and self.settings.friction is None
                and compiled_tick.covers_split(self.system))

    @property
    def chunk_cost(self) -> float:
        """The longest chunk of solver iterations so far [s of CPU time].

        It is how far a tick can go over its time cap (no chunk starts past the cap, and a
        started one runs to its end).
        """
        core = 0.0 if self._core is None else self._core.chunk_cost
        return max(self._main.chunk_cost, self._relaxed.chunk_cost, core)

    @property
    def setup_calls(self) -> int:
        """How many times a solver object was set up (once per problem shape)."""
        core = 0 if self._core is None else self._core.setup_calls
        return self._main.setup_calls + self._relaxed.setup_calls + core

    def solve(self, state: SystemState, acceleration: Array, internal_demand: Array,
              terms: ClosedChainTerms | None = None) -> DistributionResult:
        """Torques for one tick (see the module docstring).

        Where the core builds the QP and ProxQP solves it (:attr:`builds_in_core`), the
        build and the solves are one call to the core, which runs the same rules; the
        Python build and solvers run where it declines the state.
        """
        if self._core is not None and terms is None:
            fast = self._core_solve(state, acceleration, internal_demand)
            if fast is not None:
                return fast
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
            status, detail = "fallback", _non_finite_detail(bad)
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
        a, n_w = x.size, self.system.n_components
        # C's first a rows are the torques, the next c the grasp wrenches: one product
        # and one comparison give both sets of active bounds.
        at = _at_bounds(prob.C[:a + n_w] @ x, prob.lower[:a + n_w], prob.upper[:a + n_w])
        return DistributionResult(
            tau=x, status=TickStatus(status), internal_wrench=prob.Y_tau @ x + prob.y0,
            demand=prob.y_demand, motion_residual=float(np.linalg.norm(prob.E @ x - prob.b)),
            active_torque_limits=tuple(i for i in at if i < a),
            active_wrench_bounds=tuple(i - a for i in at if i >= a),
            solve_time=solve_time, failure="+".join(failures), detail=detail,
            solve_cpu_time=solve_cpu)


    def _core_solve(self, state: SystemState, acceleration: Array, internal_demand: Array
                    ) -> DistributionResult | None:
        """Return :meth:`solve`'s result by the core in one call, or None where it declines."""
        assert self._core is not None
        system, s = self.system, self.settings
        a, d, c = system.n_actuated, system.dim, system.n_components
        acc = np.asarray(acceleration, dtype=float)
        if acc.shape != (d,):  # no broadcasting of a wrong length
            raise DimensionError("acceleration", (d,), acc.shape)
        y_star = np.asarray(internal_demand, dtype=float)
        if y_star.shape != (c - d,):
            return None   # the Python build reports it, after the terms as it does
        system.check_state(state)   # as the Python build's terms check it
        got = self._core.solve(state, acc, y_star, self.last_safe, packed_limits(s, a, c),
                               s.solve_time_limit)
        return None if got is None else self.core_result(*got, demand=y_star)

    @property
    def core(self) -> compiled_tick.CoreDistribution | None:
        """The core's build and solves of this QP (one call a tick), or None.

        Set where :attr:`builds_in_core` and the solver is ProxQP; the rigid
        controller's tick on sensors calls it with its fit
        (:meth:`CoreDistribution.sense
        <coopctl.model.compiled_tick.CoreDistribution.sense>`).
        """
        return self._core

    def core_result(self, out: Array, code: int, failed: tuple[int, ...], bad: int,
                    demand: Array) -> DistributionResult:
        """Return the result of the core's solves, this tick counted as :meth:`solve` does.

        Parameters
        ----------
        out, code, failed, bad
            :meth:`CoreDistribution.solve
            <coopctl.model.compiled_tick.CoreDistribution.solve>`'s tuple.
        demand
            The result's ``demand`` (k,) [N, N m].
        """
        a, k, c = self._sizes
        status = _STATUSES[code]
        failures = [FAILURES[f] for f in failed] if failed else []
        detail = "" if not bad else _non_finite_detail(
            [name for i, name in enumerate(_PARTS) if bad >> i & 1])
        x = out[:a]
        self.last_safe = x.copy()
        self.counts[status] += 1
        for name in failures:
            self.failure_counts[name] += 1
        at = [i for i, f in enumerate(out[a + k:2 * a + k + c].tolist()) if f]
        torques = tuple(i for i in at if i < a) if at else ()
        wrenches = tuple(i - a for i in at if i >= a) if at else ()
        end = 2 * a + k + c
        return DistributionResult(
            tau=x, status=status, internal_wrench=out[a:a + k], demand=demand,
            motion_residual=float(out[end]), active_torque_limits=torques,
            active_wrench_bounds=wrenches, solve_time=float(out[end + 1]),
            failure="+".join(failures), detail=detail, solve_cpu_time=float(out[end + 2]))

    @cached_property
    def _sizes(self) -> tuple[int, int, int]:
        """``(a, k, c)``: torques, internal directions and grasp-wrench components."""
        s = self.system
        return s.n_actuated, s.n_components - s.dim, s.n_components


#: The core's QP status codes (0, 1, 2) as tick statuses.
_STATUSES = (TickStatus.OPTIMAL, TickStatus.RELAXED, TickStatus.FALLBACK)


#: The problem's parts in the order of the core's mask of non-finite parts.
_PARTS = ("P", "q", "E", "b", "C", "lower", "upper")


def _non_finite_detail(bad: list[str]) -> str:
    """Return the sentence of a ``non_finite`` failure naming the arrays ``bad``."""
    return (f"the QP's {', '.join(bad)} hold NaN or infinite values (the state, the "
            "commanded acceleration or the internal-wrench demand is not finite)")


def _at_bounds(values: Array, lower: Array, upper: Array) -> tuple[int, ...]:
    """Return the indices of ``values`` at one of their bounds, to 1e-6 relative.

    Parameters
    ----------
    values, lower, upper
        Constrained values and their bounds, the same shape (r,) (torques [N m] or
        grasp-wrench components [N, N m] relative to their value at zero torque).
    """
    tol = 1e-6 * (1.0 + np.abs(values))
    at = np.flatnonzero((np.abs(values - lower) <= tol) | (np.abs(values - upper) <= tol))
    return tuple(at.tolist())
