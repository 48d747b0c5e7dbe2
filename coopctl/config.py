"""YAML configuration: the pydantic schema and :func:`load_system`.

Every length is in m, angle in rad, mass in kg, inertia in kg m^2.  Unknown
fields are rejected; a missing or non-physical value raises
:class:`coopctl.errors.ConfigError` naming the field.
"""

from __future__ import annotations

import types
from importlib import metadata
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
import pinocchio as pin
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from ._spatial import rpy_matrix
from .arms import Arm, IKSettings
from .errors import ConfigError
from .grasp import Grasp, grasp_directions
from .mdh import MDHRow, build_mdh_model
from .objects.articulated import ArticulatedBody, CompliantJoint, RigidPart, articulated_model
from .objects.base import ObjectModel
from .objects.fem import BeamSection, beam, load_npz
from .objects.flexible import FlexibleBody
from .objects.modal import ModalBasis, craig_bampton_modes, free_free_modes, modal_damping
from .objects.rigid import RigidObject
from .system import CooperativeSystem

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    # NaN and infinity are refused where they are read: a NaN gravity or length
    # otherwise surfaces far away, as a LAPACK failure or a "singular" arm.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PlacementConfig(_Strict):
    """A placement: position [m] and roll-pitch-yaw [rad] (Rz Ry Rx)."""

    position: Vec3 = [0.0, 0.0, 0.0]
    rpy: Vec3 = [0.0, 0.0, 0.0]


class MDHRowConfig(_Strict):
    """One row of a Khalil modified-DH table with the link's inertial parameters."""

    sigma: Literal[0, 1, 2]
    gamma: float = 0.0
    b: float = 0.0
    alpha: float = 0.0
    d: float = 0.0
    theta: float = 0.0
    r: float = 0.0
    XX: float = 0.0
    XY: float = 0.0
    XZ: float = 0.0
    YY: float = 0.0
    YZ: float = 0.0
    ZZ: float = 0.0
    MX: float = 0.0
    MY: float = 0.0
    MZ: float = 0.0
    M: float = 0.0


class IKConfig(_Strict):
    """Inverse kinematics of the grasp frame."""

    method: Literal["planar_3r", "newton"] = "newton"
    elbow: Literal["positive", "negative", "any"] = "any"
    elbow_joint: int = Field(1, ge=0)
    q_init: list[float] | None = None
    tolerance: float = Field(1e-12, gt=0)
    max_iterations: int = Field(100, ge=1)


class URDFConfig(_Strict):
    """A URDF file: ``path`` relative to the config file, or to ``package``'s share folder."""

    path: str
    package: str | None = None


class ArmConfig(_Strict):
    """One arm: a modified-DH table or a URDF, its base, joints and IK."""

    name: str
    base: PlacementConfig = PlacementConfig()
    mdh: list[MDHRowConfig] | None = None
    urdf: URDFConfig | None = None
    grasp_frame: str | None = None
    actuated: list[bool] | None = None
    ik: IKConfig = IKConfig()


class RigidObjectConfig(_Strict):
    """A rigid object: mass, centre of mass in R_p, inertia about the centre of mass.

    ``inertia`` is either I_zz (a number, for planar systems: the tensor is
    taken as I_zz times identity) or the full 3x3 tensor in R_p axes.
    """

    type: Literal["rigid"]
    mass: float
    com: Vec3 = [0.0, 0.0, 0.0]
    inertia: float | list[Vec3]


class SectionConfig(_Strict):
    """Beam cross-section: a solid rectangle (height in-plane along y, width along z)
    or given properties [m^2, m^4]."""

    type: Literal["rectangle", "general"] = "rectangle"
    height: float | None = None
    width: float | None = None
    area: float | None = None
    iy: float | None = None
    iz: float | None = None
    torsion: float | None = None


class MaterialConfig(_Strict):
    """Material: Young's modulus E [Pa], shear modulus G [Pa] or Poisson's ratio nu,
    density [kg/m^3]; optionally the yield strength [Pa], the limit on the bending
    stress a run reports (:mod:`coopctl.model_range`)."""

    E: float
    density: float
    G: float | None = None
    nu: float | None = None
    yield_strength: float | None = Field(None, gt=0.0)


class ModesConfig(_Strict):
    """Modal reduction: basis, number N of elastic coordinates, rigid-mode threshold."""

    basis: Literal["free_free", "craig_bampton"] = "free_free"
    count: int | None = None
    zero_ratio: float = Field(1e-5, gt=0.0, lt=1.0)


