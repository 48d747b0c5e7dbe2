"""plant.sensors (issue 16): the config section and coopctl.config.sensors_builder."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

import coopctl
from coopctl.config.parsing import parse_config
from coopctl.config.schema.plant import (
    EncodersConfig,
    ForceTorqueConfig,
    JointTorqueConfig,
    PlantConfig,
    StrainGaugesConfig,
)
from coopctl.config.sensors_builder import sensors_from_config
from coopctl.sim.sensors import (
    EncoderSpec,
    ForceTorqueSpec,
    JointTorqueSpec,
    SensorBank,
    StrainGaugeSpec,
    cell_sensors,
    oracle_sensors,
)
from coopctl.sim.signals import Sensing
from tests.conftest import config_dict, shipped


def _plant(name: str, **plant: Any) -> PlantConfig:
    """The plant section of a shipped config with ``plant`` keys set."""
    data = config_dict(name)
    data.setdefault("plant", {}).update(plant)
    return parse_config(data).plant


def _sensors(name: str, sensors: dict[str, Any], **plant: Any) -> Any:
    return sensors_from_config(shipped(name), _plant(name, sensors=sensors, **plant))


@pytest.mark.parametrize("name", ["paper_rigid", "paper_flexible"])
def test_default_section_gives_the_default_cell(name: str) -> None:
    """No plant.sensors, or ``set: cell`` alone: the default cell sensors of cell_sensors."""
    system = shipped(name)
    assert sensors_from_config(system, _plant(name, sensors={})) == cell_sensors(system)
    assert sensors_from_config(system, _plant(name)) == cell_sensors(system)


@pytest.mark.parametrize(("section", "runtime", "config_only"), [
    (EncodersConfig, EncoderSpec, {"off"}),
    (ForceTorqueConfig, ForceTorqueSpec, {"grasps"}),
    (JointTorqueConfig, JointTorqueSpec, set()),
])
def test_config_defaults_are_the_runtime_defaults(section: type, runtime: type,
                                                  config_only: set[str]) -> None:
    """Every runtime field has its config key with the same default (one source of truth)."""
    fields = {f.name: f.default for f in dataclasses.fields(runtime)}
    assert set(section.model_fields) == set(fields) | config_only
    for name, default in fields.items():
        assert section.model_fields[name].default == default, name


def test_channels_resolve_names_against_the_system() -> None:
    """off: arm name -> joint indices from 0; grasps: arm names; figures copied."""
    ss = _sensors("paper_flexible", {
        "encoders": {"noise": 1e-5, "delay": 2e-3, "rate": 500.0, "off": {"arm2": [0, 2]}},
        "force_torque": {"grasps": ["arm2"], "bias": [1.0, 2.0, 3.0], "rate": 7000.0},
        "joint_torque": {"noise": 0.1}})
    assert ss.kind == "cell"
    assert ss.encoders == EncoderSpec(noise=1e-5, delay=2e-3, rate=500.0)
    assert ss.encoder_mask == ((True, True, True), (False, True, False))
    assert ss.ft_grasps == (False, True)
    assert ss.force_torque == ForceTorqueSpec(bias=(1.0, 2.0, 3.0), rate=7000.0)
    assert ss.joint_torque == JointTorqueSpec(noise=0.1)
    SensorBank(shipped("paper_flexible"), ss)   # the masks fit the system


def test_no_wrist_sensors() -> None:
    """force_torque: null: no wrist sensor at any grasp."""
    ss = _sensors("paper_rigid", {"force_torque": None})
    assert ss.force_torque is None
    assert ss.ft_on(shipped("paper_rigid")) == (False, False)


def test_oracle_set_takes_plant_sensing() -> None:
    """set: oracle: the plant's state with plant.sensing's delay and noise."""
    sensing = {"delay": 0.002, "pose_noise": 1e-4}
    ss = _sensors("paper_rigid", {"set": "oracle"}, sensing=sensing)
    assert ss == oracle_sensors(Sensing(delay=0.002, pose_noise=1e-4))
    assert ss.kind == "oracle" and ss.encoders.delay == 0.002


@pytest.mark.parametrize(("sensors", "plant", "field", "words"), [
    ({}, {"sensing": {"delay": 0.002}}, "plant.sensing", "plant.sensors.set: oracle"),
    ({"set": "oracle", "encoders": {"noise": 1e-5}}, {}, "plant.sensors.encoders", "oracle"),
    ({"encoders": {"off": {"arm3": [0]}}}, {}, "plant.sensors.encoders.off", "arm1"),
    ({"encoders": {"off": {"arm1": [3]}}}, {}, "plant.sensors.encoders.off.arm1", "0 to 2"),
    ({"encoders": {"off": {"arm1": [-1]}}}, {}, "plant.sensors.encoders.off.arm1", "range"),
    ({"encoders": {"off": {"arm1": [1, 1]}}}, {}, "plant.sensors.encoders.off.arm1", "twice"),
    ({"force_torque": {"grasps": ["arm9"]}}, {}, "plant.sensors.force_torque.grasps", "arm2"),
    ({"force_torque": {"grasps": ["arm1", "arm1"]}}, {}, "plant.sensors.force_torque.grasps",
     "twice"),
    ({"force_torque": {"bias": [0.0] * 6}}, {}, "plant.sensors.force_torque.bias", "planar"),
    ({"force_torque": {"bias": [0.0, 1.0]}}, {}, "plant.sensors.force_torque.bias", "3"),
])
def test_bad_sections_name_their_field(sensors: dict[str, Any], plant: dict[str, Any],
                                       field: str, words: str) -> None:
    """Each mistake is a ConfigError naming its field, with the fix in the message."""
    with pytest.raises(coopctl.ConfigError) as info:
        _sensors("paper_rigid", sensors, **plant)
    assert info.value.field == field
    assert words in str(info.value)


@pytest.mark.parametrize(("sensors", "field"), [
    ({"encoders": {"noise": -1.0}}, "plant.sensors.encoders.noise"),
    ({"encoders": {"rate": 0.0}}, "plant.sensors.encoders.rate"),
    ({"force_torque": {"delay": -1e-3}}, "plant.sensors.force_torque.delay"),
    ({"set": "perfect"}, "plant.sensors.set"),
    ({"encoders": {"latency": 1e-3}}, "plant.sensors.encoders.latency"),
])
def test_schema_refuses_bad_values(sensors: dict[str, Any], field: str) -> None:
    """The schema refuses out-of-range figures and unknown keys, naming the field."""
    with pytest.raises(coopctl.ConfigError) as info:
        _plant("paper_rigid", sensors=sensors)
    assert info.value.field == field


# ------------------------------------------------------------------ strain gauges
def test_strain_gauge_defaults_are_the_runtime_defaults() -> None:
    """Every runtime field but the nodes has its key with the same default; ``points`` is
    the config's other way to give the nodes."""
    fields = {f.name: f.default for f in dataclasses.fields(StrainGaugeSpec)}
    assert set(StrainGaugesConfig.model_fields) == set(fields) | {"points"}
    for name, default in fields.items():
        if name != "nodes":
            assert StrainGaugesConfig.model_fields[name].default == default, name


