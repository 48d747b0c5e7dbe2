"""The control tick, and the closed loop around a plant.

Each tick (``Controller.update``): read the state; object motion task
``a* = a_ref + Kd (V_ref - V) + Kp e(pose)`` with the pose error on
SE(2)/SE(3) (world axes).  Then, by object class:

* rigid (a > d): internal-wrench demand in the named basis, and the QP of
  :mod:`coopctl.distribution` shares the torques under the limits;
* articulated (a = d + N, W_s square): the elastic task
  ``qdd_e* = -Kp_e q_e - Kd_e qd_e`` is imposed with the motion through the
  inverse dynamics (no freedom is left for a QP; limits are only checked).

* flexible (a < d + N): the elastic part can only be damped: a collocated joint
  PD hold on the feedforward, plus an optional discrete LQR on the torque
  increments (:class:`_FlexibleLoop`).

A plant whose modal basis differs from the controller's (mismatch, or the
controller's own basis) is read through the mass-weighted projection of its
deformation on the controller's shapes (:class:`ModalProjection`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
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
    controller_model_config,
    load_config,
)
from .distribution import DistributionResult, DistributionSettings, TorqueDistributor
from .errors import (
    ConfigError,
    ModelError,
    SimulationDivergedError,
    SingularConfigurationError,
    UnreachableGraspError,
)
from .lqr import DiscreteLQR, Linearization, _perturbed, design_discrete_lqr, linearize
from .plant import Plant, static_equilibrium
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
    stable for ``elastic_ki < elastic_kp * elastic_kd``); flexible class: the joint PD
    ``joint_kp`` [N m/rad], ``joint_kd`` [N m s/rad] per actuated joint or one number."""

    kp: float | Array = 400.0
    kd: float | Array = 40.0
    elastic_kp: float = 400.0
    elastic_kd: float = 40.0
    elastic_ki: float = 0.0
    joint_kp: float | Array = 2000.0
    joint_kd: float | Array = 100.0

    def __post_init__(self) -> None:
        if self.elastic_ki >= self.elastic_kp * self.elastic_kd and self.elastic_ki > 0:
            raise ConfigError("controller.gains.elastic_ki",
                              f"{self.elastic_ki} makes the elastic task unstable; keep it below "
                              f"elastic_kp * elastic_kd = {self.elastic_kp * self.elastic_kd}")
        for name in ("kp", "kd", "elastic_kp", "elastic_kd", "elastic_ki", "joint_kp",
                     "joint_kd"):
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
        QP weights, limits and solver (a number as a limit holds for every joint).
    internal_demand
        Demanded internal wrench in the system's named basis (k,) (rigid class;
        empty otherwise).
    lqr
        Flexible class only: the elastic LQR's weights; None for the joint PD hold
        alone.
    """

    def __init__(self, system: CooperativeSystem, gains: Gains,
                 distribution: DistributionSettings, internal_demand: Array,
                 lqr: LQRSettings | None = None) -> None:
        cls = system.object_class
        if cls == "rigid" and system.n_elastic:
            raise ModelError(
                "a deformable object held with more actuators than coordinates "
                f"(a = {system.n_actuated} > d + N = {system.dim + system.n_elastic}) has no "
                "controller in coopctl yet; keep more elastic coordinates or make joints passive")
        self.system = system
        self.gains = gains
        # Scalar limits become arrays (a,) / (c,) here, as the config's tau_limit.
        self.settings = distribution.for_system(system)
        self.last: DistributionResult | None = None
        self.limit_violations = 0
        self._integral = np.zeros(system.n_elastic)
        self._t_last: float | None = None
        self.flexible: _FlexibleLoop | None = None
        if lqr is not None and cls != "flexible":
            raise ConfigError("controller.lqr", f"the elastic LQR is for flexible objects; this "
                              f"system's class is '{cls}': remove controller.lqr")
        if cls in ("flexible", "articulated"):
            if np.asarray(internal_demand).size:
                why = "a flexible object (a < d + N)" if cls == "flexible" else \
                    "an articulated object (W_s is square)"
                raise ConfigError("controller.internal_demand",
                                  f"{why} has no internal wrenches to demand; leave the demand "
                                  "empty")
            self.distributor = None
            self.internal_demand = np.zeros(0)
            if cls == "flexible":
                self.flexible = _FlexibleLoop(system, gains, lqr, distribution.period)
            return
        self.distributor = TorqueDistributor(system, self.settings)
        k = len(system.internal_basis(system.nominal_state).names)
        demand = np.asarray(internal_demand, dtype=float)
        if demand.shape != (k,):
            raise ConfigError("controller.internal_demand",
                              f"{demand.size} values for the {k} internal directions "
                              f"{system.internal_basis(system.nominal_state).names}")
        self.internal_demand = demand

    @property
    def reads_joints(self) -> bool:
        """Whether :meth:`update` reads the arms' joints of the state it is given (the
        flexible class reads only the object's state; its joints come from its model)."""
        return self.flexible is None

    def update(self, t: float, state: SystemState, reference: ReferencePoint) -> Array:
        """Torques (a,) [N m] for this tick."""
        if self.flexible is not None:
            t0 = time.perf_counter()
            tau, status = self.flexible.torque(state, reference)
            self._finish(tau, status, t0)
            return tau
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
        self._finish(tau, "square", t0)
        return tau

    def _finish(self, tau: Array, status: str, t0: float) -> None:
        """Check the limits (reported, not clipped) and store this tick's result."""
        lo, hi = self.settings.tau_min, self.settings.tau_max
        over = np.zeros(tau.size, bool)
        if lo is not None:
            over |= tau < np.asarray(lo)
        if hi is not None:
            over |= tau > np.asarray(hi)
        self.limit_violations += int(over.any())
        self.last = DistributionResult(
            tau=tau, status=status, internal_wrench=np.zeros(0), demand=np.zeros(0),
            motion_residual=0.0, active_torque_limits=tuple(int(i) for i in np.flatnonzero(over)),
            active_wrench_bounds=(), solve_time=time.perf_counter() - t0)