class DampingConfig(_Strict):
    """Modal damping: a ratio (one, or one per mode) or Rayleigh (alpha [1/s], beta [s])."""

    ratio: float | list[float] | None = None
    rayleigh: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None


class BeamObjectConfig(_Strict):
    """A straight Euler-Bernoulli beam along R_p's x axis, centred on R_p."""

    type: Literal["beam"]
    length: float
    section: SectionConfig
    material: MaterialConfig
    elements: int
    modes: ModesConfig
    damping: DampingConfig | None = None
    evaluation: Literal["fast", "projection"] = "fast"


class FEFileObjectConfig(_Strict):
    """An FE model exported to .npz (arrays M, K, nodes), path relative to the config."""

    type: Literal["fe_file"]
    path: str
    modes: ModesConfig
    damping: DampingConfig | None = None
    evaluation: Literal["fast", "projection"] = "fast"


class PartConfig(_Strict):
    """A rigid part of an articulated object; ``node`` is its attachment point
    (default its centre of mass)."""

    name: str
    mass: float
    com: Vec3
    inertia: float | list[Vec3]
    node: Vec3 | None = None


class JointConfig(_Strict):
    """A compliant joint between two parts: stiffness (and damping) per direction,
    (x, y, rz) planar or (x, y, z, rx, ry, rz) spatial, R_p axes."""

    parts: Annotated[list[str], Field(min_length=2, max_length=2)]
    position: Vec3
    stiffness: list[float]
    damping: list[float] | None = None


class ArticulatedObjectConfig(_Strict):
    """Rigid parts joined by compliant joints."""

    type: Literal["articulated"]
    parts: list[PartConfig]
    joints: list[JointConfig]
    modes: ModesConfig = ModesConfig()
    damping: DampingConfig | None = None
    evaluation: Literal["fast", "projection"] = "fast"


ObjectConfig = Annotated[
    RigidObjectConfig | BeamObjectConfig | FEFileObjectConfig | ArticulatedObjectConfig,
    Field(discriminator="type"),
]


class GraspConfig(_Strict):
    """The grasp of one arm: type, point and orientation on the object."""

    arm: str
    type: str | list[str]
    position: Vec3
    rpy: Vec3 = [0.0, 0.0, 0.0]
    load_share: float | None = None

    @field_validator("type")
    @classmethod
    def _known(cls, v: str | list[str]) -> str | list[str]:
        grasp_directions(v if isinstance(v, str) else tuple(v))
        return v


class NominalConfig(_Strict):
    """Nominal pose of R_p: (x, y, theta) planar, or position + rpy spatial."""

    pose: list[float] | None = None
    position: Vec3 | None = None
    rpy: Vec3 = [0.0, 0.0, 0.0]


class LimitsConfig(_Strict):
    """Numerical limits of the model."""

    max_jacobian_condition: float = Field(1e6, gt=1.0)
    rank_tolerance: float = Field(1e-9, gt=0.0, lt=1.0)


class ExciteConfig(_Strict):
    """Initial excitation of one elastic mode: its peak nodal displacement [m].

    ``shape: object``: the object's own modal coordinate ``mode`` (a free-free mode
    moves the grasp nodes, so the arms start displaced too); ``locked``: the
    ``mode``-th mode of the closed chain with every joint locked (the grasps stay
    where they are, the arms start at rest at their equilibrium joints).
    """

    mode: int = Field(1, ge=1)
    deflection: float
    shape: Literal["object", "locked"] = "object"


class InitialConfig(_Strict):
    """Initial state of the plant (defaults: nominal pose, at rest, static deflection)."""

    pose: list[float] | None = None
    position: Vec3 | None = None
    rpy: Vec3 = [0.0, 0.0, 0.0]
    twist: list[float] | None = None
    q_e: list[float] | None = None
    qd_e: list[float] | None = None
    equilibrium: bool = True
    excite: ExciteConfig | None = None


class MismatchConfig(_Strict):
    """How the plant differs from the model: scale factors, mode count, grasp offsets [m]."""

    mass_scale: float = Field(1.0, gt=0.0)
    stiffness_scale: float = Field(1.0, gt=0.0)
    damping_scale: float = Field(1.0, ge=0.0)
    modes: int | None = Field(None, ge=1)
    grasp_offsets: list[Vec3] | None = None


class PushConfig(_Strict):
    """An external wrench at R_p's origin, world axes (d values) [N, N m]."""

    wrench: list[float]
    start: float = Field(ge=0.0)
    duration: float = Field(gt=0.0)


