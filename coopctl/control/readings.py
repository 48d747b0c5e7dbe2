"""What a cell's sensors give the controller at one tick: :class:`Readings`.

The plant produces them (:class:`coopctl.sim.sensors.SensorBank`); a controller sees
nothing else.  Each channel carries the time at which it was sampled, so a
controller knows how old it is (its sensor's delay plus the hold of its sample
rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopctl.model.spatial import Array
from coopctl.model.state import SystemState


@dataclass(frozen=True)
class Readings:
    """One tick's sensor readings.

    Attributes
    ----------
    t
        The controller's time when the readings are taken [s].
    joint_positions
        Per arm, the encoder readings of all its joints (m_i,) [rad, m for a prismatic
        joint] (passive joints included), in the arm's joint order; None for an arm
        whose encoders are off.
    joint_time
        The time [s] at which the encoders were sampled (``t`` less their delay and
        their sample hold); NaN without encoders.
    wrist_wrenches
        Per grasp, the wrist force/torque sensor's reading in its own frame (the
        arm's grasp frame, about the grasp point): planar (fx, fy, mz) (3,), spatial
        (fx, fy, fz, mx, my, mz) (6,) [N, N m], the wrench the arm applies on the
        object; None for a grasp without a sensor.
    wrench_time
        The time [s] at which the force/torque sensors were sampled; NaN without them.
    joint_torques
        Per arm, the joint torque sensors' readings of its actuated joints (a_i,)
        [N m]; None for an arm without them.
    oracle
        The plant's own state (only with the ``oracle`` sensor set, for comparison
        studies; None for a cell's sensors).  Delayed and noisy as the ``oracle`` set
        is configured.
    strains
        The strain gauges' readings (n_gauges,) [m/m], in the order of their spec's
        nodes: each the axial strain of the beam's top fibre (+c_y along R_p's y) at its
        FE node; None without gauges.
    strain_time
        The time [s] at which the gauges were sampled; NaN without them.
    """

    t: float
    joint_positions: tuple[Array | None, ...]
    joint_time: float
    wrist_wrenches: tuple[Array | None, ...]
    wrench_time: float
    joint_torques: tuple[Array | None, ...] = ()
    oracle: SystemState | None = None
    strains: Array | None = None
    strain_time: float = math.nan

    @property
    def is_oracle(self) -> bool:
        """Whether these readings are the plant's own state (the ``oracle`` set)."""
        return self.oracle is not None


def wrench_to_sensor(wrench: Array, rotation: Array) -> Array:
    """Return a world-axes wrench as a sensor in a frame of ``rotation`` reads it.

    Parameters
    ----------
    wrench
        About the sensor's point, world axes: planar (fx, fy, mz) (3,) or spatial
        (fx, fy, fz, mx, my, mz) (6,) [N, N m].
    rotation
        The sensor frame's orientation in the world (3, 3) (planar: a rotation about z,
        possibly composed with a half turn about an in-plane axis).

    Returns
    -------
    numpy.ndarray
        The same wrench in the sensor's axes, same shape: ``(R^T f, R^T m)``, planar
        the in-plane force and the moment about z.
    """
    return _rotate(wrench, np.asarray(rotation, dtype=float).T)


def wrench_to_world(reading: Array, rotation: Array) -> Array:
    """Return a sensor's reading in world axes (the inverse of :func:`wrench_to_sensor`).

    Parameters
    ----------
    reading
        In the sensor's axes, about its point, planar (3,) or spatial (6,) [N, N m].
    rotation
        The sensor frame's orientation in the world (3, 3).
    """
    return _rotate(reading, np.asarray(rotation, dtype=float))


def _rotate(wrench: Array, rot: Array) -> Array:
    """Return ``(rot f, rot m)`` of a planar (3,) or spatial (6,) wrench ``(f, m)``."""
    w = np.asarray(wrench, dtype=float)
    if w.shape == (6,):
        return np.concatenate([rot @ w[:3], rot @ w[3:]])
    force = rot @ np.array([w[0], w[1], 0.0])
    moment = rot @ np.array([0.0, 0.0, w[2]])
    return np.array([force[0], force[1], moment[2]])
