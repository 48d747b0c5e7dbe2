"""The flexible class's controller (a < d + N): a collocated joint loop and an elastic LQR.

See :class:`FlexibleController`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from coopctl.control.controller import Controller, Gains
from coopctl.control.distribution_types import DistributionSettings
from coopctl.control.flexible_design import FlexibleDesignPoint, design_flexible_lqr, joint_map
from coopctl.control.flexible_sensing import SensedLoop, design_sensed
from coopctl.control.linearization import Linearization, linearize
from coopctl.control.lqr import LQRSettings
from coopctl.control.measurement_model import MeasurementSpec
from coopctl.control.observer import ObserverSettings
from coopctl.control.readings import Readings
from coopctl.control.tick import StateEstimate, TickResult, TickStatus
from coopctl.control.trajectory import ReferencePoint, pose_error
from coopctl.errors import ConfigError
from coopctl.model.equilibrium import static_equilibrium
from coopctl.model.pose import Pose
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState
from coopctl.model.system import CooperativeSystem


class FlexibleController(Controller):
    """The flexible class (a < d + N): the elastic part can only be damped.

    Inner loop, collocated and so robust: the actuated joints follow, by PD, the
    joint positions and rates the arms have when the object is at the reference with
    the static deflection ``q_s`` of the design pose, on top of the feedforward at that
    reference state (:meth:`CooperativeSystem.inverse_dynamics`, the two-step solution
    with the spare freedom, if any, on the elastic accelerations):
    ``tau = tau_ff + Kp (q_ref - q) + Kd (qd_ref - qd)``.  (Imposing the measured
    object acceleration through eq. 27 instead inverts a non-collocated map: its zero
    dynamics are unstable, which :func:`coopctl.control.linearization.linearize` shows
    at once.)
    The joints ``q``, ``qd`` are those of the controller's own model at the measured
    object state, so they carry no content of the modes it does not model; they enter
    through their first-order map ``[q - q_ref; qd - qd_ref] = G dx`` (``G`` by
    central differences of the grasp inverse kinematics at the design state, the
    same differences :func:`coopctl.control.linearization.linearize` takes,
    :func:`~coopctl.control.flexible_design.joint_map`), so a tick solves no inverse
    kinematics: the law is ``tau = tau_ff - (Kp G_q + Kd G_v) dx``, exact to first
    order in the state deviation ``dx``, which is what the LQR is designed on.

    Outer loop, optional: a discrete LQR on the torque increments, designed on the
    closed chain linearised about the static equilibrium at the design pose with the
    inner loop closed, so it sees the rigid-elastic coupling.  Gain scheduling by
    re-design: when the reference pose is more than ``redesign_distance`` from the
    design pose the static equilibrium and the LQR are computed anew there
    (:attr:`design_times` records the cost of each design).
    """

    reads_joints = False

    def __init__(self, system: CooperativeSystem, gains: Gains,
                 distribution: DistributionSettings, internal_demand: Array,
                 lqr: LQRSettings | None = None, *, sensing: MeasurementSpec | None = None,
                 observer: ObserverSettings | None = None) -> None:
        super().__init__(system, gains, distribution, internal_demand, lqr)
        self.internal_demand = np.zeros(0)
        a = system.n_actuated
        #: The sensors the controller reads (None: it is given states, :meth:`update`).
        self.sensing = sensing
        #: The observer's process noise (with ``sensing``).
        self.observer_settings = ObserverSettings() if observer is None else observer
        self.sensed = None if sensing is None else SensedLoop(system, sensing)
        self.kp = np.broadcast_to(np.asarray(gains.joint_kp, float), (a,)).copy()
        self.kd = np.broadcast_to(np.asarray(gains.joint_kd, float), (a,)).copy()
        #: The elastic LQR's weights; None for the joint PD hold alone.
        self.lqr = lqr
        self.period = distribution.period
        self.redesign_distance = LQRSettings().redesign_distance if lqr is None \
            else lqr.redesign_distance
        #: The wall time [s] of every design point so far (the first at construction).
        self.design_times: list[float] = []
        self.u = np.zeros(a)
        self.z = np.zeros(system.dim)
        self._ref_key: tuple[bytes, ...] | None = None   # the last reference solved
        self._ref = np.zeros(a)   # the feedforward torque at the reference state
        self._q_ref = np.zeros(a)   # the actuated joints there [rad], and their rates
        self._qd_ref = np.zeros(a)
        self._warm: Sequence[Array] = system.nominal_state.arm_q
        self._ref_dev = np.zeros(2 * (system.dim + system.n_elastic))
        # The joint loop's constant part at the reference: tau_ff + Kp q_ref + Kd qd_ref.
        self._joint_bias = np.zeros(a)
        self._dims = (system.dim, system.n_elastic)
        self.design_point = self.design_at(system.nominal_pose)
        if self.sensed is not None:
            assert self.design_point.sensed is not None
            self.sensed.start(self.design_point.sensed)

    def actuated(self, values: tuple[Array, ...]) -> Array:
        """Return the actuated joints' entries (a,) of per-arm joint vectors."""
        return np.concatenate([v[arm.actuated_indices] for v, arm in
                               zip(values, self.system.arms, strict=True)])

    def design_at(self, pose: Array) -> FlexibleDesignPoint:
        """Return the design point at ``pose``.

        The static equilibrium, the inner loop's gain, the closed inner loop's
        linearisation and the LQR on it.
        """
        t0 = time.perf_counter()
        system = self.system
        tau0, eq = static_equilibrium(system, pose)
        g_q, g_v = joint_map(system, eq, self.actuated)
        k_pd = self.kp[:, None] * g_q + self.kd[:, None] * g_v
        inner = design = sensed = None
        # The joint PD alone on given states needs no linearisation.
        lin = linearize(system, eq, tau0) if self.lqr is not None or self.sensing else None
        if lin is not None and self.lqr is not None:
            inner = replace(lin, A=lin.A - lin.B @ k_pd)
            design = design_flexible_lqr(inner, self.period, self.lqr,
                                         getattr(system.obj, "stiffness", None))
        if lin is not None and self.sensing is not None:
            sensed = design_sensed(system, lin, self.sensing, self.observer_settings,
                                   self.period)
        elapsed = time.perf_counter() - t0
        self.design_times.append(elapsed)
        return FlexibleDesignPoint(np.array(pose), eq.q_e.copy(), eq, tau0, k_pd, inner,
                                   design, elapsed, sensed)

    def _closed_inner(self, eq: SystemState, tau0: Array, k_pd: Array) -> Linearization:
        lin = linearize(self.system, eq, tau0)
        return replace(lin, A=lin.A - lin.B @ k_pd)

    def inner_model(self) -> Linearization:
        """Return the current design point's model with the inner loop closed.

        Computed once per design point (at the design when an LQR is designed, else
        here, on first demand, and kept in :attr:`design_point`).
        """
        dp = self.design_point
        if dp.inner is None:
            dp = replace(dp, inner=self._closed_inner(dp.equilibrium, dp.equilibrium_torque,
                                                      dp.k_pd))
            self.design_point = dp
        assert dp.inner is not None
        return dp.inner

    def reference_state(self, reference: ReferencePoint, warm_start: Sequence[Array]
                        ) -> SystemState:
        """Return the state at the reference with the design's static deflection, at rest."""
        n = self.system.n_elastic
        return self.system.state_at(reference.pose, reference.twist,
                                    self.design_point.q_static, np.zeros(n),
                                    warm_start=warm_start)

    def feedforward(self, reference: ReferencePoint, warm_start: Sequence[Array]) -> Array:
        """Return the feedforward torque (a,) [N m] at the reference state.

        The torque at the reference state with the design's static deflection
        (:meth:`CooperativeSystem.inverse_dynamics`); at a hold, the holding torque.
        """
        ref = self.reference_state(reference, warm_start)
        return self.system.inverse_dynamics(ref, reference.acceleration)

    def _follow(self, reference: ReferencePoint, warm_start: Sequence[Array]) -> None:
        """Re-design when the reference has moved away; solve a new reference once.

        A reference equal to the last one (a hold) costs a comparison of its bytes.
        """
        key = (np.asarray(reference.pose).tobytes(), reference.twist.tobytes(),
               reference.acceleration.tobytes())
        if key == self._ref_key:
            return
        if np.abs(pose_error(reference.pose, self.design_point.pose)).max() > \
                self.redesign_distance:
            old = self.design_point
            self.design_point = self.design_at(reference.pose)
            if self.sensed is not None:
                self._restart_observer(old)
        ref = self.reference_state(reference, warm_start)
        self._ref = self.system.inverse_dynamics(ref, reference.acceleration)
        self._q_ref, self._qd_ref = self.actuated(ref.arm_q), self.actuated(ref.arm_qd)
        self._joint_bias = self._ref + self.kp * self._q_ref + self.kd * self._qd_ref
        d, n = self._dims
        xi = Pose.of(reference.pose, d).minus(self.design_point.pose)
        self._ref_dev = np.concatenate([xi, np.zeros(n), reference.twist, np.zeros(n)])
        self._ref_key = key

    def update(self, t: float, state: SystemState, reference: ReferencePoint) -> TickResult:
        """Return the joint PD hold's torques, plus the LQR's increment if designed."""
        t0 = time.perf_counter()
        self._follow(reference, state.arm_q)
        dp = self.design_point
        xi = -pose_error(reference.pose, state.pose)
        dx = np.concatenate([xi, state.q_e - dp.q_static, state.twist - reference.twist,
                             state.qd_e])
        tau = self._ref - dp.k_pd @ dx
        if dp.lqr is None:
            return self._limited(tau, TickStatus.PD, t0)
        if self.lqr is not None and self.lqr.integral_weight > 0:
            dx = np.concatenate([dx, self.z])
            self.z = self.z + self.period * xi
        self.u = dp.lqr.update(dx, self.u)
        return self._limited(tau + self.u, TickStatus.LQR, t0)

    def sense(self, t: float, readings: Readings, reference: ReferencePoint) -> TickResult:
        """Return the tick's torques from the cell's sensors (see the class docstring).

        The collocated joint loop ``tau = tau_ff + Kp (q_ref - q) + Kd (qd_ref - qd)``
        on the actuated joints' encoder readings ``q`` and the rates ``qd``
        differentiated from them; the LQR's increment on the observer's estimate
        (predicted to the present) and the torque that cancels the estimated
        disturbance wrench.  The applied (limited) torque is what the observer
        propagates.
        """
        if self.sensed is None or readings.is_oracle:
            raise ConfigError("plant.sensors", "this controller was built without a cell's "
                              "sensors; give it states (update) or build it with sensing")
        t0 = time.perf_counter()
        if all(q is not None for q in readings.joint_positions):
            # The reference's inverse kinematics starts where the encoders say the arms are.
            self._warm = readings.joint_positions  # type: ignore[assignment]
        self._follow(reference, self._warm)
        dp = self.design_point
        sensed = dp.sensed
        assert sensed is not None
        q_a, qd_a = self.sensed.joints(readings)
        # tau_ff + Kp (q_ref - q) + Kd (qd_ref - qd), its constant part kept per reference.
        tau = self._joint_bias - self.kp * q_a - self.kd * qd_a
        z = self.sensed.estimate(readings)
        nx = self._ref_dev.size
        status = TickStatus.PD
        lq = dp.lqr
        if lq is not None:
            dx = z[:nx] - self._ref_dev   # the reference as a deviation from the design
            if self.lqr is not None and self.lqr.integral_weight > 0:
                z_int = self.z
                self.z = z_int + self.period * dx[:self._dims[0]]
                dx = np.concatenate([dx, z_int])
            self.u = lq.update(dx, self.u)
            tau = tau + self.u
            if z.size > nx:   # the estimated disturbance's torque, part of the LQG
                tau = tau + sensed.wrench_torque @ z[nx:]
            status = TickStatus.LQG
        result = self._limited(tau, status, t0, self._estimate(z))
        assert self.sensed.observer is not None
        self.sensed.observer.record_input(t, result.tau - dp.equilibrium_torque)
        return result

    def _estimate(self, z: Array) -> StateEstimate:
        """Return the absolute state ``z`` (the observer's deviation) stands for."""
        d, n = self._dims
        dp = self.design_point
        # A planar heading adds (Pose.retract of (x, y, theta)); spatial: exp(w^) R.
        pose = dp.pose + z[:d] if d == 3 else Pose.of(dp.pose, d).retract(z[:d]).array()
        m = d + n
        w = z[2 * m:].copy() if z.size > 2 * m else np.zeros(d)
        return StateEstimate(pose, z[m:m + d].copy(), dp.q_static + z[d:m],
                             z[m + d:2 * m].copy(), w)

    def _restart_observer(self, old: FlexibleDesignPoint) -> None:
        """Carry the observer's estimate from design point ``old`` to the current one."""
        assert self.sensed is not None and self.sensed.observer is not None
        obs = self.sensed.observer
        d, n = self.system.dim, self.system.n_elastic
        new = self.design_point
        z = obs.z.copy()
        pose = Pose.of(old.pose, d).retract(z[:d])
        z[:d] = pose.minus(new.pose)
        z[d:d + n] += old.q_static - new.q_static
        assert new.sensed is not None
        k, inputs, cov = obs.k, obs.inputs, obs.P
        self.sensed.start(new.sensed, z)
        restarted = self.sensed.observer
        restarted.k = k
        # The estimate is as certain as it was: the time-varying start goes on where it
        # was (or the steady gain, once reached), not from the initial covariance.
        restarted.P = None if cov is None else cov.copy()
        for tick, u in inputs.items():   # the torques since, about the new equilibrium
            restarted.inputs[tick] = u + old.equilibrium_torque - new.equilibrium_torque
