"""A closed loop built from a validated config: plant, controller, reference.

:func:`build_closed_loop` turns a :class:`~coopctl.config.schema.SystemConfig` into
a :class:`ClosedLoopSetup` (the plant of the mismatched model, the controller of the
nominal one, the reference), checked before anything runs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
import scipy.linalg as sla

from coopctl.config.mismatch import apply_mismatch, controller_model_config
from coopctl.config.parsing import load_config
from coopctl.config.plant_builder import initial_state, plant_from_plant_config
from coopctl.config.schema import (
    ControllerConfig,
    GainsConfig,
    LQRConfig,
    ReferenceConfig,
    SystemConfig,
    to_runtime,
)
from coopctl.config.sensors_builder import sensors_from_config
from coopctl.config.system_builder import build_system
from coopctl.control.controller import (
    Controller,
    Gains,
    Reference,
    controller_class,
)
from coopctl.control.distribution_types import DistributionSettings
from coopctl.control.flexible_controller import FlexibleController
from coopctl.control.linearization import linearize, zero_order_hold
from coopctl.control.lqr import LQRSettings
from coopctl.control.measurement_model import MeasurementSpec
from coopctl.control.modal_projection import ModalProjection
from coopctl.control.observer import ObserverSettings
from coopctl.control.trajectory import Hold, MinimumJerk, Periodic, pose_error
from coopctl.errors import (
    ConfigError,
    ModelError,
    SingularConfigurationError,
    UnreachableGraspError,
)
from coopctl.model.equilibrium import static_equilibrium
from coopctl.model.pose import Pose
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem
from coopctl.sim import sensed_linear_loop as sensed
from coopctl.sim.linear_loop import LoopModel
from coopctl.sim.loop import close_loop
from coopctl.sim.plant import Plant
from coopctl.sim.result import ClosedLoopResult
from coopctl.sim.sensor_specs import SensorSet


def _vector(value: float | list[float] | None, size: int, field: str) -> Array | None:
    if value is None:
        return None
    arr = np.broadcast_to(np.asarray(value, dtype=float), (size,)) if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise ConfigError(field, f"{arr.size} values, expected {size}")
    return np.array(arr)


def distribution_from_config(system: CooperativeSystem, cfg: ControllerConfig
                             ) -> DistributionSettings:
    """Return the QP settings of a validated ``controller`` section for ``system``.

    The keys of ``controller.distribution`` are copied (:func:`to_runtime`), the limits
    broadcast to ``system``'s sizes, ``tau_limit`` turned into ``tau_min``/``tau_max``
    and the period taken as 1 / ``controller.rate``.
    """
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
    return to_runtime(
        DistributionSettings, dc, tau_min=tau_min, tau_max=tau_max,
        wrench_min=_vector(dc.wrench_min, c, "controller.distribution.wrench_min"),
        wrench_max=_vector(dc.wrench_max, c, "controller.distribution.wrench_max"),
        rate_limit=_vector(dc.rate_limit, a, "controller.distribution.rate_limit"),
        period=1.0 / cfg.rate)


def gains_from_config(system: CooperativeSystem, g: GainsConfig) -> Gains:
    """Return the gains of a validated ``controller.gains`` section, vectors broadcast."""
    a = system.n_actuated
    return to_runtime(Gains, g, kp=_vector(g.kp, system.dim, "controller.gains.kp"),
                      kd=_vector(g.kd, system.dim, "controller.gains.kd"),
                      joint_kp=_vector(g.joint_kp, a, "controller.gains.joint_kp"),
                      joint_kd=_vector(g.joint_kd, a, "controller.gains.joint_kd"))


def lqr_from_config(lq: LQRConfig | None) -> LQRSettings | None:
    """Return the LQR settings of a validated ``controller.lqr`` section (None: none)."""
    return None if lq is None else to_runtime(LQRSettings, lq)


def measurement_spec(system: CooperativeSystem, sensors: SensorSet,
                     period: float) -> MeasurementSpec:
    """Return what a controller of ``system`` knows of a cell's ``sensors``.

    Each channel's standard deviation is ``sqrt(noise^2 + resolution^2 / 12)`` (white
    noise and a uniform quantisation error).

    Raises
    ------
    ConfigError
        (``plant.sensors.force_torque.delay``) when the force/torque sensors and the
        encoders differ in delay or rate: the observer fuses readings of one instant;
        (``plant.sensors.strain_gauges.delay``) likewise for the strain gauges;
        (``plant.sensors.encoders.rate``, ``.delay``) for a rate other than the control
        rate or a delay that is not a whole number of periods.
    """
    enc, ft = sensors.encoders, sensors.force_torque
    grasps = sensors.ft_on(system) if ft is not None else (False,) * len(system.grasps)
    if not np.isclose(enc.rate * period, 1.0, rtol=1e-9):
        raise ConfigError("plant.sensors.encoders.rate",
                          f"the observer reads the sensors once a control period: give "
                          f"{1.0 / period:g} Hz (controller.rate), got {enc.rate:g} Hz")
    if not np.isclose(enc.delay / period, round(enc.delay / period), atol=1e-9):
        raise ConfigError("plant.sensors.encoders.delay",
                          f"the observer predicts over whole control periods: give a multiple "
                          f"of {period:g} s, got {enc.delay:g} s")
    if ft is not None and any(grasps) and (ft.delay != enc.delay or ft.rate != enc.rate):
        raise ConfigError("plant.sensors.force_torque.delay",
                          f"the force/torque sensors ({ft.delay:g} s, {ft.rate:g} Hz) and the "
                          f"encoders ({enc.delay:g} s, {enc.rate:g} Hz) must share delay and "
                          "rate: the observer fuses readings of one instant")
    sg = sensors.strain_gauges
    if sg is not None and (sg.delay != enc.delay or sg.rate != enc.rate):
        raise ConfigError("plant.sensors.strain_gauges.delay",
                          f"the strain gauges ({sg.delay:g} s, {sg.rate:g} Hz) and the "
                          f"encoders ({enc.delay:g} s, {enc.rate:g} Hz) must share delay and "
                          "rate: the observer fuses readings of one instant")

    def std(noise: float, resolution: float) -> float:
        return float(np.sqrt(noise ** 2 + resolution ** 2 / 12.0))

    force = torque = 1.0
    if ft is not None:
        force = std(ft.force_noise, ft.force_resolution)
        torque = std(ft.torque_noise, ft.torque_resolution)
    return MeasurementSpec(sensors.encoders_on(system), tuple(grasps),
                           std(enc.noise, enc.resolution), force, torque, enc.delay,
                           strain_nodes=() if sg is None else sg.nodes,
                           strain_std=1.0 if sg is None else std(sg.noise, sg.resolution))


def observer_from_config(cfg: ControllerConfig) -> ObserverSettings:
    """Return the observer settings of a validated ``controller.observer`` section."""
    return to_runtime(ObserverSettings, cfg.observer)


def controller_from_config(system: CooperativeSystem, cfg: ControllerConfig,
                           sensors: SensorSet | None = None) -> Controller:
    """Build a :class:`Controller` of ``system`` from a validated ``controller`` section.

    With a cell's ``sensors`` (kind ``cell``) a flexible controller is built on them
    (its observer designed on their channels and noise).
    """
    settings = distribution_from_config(system, cfg)
    gains = gains_from_config(system, cfg.gains)
    demand = np.asarray(cfg.internal_demand, dtype=float)
    if demand.size == 0 and system.object_class == "rigid" and not system.n_elastic:
        demand = np.zeros(len(system.internal_basis(system.nominal_state).names))
    cls = controller_class(system)
    if cls is FlexibleController and sensors is not None and sensors.kind == "cell":
        return FlexibleController(system, gains, settings, demand, lqr_from_config(cfg.lqr),
                                  sensing=measurement_spec(system, sensors,
                                                           settings.period),
                                  observer=observer_from_config(cfg))
    return cls(system, gains, settings, demand, lqr_from_config(cfg.lqr))


def reference_from_config(system: CooperativeSystem, cfg: ReferenceConfig) -> Reference:
    """Build the reference a ``reference`` section describes, about the nominal pose."""
    d = system.dim
    nominal = np.asarray(system.nominal_pose, dtype=float)

    def offset(pose: Array, delta: Array) -> Array:
        """Return ``pose`` moved by the world-axes twist ``delta`` (d,) (Pose.retract)."""
        return Pose.of(pose, d).retract(delta).array()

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
    #: ``run.max_elastic_energy`` [J] (None: the default bound of ``close_loop``).
    max_elastic_energy: float | None = None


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
    """Build the controller, reference and plant of a validated config.

    The controller is built on its own model, the plant with its mismatch; every
    check is done here, before the first tick (config fields, limits, the LQR
    design, reachability of the reference).
    """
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
    sensors = sensors_from_config(system, cfg.plant)
    controller = controller_from_config(system, cfg.controller, sensors)
    reference = reference_from_config(system, cfg.reference)
    check_reachable(system, reference, cfg.run.duration)
    plant_system = build_system(apply_mismatch(cfg, cfg.plant.mismatch), folder)
    plant = plant_from_plant_config(plant_system, cfg.plant)
    return ClosedLoopSetup(cfg, controller, reference, plant, cfg.run.duration,
                           1.0 / cfg.controller.rate, substeps, cfg.run.max_elastic_energy)


def run_closed_loop(config: str | Path | SystemConfig, base_dir: str | Path = "."
                    ) -> ClosedLoopResult:
    """Run the closed loop a config file describes.

    See :func:`build_closed_loop`; the run lasts ``run.duration`` at the controller's
    rate.
    """
    if isinstance(config, SystemConfig):
        cfg, folder = config, Path(base_dir)
    else:
        cfg, folder = load_config(config), Path(config).parent
    setup = build_closed_loop(cfg, folder)
    return close_loop(setup.plant, setup.controller, setup.reference, setup.duration,
                      setup.period, substeps=setup.substeps,
                      max_elastic_energy=setup.max_elastic_energy)


def linearize_loop(setup: ClosedLoopSetup, plant_step: str = "exact") -> LoopModel:
    """Build the weight-independent parts of the linear closed loop of ``setup``.

    Parameters
    ----------
    plant_step
        ``"exact"``: the linear plant's exact zero-order-hold map (every mode at its
        own frequency); ``"midpoint"``: its implicit-midpoint step, the scheme
        :class:`coopctl.sim.plant.Plant` integrates with, to compare with a simulated
        run.  It slows every mode whose ``omega h`` is not small to
        ``2 atan(omega h / 2) / h`` (at 1 ms: 0.1 % at 16 Hz, 5 % at 127 Hz, 17 % at
        274 Hz) and damps the high ones far less.

    Raises
    ------
    ModelError
        If the controller is not of the flexible class, was designed at another pose
        than the hold, or does not share the plant's FE mesh.
    SimulationDivergedError
        If the static equilibrium at the hold cannot be found.
    ConfigError
        If the reference is not a hold, the sensing has a delay or ``plant_step`` is
        unknown.
    """
    if plant_step not in ("exact", "midpoint"):
        raise ConfigError("plant_step", f"must be 'exact' or 'midpoint', got '{plant_step}'")
    loop = setup.controller
    if not isinstance(loop, FlexibleController):
        raise ModelError(f"the linear closed loop is for the flexible class; this "
                         f"controller's system is '{setup.controller.system.object_class}'")
    point = loop.design_point
    cfg = setup.config
    if cfg.reference.type != "hold":
        raise ConfigError("reference.type", f"the linear loop is about a hold, got "
                          f"'{cfg.reference.type}'; use type: hold")
    if setup.plant.sensors.kind != "oracle":
        raise ConfigError("plant.sensors.set", "the linear loop models the controller on the "
                          "plant's state, not yet its observer on a cell's sensors; set "
                          "plant.sensors.set: oracle")
    if cfg.plant.sensing.delay > 0:
        raise ConfigError("plant.sensing.delay", "the linear loop models no measurement "
                          f"delay, got {cfg.plant.sensing.delay} s; set it to 0")
    csys, psys, period = setup.controller.system, setup.plant.system, setup.period
    pose = setup.reference.at(0.0).pose
    if np.abs(pose_error(pose, point.pose)).max() > 0:
        raise ModelError("the controller was designed at another pose than the hold")
    d = psys.dim
    tau_p, eq_p = static_equilibrium(psys, pose)
    lin_p = linearize(psys, eq_p, tau_p)
    a_p: Array
    b_p: Array
    if plant_step == "exact":
        a_p, b_p = zero_order_hold(lin_p.A, lin_p.B, period)
    else:
        half = np.eye(lin_p.A.shape[0]) - 0.5 * period * lin_p.A
        a_p = np.asarray(np.linalg.solve(half, np.eye(half.shape[0]) + 0.5 * period * lin_p.A),
                         dtype=float)
        b_p = np.asarray(np.linalg.solve(half, period * lin_p.B), dtype=float)
    t_q = ModalProjection(csys, psys).T
    t_x = sla.block_diag(np.eye(d), t_q, np.eye(d), t_q)   # [pose, q_e, twist, qd_e]
    offset = np.zeros(t_x.shape[0])
    offset[d:d + csys.n_elastic] = t_q @ eq_p.q_e - point.q_static
    tau_c = loop.feedforward(setup.reference.at(0.0), point.equilibrium.arm_q)
    model = LoopModel(a_p, b_p, tau_p, np.asarray(tau_c, float), point.k_pd, t_x, offset,
                      loop.inner_model(), np.zeros(0),
                      np.asarray(psys.obj.stiffness),  # type: ignore[attr-defined]
                      np.asarray(csys.obj.stiffness),  # type: ignore[attr-defined]
                      period, np.array(pose, dtype=float), eq_p.q_e.copy())
    # The config's initial state, not setup.plant.state (a run may have moved it).
    return replace(model, x0=model.deviation(initial_state(psys, cfg.plant.initial)))


def linearize_sensed_loop(setup: ClosedLoopSetup, plant_step: str = "exact",
                          start: Literal["zero", "plant"] = "zero"
                          ) -> sensed.SensedLinearLoop:
    """Build the linear closed loop of ``setup`` on a cell's sensors.

    :mod:`coopctl.sim.sensed_linear_loop`: the plant about its static equilibrium at
    the hold (``plant_step`` as :func:`linearize_loop`), its readings
    ``ceil(delay / period)`` ticks late, and ``FlexibleController.sense`` with its
    observer on the steady-state gain.

    ``start``: the observer's initial estimate in ``x0``: ``"zero"`` (the steady gain
    from a zero estimate: its first ticks ask kN m of the wrist), or ``"plant"`` (the
    plant's initial deviation projected on the controller's coordinates,
    :class:`~coopctl.control.modal_projection.ModalProjection`, about the controller's
    own static deflection: the start of a run, whose time-varying Kalman gain corrects
    its estimate within a few ticks).

    Raises
    ------
    ModelError
        For a controller not of the flexible class or designed at another pose.
    ConfigError
        For a reference that is not a hold, sensors that are not a cell's or not
        sampled every tick, or an unknown ``plant_step``.
    """
    loop, cfg, period = setup.controller, setup.config, setup.period
    if start not in ("zero", "plant"):
        raise ValueError(f"start must be 'zero' or 'plant', got {start!r}")
    if not isinstance(loop, FlexibleController):
        raise ModelError(f"the linear closed loop is for the flexible class; this "
                         f"controller's system is '{loop.system.object_class}'")
    if cfg.reference.type != "hold":
        raise ConfigError("reference.type", f"the linear loop is about a hold, got "
                          f"'{cfg.reference.type}'; use type: hold")
    enc = setup.plant.sensors.encoders
    if setup.plant.sensors.kind != "cell" or loop.sensing is None:
        raise ConfigError("plant.sensors.set", "the sensed linear loop models a cell's "
                          "sensors; set plant.sensors.set: cell (or use linearize_loop)")
    if not (abs(enc.rate * period - 1.0) <= 1e-9 or np.isinf(enc.rate) and setup.substeps == 1):
        raise ConfigError("plant.sensors.encoders.rate", f"the linear loop samples the sensors "
                          f"every tick: give {1.0 / period:g} Hz, got {enc.rate:g} Hz")
    psys, reference = setup.plant.system, setup.reference.at(0.0)
    tau_p, eq_p = static_equilibrium(psys, reference.pose)
    plant = sensed.sensed_plant(psys, loop.sensing, linearize(psys, eq_p, tau_p), period,
                                sensed.delay_ticks(enc.delay, period),
                                initial_state(psys, cfg.plant.initial), plant_step)
    lin = sensed.close_sensed_loop(plant, sensed.sensed_law(loop, reference))
    if start == "zero":
        return lin
    csys, d = loop.system, loop.system.dim
    t_q = ModalProjection(csys, psys).T
    z = np.zeros(lin.layout.estimate.stop - lin.layout.estimate.start)
    nxc = 2 * (d + csys.n_elastic)
    z[:nxc] = sla.block_diag(np.eye(d), t_q, np.eye(d), t_q) @ lin.plant.x0
    z[d:d + csys.n_elastic] += t_q @ lin.plant.q_static - loop.design_point.q_static
    return lin.starting_with(z)