@dataclass(frozen=True)
class LQRSettings:
    """Weights of the elastic LQR (see :func:`coopctl.lqr.design_discrete_lqr`).

    Attributes
    ----------
    pose_weight, velocity_weight
        On the pose error [1/m^2, 1/rad^2] and the twist [s^2/m^2].
    elastic_weight
        On the elastic energy of the weighted modes [1/J].
    torque_weight, rate_weight
        On the torque [1/(N m)^2] and on its increment per tick [1/(N m)^2].
    modes
        Indices (from 0) of the weighted elastic coordinates; None: all.
    redesign_distance
        How far [m, rad] the reference may move from the design pose before the
        static equilibrium and the LQR are computed anew.
    integral_weight
        On the pose error's integral [1/(m^2 s^2)]; 0: none.
    """

    pose_weight: float = 10.0
    velocity_weight: float = 0.1
    elastic_weight: float = 1000.0
    torque_weight: float = 1e-3
    rate_weight: float = 0.3
    modes: list[int] | None = None
    redesign_distance: float = 0.02
    integral_weight: float = 0.0


def design_flexible_lqr(inner: Linearization, period: float, settings: LQRSettings,
                        stiffness: Array | None) -> DiscreteLQR:
    """The flexible class's elastic LQR: :func:`coopctl.lqr.design_discrete_lqr` with
    ``settings`` on ``inner`` (the model with the inner loop closed), refused if it is
    not stable on that model.

    Raises
    ------
    ModelError
        If the design's closed loop on its own model is not stable.
    """
    s = settings
    design = design_discrete_lqr(inner, period, s.pose_weight, s.velocity_weight,
                                 s.elastic_weight, s.torque_weight, s.rate_weight, s.modes,
                                 stiffness, s.integral_weight)
    if np.abs(design.closed_loop_poles).max() >= 1.0:
        raise ModelError("the elastic LQR design is not stable on its own model; "
                         "lower lqr.elastic_weight or raise lqr.torque_weight")
    return design


