"""A cell's sensors from a validated ``plant`` section: its ``sensors`` (and ``sensing``).

``plant.sensors.set: cell`` gives the channels ``plant.sensors`` describes, arm and
grasp names resolved against the system; ``set: oracle`` the plant's own state, with
``plant.sensing``'s delay and noise (:func:`coopctl.sim.sensor_specs.oracle_sensors`).
Strain gauges' ``points`` are resolved to the object's FE nodes
(:meth:`~coopctl.model.objects.fem.FEModel.node_at`).
"""

from __future__ import annotations

import numpy as np

from coopctl.config.schema import PlantConfig, SensingConfig, to_runtime
from coopctl.config.schema.plant import (
    EncodersConfig,
    ForceTorqueConfig,
    SensorsConfig,
    StrainGaugesConfig,
)
from coopctl.errors import ConfigError
from coopctl.model.objects.fem import FEModel
from coopctl.model.objects.strain import GAUGE_FIELD, beam_fibres, object_strain_rows
from coopctl.model.system import CooperativeSystem
from coopctl.sim.sensor_specs import (
    EncoderSpec,
    ForceTorqueSpec,
    JointTorqueSpec,
    SensorSet,
    StrainGaugeSpec,
    oracle_sensors,
)
from coopctl.sim.signals import Sensing

#: The channel sections an ``oracle`` set does not take.
_CHANNELS = ("encoders", "force_torque", "joint_torque", "strain_gauges")


def sensors_from_config(system: CooperativeSystem, pc: PlantConfig) -> SensorSet:
    """Return the sensor set a validated ``plant`` section gives ``system``.

    Raises
    ------
    ConfigError
        Naming ``plant.sensing`` (not at its defaults with ``sensors.set: cell``),
        ``plant.sensors.<channel>`` (given with ``set: oracle``),
        ``plant.sensors.encoders.off[.<arm>]`` (an unknown arm, a joint index out of
        range), ``plant.sensors.force_torque.grasps`` (an unknown or repeated arm),
        ``plant.sensors.force_torque.bias`` (not one value or d) or
        ``plant.sensors.strain_gauges.nodes`` / ``.points`` (:func:`strain_gauges`).
    """
    sc = pc.sensors
    if sc.set == "oracle":
        _check_oracle(sc)
        return oracle_sensors(to_runtime(Sensing, pc.sensing))
    if pc.sensing != SensingConfig():
        raise ConfigError("plant.sensing", "with plant.sensors.set: cell the controller reads "
                          "the cell's sensors, not the plant's state, so plant.sensing (the "
                          "oracle's delay and noise) does not apply: set plant.sensors.set: "
                          "oracle to use it, or give the sensors' delay and noise in "
                          "plant.sensors.encoders and plant.sensors.force_torque")
    ft = None if sc.force_torque is None else _force_torque(system, sc.force_torque)
    jt = None if sc.joint_torque is None else to_runtime(JointTorqueSpec, sc.joint_torque)
    return SensorSet(
        kind="cell", encoders=to_runtime(EncoderSpec, sc.encoders),
        encoder_mask=encoder_mask(system, sc.encoders),
        force_torque=ft,
        ft_grasps=None if sc.force_torque is None else grasp_mask(system, sc.force_torque),
        joint_torque=jt,
        strain_gauges=None if sc.strain_gauges is None else strain_gauges(system,
                                                                          sc.strain_gauges))


def strain_gauges(system: CooperativeSystem, gc: StrainGaugesConfig) -> StrainGaugeSpec:
    """Return the gauges' spec, their ``points`` (R_p, [m]) resolved to FE nodes.

    Raises
    ------
    ConfigError
        Naming ``plant.sensors.strain_gauges`` for both ``nodes`` and ``points`` or
        neither, ``plant.sensors.strain_gauges.nodes`` for an object that is not a beam
        with a section height, ``plant.sensors.strain_gauges.points[i]`` for a point
        that is not a node.
    """
    field = "plant.sensors.strain_gauges"
    if (gc.nodes is None) == (gc.points is None):
        raise ConfigError(field, "give the gauges' nodes (FE node indices) or their points "
                          "(positions in R_p [m]), one of the two"
                          + (", not both" if gc.nodes is not None else ""))
    fe = getattr(system.obj, "fe", None)
    beam_fibres(fe if isinstance(fe, FEModel) else None,   # a beam, or raise
                GAUGE_FIELD if gc.points is None else f"{field}.points")
    assert isinstance(fe, FEModel)
    if gc.points is None:
        nodes = tuple(gc.nodes or ())
    else:
        nodes = tuple(_gauge_node(fe, p, f"{field}.points[{i}]")
                      for i, p in enumerate(gc.points))
    spec = to_runtime(StrainGaugeSpec, gc, nodes=nodes)
    object_strain_rows(system.obj, spec.nodes)   # raises for a node the beam lacks
    return spec


