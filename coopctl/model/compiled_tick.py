"""The control tick's model part in the compiled core: the state fit and the projector.

Two pieces of a rigid-class control tick, each one C++ call (``src/core/estimate.cpp``):

* :func:`compiled_fit`: the encoders' state estimate of
  :class:`coopctl.control.kinematic_estimate.KinematicEstimator` (Gauss-Newton on the
  grasp frames' closure error, minimum-norm least-squares steps, then the twist and the
  elastic rates by least squares), for the objects whose closure the core holds;
* :func:`compiled_projector`: :func:`coopctl.model.internal.internal_projector`'s
  ``Y = E^+ (I - G^# G)`` for a rigid object held by two full grasps (the analytic
  named basis).

Both return None where the core does not cover the case or the computation fails: the
caller then runs the Python algorithm, whose errors name the failure.  The two agree
with the Python algorithms to round-off (tests/model/test_compiled_tick.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from coopctl.model import linalg
from coopctl.model.compiled import chain_of, core_status
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState

if TYPE_CHECKING:
    from coopctl.model.system import CooperativeSystem


@dataclass(frozen=True)
class FittedState:
    """The closed-chain state the encoders give (:func:`compiled_fit`).

    Attributes
    ----------
    state
        The fitted object state closed by the arms' IK (warm-started at the readings),
        as ``state_at`` gives it.
    iterations
        Gauss-Newton iterations taken.
    """

    state: SystemState
    iterations: int


def compiled_fit(system: CooperativeSystem, q: Sequence[Array], qd: Sequence[Array],
                 pose_grasps: Sequence[int], rate_grasps: Sequence[int],
                 guess: SystemState, tolerance: float,
                 max_iterations: int) -> FittedState | None:
    """Fit the object's state to the arms' encoders and close the chain, in one call.

    Parameters
    ----------
    system
        A system on the compiled backend.
    q
        Per arm, its joints (m_i,) [rad, m], every entry finite (unread joints filled);
        the closure's warm start.
    qd
        Per arm, its joint rates (m_i,) [rad/s, m/s], zero where not used.
    pose_grasps
        The grasps whose frames fix the pose (their arms' supporting joints read).
    rate_grasps
        The grasps whose arms' rates give the twist (a subset of ``pose_grasps``).
    guess
        The warm start: the pose and ``q_e`` Gauss-Newton starts from, and the
        ``nu = [twist; qd_e]`` the rates correct (minimum-norm steps).
    tolerance, max_iterations
        Gauss-Newton stops when a step's norm is below ``tolerance`` [m, rad]; it gives
        up after ``max_iterations``.

    Returns
    -------
    FittedState or None
        None where the core does not hold this system's closure, on input of another
        shape, and where the fit or the closure fails (no convergence, NaN, an
        unreachable grasp, a singular arm).
    """
    chain = chain_of(system, system.data)
    if not chain.has_closure:
        return None
    r = guess.rotation
    heading = math.atan2(r[1, 0], r[0, 0]) if system.dim == 3 else 0.0
    try:
        packed = np.concatenate((*q, *qd, np.ravel(r), guess.position, (heading,),
                                 guess.q_e, guess.twist, guess.qd_e))
    except ValueError:
        return None   # arrays of another dimension: the Python fit reports them
    slices = system.layout.step_slices
    out = np.empty(slices[3] + 1)
    pose_mask = sum(1 << k for k in pose_grasps)
    rate_mask = sum(1 << k for k in rate_grasps)
    try:
        status, iterations = chain.fit_state_into(packed, pose_mask, rate_mask,
                                                  float(tolerance), int(max_iterations), out)
    except ValueError:
        return None   # arrays of another size: the Python fit reports them
    if status != 0:
        return None
    return FittedState(SystemState.of_buffer(out, slices, system.owner_id), iterations)


def covers_split(system: CooperativeSystem) -> bool:
    """Return whether the core holds the internal-wrench split of ``system``.

    A rigid object held by two full grasps (:func:`compiled_projector`,
    :func:`compiled_distribution`); False on the Python backend.
    """
    return system.uses_compiled and bool(chain_of(system, system.data).has_internal)


def compiled_projector(system: CooperativeSystem, state: SystemState,
                       points: Sequence[Array]) -> Array | None:
    """Return the internal-wrench projector ``Y`` (k, c) by the core, or None.

    :func:`coopctl.model.internal.internal_projector` with the grasps at ``points``
    (world [m], (3,) each), for a rigid object held by two full grasps at distinct
    points; None otherwise, and where ``G M_v G^T`` is singular (the Python function
    raises the error that names it).
    """
    chain = chain_of(system, system.data)
    if not chain.has_internal:
        return None
    try:
        status, y = chain.internal_projector(state.rotation, state.position, list(points))
    except (TypeError, ValueError):
        return None   # points nanobind cannot take, or too few: the Python code reports them
    return y if status == 0 else None


@cache
def _qp_layout(a: int, d: int, c: int) -> tuple[int, tuple[tuple[slice, tuple[int, ...]], ...]]:
    """Return the size of ``distribution_into``'s output and each part's slice and shape."""
    k = c - d
    shapes = ((a, a), (a,), (d, a), (d,), (a + c, a), (a + c,), (a + c,), (k, a), (k,), (c,))
    parts, o = [], 0
    for shape in shapes:
        n = int(np.prod(shape))
        parts.append((slice(o, o + n), shape))
        o += n
    return o, tuple(parts)


def compiled_distribution(system: CooperativeSystem, state: SystemState, acceleration: Array,
                          demand: Array, prev: Array, limits: Array
                          ) -> tuple[tuple[Array, ...], bool] | None:
    """Return the distribution QP's arrays at ``state`` by the core, or None.

    :func:`coopctl.control.distribution_qp.build_distribution`'s problem without
    friction cones, the terms and the projector evaluated in the same call.

    Parameters
    ----------
    acceleration
        The commanded object acceleration ``a*`` (d,) [m/s^2, rad/s^2].
    demand
        The internal-wrench demand ``y*`` (k,) [N, N m], named basis.
    prev
        The previous torque (a,) [N m].
    limits
        ``(w_internal, w_effort, w_rate)``, the torque box (a,) twice [N m], the
        grasp-wrench bounds (c,) twice [N, N m] (+-1e20 where absent) and, with a rate
        limit, its step over one period (a,) [N m]; one array.

    Returns
    -------
    tuple or None
        ``(P, q, E, b, C, lower, upper, Y_tau, y0, f0)`` as
        :class:`~coopctl.control.distribution_qp.DistributionProblem` names them, views
        of one new array, and whether every value is finite (NaN in the state or the
        acceleration reaches them); None where the core does not cover the system
        (:func:`compiled_projector`) or ``G M_v G^T`` is singular.
    """
    chain = chain_of(system, system.data)
    packed = _qp_input(system, state, acceleration, demand, prev) if chain.has_internal \
        else None
    if packed is None:
        return None   # a hand-built state of other shapes: the Python build reports it
    size, parts = _qp_layout(system.n_actuated, system.dim, system.n_components)
    out = np.empty(size)
    try:
        status = chain.distribution_into(packed, limits, out)
    except core_status()[0].SingularJacobian:
        return None   # the Python build's terms name the arm and its condition
    if status != 0:
        return None
    return tuple([out[s].reshape(shape) for s, shape in parts]), linalg.all_finite(out)


def _qp_input(system: CooperativeSystem, state: SystemState, acceleration: Array,
              demand: Array, prev: Array) -> Array | None:
    """Return the QP calls' packed input, or None for a state of other shapes.

    ``distribution_into``'s and ``distribute_into``'s ``in``: R (9, row-major), p, the
    twist, each arm's q and qd, the acceleration, the demand and the previous torque.
    """
    if not _state_fits(system, state):
        return None
    return np.concatenate((np.ravel(state.rotation), state.position, state.twist,
                           *state.arm_q, *state.arm_qd, acceleration, demand, prev))


def _state_fits(system: CooperativeSystem, state: SystemState) -> bool:
    """Return whether the state's arrays have the shapes the core's packed input reads."""
    rows = system.layout.step_slices[1]
    return (np.shape(state.rotation) == (3, 3) and np.shape(state.position) == (3,)
            and np.shape(state.twist) == (system.dim,)
            and len(state.arm_q) == len(rows) == len(state.arm_qd)
            and all(np.shape(q) == (s.stop - s.start,) == np.shape(qd)
                    for q, qd, s in zip(state.arm_q, state.arm_qd, rows, strict=True)))


def compiled_measured_internal(system: CooperativeSystem, state: SystemState,
                               joints: Sequence[Array], wrists: Sequence[Array]
                               ) -> Array | None:
    """Return the internal wrench (k,) [N, N m] the wrist sensors measure, or None.

    :func:`coopctl.control.wrench_feedback.measured_internal_wrench` by the core, for
    each grasp's arm at ``joints`` (m_i,) [rad] (its sensor frame and grasp point) and
    its reading ``wrists`` (d,) [N, N m] in the sensor's axes; None where the core does
    not cover the system (:func:`compiled_projector`) or on input of another size.
    """
    chain = chain_of(system, system.data)
    if not chain.has_internal or not chain.has_closure:
        return None
    rows = system.layout.step_slices[1]
    if len(joints) != len(rows) or any(np.shape(q) != (s.stop - s.start,)
                                       for q, s in zip(joints, rows, strict=False)):
        return None   # joints of other shapes: the Python function reports them
    out = np.empty(system.n_components - system.dim)
    packed = np.concatenate((np.ravel(state.rotation), state.position, *joints, *wrists))
    status = chain.measured_internal_into(packed, out)
    return out if status == 0 else None


class CoreDistribution:
    """The distribution QP built and solved in one core call a tick (``src/core/qp.cpp``).

    :func:`compiled_distribution`'s problem, solved in the same call as
    :class:`coopctl.control.distribution.TorqueDistributor` solves it (ProxSuite's dense
    ProxQP compiled into the core: the persistent main and relaxed solver objects, the
    chunks of iterations between checks of the tick's CPU-time cap, the retry of a
    false infeasibility, the last safe torque), for the systems
    :func:`covers_split` accepts.

    Parameters
    ----------
    system
        A system on the compiled backend that :func:`covers_split` accepts.
    n_in
        The problem's inequality rows (a + c without friction cones).
    tolerance, max_iter, w_motion_slack
        :class:`~coopctl.control.distribution_types.DistributionSettings`' solver
        tolerance, iteration cap of one solve and the relaxed problem's motion weight.
    """

    __slots__ = ("_chain", "_solver", "_singular", "_a", "_k", "_size", "_system")

    def __init__(self, system: CooperativeSystem, n_in: int, tolerance: float,
                 max_iter: int, w_motion_slack: float) -> None:
        core = core_status()[0]
        a, d, c = system.n_actuated, system.dim, system.n_components
        self._system = system
        self._chain = chain_of(system, system.data)
        self._solver = core.DistributionSolver(a, d, n_in, float(tolerance), int(max_iter),
                                               float(w_motion_slack))
        self._singular = core.SingularJacobian
        self._a, self._k = a, c - d
        self._size = 2 * a + (c - d) + c + 3

    @property
    def setup_calls(self) -> int:
        """How many times a solver object was set up (once per problem shape)."""
        return int(self._solver.setup_calls)

    @property
    def chunk_cost(self) -> float:
        """The longest chunk of solver iterations so far [s of CPU time]."""
        return float(self._solver.chunk_cost)

    def solve(self, state: SystemState, acceleration: Array, demand: Array,
              last_safe: Array, limits: Array, time_limit: float
              ) -> tuple[Array, int, tuple[int, ...], int] | None:
        """Return one tick's solution, or None where the core does not cover the state.

        Parameters
        ----------
        state
            The controller's state (its shapes as the system's).
        acceleration, demand
            ``a*`` (d,) [m/s^2, rad/s^2] and ``y*`` (k,) [N, N m], float arrays.
        last_safe
            The previous torque (a,) [N m]: the rate limit's centre and the fallback.
        limits
            :func:`compiled_distribution`'s ``limits``.
        time_limit
            The cap of the tick's solves together [s of the thread's CPU time].

        Returns
        -------
        tuple or None
            ``out``: the torque (a,) [N m], the internal wrench ``Y_tau tau + y0``
            (k,) [N, N m], one flag per row of C's first a + c (1.0: at a bound),
            ``|E tau - b|``, the solves' wall and CPU time [s]; the status (0 optimal,
            1 relaxed, 2 fallback); the failures' indices in
            :data:`coopctl.control.distribution.FAILURES`; the mask of the problem's
            non-finite parts (bit i: part i of P, q, E, b, C, lower, upper).  None
            where :func:`compiled_distribution` gives None.
        """
        packed = _qp_input(self._system, state, acceleration, demand, last_safe)
        if packed is None:
            return None
        out = np.empty(self._size)
        try:
            st, status, f0, f1, bad = self._chain.distribute_into(
                packed, limits, self._solver, float(time_limit), out)
        except self._singular:
            return None   # the Python build's terms name the arm and its condition
        if st != 0:
            return None
        return out, status, tuple(f for f in (f0, f1) if f >= 0), bad

    def sense(self, packed: Array, guess: Array, static: Array, limits: Array,
              time_limit: float, tolerance: float, max_iterations: int, rates: Array,
              integral: Array
              ) -> tuple[Array, int, Array, Array, tuple[Array, int, tuple[int, ...], int]
                         ] | None:
        """Return the rigid class's tick on sensors in one call, or None where it stops.

        :meth:`coopctl.control.rigid_controller.RigidController.sense` for readings of every
        joint and wrist (``src/core/rigid_tick.hpp``): the joint rates, the encoders'
        state fit (:func:`compiled_fit`), the internal wrench the wrists measure there,
        the motion task, the integral's demand, :meth:`solve`'s QP and the integral's
        step.

        Parameters
        ----------
        packed
            Each arm's encoder readings (m_i,) [rad, m]; each grasp's wrist reading
            (d,) [N, N m] in the sensor's axes; the reference pose (planar (x, y,
            theta); spatial 4x4, row-major), twist (d,) and acceleration (d,); the
            configured internal demand (k,) [N, N m]; the last safe torque (a,) [N m];
            the tick's time, the encoders' sample time [s] and the integral's gain
            [1/s].
        guess
            The fit's warm start: the last tick's ``out`` (its fitted state leads it),
            or :func:`packed_guess` of a state.
        static
            ``kp`` (d,) [1/s^2], ``kd`` (d,) [1/s], per joint 1.0 where it moves its
            arm's grasp frame (arms stacked), the rate filter's cut-off [Hz].
        limits, time_limit
            As :meth:`solve` takes them.
        tolerance, max_iterations
            The fit's Gauss-Newton step tolerance [m, rad] and iteration cap.
        rates, integral
            :meth:`JointRateFilter.core_state
            <coopctl.control.joint_rates.JointRateFilter.core_state>` and
            :meth:`InternalWrenchIntegral.core_state
            <coopctl.control.wrench_feedback.InternalWrenchIntegral.core_state>`,
            updated in place when the tick succeeds (untouched otherwise).

        Returns
        -------
        tuple or None
            ``out``, whose first part is the fitted state (as
            :meth:`SystemState.of_buffer <coopctl.model.state.SystemState.of_buffer>`
            reads it); the fit's iterations; the measured internal wrench (k,) [N, N m]; the
            QP's demand (k,) [N, N m]; :meth:`solve`'s tuple.  None where a step stops
            (the Python tick names why).
        """
        fit = self._system.layout.step_slices[3] + 1
        k = self._k
        out = np.empty(fit + 2 * k + self._size)
        try:
            st, iterations, measured, built, status, f0, f1, bad = \
                self._chain.rigid_sense_into(packed, guess, static, limits, self._solver,
                                             float(time_limit), float(tolerance),
                                             int(max_iterations), rates, integral, out)
        except (self._singular, ValueError, TypeError):
            return None   # a singular arm or input of another size: the Python tick names it
        if st != 0 or measured != 0 or built != 0:
            return None
        qp = fit + 2 * k
        return (out, iterations, out[fit:fit + k], out[fit + k:qp],
                (out[qp:], status, tuple(f for f in (f0, f1) if f >= 0), bad))


def packed_guess(state: SystemState) -> Array:
    """Return ``state`` as :meth:`CoreDistribution.sense` takes its ``guess``.

    ``[R (9, row-major); p (3); V_p (d); q_e (N); qd_e (N)]``.
    """
    return np.concatenate((np.ravel(state.rotation), state.position, state.twist,
                           state.q_e, state.qd_e))


def core_observer(a: Array, b: Array, c: Array, d: Array, m: Array, y0: Array
                  ) -> CoreObserver | None:
    """Return the core's steady-gain observer step for these matrices, or None.

    None where the core is not built (the Python step then runs).
    """
    core = core_status()[0]
    return None if core is None else CoreObserver(core, a, b, c, d, m, y0)


class CoreObserver:
    """The steady-gain step of :class:`coopctl.control.observer.StateObserver` in one call.

    ``src/core/observer.hpp`` gives the maths: from the estimate ``z`` (nz,) at tick k,
    the model and the inputs to the sample's tick k_s, the correction with the
    steady gain ``M`` by the readings ``y`` (ny,), then the prediction to the present
    tick k_n, the products in the Python loop's order (``z <- A z + B u``).

    Parameters
    ----------
    core
        The core module.
    a, b, c, d, m, y0
        The design's ``A`` (nz, nz), ``B`` (nz, a), ``C`` (ny, nz), ``D`` (ny, a),
        ``M`` (nz, ny) and ``y0`` (ny,) (:class:`coopctl.control.observer.KalmanDesign`).
    """

    __slots__ = ("_obj", "_nz")

    def __init__(self, core: object, a: Array, b: Array, c: Array, d: Array, m: Array,
                 y0: Array) -> None:
        self._obj = core.LinearObserver(a, b, c, d, m, y0)  # type: ignore[attr-defined]
        self._nz = a.shape[0]

    def step(self, z: Array, inputs: Array, pre: int, u_corr: Array, y: Array
             ) -> tuple[Array, Array]:
        """Return the corrected estimate at tick k_s and its prediction to k_n, (nz,) each.

        Parameters
        ----------
        z
            The estimate at tick k (nz,).
        inputs
            The torque deviations [N m] of ticks k .. k_n - 1, concatenated ((k_n - k) a,).
        pre
            ``k_s - k`` >= 1.
        u_corr
            Tick k_s - 1's input (a,) [N m].
        y
            The readings (ny,).
        """
        z_s, z_n = np.empty(self._nz), np.empty(self._nz)
        self._obj.step(z, inputs, int(pre), u_corr, y, z_s, z_n)
        return z_s, z_n
