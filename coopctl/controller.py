"""The control tick, and the closed loop around a plant.

Each tick (``Controller.update``): read the state; object motion task
``a* = a_ref + Kd (V_ref - V) + Kp e(pose)`` with the pose error on
SE(2)/SE(3) (world axes).  Then, by object class:

* rigid (a > d): internal-wrench demand in the named basis, and the QP of
  :mod:`coopctl.distribution` shares the torques under the limits;
* articulated (a = d + N, W_s square): the elastic task
  ``qdd_e* = -Kp_e q_e - Kd_e qd_e`` is imposed with the motion through the
  inverse dynamics (no freedom is left for a QP; limits are only checked).

The flexible class (elastic LQR) is not handled here yet.  A plant whose modal
basis differs from the controller's (mismatch) is read through the
mass-weighted projection of its deformation on the controller's shapes
(:class:`ModalProjection`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
import pinocchio as pin

from ._spatial import Array
from .config import (
    ControllerConfig,
    ReferenceConfig,
    SystemConfig,
    apply_mismatch,
    build_system,
    load_config,
)
from .distribution import DistributionResult, DistributionSettings, TorqueDistributor
from .errors import ConfigError, ModelError, SingularConfigurationError, UnreachableGraspError
from .plant import Plant
from .system import CooperativeSystem, SystemState
from .trajectory import Hold, MinimumJerk, Periodic, ReferencePoint, pose_error


class Reference(Protocol):
    """Anything with ``at(t) -> ReferencePoint``."""

    def at(self, t: float) -> ReferencePoint:
        """The reference at time ``t`` [s]."""


@dataclass(frozen=True)
class Gains:
    """Gains: object space ``kp`` [1/s^2], ``kd`` [1/s] per task direction (d,) or one
    number; elastic task ``elastic_kp`` [1/s^2], ``elastic_kd`` [1/s] and integral
    ``elastic_ki`` [1/s^3] (removes the static deflection a model error leaves;
    stable for ``elastic_ki < elastic_kp * elastic_kd``)."""

    kp: float | Array = 400.0
    kd: float | Array = 40.0
    elastic_kp: float = 400.0
    elastic_kd: float = 40.0
    elastic_ki: float = 0.0

    def __post_init__(self) -> None:
        if self.elastic_ki >= self.elastic_kp * self.elastic_kd and self.elastic_ki > 0:
            raise ConfigError("controller.gains.elastic_ki",
                              f"{self.elastic_ki} makes the elastic task unstable; keep it below "
                              f"elastic_kp * elastic_kd = {self.elastic_kp * self.elastic_kd}")
        for name in ("kp", "kd", "elastic_kp", "elastic_kd", "elastic_ki"):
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
        cls = system.object_class
        if cls == "flexible" or (cls == "rigid" and system.n_elastic):
            raise ModelError(
                f"Controller handles rigid and articulated objects; this system's class is "
                f"'{cls}' (the elastic LQR loop is not built yet)")
        self.system = system
        self.gains = gains
        self.settings = distribution
        self.last: DistributionResult | None = None
        self.limit_violations = 0
        self._integral = np.zeros(system.n_elastic)
        self._t_last: float | None = None
        if cls == "articulated":
            if np.asarray(internal_demand).size:
                raise ConfigError("controller.internal_demand",
                                  "an articulated object has no internal wrenches (W_s is "
                                  "square); leave the demand empty")
            self.distributor = None
            self.internal_demand = np.zeros(0)
            return
        self.distributor = TorqueDistributor(system, distribution)
        k = len(system.internal_basis(system.nominal_state).names)
        demand = np.asarray(internal_demand, dtype=float)
        if demand.shape != (k,):
            raise ConfigError("controller.internal_demand",
                              f"{demand.size} values for the {k} internal directions "
                              f"{system.internal_basis(system.nominal_state).names}")
        self.internal_demand = demand

    def update(self, t: float, state: SystemState, reference: ReferencePoint) -> Array:
        """Torques (a,) [N m] for this tick."""
        err = pose_error(reference.pose, state.pose)
        acc = (reference.acceleration + np.asarray(self.gains.kd) * (reference.twist - state.twist)
               + np.asarray(self.gains.kp) * err)
        if self.distributor is not None:
            res = self.distributor.solve(state, acc, self.internal_demand)
            self.last = res
            return res.tau
        g = self.gains
        t0 = time.perf_counter()
        if self._t_last is not None:
            self._integral += (t - self._t_last) * state.q_e
        self._t_last = t
        qdd = -g.elastic_kp * state.q_e - g.elastic_kd * state.qd_e - g.elastic_ki * self._integral
        tau = self.system.inverse_dynamics(state, acc, elastic_acceleration=qdd)
        lo, hi = self.settings.tau_min, self.settings.tau_max
        over = np.zeros(tau.size, bool)
        if lo is not None:
            over |= tau < np.asarray(lo)
        if hi is not None:
            over |= tau > np.asarray(hi)
        self.limit_violations += int(over.any())
        self.last = DistributionResult(
            tau=tau, status="square", internal_wrench=np.zeros(0), demand=np.zeros(0),
            motion_residual=0.0, active_torque_limits=tuple(int(i) for i in np.flatnonzero(over)),
            active_wrench_bounds=(), solve_time=time.perf_counter() - t0)
        return tau


class ModalProjection:
    """Reads a plant's state in the controller's coordinates.

    Both objects must share the FE nodes (the same mesh); the plant's deformation
    ``u = Phi_p q_p`` is projected mass-weighted on the controller's shapes:
    ``q_c = Phi_c^T M_c u`` (exact when the plant's shapes lie in the controller's
    span, e.g. a uniform mass or stiffness scale).  Pose and twist pass unchanged
    (both frames follow the mean axes).
    """

    def __init__(self, controller_system: CooperativeSystem,
                 plant_system: CooperativeSystem) -> None:
        self.controller_system = controller_system
        c, p = controller_system.obj, plant_system.obj
        n_c, n_p = controller_system.n_elastic, plant_system.n_elastic
        if n_c == 0:
            self.T = np.zeros((0, n_p))
            return
        fe_c, fe_p = getattr(c, "fe", None), getattr(p, "fe", None)
        if fe_c is None or fe_p is None or fe_c.nodes.shape != fe_p.nodes.shape or \
                not np.allclose(fe_c.nodes, fe_p.nodes):
            raise ModelError("the plant and the controller must share the FE mesh to project "
                             "the measured deformation")
        self.T = c.basis.phi.T @ fe_c.mass @ p.basis.phi  # type: ignore[attr-defined]

    def __call__(self, state: SystemState) -> SystemState:
        """The controller's state for a plant state."""
        q = self.T @ state.q_e if self.T.size else None
        qd = self.T @ state.qd_e if self.T.size else None
        return self.controller_system.state_at(
            state.pose if state.twist.size == 3 else _se3(state), state.twist, q, qd)


