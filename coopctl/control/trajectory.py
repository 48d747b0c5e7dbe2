"""Reference trajectories of the object frame R_p: hold, minimum jerk, periodic.

Each reference gives, at time t, the pose (planar (x, y, theta) or 4x4), the
twist and its time derivative (world axes, the origin's velocity and
acceleration, task coordinates).  Rotations are interpolated on SO(3):
``R(t) = R0 exp(s(t) phi)`` with ``phi = log(R0^T R1)``, whose world angular
velocity is ``R0 phi sdot``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from coopctl.errors import ConfigError
from coopctl.model.spatial import Array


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
class MinimumJerk:
    """Point to point from ``start`` to ``goal`` in ``duration`` [s] from ``t0`` [s].

    ``start`` and ``goal`` are poses: (x, y, theta) planar or 4x4 spatial.
    """

    start: Array
    goal: Array
    t0: float
    duration: float

    def __post_init__(self) -> None:
        """Check that the duration is positive."""
        if not self.duration > 0:
            raise ConfigError("reference.duration", f"must be positive, got {self.duration}")

    def at(self, t: float) -> ReferencePoint:
        """Return the reference at time ``t`` [s]."""
        s, ds, dds = _minjerk((t - self.t0) / self.duration)
        ds, dds = ds / self.duration, dds / self.duration**2
        start, goal = np.asarray(self.start, float), np.asarray(self.goal, float)
        if start.shape == (3,):
            delta = goal - start
            return ReferencePoint(start + s * delta, ds * delta, dds * delta)
        r0, r1 = start[:3, :3], goal[:3, :3]
        phi = pin.log3(r0.T @ r1)
        dp = goal[:3, 3] - start[:3, 3]
        pose = np.eye(4)
        pose[:3, :3] = r0 @ pin.exp3(s * phi)
        pose[:3, 3] = start[:3, 3] + s * dp
        w = r0 @ phi
        return ReferencePoint(pose, np.concatenate([ds * dp, ds * w]),
                              np.concatenate([dds * dp, dds * w]))


@dataclass(frozen=True)
class Hold:
    """Stay at ``pose``."""

    pose: Array

    def at(self, t: float) -> ReferencePoint:
        """Return the reference at time ``t`` [s] (constant)."""
        d = 3 if np.asarray(self.pose).shape == (3,) else 6
        return ReferencePoint(np.asarray(self.pose, float), np.zeros(d), np.zeros(d))


def pose_error(reference: Array, pose: Array) -> Array:
    """Error ``reference - pose`` on SE(2)/SE(3) in world axes, shape (d,).

    Planar: (dx, dy, wrapped dtheta).  Spatial: (p_ref - p, log(R_ref R^T)).
    """
    ref, cur = np.asarray(reference, float), np.asarray(pose, float)
    if ref.shape == (3,):
        e = ref - cur
        e[2] = (e[2] + np.pi) % (2 * np.pi) - np.pi
        return e
    return np.concatenate([ref[:3, 3] - cur[:3, 3], pin.log3(ref[:3, :3] @ cur[:3, :3].T)])


@dataclass(frozen=True)
class Periodic:
    """A smooth periodic path about ``center``: ``center + amplitude sin(2 pi f t)``.

    ``amplitude`` (d,) in task coordinates [m, rad]; spatial rotations are
    ``exp(amplitude_w sin(2 pi f t)) R_center`` (world axes, fixed axis).
    """

    center: Array
    amplitude: Array
    frequency: float

    def __post_init__(self) -> None:
        """Check that the frequency is positive."""
        if not self.frequency > 0:
            raise ConfigError("reference.frequency", f"must be positive, got {self.frequency}")

    def at(self, t: float) -> ReferencePoint:
        """Return the reference at time ``t`` [s]."""
        w = 2 * np.pi * self.frequency
        s, ds, dds = np.sin(w * t), w * np.cos(w * t), -w * w * np.sin(w * t)
        amp = np.asarray(self.amplitude, float)
        center = np.asarray(self.center, float)
        if center.shape == (3,):
            return ReferencePoint(center + s * amp, ds * amp, dds * amp)
        pose = np.eye(4)
        pose[:3, :3] = pin.exp3(s * amp[3:]) @ center[:3, :3]
        pose[:3, 3] = center[:3, 3] + s * amp[:3]
        return ReferencePoint(pose, ds * amp, dds * amp)