class _FlexibleLoop:
    """The flexible class (a < d + N): the elastic part can only be damped.

    Inner loop, collocated and so robust: the actuated joints follow, by PD, the
    joint positions and rates the arms have when the object is at the reference with
    the static deflection ``q_s`` of the design pose, on top of the feedforward at that
    reference state (:meth:`CooperativeSystem.inverse_dynamics`, the two-step solution
    with the spare freedom, if any, on the elastic accelerations):
    ``tau = tau_ff + Kp (q_ref - q) + Kd (qd_ref - qd)``.  (Imposing the measured
    object acceleration through eq. 27 instead inverts a non-collocated map: its zero
    dynamics are unstable, which :func:`coopctl.lqr.linearize` shows at once.)
    The joints ``q``, ``qd`` are those of the controller's own model at the measured
    object state, so they carry no content of the modes it does not model; they enter
    through their first-order map ``[q - q_ref; qd - qd_ref] = G dx`` (``G`` by
    central differences of the grasp inverse kinematics at the design state, the
    same differences :func:`coopctl.lqr.linearize` takes), so a tick solves no
    inverse kinematics: the law is ``tau = tau_ff - (Kp G_q + Kd G_v) dx``, exact
    to first order in the state deviation ``dx``, which is what the LQR is designed
    on.

    Outer loop, optional: a discrete LQR on the torque increments, designed on the
    closed chain linearised about the static equilibrium at the design pose with the
    inner loop closed, so it sees the rigid-elastic coupling.  Gain scheduling by
    re-design: when the reference pose is more than ``redesign_distance`` from the
    design pose the static equilibrium and the LQR are computed anew there
    (``design_time`` records the cost of each design).
    """

    def __init__(self, system: CooperativeSystem, gains: Gains, lqr: LQRSettings | None,
                 period: float) -> None:
        self.system = system
        a = system.n_actuated
        self.kp = np.broadcast_to(np.asarray(gains.joint_kp, float), (a,)).copy()
        self.kd = np.broadcast_to(np.asarray(gains.joint_kd, float), (a,)).copy()
        self.settings = lqr
        self.period = period
        self.redesign_distance = LQRSettings().redesign_distance if lqr is None \
            else lqr.redesign_distance
        self.design: DiscreteLQR | None = None
        self.design_time: list[float] = []
        self.u = np.zeros(a)
        self.z = np.zeros(system.dim)
        self._ref_key: tuple[bytes, ...] | None = None
        self._ref = np.zeros(a)   # the feedforward torque at the reference state
        self._design_at(system.nominal_pose)

    def _actuated(self, values: tuple[Array, ...]) -> Array:
        return np.concatenate([v[arm._act_idx] for v, arm in zip(values, self.system.arms,
                                                                 strict=True)])

    def _design_at(self, pose: Array) -> None:
        t0 = time.perf_counter()
        system = self.system
        tau0, eq = static_equilibrium(system, pose)
        self.design_pose, self.q_static, self.equilibrium = np.array(pose), eq.q_e.copy(), eq
        self.equilibrium_torque = tau0
        g_q, g_v = _joint_map(system, eq, self._actuated)
        self.k_pd = self.kp[:, None] * g_q + self.kd[:, None] * g_v
        self._inner: Linearization | None = None
        if self.settings is not None:
            self.design = design_flexible_lqr(self.inner_model(), self.period, self.settings,
                                              getattr(system.obj, "stiffness", None))
        self.design_time.append(time.perf_counter() - t0)

    def inner_model(self) -> Linearization:
        """The controller's model linearised about the design state with the inner loop
        closed (``tau = tau0 - k_pd dx + u``, the law that runs), which the LQR is
        designed on; computed once per design point."""
        if self._inner is None:
            lin = linearize(self.system, self.equilibrium, self.equilibrium_torque)
            self._inner = replace(lin, A=lin.A - lin.B @ self.k_pd)
        return self._inner

    def feedforward(self, reference: ReferencePoint, warm_start: Sequence[Array]) -> Array:
        """The torque (a,) [N m] at the reference state with the design's static
        deflection (:meth:`CooperativeSystem.inverse_dynamics`); at a hold, the
        holding torque."""
        n = self.system.n_elastic
        ref = self.system.state_at(reference.pose, reference.twist, self.q_static,
                                   np.zeros(n), warm_start=warm_start)
        return self.system.inverse_dynamics(ref, reference.acceleration)

    def torque(self, state: SystemState, reference: ReferencePoint) -> tuple[Array, str]:
        """Torques (a,) [N m] and the tick's status (``"pd"`` or ``"lqr"``)."""
        s = self.settings
        limit = self.redesign_distance if s is None else s.redesign_distance
        if np.abs(pose_error(reference.pose, self.design_pose)).max() > limit:
            self._design_at(reference.pose)
        key = (np.asarray(reference.pose).tobytes(), reference.twist.tobytes(),
               reference.acceleration.tobytes(), self.q_static.tobytes())
        if key != self._ref_key:   # a held reference is solved once, not every tick
            self._ref = self.feedforward(reference, state.arm_q)
            self._ref_key = key
        xi = -pose_error(reference.pose, state.pose)
        dx = np.concatenate([xi, state.q_e - self.q_static, state.twist - reference.twist,
                             state.qd_e])
        tau = self._ref - self.k_pd @ dx
        if self.design is None:
            return tau, "pd"
        if s is not None and s.integral_weight > 0:
            dx = np.concatenate([dx, self.z])
            self.z = self.z + self.period * xi
        self.u = self.design.update(dx, self.u)
        return tau + self.u, "lqr"


def _joint_map(system: CooperativeSystem, state: SystemState,
               actuated: Callable[[tuple[Array, ...]], Array],
               step: float = 1e-6) -> tuple[Array, Array]:
    """First-order map of the actuated joints on the state deviation at ``state``.

    Returns ``(G_q, G_v)``, each shape (a, 2(d+N)), with ``q_a - q_a0 = G_q dx`` and
    ``qd_a - qd_a0 = G_v dx`` [rad, rad/s] for ``dx`` in :mod:`coopctl.lqr`'s
    coordinates (pose error in world axes, elastic coordinates, twist, elastic
    rates), by central differences of the grasp inverse kinematics (step ``step``).
    """
    nx = 2 * (system.dim + system.n_elastic)
    g_q = np.zeros((system.n_actuated, nx))
    g_v = np.zeros((system.n_actuated, nx))
    for j in range(nx):
        e = np.zeros(nx)
        e[j] = step
        plus, minus = _perturbed(system, state, e), _perturbed(system, state, -e)
        g_q[:, j] = (actuated(plus.arm_q) - actuated(minus.arm_q)) / (2 * step)
        g_v[:, j] = (actuated(plus.arm_qd) - actuated(minus.arm_qd)) / (2 * step)
    return g_q, g_v


