"""The controller sections of the config schema: QP, gains, LQR, reference."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from coopctl.config.schema.base import StrictSection, number_default, prose
from coopctl.config.schema.objects import ModesConfig
from coopctl.control.controller import Gains
from coopctl.control.distribution_types import DistributionSettings
from coopctl.control.lqr import LQRSettings
from coopctl.control.observer import ObserverSettings


class DistributionConfig(StrictSection):
    """The torque-distribution QP: weights, limits [N m, N or N m] and solver."""

    # Defaults from DistributionSettings.  Differs by design: ``tau_limit`` is
    # config-only (the builder turns it into tau_min/tau_max); DistributionSettings'
    # ``tolerance`` has no key (its default holds) and its ``period`` is 1 /
    # ``controller.rate``; the vectors are lists here, arrays (a or c values) there.
    solver: Literal["proxqp", "osqp"] = Field(
        DistributionSettings.solver,  # type: ignore[arg-type]
        description=prose("""
        QP backend: ``proxqp`` (ProxSuite's dense ProxQP) or ``osqp``, one persistent warm-started
        solver stopped at the caps; the loop refuses any other."""))
    w_internal: float = Field(DistributionSettings.w_internal, description=prose("""
        Weight of the squared internal-wrench error (internal wrench minus ``internal_demand``,
        named basis) in the QP cost, >= 0."""))
    w_effort: float = Field(DistributionSettings.w_effort, description=prose("""
        Weight of the squared torques in the QP cost, >= 0; ``w_effort + w_rate`` must be > 0."""))
    w_rate: float = Field(DistributionSettings.w_rate, description=prose("""
        Weight of the squared torque change from the previous tick in the QP cost, >= 0."""))
    w_motion_slack: float = Field(DistributionSettings.w_motion_slack, description=prose("""
        Weight of the squared motion error once the motion equality, infeasible within the limits,
        is relaxed into the cost (status ``relaxed``), >= 0."""))
    tau_limit: float | list[float] | None = Field(None, description=prose("""
        Symmetric torque limits [N m] (N for a prismatic joint), -tau_limit <= tau <= tau_limit: one
        number for every actuated joint or a values, >= 0; not with ``tau_min``/``tau_max``; None:
        those (unbounded where they are None)."""))
    tau_min: list[float] | None = Field(
        number_default(DistributionSettings.tau_min), description=prose("""
        Lower torque limits [N m] (N for a prismatic joint), one per actuated joint (a values);
        None: unbounded below."""))
    tau_max: list[float] | None = Field(
        number_default(DistributionSettings.tau_max), description=prose("""
        Upper torque limits [N m] (N for a prismatic joint), one per actuated joint (a values);
        None: unbounded above."""))
    wrench_min: list[float] | None = Field(
        number_default(DistributionSettings.wrench_min), description=prose("""
        Lower bound of each grasp-wrench component (arm on object, world axes, about its grasp
        point) [N or N m], c values; None: unbounded."""))
    wrench_max: list[float] | None = Field(
        number_default(DistributionSettings.wrench_max), description=prose("""
        Upper bound of each grasp-wrench component [N or N m], c values; None: unbounded."""))
    rate_limit: float | list[float] | None = Field(
        number_default(DistributionSettings.rate_limit), description=prose("""
        Torque-rate limit [N m/s], one number or a values, > 0: over a control period the torque
        moves at most rate_limit times the period; None: none."""))
    friction: float | None = Field(DistributionSettings.friction, description=prose("""
        Coulomb coefficient of grasps held by friction (planar and point grasps): a linearised cone
        about the grasp frame's x axis (the normal, into the object), > 0; None: no friction
        cone."""))
    min_normal: float = Field(DistributionSettings.min_normal, description=prose("""
        Smallest normal force of a friction grasp [N], >= 0; used with ``friction``."""))
    max_iter: int = Field(DistributionSettings.max_iter, ge=1, description=prose("""
        Iteration cap of one QP solve: OSQP's ADMM iterations, ProxQP's outer ones (at most 200
        inner ones each)."""))
    time_limit: float | None = Field(DistributionSettings.time_limit, gt=0.0, description=prose("""
        CPU-time cap of one tick's QP solves [s], the motion-constrained and relaxed attempts
        together; None: one control period."""))


class GainsConfig(StrictSection):
    """Object-space PD gains [1/s^2, 1/s] and the elastic task's gains."""

    # Defaults from Gains.  ``kp``, ``kd``, ``joint_kp``, ``joint_kd``: a number or a list
    # here, broadcast by the builder to an array (d or a values) there.
    kp: float | list[float] = Field(number_default(Gains.kp), description=prose("""
        Rigid and articulated classes: proportional gain on the pose error [1/s^2], one number or d
        values (one per task direction)."""))
    kd: float | list[float] = Field(number_default(Gains.kd), description=prose("""
        Rigid and articulated classes: derivative gain on the twist error [1/s], one number or d
        values."""))
    elastic_kp: float = Field(Gains.elastic_kp, description=prose("""
        Articulated class: proportional gain of the elastic task qdd_e* = -kp_e q_e - kd_e qd_e -
        ki_e int q_e [1/s^2]."""))
    elastic_kd: float = Field(Gains.elastic_kd, description=prose("""
        Articulated class: derivative gain of the elastic task [1/s]."""))
    elastic_ki: float = Field(Gains.elastic_ki, description=prose("""
        Articulated class: integral gain of the elastic task [1/s^3], removes the deflection a model
        error leaves; below ``elastic_kp * elastic_kd``."""))
    joint_kp: float | list[float] = Field(number_default(Gains.joint_kp), description=prose("""
        Flexible class: proportional gain of the joint PD [N m/rad], one number or a values (one per
        actuated joint)."""))
    joint_kd: float | list[float] = Field(number_default(Gains.joint_kd), description=prose("""
        Flexible class: derivative gain of the joint PD [N m s/rad], one number or a values."""))
    internal_ki: float = Field(Gains.internal_ki, ge=0.0, description=prose("""
        Rigid class on a cell's sensors: integral gain [1/s] on the internal wrench the wrist
        force/torque sensors measure; the QP is given internal_demand + internal_ki * the integral
        of (internal_demand - measured), not integrated on a tick whose QP is not optimal or holds a
        grasp-wrench bound; needs a sensor on every grasp; 0: none."""))


class LQRConfig(StrictSection):
    """The elastic LQR of the flexible class.

    See :func:`coopctl.control.lqr.design_discrete_lqr`: weights on the pose
    error [1/m^2], the twist [s^2/m^2], the elastic energy of the weighted
    ``modes`` (indices from 0; default all), the torque [1/(N m)^2] and its
    increment per tick; re-designed when the reference moves
    ``redesign_distance`` [m or rad] from the last design pose.
    """

    pose_weight: float = Field(LQRSettings.pose_weight, ge=0.0, description=prose("""
        Weight on the pose error [1/m^2, 1/rad^2 on angles]."""))
    velocity_weight: float = Field(LQRSettings.velocity_weight, ge=0.0, description=prose("""
        Weight on the twist [s^2/m^2, s^2/rad^2 on angular rates]."""))
    elastic_weight: float = Field(LQRSettings.elastic_weight, ge=0.0, description=prose("""
        Weight on the elastic energy of the weighted ``modes`` [1/J]."""))
    torque_weight: float = Field(LQRSettings.torque_weight, gt=0.0, description=prose("""
        Weight on the torque [1/(N m)^2]."""))
    rate_weight: float = Field(LQRSettings.rate_weight, ge=0.0, description=prose("""
        Weight on the torque's increment per tick [1/(N m)^2]; > 0 makes the increment the input, so
        the feedback rolls off at high frequency."""))
    modes: list[int] | None = Field(LQRSettings.modes, description=prose("""
        Indices (from 0) of the controller's elastic coordinates whose energy is weighted; None:
        all."""))
    redesign_distance: float = Field(LQRSettings.redesign_distance, gt=0.0, description=prose("""
        Re-design (static equilibrium and LQR) when a component of the reference's pose error from
        the design pose exceeds this [m or rad]."""))
    integral_weight: float = Field(LQRSettings.integral_weight, ge=0.0, description=prose("""
        Weight on the pose error's integral [1/(m^2 s^2)]; 0: no integral."""))


class ObserverConfig(StrictSection):
    """The flexible class's state observer on a cell's sensors (a steady-state Kalman filter).

    See :mod:`coopctl.control.observer`: the process noise it weighs the sensors'
    noise against, the disturbance wrench it estimates and cancels (integral action),
    and the initial estimate's uncertainty.
    """

    torque_noise: float = Field(ObserverSettings.torque_noise, gt=0.0, description=prose("""
        Standard deviation of an unmodelled torque on each actuated joint over a tick [N m]."""))
    acceleration_noise: float = Field(ObserverSettings.acceleration_noise, ge=0.0,
                                      description=prose("""
        Standard deviation of an unmodelled acceleration on every velocity coordinate over a tick
        [m/s^2, rad/s^2, modal units/s^2]: raise it when the model's frequencies differ from the
        cell's."""))
    disturbance_rate: float = Field(ObserverSettings.disturbance_rate, ge=0.0,
                                    description=prose("""
        Random-walk intensity of the disturbance wrench on the object [N/sqrt(s), N m/sqrt(s)]."""))
    disturbance: bool = Field(ObserverSettings.disturbance, description=prose("""
        Estimate a constant disturbance wrench on the object and cancel it (integral action)."""))
    initial_pose_std: float = Field(ObserverSettings.initial_pose_std, gt=0.0,
                                    description="Initial estimate's pose error std [m, rad].")
    initial_elastic_std: float = Field(ObserverSettings.initial_elastic_std, gt=0.0,
                                       description="Initial elastic coordinates' std [modal].")
    initial_twist_std: float = Field(ObserverSettings.initial_twist_std, gt=0.0,
                                     description="Initial twist std [m/s, rad/s].")
    initial_elastic_rate_std: float = Field(ObserverSettings.initial_elastic_rate_std, gt=0.0,
                                            description="Initial elastic rates' std [modal/s].")
    initial_disturbance_std: float = Field(ObserverSettings.initial_disturbance_std, gt=0.0,
                                           description="Initial disturbance std [N, N m].")
    force_model_std: float = Field(ObserverSettings.force_model_std, ge=0.0,
                                   description=prose("""
        The model's error in predicting a wrist force [N], added in quadrature to the sensor's
        noise (the cell's higher modes, which the controller's model lacks)."""))
    moment_model_std: float = Field(ObserverSettings.moment_model_std, ge=0.0,
                                    description=prose("""
        The model's error in predicting a wrist moment [N m], as ``force_model_std``."""))
    strain_model_std: float = Field(ObserverSettings.strain_model_std, ge=0.0,
                                    description=prose("""
        The model's error in predicting a strain gauge's reading [m/m], as
        ``force_model_std``."""))


class ControllerConfig(StrictSection):
    """The controller: rate [Hz], gains, QP and internal-wrench demand (named basis).

    For a flexible object, its own modal basis (``modes``, default the
    object's) and the elastic LQR (``lqr``, none: joint PD hold only).
    """

    rate: float = Field(1000.0, gt=0.0, description=prose("""
        Control rate [Hz]; the period 1 / rate is a whole number of ``plant.dt`` steps and
        ``run.duration`` a whole number of periods."""))
    gains: GainsConfig = Field(GainsConfig(), description="The feedback gains.")
    distribution: DistributionConfig = Field(DistributionConfig(), description=prose("""
        How the rigid class shares the torques (the QP)."""))
    internal_demand: list[float] = Field([], description=prose("""
        Rigid class: the demanded internal wrench, k values in the order of the named basis (two
        full grasps: squeeze, shear [N], bending, torsion [N m]; other grasp sets: squeeze_i_j [N],
        then internal_k); empty: zero. Other classes leave it empty."""))
    modes: ModesConfig | None = Field(None, description=prose("""
        The modal basis of the controller's model; None: the object's ``object.modes`` (a rigid
        object has none)."""))
    lqr: LQRConfig | None = Field(None, description=prose("""
        Flexible class: the elastic LQR; None: the joint PD hold alone."""))
    observer: ObserverConfig = Field(ObserverConfig(), description=prose("""
        Flexible class on a cell's sensors (``plant.sensors.set: cell``): the state observer the
        LQR acts on."""))


class ReferenceConfig(StrictSection):
    """The object's reference: ``hold``, ``minimum_jerk`` to ``goal`` or ``periodic``.

    ``goal`` holds offsets from the nominal pose, in task coordinates [m, rad];
    ``periodic`` moves about the nominal pose.
    """

    type: Literal["hold", "minimum_jerk", "periodic"] = Field("hold", description=prose("""
        ``hold``: stay at the nominal pose; ``minimum_jerk``: from it to ``goal`` from ``start`` in
        ``duration``; ``periodic``: it plus ``amplitude`` sin(2 pi ``frequency`` t)."""))
    goal: list[float] | None = Field(None, description=prose("""
        ``minimum_jerk`` (required): offsets from the nominal pose, d values in task coordinates [m,
        rad] (spatial: a rotation vector in world axes)."""))
    start: float = Field(0.0, ge=0.0, description="``minimum_jerk``: when the motion starts [s].")
    duration: float = Field(1.0, gt=0.0, description="``minimum_jerk``: its duration [s].")
    amplitude: list[float] | None = Field(None, description=prose("""
        ``periodic`` (required): amplitude, d values in task coordinates [m, rad] (spatial rotations
        about a fixed world axis)."""))
    frequency: float = Field(1.0, gt=0.0, description="``periodic``: frequency [Hz].")