def _se3(state: SystemState) -> Array:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = state.rotation, state.position
    return out


@dataclass
class ClosedLoopResult:
    """Time series (one row a tick) and summary metrics of a closed-loop run; ``q_e`` and
    ``qd_e`` are the plant's own elastic coordinates."""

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
    q_e: list[Array] = field(default_factory=list)
    qd_e: list[Array] = field(default_factory=list)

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


def close_loop(plant: Plant, controller: Controller, reference: Reference,
               duration: float, dt: float) -> ClosedLoopResult:
    """Close the loop: each tick the controller reads the plant's state (projected on
    its own modes when the plant's model differs), the torque is held for ``dt`` [s]
    (zero-order hold)."""
    out = ClosedLoopResult()
    same = plant.system is controller.system
    project = None if same else ModalProjection(controller.system, plant.system)
    for _ in range(int(round(duration / dt))):
        t = plant.t
        ref = reference.at(t)
        t0 = time.perf_counter()
        seen = plant.state if project is None else project(plant.state)
        tau = controller.update(t, seen, ref)
        out.tick_time.append(time.perf_counter() - t0)
        res = controller.last
        if res is None:
            raise ModelError("the controller returned no result for this tick")
        out.t.append(t)
        out.pose_error.append(pose_error(ref.pose, plant.state.pose))
        out.tau.append(tau.copy())
        out.internal_wrench.append(res.internal_wrench)
        out.internal_demand.append(res.demand)
        out.status.append(res.status)
        out.solve_time.append(res.solve_time)
        out.active_torque_limits.append(res.active_torque_limits)
        out.active_wrench_bounds.append(res.active_wrench_bounds)
        out.q_e.append(plant.state.q_e.copy())
        out.qd_e.append(plant.state.qd_e.copy())
        plant.step(tau, dt)
    return out


def _vector(value: float | list[float] | None, size: int, field: str) -> Array | None:
    if value is None:
        return None
    arr = np.broadcast_to(np.asarray(value, dtype=float), (size,)) if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise ConfigError(field, f"{arr.size} values, expected {size}")
    return np.array(arr)


