"""The plant/controller model split of a config.

The controller's model, and the plant's with the configured mismatch applied.
"""

from __future__ import annotations

import numpy as np

from coopctl.config.parsing import parse_config
from coopctl.config.schema import MismatchConfig, SystemConfig
from coopctl.errors import ConfigError


def controller_model_config(cfg: SystemConfig) -> SystemConfig:
    """Return the configuration of the controller's model.

    That is ``cfg`` with the object's modal basis replaced by ``controller.modes`` when
    given.
    """
    if cfg.controller.modes is None:
        return cfg
    data = cfg.model_dump()
    if "modes" not in data["object"]:
        raise ConfigError("controller.modes",
                          f"a {cfg.object.type} object has no modal basis to choose; remove "
                          "controller.modes")
    data["object"]["modes"] = cfg.controller.modes.model_dump()
    return parse_config(data)


def apply_mismatch(cfg: SystemConfig, mismatch: MismatchConfig) -> SystemConfig:
    """Return the configuration of a plant that differs from ``cfg`` as ``mismatch`` says.

    Mass scale: rigid mass and inertia, beam density, part masses and inertias.
    Stiffness scale: beam E (and G), joint stiffnesses.  Damping scale: modal
    ratios, Rayleigh coefficients, joint damping.  ``modes``: elastic coordinate
    count.  Grasp offsets move each grasp point [m] (on an FE object it must land
    on a node).
    """
    data = cfg.model_dump()
    obj = data["object"]
    sm, sk, sd = mismatch.mass_scale, mismatch.stiffness_scale, mismatch.damping_scale
    kind = obj["type"]
    if kind == "rigid":
        obj["mass"] *= sm
        obj["inertia"] = (obj["inertia"] * sm if isinstance(obj["inertia"], float | int)
                          else (np.array(obj["inertia"]) * sm).tolist())
    elif kind == "beam":
        obj["material"]["density"] *= sm
        obj["material"]["E"] *= sk
        if obj["material"].get("G") is not None:
            obj["material"]["G"] *= sk
    elif kind == "articulated":
        for part in obj["parts"]:
            part["mass"] *= sm
            part["inertia"] = (part["inertia"] * sm if isinstance(part["inertia"], float | int)
                               else (np.array(part["inertia"]) * sm).tolist())
        for joint in obj["joints"]:
            joint["stiffness"] = [v * sk for v in joint["stiffness"]]
            if joint.get("damping") is not None:
                joint["damping"] = [v * sd for v in joint["damping"]]
    elif sm != 1.0 or sk != 1.0:
        raise ConfigError("plant.mismatch", "mass/stiffness scales do not apply to an FE file; "
                          "export the perturbed model instead")
    if kind != "rigid":
        damp = obj.get("damping")
        if damp is not None:
            if damp.get("ratio") is not None:
                r = damp["ratio"]
                damp["ratio"] = r * sd if isinstance(r, float | int) else [v * sd for v in r]
            if damp.get("rayleigh") is not None:
                damp["rayleigh"] = [v * sd for v in damp["rayleigh"]]
        if mismatch.modes is not None:
            obj["modes"]["count"] = mismatch.modes
    if mismatch.grasp_offsets is not None:
        if len(mismatch.grasp_offsets) != len(data["grasps"]):
            raise ConfigError("plant.mismatch.grasp_offsets",
                              f"{len(mismatch.grasp_offsets)} offsets for "
                              f"{len(data['grasps'])} grasps")
        for g, off in zip(data["grasps"], mismatch.grasp_offsets, strict=True):
            g["position"] = (np.array(g["position"]) + off).tolist()
    return parse_config(data)