class SensingConfig(_Strict):
    """Delay [s] and noise standard deviations of what the controller sees."""

    delay: float = Field(0.0, ge=0.0)
    pose_noise: float = Field(0.0, ge=0.0)
    twist_noise: float = Field(0.0, ge=0.0)
    q_e_noise: float = Field(0.0, ge=0.0)
    qd_e_noise: float = Field(0.0, ge=0.0)


class PlantConfig(_Strict):
    """The simulated plant: step, initial state, mismatch, disturbances, sensing.  In a
    closed-loop run the plant takes ``period / dt`` steps of ``dt`` [s] per control
    period (the torque held over them); ``dt`` must divide the period."""

    dt: float = Field(1e-3, gt=0.0)
    initial: InitialConfig = InitialConfig()
    mismatch: MismatchConfig = MismatchConfig()
    pushes: list[PushConfig] = []
    torque_noise: float = Field(0.0, ge=0.0)
    sensing: SensingConfig = SensingConfig()
    seed: int = 0
    energy_bound: float = Field(1e3, gt=0.0)


class DistributionConfig(_Strict):
    """The torque-distribution QP: weights, limits [N m, N or N m] and solver."""

    solver: str = "proxqp"
    w_internal: float = 1.0
    w_effort: float = 1e-6
    w_rate: float = 0.0
    w_motion_slack: float = 1e6
    tau_limit: float | list[float] | None = None
    tau_min: list[float] | None = None
    tau_max: list[float] | None = None
    wrench_min: list[float] | None = None
    wrench_max: list[float] | None = None
    rate_limit: float | list[float] | None = None
    friction: float | None = None
    min_normal: float = 0.0
    max_iter: int = Field(1000, ge=1, description="iteration cap of one QP solve")
    time_limit: float | None = Field(
        None, gt=0.0,
        description="CPU-time cap of one tick's QP solves [s]; default one control period")


class GainsConfig(_Strict):
    """Object-space PD gains [1/s^2, 1/s] and the elastic task's gains."""

    kp: float | list[float] = 400.0
    kd: float | list[float] = 40.0
    elastic_kp: float = 400.0
    elastic_kd: float = 40.0
    elastic_ki: float = 0.0
    joint_kp: float | list[float] = Field(2000.0, description="flexible class: joint PD [N m/rad]")
    joint_kd: float | list[float] = Field(100.0, description="flexible class: [N m s/rad]")


class LQRConfig(_Strict):
    """The elastic LQR of the flexible class (see :func:`coopctl.lqr.design_discrete_lqr`):
    weights on the pose error [1/m^2], the twist [s^2/m^2], the elastic energy of the
    weighted ``modes`` (indices from 0; default all), the torque [1/(N m)^2] and its
    increment per tick; re-designed when the reference moves ``redesign_distance``
    [m or rad] from the last design pose."""

    pose_weight: float = Field(10.0, ge=0.0)
    velocity_weight: float = Field(0.1, ge=0.0)
    elastic_weight: float = Field(1000.0, ge=0.0)
    torque_weight: float = Field(1e-3, gt=0.0)
    rate_weight: float = Field(0.3, ge=0.0)
    modes: list[int] | None = None
    redesign_distance: float = Field(0.02, gt=0.0)
    integral_weight: float = Field(0.0, ge=0.0)


class ControllerConfig(_Strict):
    """The controller: rate [Hz], gains, QP and internal-wrench demand (named basis); for
    a flexible object its own modal basis (``modes``, default the object's) and the
    elastic LQR (``lqr``, none: joint PD hold only)."""

    rate: float = Field(1000.0, gt=0.0)
    gains: GainsConfig = GainsConfig()
    distribution: DistributionConfig = DistributionConfig()
    internal_demand: list[float] = []
    modes: ModesConfig | None = None
    lqr: LQRConfig | None = None


class ReferenceConfig(_Strict):
    """The object's reference: ``hold``, ``minimum_jerk`` to ``goal`` (offsets from the
    nominal pose, task coordinates [m, rad]) or ``periodic`` about the nominal pose."""

    type: Literal["hold", "minimum_jerk", "periodic"] = "hold"
    goal: list[float] | None = None
    start: float = Field(0.0, ge=0.0)
    duration: float = Field(1.0, gt=0.0)
    amplitude: list[float] | None = None
    frequency: float = Field(1.0, gt=0.0)


class RunConfig(_Strict):
    """How long the closed loop runs [s]."""

    duration: float = Field(1.0, gt=0.0)