def controller_from_config(system: CooperativeSystem, cfg: ControllerConfig) -> Controller:
    """A :class:`Controller` of ``system`` from a validated ``controller`` section."""
    dc, a, c = cfg.distribution, system.n_actuated, system.n_components
    tau_min = _vector(dc.tau_min, a, "controller.distribution.tau_min")
    tau_max = _vector(dc.tau_max, a, "controller.distribution.tau_max")
    if dc.tau_limit is not None:
        if tau_min is not None or tau_max is not None:
            raise ConfigError("controller.distribution.tau_limit",
                              "give tau_limit or tau_min/tau_max, not both")
        lim = np.broadcast_to(np.asarray(dc.tau_limit, dtype=float), (a,)) \
            if np.ndim(dc.tau_limit) == 0 else np.asarray(dc.tau_limit, dtype=float)
        if lim.shape != (a,):
            raise ConfigError("controller.distribution.tau_limit",
                              f"{lim.size} values, expected {a}")
        if np.any(lim < 0):
            raise ConfigError("controller.distribution.tau_limit", "limits must be >= 0")
        tau_min, tau_max = -lim, lim
    settings = DistributionSettings(
        w_internal=dc.w_internal, w_effort=dc.w_effort, w_rate=dc.w_rate,
        w_motion_slack=dc.w_motion_slack, tau_min=tau_min, tau_max=tau_max,
        wrench_min=_vector(dc.wrench_min, c, "controller.distribution.wrench_min"),
        wrench_max=_vector(dc.wrench_max, c, "controller.distribution.wrench_max"),
        solver=dc.solver,
        rate_limit=_vector(dc.rate_limit, a, "controller.distribution.rate_limit"),
        period=1.0 / cfg.rate, friction=dc.friction, min_normal=dc.min_normal)
    g = cfg.gains
    gains = Gains(kp=np.asarray(g.kp, float), kd=np.asarray(g.kd, float),
                  elastic_kp=g.elastic_kp, elastic_kd=g.elastic_kd, elastic_ki=g.elastic_ki)
    demand = np.asarray(cfg.internal_demand, dtype=float)
    if demand.size == 0 and system.object_class == "rigid" and not system.n_elastic:
        demand = np.zeros(len(system.internal_basis(system.nominal_state).names))
    return Controller(system, gains, settings, demand)


def reference_from_config(system: CooperativeSystem, cfg: ReferenceConfig) -> Reference:
    """The reference a ``reference`` section describes, about the nominal pose."""
    d = system.dim
    nominal = np.asarray(system.nominal_pose, dtype=float)

    def offset(pose: Array, delta: Array) -> Array:
        if d == 3:
            return pose + delta
        out = pose.copy()
        out[:3, 3] += delta[:3]
        out[:3, :3] = pin.exp3(delta[3:]) @ pose[:3, :3]
        return out

    if cfg.type == "hold":
        return Hold(nominal)
    if cfg.type == "minimum_jerk":
        goal = _vector(cfg.goal, d, "reference.goal")
        if goal is None:
            raise ConfigError("reference.goal", "a minimum_jerk reference needs goal offsets")
        return MinimumJerk(nominal, offset(nominal, goal), cfg.start, cfg.duration)
    amp = _vector(cfg.amplitude, d, "reference.amplitude")
    if amp is None:
        raise ConfigError("reference.amplitude", "a periodic reference needs an amplitude")
    return Periodic(nominal, amp, cfg.frequency)


def check_reachable(system: CooperativeSystem, reference: Reference, duration: float,
                    samples: int = 50) -> None:
    """Raise a ConfigError naming the time if the reference leaves the workspace."""
    for t in np.linspace(0.0, duration, samples):
        ref = reference.at(float(t))
        try:
            system.state_at(ref.pose, ref.twist)
        except (UnreachableGraspError, SingularConfigurationError) as exc:
            raise ConfigError("reference", f"the reference leaves the workspace at t = {t:.3f} s:"
                              f" {exc}") from None


def run_closed_loop(config: str | Path | SystemConfig, base_dir: str | Path = "."
                    ) -> ClosedLoopResult:
    """Run the closed loop a config file describes: plant (with its mismatch), controller,
    reference, for ``run.duration`` at the controller's rate.  Everything is checked
    before the first tick (config fields, limits, reachability of the reference)."""
    if isinstance(config, SystemConfig):
        cfg, folder = config, Path(base_dir)
    else:
        cfg, folder = load_config(config), Path(config).parent
    system = build_system(cfg, folder)
    controller = controller_from_config(system, cfg.controller)
    reference = reference_from_config(system, cfg.reference)
    check_reachable(system, reference, cfg.run.duration)
    plant_system = build_system(apply_mismatch(cfg, cfg.plant.mismatch), folder)
    plant = Plant.from_plant_config(plant_system, cfg.plant)
    return close_loop(plant, controller, reference, cfg.run.duration, 1.0 / cfg.controller.rate)
