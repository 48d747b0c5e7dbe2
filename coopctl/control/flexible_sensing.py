"""The flexible class on a cell's sensors: the observer's design point and its tick.

:func:`design_sensed` adds to a flexible design point the steady-state Kalman filter
of :mod:`coopctl.control.observer` (designed on the controller's open-loop model at
the design point, the readings of :class:`MeasurementSpec`) and the map that cancels
the estimated disturbance wrench.  :class:`SensedLoop` runs a tick: the collocated
joint loop on the actuated joints' own encoder readings (rates differentiated from
them through a first-order low-pass), the LQR on the observer's estimate predicted
to the present, and the disturbance's cancellation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopctl.control.linearization import Linearization
from coopctl.control.measurement_model import MeasurementSpec, linear_measurement
from coopctl.control.observer import (
    KalmanDesign,
    ObserverSettings,
    StateObserver,
    design_observer,
)
from coopctl.control.readings import Readings
from coopctl.errors import ConfigError
from coopctl.model import linalg
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem


@dataclass(frozen=True)
class SensedDesign:
    """What a flexible design point needs to run on sensors.

    Attributes
    ----------
    kalman
        The observer's filter at the design point.
    wrench_torque
        The torque (a, d) [N m per N, N m] that cancels a unit disturbance wrench on
        the object (rigid rows of ``W_s``, minimum norm): ``tau_w = wrench_torque w``.
    """

    kalman: KalmanDesign
    wrench_torque: Array


def design_sensed(system: CooperativeSystem, lin: Linearization, spec: MeasurementSpec,
                  settings: ObserverSettings, period: float) -> SensedDesign:
    """Design the observer and the disturbance cancellation at ``lin``'s point.

    Parameters
    ----------
    system
        The controller's model.
    lin
        Its open-loop linearisation at the design point (``u`` the whole torque).
    spec
        The sensors the controller reads.
    settings
        The observer's process noise.
    period
        The control period [s].
    """
    spec.check(system)
    meas = linear_measurement(system, spec, lin)
    tm = system.terms(lin.state)
    d, m = system.dim, system.dim + system.n_elastic
    b_wrench = np.zeros((2 * m, d))
    b_wrench[m:] = linalg.cho_solve(linalg.cho_factor(tm.M_sys), np.eye(m)[:, :d])
    noise = spec.noise_std(system, settings.force_model_std, settings.moment_model_std,
                           settings.strain_model_std)
    kalman = design_observer(lin, b_wrench, meas, noise, settings, period)
    cancel = -np.linalg.pinv(tm.W_s[:d]) if settings.disturbance \
        else np.zeros((system.n_actuated, d))
    return SensedDesign(kalman, np.asarray(cancel, dtype=float))


class JointRates:
    """Joint rates differentiated from encoder readings through a first-order low-pass.

    ``v_k = v_{k-1} + alpha ((q_k - q_{k-1}) / dt - v_{k-1})`` with
    ``alpha = 1 - exp(-2 pi f_c dt)`` for a new sample ``dt`` after the last; a
    repeated sample (same time) keeps the rate.

    Parameters
    ----------
    cutoff
        The low-pass cut-off [Hz].
    size
        The number of joints.
    """

    def __init__(self, cutoff: float, size: int) -> None:
        if not np.isfinite(cutoff) or cutoff <= 0:
            raise ConfigError("joint-rate filter cutoff (MeasurementSpec.rate_cutoff)",
                              f"must be finite and > 0 Hz, got {cutoff}")
        self.cutoff = float(cutoff)
        self.rate = np.zeros(size)
        self._last: tuple[float, Array] | None = None
        self._dt, self._alpha = 0.0, 0.0

    def update(self, t_sample: float, q: Array) -> Array:
        """Return the filtered rates (size,) [rad/s] after the reading ``q`` at ``t_sample``."""
        if self._last is None:
            self._last = (t_sample, np.array(q, dtype=float))
            return self.rate
        t0, q0 = self._last
        dt = t_sample - t0
        if dt > 0:
            if dt != self._dt:   # the filter's factor, once per sample interval
                self._dt, self._alpha = dt, 1.0 - np.exp(-2.0 * np.pi * self.cutoff * dt)
            alpha = self._alpha
            self.rate = self.rate + alpha * ((q - q0) / dt - self.rate)
            self._last = (t_sample, np.array(q, dtype=float))
        return self.rate


def _encoder_off(arm: str) -> ConfigError:
    """Return the error of an actuated joint without its encoder on ``arm``."""
    return ConfigError("plant.sensors.encoders.off",
                       f"arm '{arm}' has an actuated joint without its encoder: the joint "
                       "loop needs every actuated joint's")


class SensedLoop:
    """The sensed part of a flexible controller's tick (its state across ticks).

    Parameters
    ----------
    system
        The controller's model.
    spec
        The sensors it reads.
    """

    def __init__(self, system: CooperativeSystem, spec: MeasurementSpec) -> None:
        self.system = system
        self.spec = spec
        self._actuated = [np.asarray(arm.actuated_indices) for arm in system.arms]
        spec.check(system)
        for mask, idx, arm in zip(spec.encoder_mask, self._actuated, system.arms,
                                  strict=True):
            if not all(mask[i] for i in idx):   # refused before the first tick
                raise _encoder_off(arm.name)
        self.rates = JointRates(spec.rate_cutoff, system.n_actuated)
        self.observer: StateObserver | None = None
        # Which readings the observer stacks (spec.vector's order), as index arrays.
        self._enc = [(i, np.flatnonzero(m)) for i, m in enumerate(spec.encoder_mask) if any(m)]
        self._ft = [k for k, on in enumerate(spec.ft_grasps) if on]
        self._n_strain = len(spec.strain_nodes)

    def vector(self, readings: Readings) -> Array:
        """Return the readings the observer stacks (:meth:`MeasurementSpec.vector`)."""
        try:
            parts = [readings.joint_positions[i][idx]   # type: ignore[index]
                     for i, idx in self._enc]
            parts += [readings.wrist_wrenches[k] for k in self._ft]
            if self._n_strain:
                if readings.strains is None or readings.strains.shape != (self._n_strain,):
                    return self.spec.vector(readings)   # raises, naming the gauges
                parts.append(readings.strains)
            return np.concatenate(parts)
        except (TypeError, ValueError):   # a channel missing: the spec says which
            return self.spec.vector(readings)

    def joints(self, readings: Readings) -> tuple[Array, Array]:
        """Return the actuated joints' encoder positions and filtered rates (a,), (a,).

        Raises
        ------
        ConfigError
            If an actuated joint's encoder is off (the joint loop needs it).
        """
        parts = []
        for q, idx, arm in zip(readings.joint_positions, self._actuated, self.system.arms,
                               strict=True):
            if idx.size == 0:
                continue
            if q is None:
                raise _encoder_off(arm.name)
            parts.append(q[idx])
        q_a = np.concatenate(parts)
        if not linalg.all_finite(q_a):
            bad = [arm.name for q, idx, arm in zip(readings.joint_positions, self._actuated,
                                                   self.system.arms, strict=True)
                   if idx.size and q is not None and not np.isfinite(q[idx]).all()]
            raise _encoder_off(bad[0])
        return q_a, self.rates.update(readings.joint_time, q_a)

    def start(self, design: SensedDesign, initial: Array | None = None) -> None:
        """Start (or restart, at a new design point) the observer from ``initial``."""
        self.observer = StateObserver(design.kalman, initial,
                                      compiled=self.system.uses_compiled)

    def estimate(self, readings: Readings) -> Array:
        """Return the observer's estimate of ``z = [dx; w]`` now (nz,)."""
        assert self.observer is not None
        if any(self.spec.ft_grasps) and readings.wrench_time != readings.joint_time:
            raise ConfigError("plant.sensors.force_torque.delay",
                              f"the force/torque sensors were sampled at "
                              f"{readings.wrench_time:.6g} s and the encoders at "
                              f"{readings.joint_time:.6g} s: the observer fuses readings of "
                              "one instant; give both the same delay and rate")
        if self._n_strain and readings.strain_time != readings.joint_time:
            raise ConfigError("plant.sensors.strain_gauges.delay",
                              f"the strain gauges were sampled at {readings.strain_time:.6g} s "
                              f"and the encoders at {readings.joint_time:.6g} s: the observer "
                              "fuses readings of one instant; give both the same delay and rate")
        return self.observer.estimate(readings.t, self.vector(readings), readings.joint_time)
