"""What the controller knows of its sensors, and their readings as a function of the state.

:class:`MeasurementSpec` says which channels a cell has (encoders per joint, a wrist
force/torque sensor per grasp, strain gauges at FE nodes of a beam) and their noise;
:func:`measure_model` gives the
readings the controller's own model predicts at a state, and
:func:`linear_measurement` their first-order map on the state deviation, the torque
and a disturbance wrench on the object, which the observer
(:mod:`coopctl.control.observer`) is designed on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopctl.control.linearization import Linearization, perturbed_state
from coopctl.control.readings import Readings, wrench_to_sensor
from coopctl.errors import ConfigError
from coopctl.model.objects.strain import object_strain_rows
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState
from coopctl.model.system import CooperativeSystem


@dataclass(frozen=True)
class MeasurementSpec:
    """The channels of a cell's sensors as the controller knows them.

    Attributes
    ----------
    encoder_mask
        Per arm, per joint (in the arm's joint order), whether its encoder is read.
    ft_grasps
        Per grasp, whether its wrist carries a force/torque sensor.
    encoder_std
        Standard deviation of an encoder reading [rad] (noise and quantisation,
        ``sqrt(noise^2 + resolution^2 / 12)``).
    force_std, torque_std
        Standard deviation of a force [N] and of a moment [N m] reading of the
        force/torque sensors (same composition).
    delay
        Age of a reading when the controller gets it [s] (the sensors' delay; the
        encoders' and the force/torque sensors' must agree).
    rate_cutoff
        Cut-off [Hz] of the first-order low-pass through which the joint rates are
        differentiated from the encoders.
    strain_nodes
        The FE nodes of the strain gauges on the object's top fibre, in their
        readings' order (:mod:`coopctl.model.objects.strain`); empty: none.  They
        share the encoders' delay.
    strain_std
        Standard deviation of a gauge's reading [m/m] (same composition); unused
        without gauges.
    """

    encoder_mask: tuple[tuple[bool, ...], ...]
    ft_grasps: tuple[bool, ...]
    encoder_std: float
    force_std: float
    torque_std: float
    delay: float = 0.0
    rate_cutoff: float = 200.0
    strain_nodes: tuple[int, ...] = ()
    strain_std: float = 1.0

    def __post_init__(self) -> None:
        """Check the noise levels: finite and > 0 (a Kalman filter needs them)."""
        checks = [("encoder_std", "encoders"), ("force_std", "force_torque"),
                  ("torque_std", "force_torque")]
        for name, field in checks + ([("strain_std", "strain_gauges")]
                                     if self.strain_nodes else []):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise ConfigError(f"plant.sensors.{field}",
                                  f"the observer needs a reading noise > 0 ({name} = {v}): "
                                  "give the sensors a noise or a resolution")
        if not np.isfinite(self.delay) or self.delay < 0:
            raise ConfigError("plant.sensors.encoders.delay", f"must be >= 0, got {self.delay}")

    def check(self, system: CooperativeSystem) -> None:
        """Raise ConfigError if the channels do not match ``system``'s arms and grasps."""
        if len(self.encoder_mask) != len(system.arms) or any(
                len(m) != arm.n_joints for m, arm in zip(self.encoder_mask, system.arms,
                                                         strict=True)):
            raise ConfigError("plant.sensors.encoders",
                              "one flag per joint of every arm is needed")
        if len(self.ft_grasps) != len(system.grasps):
            raise ConfigError("plant.sensors.force_torque.grasps",
                              f"one flag per grasp ({len(system.grasps)}) is needed")
        if self.strain_nodes:   # raises for an object without a beam's fibres
            object_strain_rows(system.obj, self.strain_nodes)

    def noise_std(self, system: CooperativeSystem, force_floor: float = 0.0,
                  moment_floor: float = 0.0, strain_floor: float = 0.0) -> Array:
        """Return the standard deviation of every reading of :meth:`vector`'s order.

        ``force_floor`` [N] and ``moment_floor`` [N m] are added in quadrature to the
        force/torque channels, ``strain_floor`` [m/m] to the strain gauges' (``strain_std``,
        the last rows): the model's own error in predicting them.
        """
        enc = [self.encoder_std] * sum(sum(m) for m in self.encoder_mask)
        forces, moments = (2, 1) if system.dim == 3 else (3, 3)   # (fx, fy, mz) planar
        force = float(np.hypot(self.force_std, force_floor))
        moment = float(np.hypot(self.torque_std, moment_floor))
        wrench = [force] * forces + [moment] * moments
        strains = [float(np.hypot(self.strain_std, strain_floor))] * len(self.strain_nodes)
        return np.array(enc + wrench * sum(self.ft_grasps) + strains, dtype=float)

    def vector(self, readings: Readings) -> Array:
        """Return the readings the spec has, stacked: encoders by arm, wrenches, strains."""
        parts = []
        for q, mask in zip(readings.joint_positions, self.encoder_mask, strict=True):
            if any(mask):
                if q is None:
                    raise ConfigError("plant.sensors.encoders",
                                      "an arm the observer reads has no encoder readings")
                parts.append(np.asarray(q, dtype=float)[list(np.flatnonzero(mask))])
        for w, on in zip(readings.wrist_wrenches, self.ft_grasps, strict=True):
            if on:
                if w is None:
                    raise ConfigError("plant.sensors.force_torque",
                                      "a wrist the observer reads has no force/torque reading")
                parts.append(np.asarray(w, dtype=float))
        if self.strain_nodes:
            eps = readings.strains
            if eps is None or np.shape(eps) != (len(self.strain_nodes),):
                raise ConfigError("plant.sensors.strain_gauges",
                                  f"the observer reads {len(self.strain_nodes)} strain gauges "
                                  f"and the readings have "
                                  f"{'none' if eps is None else np.size(eps)}")
            parts.append(np.asarray(eps, dtype=float))
        return np.concatenate(parts) if parts else np.zeros(0)


def measure_model(system: CooperativeSystem, spec: MeasurementSpec, state: SystemState,
                  tau: Array, wrench: Array) -> Array:
    """Return the readings ``system`` predicts at ``state`` (:meth:`MeasurementSpec.vector`).

    Parameters
    ----------
    system, spec
        The controller's model and its channels.
    state
        A consistent state.
    tau
        The actuated joints' torque (a,) [N m].
    wrench
        A disturbance wrench on the object at R_p's origin, world axes (d,) [N, N m].

    Returns
    -------
    numpy.ndarray
        Encoder positions of the read joints [rad], then each sensed grasp's wrench in
        its sensor's frame (the arm's grasp frame) [N, N m], then the gauges' strains
        ``S q_e`` [m/m] on ``system``'s object (its FE and its own modal basis).
    """
    parts = [q[list(np.flatnonzero(m))] for q, m in
             zip(state.arm_q, spec.encoder_mask, strict=True) if any(m)]
    if any(spec.ft_grasps):
        push = np.zeros(system.dim + system.n_elastic)
        push[:system.dim] = wrench
        forces = system.direct_dynamics(state, tau, None, push).grasp_wrenches
        for k, g in enumerate(system.grasps):
            if spec.ft_grasps[k]:
                arm = system.arms[g.arm]
                rot = arm.grasp_placement(state.arm_q[g.arm]).rotation
                parts.append(wrench_to_sensor(system.selections[k] @ forces[k], rot))
    if spec.strain_nodes:
        parts.append(object_strain_rows(system.obj, spec.strain_nodes) @ state.q_e)
    return np.concatenate(parts) if parts else np.zeros(0)


@dataclass(frozen=True)
class LinearMeasurement:
    """``y = y0 + C dx + D (tau - tau0) + E w`` about a linearisation point.

    Attributes
    ----------
    y0
        The readings at the point (ny,).
    C
        On the state deviation (ny, 2(d+N)) (:mod:`coopctl.control.linearization`'s
        coordinates).
    D
        On the torque (ny, a) [per N m].
    E
        On the disturbance wrench on the object (ny, d).
    """

    y0: Array
    C: Array
    D: Array
    E: Array


def linear_measurement(system: CooperativeSystem, spec: MeasurementSpec, lin: Linearization,
                       step: float = 1e-6) -> LinearMeasurement:
    """Linearise :func:`measure_model` about ``lin``'s point, by central differences.

    The readings are linear in the torque and the wrench at a fixed state (their
    differences are exact to round-off); the state columns are central differences
    over the perturbed closed-chain state
    (:func:`~coopctl.control.linearization.perturbed_state`, step ``step``).
    """
    st, tau0 = lin.state, lin.tau
    d = system.dim
    w0 = np.zeros(d)

    def at(s: SystemState, tau: Array, w: Array) -> Array:
        return measure_model(system, spec, s, tau, w)

    y0 = at(st, tau0, w0)
    nx = 2 * (d + system.n_elastic)
    c = np.zeros((y0.size, nx))
    for j in range(nx):
        e = np.zeros(nx)
        e[j] = step
        c[:, j] = (at(perturbed_state(system, st, e), tau0, w0)
                   - at(perturbed_state(system, st, -e), tau0, w0)) / (2 * step)
    eye_a, eye_d = np.eye(system.n_actuated), np.eye(d)
    dmat = np.column_stack([(at(st, tau0 + eye_a[i], w0) - at(st, tau0 - eye_a[i], w0)) / 2
                            for i in range(system.n_actuated)])
    emat = np.column_stack([(at(st, tau0, eye_d[i]) - at(st, tau0, -eye_d[i])) / 2
                            for i in range(d)])
    return LinearMeasurement(y0, c, dmat, emat)
