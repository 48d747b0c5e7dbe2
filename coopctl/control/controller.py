"""The control tick: one controller per object class.

:class:`Controller` is the interface (``update(t, state, reference) -> TickResult``)
and the factory: ``Controller(system, ...)`` gives the implementation of the
system's class, :class:`~coopctl.control.rigid_controller.RigidController`,
:class:`ArticulatedController` or :class:`FlexibleController`.  Each tick: read the
state; object motion task ``a* = a_ref + Kd (V_ref - V) + Kp e(pose)`` with the pose
error on SE(2)/SE(3) (world axes).  Then, by object class:

* rigid (a > d): internal-wrench demand in the named basis, and the QP of
  :mod:`coopctl.control.distribution` shares the torques under the limits;
* articulated (a = d + N, W_s square): the elastic task
  ``qdd_e* = -Kp_e q_e - Kd_e qd_e`` is imposed with the motion through the
  inverse dynamics (no freedom is left for tasks; the limits QP bounds the torque).

* flexible (a < d + N): the elastic part can only be damped: a collocated joint
  PD hold on the feedforward, plus an optional discrete LQR on the torque
  increments (:class:`FlexibleController`, about a :class:`FlexibleDesignPoint`).

A plant whose modal basis differs from the controller's (mismatch, or the
controller's own basis) is read through the mass-weighted projection of its
deformation on the controller's shapes (:class:`ModalProjection`).

On a cell's sensors, ``sense(t, readings, reference) -> TickResult``: the state is
estimated from the encoders (:mod:`coopctl.control.kinematic_estimate`: joint rates by
a filtered difference, the object's pose, twist and elastic state from the grasp
closure) and handed to ``update``; the rigid class also closes the internal wrench on
the wrist force/torque sensors (:mod:`coopctl.control.wrench_feedback`, gain
``Gains.internal_ki``).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from coopctl.control.distribution_types import DistributionSettings
from coopctl.control.joint_rates import DEFAULT_RATE_CUTOFF, JointRateFilter
from coopctl.control.kinematic_estimate import (
    KinematicEstimator,
    readings_mask,
)
from coopctl.control.lqr import LQRSettings
from coopctl.control.readings import Readings
from coopctl.control.tick import StateEstimate, TickResult, TickStatus
from coopctl.control.torque_limits import TorqueLimiter
from coopctl.control.trajectory import ReferencePoint, pose_error
from coopctl.errors import (
    ConfigError,
    ModelError,
)
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState
from coopctl.model.system import CooperativeSystem

#: The empty internal wrench of the classes without one (never written to).
_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False


class Reference(Protocol):
    """Anything with ``at(t) -> ReferencePoint``."""

    def at(self, t: float) -> ReferencePoint:
        """Return the reference at time ``t`` [s]."""


@dataclass(frozen=True)
class Gains:
    """Gains of the object-space, elastic and joint PD tasks.

    Object space ``kp`` [1/s^2], ``kd`` [1/s] per task direction (d,) or one
    number; elastic task ``elastic_kp`` [1/s^2], ``elastic_kd`` [1/s] and integral
    ``elastic_ki`` [1/s^3] (removes the static deflection a model error leaves;
    stable for ``elastic_ki < elastic_kp * elastic_kd``); flexible class: the joint PD
    ``joint_kp`` [N m/rad], ``joint_kd`` [N m s/rad] per actuated joint or one number;
    rigid class, on the wrist force/torque sensors
    (:meth:`~coopctl.control.rigid_controller.RigidController.sense`): ``internal_ki``
    [1/s], the integral gain on the internal-wrench error (0: none).
    """

    kp: float | Array = 400.0
    kd: float | Array = 40.0
    elastic_kp: float = 400.0
    elastic_kd: float = 40.0
    elastic_ki: float = 0.0
    joint_kp: float | Array = 2000.0
    joint_kd: float | Array = 100.0
    internal_ki: float = 0.0

    def __post_init__(self) -> None:
        """Check that the gains are finite, >= 0 and the elastic integral stable."""
        if self.elastic_ki >= self.elastic_kp * self.elastic_kd and self.elastic_ki > 0:
            raise ConfigError("controller.gains.elastic_ki",
                              f"{self.elastic_ki} makes the elastic task unstable; keep it below "
                              f"elastic_kp * elastic_kd = {self.elastic_kp * self.elastic_kd}")
        for name in ("kp", "kd", "elastic_kp", "elastic_kd", "elastic_ki", "joint_kp",
                     "joint_kd", "internal_ki"):
            v = np.asarray(getattr(self, name), dtype=float)
            if np.any(v < 0) or not np.all(np.isfinite(v)):
                raise ConfigError(f"controller.gains.{name}", f"must be finite and >= 0, got {v}")


class Controller(ABC):
    """A controller of one object class.

    ``Controller(system, ...)`` builds the one of ``system``'s class
    (:class:`~coopctl.control.rigid_controller.RigidController`,
    :class:`ArticulatedController`, :class:`FlexibleController`).

    Every controller runs the object motion task ``a* = a_ref + Kd (V_ref - V) + Kp
    e(pose)`` (pose error on SE(2)/SE(3), world axes) and turns it into torques its
    own way.

    Parameters
    ----------
    system
        The controller's model.
    gains
        Object-space PD gains (and the elastic task's, the joint PD's).
    distribution
        QP weights, limits and solver (a number as a limit holds for every joint).
    internal_demand
        Demanded internal wrench in the system's named basis (k,) (rigid class;
        empty otherwise).
    lqr
        Flexible class only: the elastic LQR's weights; None for the joint PD hold
        alone.
    """

    #: Whether :meth:`update` reads the arms' joints of the state it is given (the
    #: flexible class reads only the object's state; its joints come from its model).
    reads_joints: bool = True
    #: The limits QP of the articulated and flexible classes (set by their constructor).
    limiter: TorqueLimiter

    def __new__(cls, *args: object, **kwargs: object) -> Controller:
        """Create the implementation of ``system``'s class when called on :class:`Controller`.

        (Called with no arguments by ``copy`` and ``pickle`` on an implementation.)
        """
        if cls is Controller:
            system = args[0] if args else kwargs.get("system")
            if not isinstance(system, CooperativeSystem):
                raise TypeError("Controller(system, gains, distribution, internal_demand, "
                                "lqr=None): system must be a CooperativeSystem")
            cls = controller_class(system)
        return super().__new__(cls)

    def __init__(self, system: CooperativeSystem, gains: Gains,
                 distribution: DistributionSettings, internal_demand: Array,
                 lqr: LQRSettings | None = None) -> None:
        cls = system.object_class
        if lqr is not None and cls != "flexible":
            raise ConfigError("controller.lqr", f"the elastic LQR is for flexible objects; this "
                              f"system's class is '{cls}': remove controller.lqr")
        if cls != "rigid" and gains.internal_ki > 0:
            raise ConfigError("controller.gains.internal_ki",
                              f"the internal-wrench integral is for rigid objects; this "
                              f"system's class is '{cls}': leave it 0")
        if cls != "rigid" and np.asarray(internal_demand).size:
            why = "a flexible object (a < d + N)" if cls == "flexible" else \
                "an articulated object (W_s is square)"
            raise ConfigError("controller.internal_demand",
                              f"{why} has no internal wrenches to demand; leave the demand "
                              "empty")
        self.system = system
        self.gains = gains
        # Scalar limits become arrays (a,) / (c,) here, as the config's tau_limit.
        self.settings = distribution.for_system(system)
        if cls != "rigid":   # the rigid class's QP holds the limits itself
            #: The torque and torque-rate limits of the classes without a distribution QP.
            self.limiter = TorqueLimiter(self.settings)
        #: The state estimator and joint-rate filter of :meth:`sense` (None until
        #: :meth:`configure_sensing`, or the first :meth:`sense` builds them).
        self.estimator: KinematicEstimator | None = None
        self.rate_filter: JointRateFilter | None = None
        self._guess: SystemState | None = None
        # The core tick's last out, whose first part is the fit (estimate_guess's source
        # until read; rigid class).
        self._guess_out: Array | None = None
        self._initial_rates: tuple[Array, ...] | None = None

    @property
    def estimate_guess(self) -> SystemState | None:
        """The warm start of the next estimate (None: the nominal state).

        After a tick of the core, the state it fitted, made when first read.
        """
        guess = self._guess
        if guess is None and self._guess_out is not None:
            guess = self._guess = SystemState.of_buffer(
                self._guess_out, self.system.layout.step_slices, self.system.owner_id)
        return guess

    @estimate_guess.setter
    def estimate_guess(self, state: SystemState | None) -> None:
        self._guess, self._guess_out = state, None

    @abstractmethod
    def update(self, t: float, state: SystemState, reference: ReferencePoint) -> TickResult:
        """Return this tick's torques and diagnostics.

        For the measured ``state`` at time ``t`` [s] (each implementation's own law).
        """

    def configure_sensing(self, encoders: Sequence[bool | Sequence[bool]] | None = None,
                          rate_cutoff: float = DEFAULT_RATE_CUTOFF) -> None:
        """Build the state estimator of :meth:`sense` for the cell's encoders.

        Parameters
        ----------
        encoders
            Per arm, one flag or one per joint, True where the encoder is read
            (:func:`~coopctl.control.kinematic_estimate.encoder_mask`); default all.
        rate_cutoff
            Cut-off [Hz] of the joint-rate low-pass (:class:`JointRateFilter
            <coopctl.control.joint_rates.JointRateFilter>`).

        Raises
        ------
        ConfigError
            (``plant.sensors.encoders``) if the read grasps do not determine the
            object's coordinates, naming the arms left out.
        """
        self.estimator = KinematicEstimator(self.system, encoders)
        self.rate_filter = JointRateFilter([arm.n_joints for arm in self.system.arms],
                                           rate_cutoff)
        self.rate_filter.reset(self._initial_rates)

    def reset_estimate(self, state: SystemState | None = None) -> None:
        """Start the estimate over at ``state`` (default the nominal state, at rest).

        The next estimate is warm-started there, and the joint-rate filter's first
        sample gives ``state``'s joint rates (kept for :meth:`configure_sensing` when
        called before it).
        """
        if state is not None:
            self.system.check_state(state)
        self.estimate_guess = state
        self._initial_rates = None if state is None else state.arm_qd
        if self.rate_filter is not None:
            self.rate_filter.reset(self._initial_rates)

    def estimate_state(self, readings: Readings) -> SystemState:
        """Return the state the readings give (the ``oracle`` state when they carry it).

        Otherwise the encoders' estimate (:class:`KinematicEstimator
        <coopctl.control.kinematic_estimate.KinematicEstimator>`, rates from the
        :class:`JointRateFilter
        <coopctl.control.joint_rates.JointRateFilter>`), warm-started at the
        last one; without :meth:`configure_sensing` the first readings' channels set
        the encoder mask (an arm without readings, a NaN joint: off), and the
        estimate starts at :meth:`reset_estimate`'s state.
        """
        if readings.oracle is not None:
            return readings.oracle
        if self.estimator is None or self.rate_filter is None:
            self.configure_sensing(readings_mask(self.system, readings.joint_positions))
        assert self.estimator is not None and self.rate_filter is not None
        rates = self.rate_filter.update(readings.joint_positions, readings.joint_time)
        guess = self.system.nominal_state if self.estimate_guess is None \
            else self.estimate_guess
        state = self.estimator.estimate(readings.joint_positions, rates, guess)
        self.estimate_guess = state
        return state

    def sense(self, t: float, readings: Readings, reference: ReferencePoint) -> TickResult:
        """Return this tick's torques from the cell's sensor readings.

        The state is :meth:`estimate_state`'s, handed to :meth:`update` (the rigid
        class also closes the internal wrench on the wrist sensors).
        """
        return self.update(t, self.estimate_state(readings), reference)

    def motion_task(self, state: SystemState, reference: ReferencePoint) -> Array:
        """Return the commanded object acceleration ``a*`` (d,) [m/s^2, rad/s^2]."""
        err = pose_error(reference.pose, state.pose)
        return np.asarray(reference.acceleration
                          + np.asarray(self.gains.kd) * (reference.twist - state.twist)
                          + np.asarray(self.gains.kp) * err, dtype=float)

    def _limited(self, tau: Array, status: TickStatus, t0: float,
                 estimate: StateEstimate | None = None) -> TickResult:
        """Return the result of a tick whose law gives one torque ``tau`` (a,) [N m].

        The applied torque is the limits QP's solution
        (:class:`~coopctl.control.torque_limits.TorqueLimiter`: the torque box and the
        rate limit); the joints it held at a limit are named.  ``estimate``: the
        observer's, for a controller on sensors.
        """
        limited = self.limiter.apply(tau)
        return TickResult(tau=limited.tau, status=status, internal_wrench=_EMPTY,
                          demand=_EMPTY, active_torque_limits=limited.active,
                          active_wrench_bounds=(), solve_time=time.perf_counter() - t0,
                          estimate=estimate)


def controller_class(system: CooperativeSystem) -> type[Controller]:
    """Return the :class:`Controller` implementation of ``system``'s object class."""
    cls = system.object_class
    if cls == "rigid" and system.n_elastic:
        raise ModelError(
            "a deformable object held with more actuators than coordinates "
            f"(a = {system.n_actuated} > d + N = {system.dim + system.n_elastic}) has no "
            "controller in coopctl yet; keep more elastic coordinates or make joints passive")
    # The rigid and flexible classes' modules build on this one (their base class).
    if cls == "flexible":
        from coopctl.control.flexible_controller import FlexibleController
        return FlexibleController
    if cls == "rigid":
        from coopctl.control.rigid_controller import RigidController
        return RigidController
    return ArticulatedController


class ArticulatedController(Controller):
    """Articulated class (a = d + N, W_s square): the square inverse dynamics.

    The elastic task ``qdd_e* = -Kp_e q_e - Kd_e qd_e - Ki_e int q_e`` is imposed
    with the motion through the inverse dynamics (no freedom is left for a QP;
    the limits QP of :mod:`coopctl.control.torque_limits` bounds the torque it gives).
    """

    def __init__(self, system: CooperativeSystem, gains: Gains,
                 distribution: DistributionSettings, internal_demand: Array,
                 lqr: LQRSettings | None = None) -> None:
        super().__init__(system, gains, distribution, internal_demand, lqr)
        self.internal_demand = np.zeros(0)
        self._integral = np.zeros(system.n_elastic)
        self._t_last: float | None = None

    def update(self, t: float, state: SystemState, reference: ReferencePoint) -> TickResult:
        """Return the square inverse dynamics' torques for both tasks."""
        acc = self.motion_task(state, reference)
        g = self.gains
        t0 = time.perf_counter()
        if self._t_last is not None:
            self._integral += (t - self._t_last) * state.q_e
        self._t_last = t
        qdd = -g.elastic_kp * state.q_e - g.elastic_kd * state.qd_e - g.elastic_ki * self._integral
        tau = self.system.inverse_dynamics(state, acc, elastic_acceleration=qdd)
        return self._limited(tau, TickStatus.SQUARE, t0)

