"""YAML configuration: the pydantic schema and :func:`load_system`.

Every length is in m, angle in rad, mass in kg, inertia in kg m^2.  Unknown
fields are rejected; a missing or non-physical value raises
:class:`coopctl.errors.ConfigError` naming the field.
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pinocchio as pin
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from ._spatial import rpy_matrix
from .arms import Arm, IKSettings
from .errors import ConfigError
from .grasp import Grasp, grasp_directions
from .mdh import MDHRow, build_mdh_model
from .objects.rigid import RigidObject
from .system import CooperativeSystem

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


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


class SystemConfig(_Strict):
    """Top-level system configuration."""

    name: str
    task: Literal["planar", "spatial"]
    gravity: Vec3 = [0.0, 0.0, -9.81]
    arms: list[ArmConfig] = Field(min_length=1)
    object: RigidObjectConfig
    grasps: list[GraspConfig]
    nominal: NominalConfig
    limits: LimitsConfig = LimitsConfig()


def _field_path(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def parse_config(data: dict[str, Any]) -> SystemConfig:
    """Validate a configuration mapping.

    Raises
    ------
    ConfigError
        Naming the first invalid field and what it expects.
    """
    try:
        return SystemConfig.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p in ("rigid",)))
        msg = err["msg"]
        if err["type"] == "missing":
            msg = "required field is missing; add it to the config"
        elif err["type"] == "extra_forbidden":
            msg = "unknown field; remove it or check its spelling"
        raise ConfigError(_field_path(loc), msg) from None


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


def _build_arm(k: int, cfg: ArmConfig, gravity: np.ndarray, base_dir: Path) -> Arm:
    field = f"arms[{k}]"
    base = _placement(cfg.base)
    planar_lengths = None
    if (cfg.mdh is None) == (cfg.urdf is None):
        raise ConfigError(field, "give exactly one of 'mdh' (a DH table) or 'urdf'")
    if cfg.mdh is not None:
        rows = [MDHRow(**r.model_dump()) for r in cfg.mdh]
        model, grasp = build_mdh_model(rows, base, gravity, cfg.name)
        if cfg.grasp_frame is not None:
            grasp = cfg.grasp_frame
        if cfg.ik.method == "planar_3r":
            mov = [r for r in rows if r.sigma != 2]
            planar = (
                len(rows) == 4 and len(mov) == 3 and all(r.sigma == 0 for r in rows[:3])
                and all(r.alpha == 0 and r.gamma == 0 and r.b == 0 and r.r == 0
                        and r.theta == 0 for r in rows)
            )
            if not planar:
                raise ConfigError(
                    f"{field}.ik.method",
                    "planar_3r needs three revolute rows and a fixed tool row with "
                    "alpha = gamma = b = r = theta = 0; use method: newton",
                )
            planar_lengths = (rows[0].d, rows[1].d, rows[2].d, rows[3].d)
    else:
        assert cfg.urdf is not None
        if cfg.grasp_frame is None:
            raise ConfigError(f"{field}.grasp_frame", "a URDF arm needs the grasp frame name")
        if cfg.ik.method == "planar_3r":
            raise ConfigError(f"{field}.ik.method", "planar_3r applies to MDH arms only")
        path = _resolve_urdf(cfg.urdf, base_dir, f"{field}.urdf")
        model = pin.buildModelFromUrdf(str(path))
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


def build_system(cfg: SystemConfig, base_dir: Path | str = ".") -> CooperativeSystem:
    """Build a :class:`CooperativeSystem` from a validated configuration."""
    base_dir = Path(base_dir)
    dim = 3 if cfg.task == "planar" else 6
    gravity = np.array(cfg.gravity, dtype=float)
    names = [a.name for a in cfg.arms]
    if len(set(names)) != len(names):
        raise ConfigError("arms", f"arm names must be unique, got {names}")
    arms = tuple(_build_arm(k, a, gravity, base_dir) for k, a in enumerate(cfg.arms))
    oc = cfg.object
    if isinstance(oc.inertia, float | int):
        inertia = float(oc.inertia) * np.eye(3)
    else:
        inertia = np.array(oc.inertia, dtype=float)
    obj = RigidObject(float(oc.mass), np.array(oc.com, dtype=float), inertia)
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
            raise ConfigError(f"grasps[{k}].arm", f"unknown arm '{g.arm}'; arms are {names}")
        if g.arm in seen:
            raise ConfigError(f"grasps[{k}].arm", f"arm '{g.arm}' has two grasps")
        seen.add(g.arm)
        share = float(shares[k])  # type: ignore[arg-type]
        if share <= 0:
            raise ConfigError(f"grasps[{k}].load_share", "must be positive")
        kind: str | tuple[str, ...] = g.type if isinstance(g.type, str) else tuple(g.type)
        grasps.append(Grasp(names.index(g.arm), kind, np.array(g.position, dtype=float),
                            rpy_matrix(np.array(g.rpy)), share))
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


def load_config(path: str | Path) -> SystemConfig:
    """Read and validate a YAML config file."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(str(path), "config file not found")
    with p.open() as fh:
        data = yaml.safe_load(fh)
    if not isinstance(data, dict):
        raise ConfigError(str(path), "the file must hold a YAML mapping")
    return parse_config(data)


def load_system(path: str | Path) -> CooperativeSystem:
    """Load a YAML config and build its system.

    Parameters
    ----------
    path
        Path to the YAML file; relative URDF paths are resolved from its folder.
    """
    return build_system(load_config(path), Path(path).parent)
