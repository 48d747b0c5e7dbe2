"""The rigid class's controller: the distribution QP on the motion task and demand.

:class:`RigidController` (a > d): the motion task of
:class:`~coopctl.control.controller.Controller` and an internal-wrench demand in the
named basis, shared by the QP of :mod:`coopctl.control.distribution` under the
limits; on a cell's sensors the demand is corrected by the wrist force/torque sensors
(:mod:`coopctl.control.wrench_feedback`), and where the core holds the system the
whole tick is one call (:meth:`RigidController.sense`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from coopctl.control.controller import Controller, Gains
from coopctl.control.distribution import TorqueDistributor
from coopctl.control.distribution_qp import packed_limits
from coopctl.control.distribution_types import DistributionSettings
from coopctl.control.joint_rates import JointRateFilter
from coopctl.control.kinematic_estimate import MAX_ITERATIONS, STEP_TOLERANCE, grasp_support
from coopctl.control.lqr import LQRSettings
from coopctl.control.readings import Readings
from coopctl.control.tick import TickResult
from coopctl.control.trajectory import ReferencePoint
from coopctl.control.wrench_feedback import InternalWrenchIntegral, measured_internal_wrench
from coopctl.errors import ConfigError
from coopctl.model.compiled_tick import packed_guess
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState
from coopctl.model.system import CooperativeSystem


class RigidController(Controller):
    """Rigid class (a > d): the torques are shared by a QP under the limits.

    The motion task and the internal-wrench demand are shared between the joints by
    the QP of :mod:`coopctl.control.distribution`, under the limits.
    """

    def __init__(self, system: CooperativeSystem, gains: Gains,
                 distribution: DistributionSettings, internal_demand: Array,
                 lqr: LQRSettings | None = None) -> None:
        super().__init__(system, gains, distribution, internal_demand, lqr)
        self.distributor = TorqueDistributor(system, self.settings)
        names = system.internal_basis(system.nominal_state).names
        demand = np.asarray(internal_demand, dtype=float)
        if demand.shape != (len(names),):
            raise ConfigError("controller.internal_demand",
                              f"{demand.size} values for the {len(names)} internal directions "
                              f"{names}")
        self.internal_demand = demand
        #: The integral on the measured internal wrench's error (:meth:`sense`).
        self.internal_integral = InternalWrenchIntegral(gains.internal_ki, len(names))
        #: The internal wrench the wrist sensors measured at the last :meth:`sense`,
        #: named basis (k,) [N, N m]; None before it, or without a sensor on every grasp.
        self.measured_internal_wrench: Array | None = None

    def update(self, t: float, state: SystemState, reference: ReferencePoint) -> TickResult:
        """Return the QP's torques for the motion task and the internal demand."""
        return self.distributor.solve(state, self.motion_task(state, reference),
                                      self.internal_demand)

    def sense(self, t: float, readings: Readings, reference: ReferencePoint) -> TickResult:
        """Return the QP's torques on the estimated state, the demand corrected by F/T.

        The wrist readings, in world axes at the estimated state, give the measured
        internal wrench ``y_meas`` (:func:`~coopctl.control.wrench_feedback.
        measured_internal_wrench`, kept in :attr:`measured_internal_wrench`); the QP
        is given ``y* + internal_ki int (y* - y_meas) dt``
        (:class:`~coopctl.control.wrench_feedback.InternalWrenchIntegral`, with its
        anti-windup), kept in :attr:`commanded_demand`; the result's ``demand`` is the
        configured one.

        Raises
        ------
        ConfigError
            (``controller.gains.internal_ki``) for a gain > 0 while a grasp has no
            wrist reading.
        """
        fast = self._sense_in_core(t, readings, reference)
        if fast is not None:
            return fast
        state = self.estimate_state(readings)
        # Where the core builds the QP, each of the two calls below evaluates its own
        # terms in the core; otherwise they share one evaluation.
        tm = None if self.distributor.builds_in_core else self.system.terms(state)
        measured = measured_internal_wrench(self.system, state, readings.wrist_wrenches, tm,
                                            self.system.data.arm_data,
                                            joints=readings.joint_positions)
        self.measured_internal_wrench = measured
        integral = self.internal_integral
        if measured is None and integral.gain > 0:
            missing = [self.system.arms[g.arm].name for g, w in
                       zip(self.system.grasps, readings.wrist_wrenches, strict=True)
                       if w is None]
            raise ConfigError("controller.gains.internal_ki",
                              f"the internal-wrench integral needs a wrist force/torque "
                              f"reading on every grasp; arms {missing} have none: set the gain "
                              "to 0 or give those wrists a sensor")
        #: The demand the QP was last given (k,) [N, N m]: the configured one corrected
        #: by the integral.
        self.commanded_demand = integral.commanded(self.internal_demand)
        result = self.distributor.solve(state, self.motion_task(state, reference),
                                        self.commanded_demand, tm)
        if measured is not None:
            integral.advance(t, self.internal_demand - measured, result)
        # The demand recorded is the configured one; the QP's corrected demand is internal.
        return replace(result, demand=self.internal_demand.copy())


    def _sense_in_core(self, t: float, readings: Readings, reference: ReferencePoint
                       ) -> TickResult | None:
        """Return :meth:`sense`'s result from one call to the core, or None.

        For readings of every joint and wrist once the rate filter has two samples of
        every arm, where the core solves the QP (:attr:`TorqueDistributor.core
        <coopctl.control.distribution.TorqueDistributor.core>`): the same steps
        (:meth:`CoreDistribution.sense
        <coopctl.model.compiled_tick.CoreDistribution.sense>`), which update the rate
        filter's and the integral's state as the Python steps do.  None where a step
        stops or the readings are of another kind, the state untouched: :meth:`sense`'s
        Python steps then run.
        """
        core, est, rate_filter = self.distributor.core, self.estimator, self.rate_filter
        if core is None or est is None or rate_filter is None \
                or readings.oracle is not None or not est.reads_everything:
            return None
        system = self.system
        joints, wrists = readings.joint_positions, readings.wrist_wrenches
        pose = reference.pose
        static, limits, time_limit, joint_shapes, wrist_shapes, reference_shapes = \
            self._core_plan(rate_filter)
        # Every joint and wrist read as an array of its size, and the reference of the
        # task's (anything else takes the Python steps).
        if [getattr(q, "shape", None) for q in joints] != joint_shapes or [
                getattr(w, "shape", None) for w in wrists] != wrist_shapes or [
                getattr(pose, "shape", None), getattr(reference.twist, "shape", None),
                getattr(reference.acceleration, "shape", None)] != reference_shapes:
            return None
        rates = rate_filter.core_state()
        if rates is None:
            return None
        # The last core tick's out holds its fit; any other guess is packed so.
        guess = self._guess_out
        if guess is None:
            given = system.nominal_state if self._guess is None else self._guess
            n, d = system.n_elastic, system.dim
            if (given.rotation.shape, given.position.shape, given.twist.shape,
                    given.q_e.shape, given.qd_e.shape) != ((3, 3), (3,), (d,), (n,), (n,)):
                return None   # a hand-built guess of other sizes: the Python fit names it
            guess = packed_guess(given)
        integral = self.internal_integral
        parts: list[Array] = [*joints, *wrists,  # type: ignore[list-item]
                              pose.reshape(-1), reference.twist,
                              reference.acceleration, self.internal_demand,
                              self.distributor.last_safe,
                              np.array([t, readings.joint_time, integral.gain])]
        packed: Array = np.concatenate(parts)
        state = integral.core_state()
        got = core.sense(packed, guess, static, limits, time_limit, STEP_TOLERANCE,
                         MAX_ITERATIONS, rates, state)
        if got is None:
            return None
        rate_filter.adopt_core_state()
        integral.adopt_core_state(state)
        out, iterations, measured, commanded, solved = got
        self._guess, self._guess_out = None, out
        est.last_iterations = iterations
        self.measured_internal_wrench = measured
        self.commanded_demand = commanded
        return self.distributor.core_result(*solved, demand=self.internal_demand.copy())

    def _core_plan(self, rate_filter: JointRateFilter) -> tuple[
            Array, Array, float, list[tuple[int, ...]], list[tuple[int, ...]],
            list[tuple[int, ...]]]:
        """Return the core tick's fixed input, kept while the filter, gains and settings are.

        ``static``: ``kp``, ``kd`` (d,) each, each joint's support of its grasp frame
        (1.0 or 0.0, arms stacked), the filter's cut-off [Hz]; the QP's packed limits
        (:func:`~coopctl.control.distribution_qp.packed_limits`); the solves' CPU-time
        cap [s]; the shapes the tick takes: each arm's joints (m_i,), each wrist's
        reading (d,), the reference's pose ((3,) planar, (4, 4) spatial), twist and
        acceleration (d,).
        """
        settings = self.distributor.settings
        kept = self.__dict__.get("_plan_kept")
        if kept is not None and kept[0] is rate_filter and kept[1] is self.gains \
                and kept[2] is settings:
            return kept[3]
        system = self.system
        d = system.dim
        static: Array = np.concatenate((
            np.broadcast_to(np.asarray(self.gains.kp, dtype=float), (d,)),
            np.broadcast_to(np.asarray(self.gains.kd, dtype=float), (d,)),
            *[np.asarray(arm_support, dtype=float) for arm_support in
              (grasp_support(arm) for arm in system.arms)],
            (rate_filter.cutoff,)))
        joint_shapes: list[tuple[int, ...]] = [(arm.n_joints,) for arm in system.arms]
        wrist_shapes: list[tuple[int, ...]] = [(d,) for _ in system.grasps]
        reference_shapes: list[tuple[int, ...]] = [(3,) if d == 3 else (4, 4), (d,), (d,)]
        plan = (static, packed_limits(settings, system.n_actuated, system.n_components),
                settings.solve_time_limit, joint_shapes, wrist_shapes, reference_shapes)
        self.__dict__["_plan_kept"] = (rate_filter, self.gains, settings, plan)
        return plan