class SystemConfig(_Strict):
    """Top-level system configuration."""

    name: str
    task: Literal["planar", "spatial"]
    gravity: Vec3 = [0.0, 0.0, -9.81]
    arms: list[ArmConfig] = Field(min_length=1)
    object: ObjectConfig
    grasps: list[GraspConfig]
    nominal: NominalConfig
    limits: LimitsConfig = LimitsConfig()
    plant: PlantConfig = PlantConfig()
    controller: ControllerConfig = ControllerConfig()
    reference: ReferenceConfig = ReferenceConfig()
    run: RunConfig = RunConfig()


def controller_model_config(cfg: SystemConfig) -> SystemConfig:
    """The configuration of the controller's model: ``cfg`` with the object's modal
    basis replaced by ``controller.modes`` when given."""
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
    """The configuration of a plant that differs from ``cfg`` as ``mismatch`` says.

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


def _field_path(loc: tuple[int | str, ...] | list[int | str]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _alternatives(annotation: Any) -> list[Any]:
    """An annotation's alternatives: ``Annotated`` and ``None`` stripped, unions split."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _alternatives(get_args(annotation)[0])
    if origin is Union or origin is types.UnionType:
        return [a for arg in get_args(annotation) for a in _alternatives(arg)]
    if annotation is type(None):
        return []
    return [annotation]