def test_strain_gauges_by_node_or_by_point() -> None:
    """Nodes 10, 20, 30 of the 40-element strip lie at x = -0.15, 0 and 0.15 m in R_p:
    the points resolve to them; the figures are copied; the default set has no gauges."""
    by_node = _sensors("paper_flexible", {"force_torque": None, "strain_gauges": {
        "nodes": [10, 20, 30], "noise": 2e-6, "bias": 1e-6}})
    by_point = _sensors("paper_flexible", {"force_torque": None, "strain_gauges": {
        "points": [[-0.15, 0.0, 0.0], [0.0, 0.0, 0.0], [0.15, 0.0, 0.0]], "noise": 2e-6,
        "bias": 1e-6}})
    assert by_node.strain_gauges == StrainGaugeSpec((10, 20, 30), noise=2e-6, bias=1e-6)
    assert by_point == by_node
    assert _sensors("paper_flexible", {}).strain_gauges is None
    SensorBank(shipped("paper_flexible"), by_node)


@pytest.mark.parametrize(("name", "gauges", "field", "words"), [
    ("paper_flexible", {"nodes": [1], "points": [[0.0, 0.0, 0.0]]},
     "plant.sensors.strain_gauges", "not both"),
    ("paper_flexible", {}, "plant.sensors.strain_gauges", "one of the two"),
    ("paper_flexible", {"nodes": [41]}, "plant.sensors.strain_gauges.nodes", "0 to 40"),
    ("paper_flexible", {"nodes": [3, 3]}, "plant.sensors.strain_gauges.nodes", "twice"),
    ("paper_flexible", {"points": [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]]},
     "plant.sensors.strain_gauges.points[1]", "gauge point"),
    ("paper_rigid", {"nodes": [1]}, "plant.sensors.strain_gauges.nodes", "beam"),
    ("paper_articulated", {"nodes": [1]}, "plant.sensors.strain_gauges.nodes", "beam"),
    ("paper_rigid", {"points": [[0.0, 0.0, 0.0]]}, "plant.sensors.strain_gauges.points",
     "beam"),
    ("paper_flexible", {"nodes": [True, 20]}, "plant.sensors.strain_gauges.nodes[0]",
     "integer"),
])
def test_bad_strain_gauges_name_their_field(name: str, gauges: dict[str, Any], field: str,
                                            words: str) -> None:
    """Both ways or neither, an unknown node, a point off the mesh, an object that is not
    a beam: a ConfigError naming the field, before anything runs."""
    with pytest.raises(coopctl.ConfigError) as info:
        _sensors(name, {"strain_gauges": gauges})
    assert info.value.field == field
    assert words in str(info.value)


def test_oracle_set_takes_no_strain_gauges() -> None:
    """The oracle set reads the plant's state: a gauge section with it is refused."""
    with pytest.raises(coopctl.ConfigError) as info:
        _sensors("paper_flexible", {"set": "oracle", "strain_gauges": {"nodes": [20]}})
    assert info.value.field == "plant.sensors.strain_gauges"
