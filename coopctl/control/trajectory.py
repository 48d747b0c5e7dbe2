"""Reference trajectories of the object frame R_p: hold, minimum jerk, periodic.

Each reference gives, at time t, the pose (planar (x, y, theta) or 4x4), the
twist and its time derivative (world axes, the origin's velocity and
acceleration, task coordinates).  Poses move by the one retraction of
:class:`coopctl.model.pose.Pose` (``R+ = exp(w^) R``, ``p+ = p + v``, world axes):
a minimum-jerk move is ``start.retract(s(t) delta)`` with ``delta = goal - start``
(world axes, ``log(R1 R0^T)`` for the rotation), whose twist is ``delta sdot``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from coopctl.errors import ConfigError
from coopctl.model.pose import Pose
from coopctl.model.spatial import Array


def _dim(pose: Array) -> int:
    """Task dimension of a pose array: 3 for (x, y, theta), else 6 (4x4 matrix)."""
    return 3 if np.shape(pose) == (3,) else 6


#: Field metadata of a reference's setting that must be positive (a duration [s], a
#: frequency [Hz]), checked when the reference is made (:class:`_CheckedReference`).
_POSITIVE = {"positive": True}


@dataclass(frozen=True)
class _CheckedReference:
    """Base of the references: checks at construction the settings marked :data:`_POSITIVE`."""

    def __post_init__(self) -> None:
        """Raise a ConfigError at ``reference.<name>`` for a marked setting not > 0."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.metadata.get("positive") and not value > 0:
                raise ConfigError(f"reference.{f.name}", f"must be positive, got {value}")


@dataclass(frozen=True)
class ReferencePoint:
    """Pose, twist (d,) and acceleration (d,) of the reference at one time."""

    pose: Array
    twist: Array
    acceleration: Array


def _minjerk(tau: float) -> tuple[float, float, float]:
    """s, ds/dtau, d2s/dtau2 of 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1]."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


@dataclass(frozen=True)
class MinimumJerk(_CheckedReference):
    """Point to point from ``start`` to ``goal`` in ``duration`` [s] from ``t0`` [s].

    ``start`` and ``goal`` are poses: (x, y, theta) planar or 4x4 spatial.
    """

    start: Array
    goal: Array
    t0: float
    duration: float = field(metadata=_POSITIVE)

    def at(self, t: float) -> ReferencePoint:
        """Return the reference at time ``t`` [s]."""
        s, ds, dds = _minjerk((t - self.t0) / self.duration)
        ds, dds = ds / self.duration, dds / self.duration**2
        d = _dim(self.start)
        start = Pose.of(self.start, d)
        delta = Pose.of(self.goal, d).minus(start, wrap=False)
        return ReferencePoint(start.retract(s * delta).array(), ds * delta, dds * delta)


@dataclass(frozen=True)
class Hold:
    """Stay at ``pose``."""

    pose: Array

    def at(self, t: float) -> ReferencePoint:
        """Return the reference at time ``t`` [s] (constant)."""
        d = _dim(self.pose)
        return ReferencePoint(np.asarray(self.pose, float), np.zeros(d), np.zeros(d))


def pose_error(reference: Array, pose: Array) -> Array:
    """Error ``reference - pose`` on SE(2)/SE(3) in world axes, shape (d,).

    Planar: (dx, dy, wrapped dtheta).  Spatial: (p_ref - p, log(R_ref R^T)).
    """
    d = _dim(reference)
    if d == 3 and np.shape(pose) == (3,):
        # Pose.minus of two (x, y, theta) arrays, its operations on plain floats (the
        # same numbers) without building the two Poses.
        r, p = np.asarray(reference, dtype=float), np.asarray(pose, dtype=float)
        dtheta = (float(r[2]) - float(p[2]) + math.pi) % (2 * math.pi) - math.pi
        return np.array([r[0] - p[0], r[1] - p[1], dtheta])
    return Pose.of(reference, d).minus(pose)


@dataclass(frozen=True)
class Periodic(_CheckedReference):
    """A smooth periodic path about ``center``: ``center + amplitude sin(2 pi f t)``.

    ``amplitude`` (d,) in task coordinates [m, rad]; spatial rotations are
    ``exp(amplitude_w sin(2 pi f t)) R_center`` (world axes, fixed axis).
    """

    center: Array
    amplitude: Array
    frequency: float = field(metadata=_POSITIVE)

    def at(self, t: float) -> ReferencePoint:
        """Return the reference at time ``t`` [s]."""
        w = 2 * np.pi * self.frequency
        s, ds, dds = np.sin(w * t), w * np.cos(w * t), -w * w * np.sin(w * t)
        amp = np.asarray(self.amplitude, float)
        pose = Pose.of(self.center, _dim(self.center)).retract(s * amp)
        return ReferencePoint(pose.array(), ds * amp, dds * amp)