class ModalProjection:
    """Reads a plant's state in the controller's coordinates.

    Both objects must share the FE nodes (the same mesh); the plant's deformation
    ``u = Phi_p q_p`` is projected mass-weighted on the controller's shapes:
    ``q_c = Phi_c^T M_c u`` (exact when the plant's shapes lie in the controller's
    span, e.g. a uniform mass or stiffness scale).  Pose and twist pass unchanged
    (both frames follow the mean axes).  The arms' joints are re-solved on the
    controller's model: the controller sees the object (pose, twist, modal
    coordinates) as :class:`coopctl.plant.Sensing` measures it, and the joints it
    reconstructs carry no content of the modes it does not model.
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

    def __call__(self, state: SystemState, joints: bool = True) -> SystemState:
        """The controller's state for a plant state.

        With ``joints=False`` the arms' joints are not re-solved: the result carries
        the plant's (measured) joints, for a controller that reads only the object's
        state (the flexible class's, see :class:`Controller`)."""
        n = self.controller_system.n_elastic
        q = self.T @ state.q_e if self.T.size else np.zeros(n)
        qd = self.T @ state.qd_e if self.T.size else np.zeros(n)
        if not joints:
            return SystemState(state.rotation, state.position, state.twist, q, qd,
                               state.arm_q, state.arm_qd)
        return self.controller_system.state_at(
            state.pose if state.twist.size == 3 else _se3(state), state.twist, q, qd)


def _se3(state: SystemState) -> Array:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = state.rotation, state.position
    return out


@dataclass
class ClosedLoopResult:
    """Time series (one row a tick, sampled before the tick's step) and summary metrics
    of a closed-loop run.  ``q_e``, ``qd_e``, the pose (``rotation`` (3, 3),
    ``position`` (3,) of R_p in the world), ``twist`` (d,), ``arm_q`` and the
    ``grasp_wrenches`` (per arm (c_i,), world axes, about the grasp point, by the
    arm on the object) are the plant's; ``energy`` [J] too.  ``elastic_energy`` [J] is
    the vibration energy ``(q_e - q_s)^T K_ee (q_e - q_s) / 2 + qd_e^T qd_e / 2``
    (modes are mass-normalised) about the rest shape the controller holds: the
    static deflection ``q_s`` at the reference's initial pose for a flexible object
    (its deflection can only be damped), the undeformed shape ``q_s = 0`` for an
    articulated one (its controller cancels the deflection).

    ``dt`` [s] is the tick, ``wall_time`` [s] the wall-clock time of the loop,
    ``tau_min``/``tau_max`` [N m] the controller's torque limits (None: none).
    ``qp_failure`` names why a tick's QP was not optimal ('' when it was;
    :attr:`coopctl.distribution.DistributionResult.failure`).  A run stopped early
    (Ctrl-C or SIGTERM, a diverging plant, a non-finite QP) keeps its rows up to the
    stop, with ``complete=False`` and ``stop_reason`` starting with ``"interrupted"``,
    ``"diverged"`` or ``"failed"``.  :meth:`arrays` gives every series as arrays (the run folder's
    ``timeseries.npz``), :meth:`metrics` the summary computed from them."""

    t: list[float] = field(default_factory=list)
    pose_error: list[Array] = field(default_factory=list)
    tau: list[Array] = field(default_factory=list)
    internal_wrench: list[Array] = field(default_factory=list)
    internal_demand: list[Array] = field(default_factory=list)
    status: list[str] = field(default_factory=list)
    qp_failure: list[str] = field(default_factory=list)
    solve_time: list[float] = field(default_factory=list)
    solve_cpu_time: list[float] = field(default_factory=list)
    tick_time: list[float] = field(default_factory=list)
    active_torque_limits: list[tuple[int, ...]] = field(default_factory=list)
    active_wrench_bounds: list[tuple[int, ...]] = field(default_factory=list)
    q_e: list[Array] = field(default_factory=list)
    qd_e: list[Array] = field(default_factory=list)
    rotation: list[Array] = field(default_factory=list)
    position: list[Array] = field(default_factory=list)
    twist: list[Array] = field(default_factory=list)
    arm_q: list[tuple[Array, ...]] = field(default_factory=list)
    grasp_wrenches: list[tuple[Array, ...]] = field(default_factory=list)
    elastic_energy: list[float] = field(default_factory=list)
    energy: list[float] = field(default_factory=list)
    dt: float = 0.0
    wall_time: float = 0.0
    tau_min: Array | None = None
    tau_max: Array | None = None
    complete: bool = True
    stop_reason: str | None = None

    _SERIES = ("t", "pose_error", "tau", "internal_wrench", "internal_demand", "status",
               "qp_failure", "solve_time", "solve_cpu_time", "tick_time", "active_torque_limits",
               "active_wrench_bounds", "q_e", "qd_e", "rotation", "position", "twist",
               "arm_q", "grasp_wrenches", "elastic_energy", "energy")

    def _truncate(self) -> None:
        """Drop the rows of a tick interrupted half way (all series get the same length)."""
        n = min(len(getattr(self, name)) for name in self._SERIES)
        for name in self._SERIES:
            del getattr(self, name)[n:]

    def arrays(self) -> dict[str, Array]:
        """Every series as an array, one row a tick (T ticks).

        Keys: ``t`` (T,) [s]; ``pose_error`` (T, d) [m, rad]; ``tau`` (T, a) [N m];
        ``internal_wrench``, ``internal_demand`` (T, k) [N, N m]; ``status`` (T,) str;
        ``qp_failure`` (T,) str ('' when the QP was optimal, else the failed attempts'
        names joined by ``+``); ``solve_time``, ``tick_time`` (T,) [s] (wall time);
        ``solve_cpu_time`` (T,) [s] (the thread's CPU time in the QP, what
        ``distribution.time_limit`` caps);
        ``active_torque_limits`` (T, a) and
        ``active_wrench_bounds`` (T, c) bool; ``q_e``, ``qd_e`` (T, N); ``rotation``
        (T, 3, 3); ``position`` (T, 3) [m]; ``twist`` (T, d); ``arm_q_<i>`` (T, m_i)
        [rad] and ``grasp_wrench_<i>`` (T, c_i) per arm i (in arm order);
        ``elastic_energy``, ``energy`` (T,) [J]; scalars ``dt``, ``wall_time`` [s],
        ``complete`` (bool), ``stop_reason`` (str, '' when complete); ``tau_min``,
        ``tau_max`` (a,) [N m] when the controller has limits.
        """
        n = len(self.t)

        def rows(values: list[Array], width: int | None = None) -> Array:
            if not n:
                return np.zeros((0, width or 0))
            return np.asarray(values, dtype=float).reshape(n, -1)

        tau = rows(self.tau)
        arms = len(self.arm_q[0]) if n else 0
        widths = [np.asarray(w).size for w in self.grasp_wrenches[0]] if n else []
        out: dict[str, Array] = {
            "t": np.asarray(self.t, dtype=float),
            "pose_error": rows(self.pose_error),
            "tau": tau,
            "internal_wrench": rows(self.internal_wrench),
            "internal_demand": rows(self.internal_demand),
            "status": np.asarray(self.status, dtype=str),
            "qp_failure": np.asarray(self.qp_failure, dtype=str),
            "solve_time": np.asarray(self.solve_time, dtype=float),
            "solve_cpu_time": np.asarray(self.solve_cpu_time, dtype=float),
            "tick_time": np.asarray(self.tick_time, dtype=float),
            "active_torque_limits": _mask(self.active_torque_limits, tau.shape[1]),
            "active_wrench_bounds": _mask(self.active_wrench_bounds, sum(widths)),
            "q_e": rows(self.q_e),
            "qd_e": rows(self.qd_e),
            "rotation": np.asarray(self.rotation, dtype=float).reshape(n, 3, 3),
            "position": rows(self.position, 3),
            "twist": rows(self.twist),
            "elastic_energy": np.asarray(self.elastic_energy, dtype=float),
            "energy": np.asarray(self.energy, dtype=float),
        }
        for i in range(arms):
            out[f"arm_q_{i}"] = rows([q[i] for q in self.arm_q])
            out[f"grasp_wrench_{i}"] = rows([w[i] for w in self.grasp_wrenches])
        out["dt"] = np.asarray(self.dt, dtype=float)
        out["wall_time"] = np.asarray(self.wall_time, dtype=float)
        out["complete"] = np.asarray(self.complete)
        out["stop_reason"] = np.asarray(self.stop_reason or "")
        if self.tau_min is not None:
            out["tau_min"] = np.asarray(self.tau_min, dtype=float)
        if self.tau_max is not None:
            out["tau_max"] = np.asarray(self.tau_max, dtype=float)
        return out

    def metrics(self) -> dict[str, object]:
        """The summary of :func:`metrics_from_arrays` on :meth:`arrays`."""
        return metrics_from_arrays(self.arrays())


#: Statuses of a tick that went as designed; any other counts as a QP failure.
NOMINAL_STATUSES = ("optimal", "square", "pd", "lqr")


def _mask(active: list[tuple[int, ...]], width: int) -> Array:
    out = np.zeros((len(active), width), dtype=bool)
    for row, idx in enumerate(active):
        out[row, list(idx)] = True
    return out


def _stat(values: Array, kind: str) -> float | None:
    if not values.size:
        return None
    return float(np.median(values) if kind == "median" else np.percentile(values, 95))


def _usage(tau: Array, limit: Array) -> Array:
    """Peak over the rows of tau / limit per joint, for tau on the limit's side (T, a);
    inf where the limit is 0 and tau is not."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(limit != 0, tau / np.where(limit != 0, limit, 1.0),
                     np.where(tau != 0, np.inf, 0.0))
    return np.asarray(r.max(axis=0))


def _list(values: Array) -> list[float] | None:
    return [float(v) for v in values] if values.size else None


def metrics_from_arrays(arrays: Mapping[str, Array]) -> dict[str, object]:
    """Summary metrics of a run from its arrays (:meth:`ClosedLoopResult.arrays`, or a
    loaded ``timeseries.npz``).  JSON-ready: lists per direction or joint, None where
    a metric does not apply (no ticks, no internal wrench, no elastic mode, no limits).

    Keys: ``ticks``; ``sim_time`` (ticks x dt) and ``wall_time`` [s];
    ``real_time_factor`` (sim_time / wall_time, > 1 is faster than real time);
    ``complete``, ``stop_reason``; ``pose_rms``, ``pose_max`` [m, rad] per direction;
    ``internal_error_rms``, ``internal_error_final`` [N, N m] per internal direction
    (actual minus demand); ``elastic_energy_initial``, ``elastic_energy_peak`` [J] and
    ``elastic_decay_time`` [s] (from when on the vibration energy stays at most 1 % of
    its initial value, :func:`settling_time`; None if it is above at the end or
    starts at 0); ``tau_max`` [N m] per joint
    (peak |tau|), ``tau_limit_ratio`` per joint (peak of tau / tau_max for tau > 0 and
    tau / tau_min for tau < 0; 1 is at the limit) and its maximum
    ``tau_limit_ratio_max``; ``active_torque_limits``, ``active_wrench_bounds`` (indices
    ever active); ``qp_status`` (count per status), ``qp_failures`` (ticks whose status
    is not in :data:`NOMINAL_STATUSES`), ``qp_relaxed``, ``qp_fallback``,
    ``qp_failure_reasons`` (failed solve attempts per name of
    :data:`coopctl.distribution.FAILURES`: ``non_finite``, ``iteration_limit``,
    ``time_limit``, ...); ``solve_time_median``/``_p95``, ``tick_time_median``/``_p95`` [s];
    ``solve_cpu_time_max`` [s] (the longest tick's QP in CPU time, against the cap).
    """
    t = np.asarray(arrays["t"], dtype=float)
    n = t.size
    dt = float(arrays["dt"])
    e = np.asarray(arrays["pose_error"], dtype=float)
    tau = np.asarray(arrays["tau"], dtype=float)
    status = [str(s) for s in np.asarray(arrays["status"]).tolist()]
    wall = float(arrays["wall_time"])
    sim_time = n * dt
    out: dict[str, object] = {
        "ticks": n,
        "sim_time": sim_time,
        "wall_time": wall,
        "real_time_factor": sim_time / wall if wall > 0 else None,
        "complete": bool(arrays["complete"]),
        "stop_reason": str(arrays["stop_reason"]) or None,
        "pose_rms": _list(np.sqrt(np.mean(e**2, axis=0))) if n else None,
        "pose_max": _list(np.abs(e).max(axis=0)) if n else None,
    }
    iw = np.asarray(arrays["internal_wrench"], dtype=float)
    if n and iw.shape[1]:
        err = iw - np.asarray(arrays["internal_demand"], dtype=float)
        out["internal_error_rms"] = _list(np.sqrt(np.mean(err**2, axis=0)))
        out["internal_error_final"] = _list(err[-1])
    else:
        out["internal_error_rms"] = out["internal_error_final"] = None
    energy = np.asarray(arrays["elastic_energy"], dtype=float)
    has_modes = bool(n and np.asarray(arrays["q_e"]).shape[1])
    decay = None
    if has_modes and energy[0] > 0:
        decay = settling_time(t, energy, 0.01)
    out["elastic_energy_initial"] = float(energy[0]) if has_modes else None
    out["elastic_energy_peak"] = float(energy.max()) if has_modes else None
    out["elastic_decay_time"] = decay
    out["tau_max"] = _list(np.abs(tau).max(axis=0)) if n else None
    lo = arrays["tau_min"] if "tau_min" in arrays else None
    hi = arrays["tau_max"] if "tau_max" in arrays else None
    ratio = None
    if n and (lo is not None or hi is not None):
        ratio = np.zeros(tau.shape[1])
        if hi is not None:
            ratio = np.maximum(ratio, _usage(np.maximum(tau, 0.0), np.asarray(hi, float)))
        if lo is not None:
            ratio = np.maximum(ratio, _usage(np.minimum(tau, 0.0), np.asarray(lo, float)))
    out["tau_limit_ratio"] = _list(ratio) if ratio is not None else None
    out["tau_limit_ratio_max"] = float(ratio.max()) if ratio is not None and ratio.size \
        else None
    out["active_torque_limits"] = np.flatnonzero(
        np.asarray(arrays["active_torque_limits"]).any(axis=0)).tolist() if n else []
    out["active_wrench_bounds"] = np.flatnonzero(
        np.asarray(arrays["active_wrench_bounds"]).any(axis=0)).tolist() if n else []
    out["qp_status"] = {s: status.count(s) for s in sorted(set(status))}
    out["qp_failures"] = sum(s not in NOMINAL_STATUSES for s in status)
    out["qp_relaxed"] = status.count("relaxed")
    out["qp_fallback"] = status.count("fallback")
    reasons: dict[str, int] = {}
    for text in np.asarray(arrays.get("qp_failure", np.zeros(0, str))).tolist():
        for name in str(text).split("+") if text else ():
            reasons[name] = reasons.get(name, 0) + 1
    out["qp_failure_reasons"] = dict(sorted(reasons.items()))
    solve = np.asarray(arrays["solve_time"], dtype=float)
    tick = np.asarray(arrays["tick_time"], dtype=float)
    out["solve_time_median"] = _stat(solve, "median")
    out["solve_time_p95"] = _stat(solve, "p95")
    cpu = np.asarray(arrays.get("solve_cpu_time", np.zeros(0)), dtype=float)
    out["solve_cpu_time_max"] = float(cpu.max()) if cpu.size else None
    out["tick_time_median"] = _stat(tick, "median")
    out["tick_time_p95"] = _stat(tick, "p95")
    return out


def settling_time(t: Array, energy: Array, fraction: float) -> float | None:
    """The first sample time ``t[k]`` [s] from which ``energy`` stays at most
    ``fraction`` of ``energy[0]`` to the end of the series; None if the last sample is
    above it.  (Not the first crossing: a slow closed-chain mode can carry the energy
    below and back above the level.)"""
    above = np.flatnonzero(np.asarray(energy) > fraction * energy[0])
    if not above.size:
        return float(t[0])
    k = int(above[-1]) + 1
    return float(t[k]) if k < len(t) else None


class _RunFailedError(Exception):
    """A tick that must stop the run (a non-finite QP): its message is the reason."""


class _StopRequestError(Exception):
    """A stop asked for between two ticks (a signal): its message is the stop reason."""


def close_loop(plant: Plant, controller: Controller, reference: Reference,
               duration: float, dt: float, on_tick: Callable[[float], None] | None = None,
               stop: Callable[[], str | None] | None = None, substeps: int = 1
               ) -> ClosedLoopResult:
    """Close the loop: each tick the controller reads the plant's state (projected on
    its own modes when the plant's model differs), the torque is held for ``dt`` [s]
    (zero-order hold), over which the plant takes ``substeps`` steps of
    ``dt / substeps``.

    ``on_tick(t)`` is called after each tick with the simulated time [s]; ``stop()``
    too, and a text it returns (e.g. ``"SIGTERM"``) ends the run there with
    ``stop_reason`` ``"interrupted: <text> at t = ..."``.  A ``KeyboardInterrupt``
    (``"interrupted: Ctrl-C ..."``), a :class:`~coopctl.errors.SimulationDivergedError`
    (``"diverged: ..."``) or a QP whose input is not finite (``"failed: ..."``; the
    tick is kept, with the ``fallback`` status and the failure ``non_finite``) end it
    early too: the result keeps the ticks so far, with ``complete=False``.

    Raises
    ------
    ConfigError
        For a ``dt`` that is not finite and > 0, a ``duration`` that is not finite and
        >= 0, or ``substeps`` < 1.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError("dt", f"the control period must be finite and > 0 s, got {dt}")
    if not (math.isfinite(duration) and duration >= 0):
        raise ConfigError("duration", f"must be finite and >= 0 s, got {duration}")
    if int(substeps) != substeps or substeps < 1:
        raise ConfigError("substeps", f"must be a whole number >= 1, got {substeps}")
    settings = getattr(controller, "settings", None)
    lo, hi = getattr(settings, "tau_min", None), getattr(settings, "tau_max", None)
    out = ClosedLoopResult(dt=dt, tau_min=None if lo is None else np.array(lo, dtype=float),
                           tau_max=None if hi is None else np.array(hi, dtype=float))
    same = plant.system is controller.system
    project = None if same else ModalProjection(controller.system, plant.system)
    n = plant.system.n_elastic
    stiffness = getattr(plant.system.obj, "stiffness", np.zeros((0, 0))) if n \
        else np.zeros((0, 0))
    q_static = static_equilibrium(plant.system, reference.at(0.0).pose)[1].q_e \
        if n and plant.system.object_class == "flexible" else np.zeros(n)
    start = time.perf_counter()
    try:
        _ticks(out, plant, controller, reference, int(round(duration / dt)), dt, project,
               stiffness, q_static, on_tick, stop, int(substeps))
    except KeyboardInterrupt:
        out.complete = False
        out.stop_reason = f"interrupted: Ctrl-C at t = {plant.t:.6g} s"
    except SimulationDivergedError as exc:
        out.complete = False
        out.stop_reason = f"diverged: {exc}"
    except _RunFailedError as exc:
        out.complete = False
        out.stop_reason = f"failed: {exc}"
    except _StopRequestError as exc:
        out.complete = False
        out.stop_reason = str(exc)
    out.wall_time = time.perf_counter() - start
    out._truncate()
    return out


def _ticks(out: ClosedLoopResult, plant: Plant, controller: Controller, reference: Reference,
           ticks: int, dt: float, project: ModalProjection | None, stiffness: Array,
           q_static: Array, on_tick: Callable[[float], None] | None,
           stop: Callable[[], str | None] | None = None, substeps: int = 1) -> None:
    """The ticks of :func:`close_loop`, appended to ``out``."""
    for _ in range(ticks):
        t = plant.t
        ref = reference.at(t)
        t0 = time.perf_counter()
        # What the sensors give (plant.sensing: delay, noise), on the controller's modes.
        seen = plant.observed_state(controller.reads_joints and project is None)
        if project is not None:
            seen = project(seen, controller.reads_joints)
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
        out.qp_failure.append(res.failure)
        out.solve_time.append(res.solve_time)
        out.solve_cpu_time.append(res.solve_cpu_time)
        out.active_torque_limits.append(res.active_torque_limits)
        out.active_wrench_bounds.append(res.active_wrench_bounds)
        st = plant.state
        out.q_e.append(st.q_e.copy())
        out.qd_e.append(st.qd_e.copy())
        out.rotation.append(st.rotation.copy())
        out.position.append(st.position.copy())
        out.twist.append(st.twist.copy())
        out.arm_q.append(tuple(q.copy() for q in st.arm_q))
        out.grasp_wrenches.append(plant.system.direct_dynamics(st, tau).grasp_wrenches)
        dq = st.q_e - q_static
        out.elastic_energy.append(0.5 * float(dq @ stiffness @ dq + st.qd_e @ st.qd_e))
        out.energy.append(plant.system.energy(st))
        if "non_finite" in res.failure.split("+"):
            raise _RunFailedError(f"at t = {t:.6g} s {res.detail}; the run stopped there (the "
                          "tick is kept, with the fallback status)")
        for _ in range(substeps):
            plant.step(tau, dt / substeps)
        if on_tick is not None:
            on_tick(plant.t)
        why = stop() if stop is not None else None
        if why:
            raise _StopRequestError(f"interrupted: {why} at t = {plant.t:.6g} s")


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
        period=1.0 / cfg.rate, friction=dc.friction, min_normal=dc.min_normal,
        max_iter=dc.max_iter, time_limit=dc.time_limit)
    g = cfg.gains
    gains = Gains(kp=_vector(g.kp, system.dim, "controller.gains.kp"),  # type: ignore[arg-type]
                  kd=_vector(g.kd, system.dim, "controller.gains.kd"),  # type: ignore[arg-type]
                  elastic_kp=g.elastic_kp, elastic_kd=g.elastic_kd, elastic_ki=g.elastic_ki,
                  joint_kp=_vector(g.joint_kp, a, "controller.gains.joint_kp"),  # type: ignore[arg-type]
                  joint_kd=_vector(g.joint_kd, a, "controller.gains.joint_kd"))  # type: ignore[arg-type]
    demand = np.asarray(cfg.internal_demand, dtype=float)
    if demand.size == 0 and system.object_class == "rigid" and not system.n_elastic:
        demand = np.zeros(len(system.internal_basis(system.nominal_state).names))
    lq = cfg.lqr
    lqr = None if lq is None else LQRSettings(
        pose_weight=lq.pose_weight, velocity_weight=lq.velocity_weight,
        elastic_weight=lq.elastic_weight, torque_weight=lq.torque_weight,
        rate_weight=lq.rate_weight, modes=lq.modes, redesign_distance=lq.redesign_distance,
        integral_weight=lq.integral_weight)
    return Controller(system, gains, settings, demand, lqr)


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


@dataclass(frozen=True)
class ClosedLoopSetup:
    """Everything a closed-loop run needs, built and checked from one config."""

    config: SystemConfig
    controller: Controller
    reference: Reference
    plant: Plant
    duration: float
    period: float
    substeps: int = 1


def plant_substeps(dt: float, period: float, rate: float) -> int:
    """Plant steps per control period: ``period / dt``, a whole number.

    Raises
    ------
    ConfigError
        (``plant.dt``) when ``dt`` does not divide the period.
    """
    k = period / dt
    if round(k) < 1 or abs(k - round(k)) > 1e-6 * k:
        divisors = ", ".join(f"{period / j:g}" for j in (1, 2, 5, 10))
        raise ConfigError("plant.dt", f"{dt:g} s does not divide the control period "
                          f"{period:g} s (controller.rate = {rate:g} Hz): the plant takes a "
                          f"whole number of steps per period; give e.g. {divisors} s")
    return int(round(k))


def build_closed_loop(cfg: SystemConfig, base_dir: str | Path = ".") -> ClosedLoopSetup:
    """The controller (on its own model), reference and plant (with its mismatch) of a
    validated config; every check is done here, before the first tick (config
    fields, limits, the LQR design, reachability of the reference)."""
    folder = Path(base_dir)
    period = 1.0 / cfg.controller.rate
    substeps = plant_substeps(cfg.plant.dt, period, cfg.controller.rate)
    ticks = cfg.run.duration / period
    if ticks < 1.0 - 1e-9 or abs(ticks - round(ticks)) > 1e-6 * max(1.0, ticks):
        raise ConfigError("run.duration", f"{cfg.run.duration} s is not a whole number of "
                          f"control periods ({period:g} s at controller.rate = "
                          f"{cfg.controller.rate:g} Hz); give a multiple of the period")
    try:
        system = build_system(controller_model_config(cfg), folder)
    except ConfigError as exc:
        if cfg.controller.modes is None or not exc.field.startswith("object.modes"):
            raise
        raise ConfigError("controller" + exc.field[len("object"):],
                          str(exc).split(": ", 1)[1] + " (the controller's own basis)") from None
    controller = controller_from_config(system, cfg.controller)
    reference = reference_from_config(system, cfg.reference)
    check_reachable(system, reference, cfg.run.duration)
    plant_system = build_system(apply_mismatch(cfg, cfg.plant.mismatch), folder)
    plant = Plant.from_plant_config(plant_system, cfg.plant)
    return ClosedLoopSetup(cfg, controller, reference, plant, cfg.run.duration,
                           1.0 / cfg.controller.rate, substeps)


def run_closed_loop(config: str | Path | SystemConfig, base_dir: str | Path = "."
                    ) -> ClosedLoopResult:
    """Run the closed loop a config file describes (see :func:`build_closed_loop`) for
    ``run.duration`` at the controller's rate."""
    if isinstance(config, SystemConfig):
        cfg, folder = config, Path(base_dir)
    else:
        cfg, folder = load_config(config), Path(config).parent
    setup = build_closed_loop(cfg, folder)
    return close_loop(setup.plant, setup.controller, setup.reference, setup.duration,
                      setup.period, substeps=setup.substeps)
