"""A :class:`~coopctl.model.system.CooperativeSystem` built from a validated config.

Arms (modified DH or URDF), object (rigid, articulated, flexible), grasps.
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import numpy as np
import pinocchio as pin

from coopctl.config.parsing import load_config
from coopctl.config.schema import (
    ArmConfig,
    ArticulatedObjectConfig,
    BeamObjectConfig,
    DampingConfig,
    FEFileObjectConfig,
    MDHRowConfig,
    PlacementConfig,
    RigidObjectConfig,
    SectionConfig,
    SystemConfig,
    URDFConfig,
    to_runtime,
)
from coopctl.errors import ConfigError
from coopctl.model.arms import Arm, IKSettings
from coopctl.model.grasp import Grasp
from coopctl.model.mdh import MDHRow, build_mdh_model
from coopctl.model.objects.articulated import (
    ArticulatedBody,
    CompliantJoint,
    RigidPart,
    articulated_model,
)
from coopctl.model.objects.base import ObjectModel
from coopctl.model.objects.fem import BeamSection, beam, load_npz
from coopctl.model.objects.flexible import FlexibleBody
from coopctl.model.objects.modal import (
    ModalBasis,
    craig_bampton_modes,
    free_free_modes,
    modal_damping,
)
from coopctl.model.objects.rigid import RigidObject
from coopctl.model.spatial import rpy_matrix
from coopctl.model.system import CooperativeSystem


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


def mdh_rows(rows: list[MDHRowConfig]) -> list[MDHRow]:
    """Return the runtime rows of a validated ``mdh`` table (every key copied as it is)."""
    return [to_runtime(MDHRow, r) for r in rows]


def _placement(p: PlacementConfig) -> pin.SE3:
    return pin.SE3(rpy_matrix(np.array(p.rpy)), np.array(p.position, dtype=float))


def _planar_3r_fault(rows: list[MDHRow]) -> str | None:
    """Say why a DH table is not a planar 3R arm with a fixed tool row, or None.

    The reason is the key at fault (``" has 5 rows"``, ``"[1].sigma is 1"``,
    ``"[2].alpha is 0.1"``).
    """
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
        rows = mdh_rows(cfg.mdh)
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
    ik = to_runtime(IKSettings, cfg.ik, elbow=elbow,
                    q_init=None if cfg.ik.q_init is None else tuple(cfg.ik.q_init))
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


def load_system(path: str | Path) -> CooperativeSystem:
    """Load a YAML config and build its system.

    Parameters
    ----------
    path
        Path to the YAML file; relative URDF paths are resolved from its folder.
    """
    return build_system(load_config(path), Path(path).parent)
