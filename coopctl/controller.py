"""The control tick for a redundantly held rigid object, and the closed loop.

Each tick (``Controller.update``): read the state; object motion task
``a* = a_ref + Kd (V_ref - V) + Kp e(pose)`` with the pose error on
SE(2)/SE(3) (world axes); internal-wrench demand in the named basis; the QP of
:mod:`coopctl.distribution` shares the torques between them under the limits.
The flexible and articulated classes (elastic LQR, imposed elastic
accelerations) are not handled here yet.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ._spatial import Array
from .distribution import DistributionResult, DistributionSettings, TorqueDistributor
from .errors import ConfigError, ModelError
from .plant import Plant
from .system import CooperativeSystem, SystemState
from .trajectory import ReferencePoint, pose_error


class Reference(Protocol):
    """Anything with ``at(t) -> ReferencePoint``."""

    def at(self, t: float) -> ReferencePoint:
        """The reference at time ``t`` [s]."""


@dataclass(frozen=True)
class Gains:
    """Object-space PD gains: stiffness ``kp`` [1/s^2] and damping ``kd`` [1/s], per
    task direction (d,) or one number for all."""

    kp: float | Array = 400.0
    kd: float | Array = 40.0

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            v = np.asarray(getattr(self, name), dtype=float)
            if np.any(v < 0) or not np.all(np.isfinite(v)):
                raise ConfigError(f"controller.gains.{name}", f"must be finite and >= 0, got {v}")


class Controller:
    """Computed torque in object space with QP torque distribution (rigid objects).

    Parameters
    ----------
    system
        The controller's model.
    gains
        Object-space PD gains.
    distribution
        QP weights, limits and solver.
    internal_demand
        Demanded internal wrench in the system's named basis (k,), or a
        function of time returning it.
    """

    def __init__(self, system: CooperativeSystem, gains: Gains,
                 distribution: DistributionSettings, internal_demand: Array) -> None:
        if system.object_class != "rigid" or system.n_elastic:
            raise ModelError(
                f"Controller handles redundantly held rigid objects; this system's class is "
                f"'{system.object_class}' (the elastic LQR loop is not built yet)")
        self.system = system
        self.gains = gains
        self.distributor = TorqueDistributor(system, distribution)
        k = len(system.internal_basis(system.nominal_state).names)
        demand = np.asarray(internal_demand, dtype=float)
        if demand.shape != (k,):
            raise ConfigError("controller.internal_demand",
                              f"{demand.size} values for the {k} internal directions "
                              f"{system.internal_basis(system.nominal_state).names}")
        self.internal_demand = demand
        self.last: DistributionResult | None = None

    def update(self, t: float, state: SystemState, reference: ReferencePoint) -> Array:
        """Torques (a,) [N m] for this tick."""
        err = pose_error(reference.pose, state.pose)
        acc = (reference.acceleration + np.asarray(self.gains.kd) * (reference.twist - state.twist)
               + np.asarray(self.gains.kp) * err)
        res = self.distributor.solve(state, acc, self.internal_demand)
        self.last = res
        return res.tau


@dataclass
class ClosedLoopResult:
    """Time series (one row a tick) and summary metrics of a closed-loop run."""

    t: list[float] = field(default_factory=list)
    pose_error: list[Array] = field(default_factory=list)
    tau: list[Array] = field(default_factory=list)
    internal_wrench: list[Array] = field(default_factory=list)
    internal_demand: list[Array] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    solve_time: list[float] = field(default_factory=list)
    tick_time: list[float] = field(default_factory=list)
    active_torque_limits: list[tuple[int, ...]] = field(default_factory=list)
    active_wrench_bounds: list[tuple[int, ...]] = field(default_factory=list)

    def metrics(self) -> dict[str, object]:
        """Summary: RMS pose error per direction, worst torque, QP statuses, tick times."""
        e = np.asarray(self.pose_error)
        tau = np.asarray(self.tau)
        limits = sorted({i for a in self.active_torque_limits for i in a})
        bounds = sorted({i for a in self.active_wrench_bounds for i in a})
        return {
            "pose_rms": np.sqrt(np.mean(e**2, axis=0)).tolist(),
            "pose_max": np.abs(e).max(axis=0).tolist(),
            "tau_max": np.abs(tau).max(axis=0).tolist(),
            "qp_status": {s: self.status.count(s) for s in set(self.status)},
            "active_torque_limits": limits,
            "active_wrench_bounds": bounds,
            "solve_time_median": float(np.median(self.solve_time)),
            "tick_time_median": float(np.median(self.tick_time)),
        }


def run_closed_loop(plant: Plant, controller: Controller, reference: Reference,
                    duration: float, dt: float) -> ClosedLoopResult:
    """Close the loop: each tick the controller reads the plant's state, the torque is
    held for ``dt`` [s] (zero-order hold)."""
    out = ClosedLoopResult()
    for _ in range(int(round(duration / dt))):
        t = plant.t
        ref = reference.at(t)
        t0 = time.perf_counter()
        tau = controller.update(t, plant.state, ref)
        out.tick_time.append(time.perf_counter() - t0)
        res = controller.last
        assert res is not None
        out.t.append(t)
        out.pose_error.append(pose_error(ref.pose, plant.state.pose))
        out.tau.append(tau.copy())
        out.internal_wrench.append(res.internal_wrench)
        out.internal_demand.append(res.demand)
        out.status.append(res.status)
        out.solve_time.append(res.solve_time)
        out.active_torque_limits.append(res.active_torque_limits)
        out.active_wrench_bounds.append(res.active_wrench_bounds)
        plant.step(tau, dt)
    return out
