"""The plant/controller model split of a config.

The controller's model, and the plant's with the configured mismatch applied.
"""

from __future__ import annotations

from typing import Any

from coopctl.config.parsing import parse_config
from coopctl.config.schema import (
    ArticulatedObjectConfig,
    BeamObjectConfig,
    DampingConfig,
    MismatchConfig,
    RigidObjectConfig,
    SystemConfig,
)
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
    oc = cfg.object
    sm, sk, sd = mismatch.mass_scale, mismatch.stiffness_scale, mismatch.damping_scale
    obj: Any
    if isinstance(oc, RigidObjectConfig):
        obj = oc.model_copy(update={"mass": oc.mass * sm, "inertia": _scaled(oc.inertia, sm)})
    elif isinstance(oc, BeamObjectConfig):
        mat = oc.material
        obj = oc.model_copy(update={"material": mat.model_copy(update={
            "density": mat.density * sm, "E": mat.E * sk,
            "G": None if mat.G is None else mat.G * sk})})
    elif isinstance(oc, ArticulatedObjectConfig):
        obj = oc.model_copy(update={
            "parts": [p.model_copy(update={"mass": p.mass * sm,
                                           "inertia": _scaled(p.inertia, sm)})
                      for p in oc.parts],
            "joints": [j.model_copy(update={
                "stiffness": [v * sk for v in j.stiffness],
                "damping": None if j.damping is None else [v * sd for v in j.damping]})
                for j in oc.joints]})
    elif sm != 1.0 or sk != 1.0:
        raise ConfigError("plant.mismatch", "mass/stiffness scales do not apply to an FE file; "
                          "export the perturbed model instead")
    else:
        obj = oc
    if not isinstance(obj, RigidObjectConfig):
        update: dict[str, Any] = {"damping": _damped(obj.damping, sd)}
        if mismatch.modes is not None:
            update["modes"] = obj.modes.model_copy(update={"count": mismatch.modes})
        obj = obj.model_copy(update=update)
    grasps = cfg.grasps
    if mismatch.grasp_offsets is not None:
        if len(mismatch.grasp_offsets) != len(grasps):
            raise ConfigError("plant.mismatch.grasp_offsets",
                              f"{len(mismatch.grasp_offsets)} offsets for "
                              f"{len(grasps)} grasps")
        grasps = [g.model_copy(update={"position": [p + o for p, o in
                                                    zip(g.position, off, strict=True)]})
                  for g, off in zip(grasps, mismatch.grasp_offsets, strict=True)]
    # model_copy does not validate: the result is validated as a whole, as a config
    # file is (the same checks and messages).
    return parse_config(cfg.model_copy(update={"object": obj, "grasps": grasps}).model_dump())


def _scaled(inertia: float | list[list[float]], scale: float) -> float | list[list[float]]:
    """Return an inertia (I_zz or the 3x3 tensor) times ``scale``."""
    if isinstance(inertia, float | int):
        return inertia * scale
    return [[v * scale for v in row] for row in inertia]


def _damped(damping: DampingConfig | None, scale: float) -> DampingConfig | None:
    """Return modal damping with its ratios and Rayleigh coefficients times ``scale``."""
    if damping is None:
        return None
    ratio, rayleigh = damping.ratio, damping.rayleigh
    return damping.model_copy(update={
        "ratio": None if ratio is None else (
            ratio * scale if isinstance(ratio, float | int) else [v * scale for v in ratio]),
        "rayleigh": None if rayleigh is None else [v * scale for v in rayleigh]})