def _is_model(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _type_tags(model: type[BaseModel]) -> tuple[Any, ...]:
    f = model.model_fields.get("type")
    if f is None or get_origin(f.annotation) is not Literal:
        return ()
    return get_args(f.annotation)


def _type_name(annotation: Any) -> str:
    """A short name of a type annotation, as pydantic tags union members: ``list[float]``."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _type_name(get_args(annotation)[0])
    if origin is list:
        return f"list[{', '.join(_type_name(a) for a in get_args(annotation))}]"
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(annotation))
    return annotation.__name__ if isinstance(annotation, type) else str(annotation)


def schema_fields(annotation: Any, value: Any = None) -> dict[str, Any] | None:
    """The keys a mapping of this schema annotation may hold, with their annotations.

    Parameters
    ----------
    annotation
        A field annotation of the config schema (e.g. ``SystemConfig``).
    value
        The mapping at that place, if any: a union of sections (``object``) is
        narrowed to the member its ``type`` names.

    Returns
    -------
    dict or None
        Field name -> annotation, in declaration order; None if the annotation
        holds no section (a number, a string, a list).
    """
    models = [a for a in _alternatives(annotation) if _is_model(a)]
    if not models:
        return None
    if isinstance(value, dict) and len(models) > 1:
        match = [m for m in models if value.get("type") in _type_tags(m)]
        models = match or models
    out: dict[str, Any] = {}
    for m in models:
        for name, f in m.model_fields.items():
            out.setdefault(name, f.annotation)
    return out


def schema_item(annotation: Any) -> Any | None:
    """The item annotation of a list in this schema annotation (None: no list)."""
    for a in _alternatives(annotation):
        if get_origin(a) is list:
            args = get_args(a)
            return args[0] if args else Any
    return None


def unknown_key_message(key: str, parent: str, fields: dict[str, Any]) -> str:
    """The message for an unknown ``key`` under ``parent`` (a dotted path, '' at the top)."""
    where = f"under '{parent}'" if parent else "at the top level"
    return (f"unknown field '{key}'; remove it or check its spelling; valid keys {where}: "
            + ", ".join(fields))


def _walk_loc(loc: tuple[int | str, ...], data: Any
              ) -> tuple[list[int | str], dict[str, Any] | None, Any]:
    """A pydantic error location without its union tags: the path, the fields of the
    section holding the last key, and the last union of plain types split on the way
    (None if none: then its members' errors are alternatives)."""
    ann: Any = SystemConfig
    value = data
    path: list[int | str] = []
    parent: dict[str, Any] | None = None
    union: Any = None
    for part in loc:
        if isinstance(part, int):
            item = schema_item(ann)
            ann = item if item is not None else Any
            value = value[part] if isinstance(value, list) and -len(value) <= part < len(
                value) else None
            path.append(part)
            continue
        fields = schema_fields(ann, value)
        if fields is not None and part in fields:
            parent = fields
            ann = fields[part]
            value = value.get(part) if isinstance(value, dict) else None
            path.append(part)
            continue
        alts = _alternatives(ann)
        tagged = [a for a in alts if (_is_model(a) and part in _type_tags(a))
                  or _type_name(a) == part]
        if len(alts) > 1 and tagged:  # a union member's tag
            if not _is_model(tagged[0]):
                union = ann
            ann = tagged[0]
            continue
        parent = fields
        path.append(part)  # an unknown key
        ann = Any
    return path, parent, union


def parse_config(data: dict[str, Any]) -> SystemConfig:
    """Validate a configuration mapping.

    Raises
    ------
    ConfigError
        Naming the first invalid field (dotted path, list items as ``[i]``) and what
        it expects: the valid keys for an unknown key, the choices for a choice, the
        bound for a range, the accepted types for a field of several.
    """
    try:
        return SystemConfig.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
        err = errors[0]
        path, parent, union = _walk_loc(tuple(err["loc"]), data)
        msg = err["msg"]
        if err["type"] == "missing":
            msg = "required field is missing; add it to the config"
        elif err["type"] == "finite_number":
            msg = (f"must be a finite number, got {err.get('input')!r}; NaN and infinity are "
                   "not accepted: give a finite value")
        elif err["type"] == "extra_forbidden":
            msg = unknown_key_message(str(path[-1]), _field_path(path[:-1]), parent or {})
        elif err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            ctx = err.get("ctx") or {}
            union_ann = (parent or {}).get(str(path[-1])) if path else None
            tags = ", ".join(repr(t) for m in _alternatives(union_ann) if _is_model(m)
                             for t in _type_tags(m))
            path.append(str(ctx.get("discriminator", "'type'")).strip("'"))
            msg = (f"unknown type {ctx.get('tag')!r}; choose one of {tags}"
                   if err["type"] == "union_tag_invalid"
                   else f"required field is missing; choose one of {tags}")
        else:
            if not isinstance(err.get("input"), dict | list):
                msg += f" (got {err.get('input')!r})"
            if union is not None:
                msg += "; the field takes " + " or ".join(
                    _type_name(a) for a in _alternatives(union))
        raise ConfigError(_field_path(path), msg) from None


def _resolve_urdf(cfg: URDFConfig, base_dir: Path, field: str) -> Path:
    if cfg.package is None:
        path = (base_dir / cfg.path).resolve()
    else:
        try:
            dist = metadata.distribution(cfg.package)
        except metadata.PackageNotFoundError:
            raise ConfigError(
                f"{field}.package", f"package '{cfg.package}' is not installed; pip install it"
            ) from None
        path = Path(str(dist.locate_file(f"cmeel.prefix/share/{cfg.package}/{cfg.path}")))
    if not path.is_file():
        raise ConfigError(f"{field}.path", f"URDF file not found: {path}")
    return path


def _placement(p: PlacementConfig) -> pin.SE3:
    return pin.SE3(rpy_matrix(np.array(p.rpy)), np.array(p.position, dtype=float))


def _planar_3r_fault(rows: list[MDHRow]) -> str | None:
    """Why a DH table is not a planar 3R arm with a fixed tool row, as the key at fault
    (``" has 5 rows"``, ``"[1].sigma is 1"``, ``"[2].alpha is 0.1"``), or None."""
    if len(rows) != 4:
        return f" has {len(rows)} rows, not 4"
    for j, row in enumerate(rows):
        want = 2 if j == 3 else 0
        if row.sigma != want:
            return f"[{j}].sigma is {row.sigma}, not {want}"
        for name in ("alpha", "gamma", "b", "r", "theta"):
            if getattr(row, name) != 0:
                return f"[{j}].{name} is {getattr(row, name)}, not 0"
    return None


def _build_arm(k: int, cfg: ArmConfig, gravity: np.ndarray, base_dir: Path) -> Arm:
    field = f"arms[{k}]"
    base = _placement(cfg.base)
    planar_lengths = None
    if cfg.mdh is None and cfg.urdf is None:
        raise ConfigError(field, "give exactly one of 'mdh' (a DH table) or 'urdf'")
    if cfg.mdh is not None and cfg.urdf is not None:
        raise ConfigError(f"{field}.urdf", "give exactly one of 'mdh' (a DH table) or 'urdf': "
                          "this arm has both a DH table (mdh) and a URDF (urdf.path, "
                          "urdf.package); remove one")
    if cfg.mdh is not None:
        rows = [MDHRow(**r.model_dump()) for r in cfg.mdh]
        model, grasp = build_mdh_model(rows, base, gravity, cfg.name, field=field)
        if cfg.grasp_frame is not None:
            grasp = cfg.grasp_frame
        if cfg.ik.method == "planar_3r":
            fault = _planar_3r_fault(rows)
            if fault is not None:
                raise ConfigError(
                    f"{field}.ik.method",
                    "planar_3r needs three revolute rows and a fixed tool row with "
                    f"alpha = gamma = b = r = theta = 0, but {field}.mdh{fault}; use "
                    "method: newton",
                )
            planar_lengths = (rows[0].d, rows[1].d, rows[2].d, rows[3].d)
    elif cfg.urdf is not None:
        if cfg.grasp_frame is None:
            raise ConfigError(f"{field}.grasp_frame", "a URDF arm needs the grasp frame name")
        if cfg.ik.method == "planar_3r":
            raise ConfigError(f"{field}.ik.method", "planar_3r applies to MDH arms only")
        path = _resolve_urdf(cfg.urdf, base_dir, f"{field}.urdf")
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (ValueError, RuntimeError) as exc:
            raise ConfigError(
                f"{field}.urdf.path",
                f"{path} is not a URDF model Pinocchio can read ({exc}); check that the file "
                "is the robot's URDF (XML with <link> and <joint> elements)",
            ) from None
        model.name = cfg.name
        model.gravity = pin.Motion(gravity, np.zeros(3))
        for j in range(1, model.njoints):
            if model.parents[j] == 0:
                model.jointPlacements[j] = base * model.jointPlacements[j]
        for f in model.frames:
            if f.parentJoint == 0:
                f.placement = base * f.placement
        grasp = cfg.grasp_frame
        if not model.existFrame(grasp):
            names = [f.name for f in model.frames]
            raise ConfigError(
                f"{field}.grasp_frame", f"no frame '{grasp}' in {path.name}; frames are {names}"
            )
    nv = int(model.nv)
    actuated = tuple(cfg.actuated) if cfg.actuated is not None else (True,) * nv
    if len(actuated) != nv:
        raise ConfigError(f"{field}.actuated", f"{len(actuated)} flags given for {nv} joints")
    elbow = {"positive": 1, "negative": -1, "any": 0}[cfg.ik.elbow]
    if cfg.ik.q_init is not None and len(cfg.ik.q_init) != nv:
        raise ConfigError(f"{field}.ik.q_init", f"{len(cfg.ik.q_init)} values for {nv} joints")
    if cfg.ik.elbow_joint >= nv:
        raise ConfigError(f"{field}.ik.elbow_joint", f"must be below {nv}")
    ik = IKSettings(
        method=cfg.ik.method, elbow=elbow, elbow_joint=cfg.ik.elbow_joint,
        q_init=None if cfg.ik.q_init is None else tuple(cfg.ik.q_init),
        tolerance=cfg.ik.tolerance, max_iterations=cfg.ik.max_iterations,
    )
    return Arm(cfg.name, model, grasp, actuated, ik, planar_lengths)


def _inertia(value: float | list[list[float]]) -> np.ndarray:
    if isinstance(value, float | int):
        return float(value) * np.eye(3)
    return np.array(value, dtype=float)


def _section(sc: SectionConfig) -> BeamSection:
    if sc.type == "rectangle":
        if sc.height is None or sc.width is None:
            raise ConfigError("object.section", "a rectangle needs height and width [m]")
        return BeamSection.rectangle(sc.height, sc.width)
    vals = {"area": sc.area, "iy": sc.iy, "iz": sc.iz, "torsion": sc.torsion}
    for name, v in vals.items():
        if v is None:
            raise ConfigError(f"object.section.{name}", "required for a general section")
        if not np.isfinite(v) or v <= 0:
            raise ConfigError(f"object.section.{name}", f"must be positive, got {v}")
    return BeamSection(float(sc.area), float(sc.iy), float(sc.iz),  # type: ignore[arg-type]
                       float(sc.torsion))  # type: ignore[arg-type]


def _damping(dc: DampingConfig | None, basis: ModalBasis, physical: np.ndarray | None
             ) -> np.ndarray:
    if dc is None:
        if physical is not None:
            return np.asarray(basis.phi.T @ physical @ basis.phi, dtype=float)
        return np.zeros((basis.omega.size, basis.omega.size))
    rayleigh = None if dc.rayleigh is None else (dc.rayleigh[0], dc.rayleigh[1])
    return modal_damping(basis.omega, dc.ratio, rayleigh)


#: Largest FE model a config may ask for [DOF].  The model is dense: its mass and
#: stiffness and the eigensolver's workspace take about ``10 n^2`` doubles (2.9 GB at
#: 6000 DOF, of the 24 GiB of the project's machines) and the eigensolve ``~n^3``
#: flops (minutes at 6000).
MAX_FE_DOF = 6000


def _check_mesh_size(elements: int, dofs_per_node: int) -> None:
    """Refuse, before allocating it, a beam mesh outside 1..MAX_FE_DOF DOF."""
    if elements < 1:
        raise ConfigError("object.elements", f"must be at least 1, got {elements}")
    n_dof = (elements + 1) * dofs_per_node
    if n_dof > MAX_FE_DOF:
        need = 10 * 8 * n_dof**2 / 2**30
        raise ConfigError(
            "object.elements",
            f"{elements} elements make {n_dof} DOF ({dofs_per_node} a node), more than "
            f"MAX_FE_DOF = {MAX_FE_DOF}: the dense FE matrices and their eigensolve would "
            f"need about {need:.3g} GiB; use at most "
            f"{MAX_FE_DOF // dofs_per_node - 1} elements (the modal basis converges long "
            "before that)")


def _build_object(cfg: SystemConfig, dim: int, base_dir: Path) -> ObjectModel:
    oc = cfg.object
    if isinstance(oc, RigidObjectConfig):
        return RigidObject(float(oc.mass), np.array(oc.com, dtype=float), _inertia(oc.inertia))
    planar = dim == 3
    physical = None
    interface: list[int] = []
    if isinstance(oc, BeamObjectConfig):
        mat = oc.material
        _check_mesh_size(oc.elements, 3 if planar else 6)
        fe = beam(oc.length, _section(oc.section), mat.E, mat.density, oc.elements, planar,
                  shear_modulus=mat.G, poisson=mat.nu, height=oc.section.height,
                  width=oc.section.width, yield_strength=mat.yield_strength)
    elif isinstance(oc, FEFileObjectConfig):
        fe = load_npz(base_dir / oc.path, "object.path")
        if fe.planar != planar:
            raise ConfigError("object.path", f"the FE file has {fe.dofs_per_node} DOF a node; a "
                              f"{cfg.task} system needs {3 if planar else 6}")
    else:
        pnames = [p.name for p in oc.parts]
        parts = [RigidPart(p.name, float(p.mass), np.array(p.com, float), _inertia(p.inertia),
                           np.array(p.node if p.node is not None else p.com, float))
                 for p in oc.parts]
        joints = []
        for j, jc in enumerate(oc.joints):
            for nm in jc.parts:
                if nm not in pnames:
                    raise ConfigError(f"object.joints[{j}].parts",
                                      f"unknown part '{nm}'; parts are {pnames}")
            joints.append(CompliantJoint(
                (pnames.index(jc.parts[0]), pnames.index(jc.parts[1])),
                np.array(jc.position, float), np.array(jc.stiffness, float),
                None if jc.damping is None else np.array(jc.damping, float)))
        fe, physical = articulated_model(parts, joints, planar)
        if not np.any(physical):
            physical = None
    count = oc.modes.count
    if count is None:
        if not isinstance(oc, ArticulatedObjectConfig):
            raise ConfigError("object.modes.count", "required field is missing; add it")
        count = fe.n_dof - dim
    if oc.modes.basis == "craig_bampton":
        for k, g in enumerate(cfg.grasps):
            interface.append(fe.node_at(np.array(g.position), f"grasps[{k}].position"))
        basis = craig_bampton_modes(fe, dim, count, interface, oc.modes.zero_ratio)
    else:
        basis = free_free_modes(fe, dim, count, oc.modes.zero_ratio)
    if isinstance(oc, ArticulatedObjectConfig):
        # Exact rigid-part dynamics on the FE model's coordinates (objects/articulated.py).
        return ArticulatedBody(fe, basis, _damping(oc.damping, basis, physical), oc.evaluation,
                               tuple(parts), tuple(joints),
                               oc.damping is None and physical is not None)
    return FlexibleBody(fe, basis, _damping(oc.damping, basis, physical), oc.evaluation)


def build_system(cfg: SystemConfig, base_dir: Path | str = ".") -> CooperativeSystem:
    """Build a :class:`CooperativeSystem` from a validated configuration."""
    base_dir = Path(base_dir)
    dim = 3 if cfg.task == "planar" else 6
    gravity = np.array(cfg.gravity, dtype=float)
    names = [a.name for a in cfg.arms]
    if len(set(names)) != len(names):
        raise ConfigError("arms", f"arm names must be unique, got {names}")
    arms = tuple(_build_arm(k, a, gravity, base_dir) for k, a in enumerate(cfg.arms))
    obj = _build_object(cfg, dim, base_dir)
    if len(cfg.grasps) != len(arms):
        raise ConfigError("grasps", f"{len(cfg.grasps)} grasps for {len(arms)} arms: one per arm")
    shares = [g.load_share for g in cfg.grasps]
    if any(s is None for s in shares):
        if not all(s is None for s in shares):
            raise ConfigError("grasps.load_share", "give a load share for every grasp or none")
        shares = [1.0 / len(arms)] * len(arms)
    grasps = []
    seen = set()
    for k, g in enumerate(cfg.grasps):
        if g.arm not in names:
            raise ConfigError(f"grasps[{k}].arm", f"unknown arm '{g.arm}'; arms are {names} "
                              f"(arms[0..{len(names) - 1}].name)")
        if g.arm in seen:
            raise ConfigError(f"grasps[{k}].arm", f"arm '{g.arm}' has two grasps")
        seen.add(g.arm)
        share = float(shares[k])  # type: ignore[arg-type]
        if share <= 0:
            raise ConfigError(f"grasps[{k}].load_share", "must be positive")
        kind: str | tuple[str, ...] = g.type if isinstance(g.type, str) else tuple(g.type)
        node = None
        if isinstance(obj, FlexibleBody):
            node = obj.fe.node_at(np.array(g.position), f"grasps[{k}].position")
        grasps.append(Grasp(names.index(g.arm), kind, np.array(g.position, dtype=float),
                            rpy_matrix(np.array(g.rpy)), share, node))
    order = sorted(range(len(grasps)), key=lambda k: grasps[k].arm)
    grasps = [grasps[k] for k in order]
    if abs(sum(g.load_share for g in grasps) - 1.0) > 1e-9:
        raise ConfigError("grasps.load_share", "load shares must sum to 1")
    nom = cfg.nominal
    if dim == 3:
        if nom.pose is None or len(nom.pose) != 3:
            raise ConfigError("nominal.pose", "a planar system needs pose: [x, y, theta]")
        pose = np.array(nom.pose, dtype=float)
    else:
        if nom.position is None:
            raise ConfigError("nominal.position", "a spatial system needs position: [x, y, z]")
        pose = np.eye(4)
        pose[:3, :3] = rpy_matrix(np.array(nom.rpy))
        pose[:3, 3] = nom.position
    return CooperativeSystem(
        name=cfg.name, dim=dim, arms=arms, grasps=tuple(grasps), obj=obj, gravity=gravity,
        nominal_pose=pose, max_jacobian_condition=cfg.limits.max_jacobian_condition,
        rank_tolerance=cfg.limits.rank_tolerance,
    )


def _yaml_syntax_message(exc: yaml.YAMLError, text: str) -> str:
    """Where (1-based line and column) and what yaml's error is, and how to fix it."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if isinstance(exc, yaml.reader.ReaderError):
        line = text[: exc.position].count("\n") + 1
        char = chr(exc.character) if isinstance(exc.character, int) else exc.character
        return (f"not valid YAML at line {line}: {exc.reason} ({char!r}); remove the "
                "control character, or write it as an escape in a double-quoted string")
    if mark is None or problem is None:
        detail = " ".join(str(exc).split())
        return f"not valid YAML: {detail}; fix the file's syntax"
    context = getattr(exc, "context", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}"
    return (f"not valid YAML at {where}: {problem}" + (f" ({context})" if context else "")
            + "; fix the syntax there (indentation, a ':' after each key, closed brackets and "
            "quotes; quote a value that holds ': ' or ' #')")


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """The top-level mapping of a YAML config file, read as UTF-8.

    Raises
    ------
    ConfigError
        Naming the file: not found, a folder, unreadable, not UTF-8, not valid
        YAML (with yaml's line and column) or not a mapping.
    """
    p = Path(path)
    if p.is_dir():
        raise ConfigError(str(path), "is a folder, not a config file; give the path of a "
                          "YAML file (e.g. configs/paper_rigid.yaml)")
    if not p.is_file():
        raise ConfigError(str(path), "config file not found")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(str(path), f"cannot read the config file ({exc.strerror or exc}); "
                          "check its permissions") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(str(path), f"not UTF-8 text (byte {exc.start}, line {line}: "
                          f"{raw[exc.start:exc.start + 1]!r}); save the file as UTF-8") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), _yaml_syntax_message(exc, text)) from None
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ConfigError(str(path), f"the file must hold a YAML mapping (key: value lines), "
                          f"got {got}")
    return data


def load_config(path: str | Path) -> SystemConfig:
    """Read and validate a YAML config file.

    Raises
    ------
    ConfigError
        For a file that cannot be read as a YAML mapping (see
        :func:`read_yaml_mapping`) or an invalid field (see :func:`parse_config`).
    """
    return parse_config(read_yaml_mapping(path))


def load_system(path: str | Path) -> CooperativeSystem:
    """Load a YAML config and build its system.

    Parameters
    ----------
    path
        Path to the YAML file; relative URDF paths are resolved from its folder.
    """
    return build_system(load_config(path), Path(path).parent)