def _gauge_node(fe: FEModel, point: list[float], field: str) -> int:
    """Return the FE node at a gauge's ``point`` (R_p, [m]), or raise naming ``field``."""
    try:
        return fe.node_at(np.asarray(point, dtype=float), field)
    except ConfigError as exc:   # node_at words it for a grasp
        raise ConfigError(field, str(exc).split(": ", 1)[1].replace(
            "grasp point", "gauge point").replace("grasp at a node", "put the gauge at a "
                                                  "node")) from None


def _check_oracle(sc: SensorsConfig) -> None:
    """Refuse the channel sections with ``set: oracle`` (its channels are perfect)."""
    # By value, not by the fields set: a config re-validated from its dump (the
    # controller's model, an override) sets every field.
    defaults = SensorsConfig()
    given = [name for name in _CHANNELS if getattr(sc, name) != getattr(defaults, name)]
    if given:
        raise ConfigError(f"plant.sensors.{given[0]}", "the oracle set reads perfect encoders "
                          "and wrist sensors as late as its state (plant.sensing.delay); "
                          "remove this section, or set plant.sensors.set: cell")


def _arm_index(system: CooperativeSystem, name: str, field: str) -> int:
    """Return the index of the arm called ``name``, or raise a ConfigError naming ``field``."""
    names = [arm.name for arm in system.arms]
    if name not in names:
        raise ConfigError(field, f"no arm named '{name}'; the arms are {names}")
    return names.index(name)


def encoder_mask(system: CooperativeSystem,
                 ec: EncodersConfig) -> tuple[tuple[bool, ...], ...]:
    """Return per arm, per joint, whether its encoder is on (``off`` resolved).

    Raises
    ------
    ConfigError
        Naming ``plant.sensors.encoders.off`` for an unknown arm, or
        ``plant.sensors.encoders.off.<arm>`` for a joint index out of range or repeated.
    """
    mask = [[True] * arm.n_joints for arm in system.arms]
    for name, joints in ec.off.items():
        i = _arm_index(system, name, "plant.sensors.encoders.off")
        field = f"plant.sensors.encoders.off.{name}"
        m = system.arms[i].n_joints
        for j in joints:
            if not 0 <= j < m:
                raise ConfigError(field, f"joint index {j} out of range: arm '{name}' has {m} "
                                  f"joints, indices 0 to {m - 1} in its joint order")
            if not mask[i][j]:
                raise ConfigError(field, f"joint index {j} is listed twice")
            mask[i][j] = False
    return tuple(tuple(m) for m in mask)


def grasp_mask(system: CooperativeSystem, fc: ForceTorqueConfig) -> tuple[bool, ...]:
    """Return per grasp whether it has a wrist sensor (``grasps``: arm names, or ``all``).

    Raises
    ------
    ConfigError
        Naming ``plant.sensors.force_torque.grasps`` for an unknown or repeated arm.
    """
    if fc.grasps == "all":
        return (True,) * len(system.grasps)
    field = "plant.sensors.force_torque.grasps"
    wanted = set()
    for name in fc.grasps:
        i = _arm_index(system, name, field)
        if i in wanted:
            raise ConfigError(field, f"arm '{name}' is listed twice")
        wanted.add(i)
    return tuple(g.arm in wanted for g in system.grasps)


def _force_torque(system: CooperativeSystem, fc: ForceTorqueConfig) -> ForceTorqueSpec:
    """Return the wrist sensors' spec, its bias checked against the task dimension.

    Raises
    ------
    ConfigError
        Naming ``plant.sensors.force_torque.bias`` for a list not of d values.
    """
    bias = fc.bias if isinstance(fc.bias, float | int) else tuple(fc.bias)
    spec = to_runtime(ForceTorqueSpec, fc, bias=bias)
    spec.per_axis(system.dim)  # raises for a per-axis bias of the other dimension
    return spec
