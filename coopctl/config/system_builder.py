"""A :class:`~coopctl.model.system.CooperativeSystem` built from a validated config.

Arms (:mod:`.arm_builder`: modified DH or URDF), object (:mod:`.object_builder`: rigid,
articulated, flexible), grasps and nominal pose (here).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coopctl.config.arm_builder import build_arm
from coopctl.config.object_builder import build_object
from coopctl.config.parsing import load_config
from coopctl.config.schema import SystemConfig
from coopctl.errors import ConfigError
from coopctl.model.grasp import Grasp
from coopctl.model.objects.base import ObjectModel
from coopctl.model.objects.flexible import FlexibleBody
from coopctl.model.spatial import rpy_matrix
from coopctl.model.system import CooperativeSystem


def _load_shares(cfg: SystemConfig) -> list[float | None]:
    """Return the grasps' load shares, in ``grasps`` order: as given, or all equal.

    Raises
    ------
    ConfigError
        If some grasps give a share and others do not.
    """
    shares = [g.load_share for g in cfg.grasps]
    if any(s is None for s in shares):
        if not all(s is None for s in shares):
            raise ConfigError("grasps.load_share", "give a load share for every grasp or none")
        shares = [1.0 / len(cfg.arms)] * len(cfg.arms)
    return shares


def _grasps(cfg: SystemConfig, names: list[str], obj: ObjectModel) -> tuple[Grasp, ...]:
    """Return the grasps, one per arm, in arm order (positions in R_p [m]).

    Parameters
    ----------
    cfg
        The validated configuration.
    names
        The arms' names, in arm order.
    obj
        The object model: a flexible body's grasps sit on its FE nodes.

    Raises
    ------
    ConfigError
        For a grasp count other than the arm count, an unknown arm, an arm with two
        grasps, or load shares that are not positive or do not sum to 1.
    """
    if len(cfg.grasps) != len(names):
        raise ConfigError("grasps", f"{len(cfg.grasps)} grasps for {len(names)} arms: one per arm")
    shares = _load_shares(cfg)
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
    grasps.sort(key=lambda grasp: grasp.arm)
    if abs(sum(g.load_share for g in grasps) - 1.0) > 1e-9:
        raise ConfigError("grasps.load_share", "load shares must sum to 1")
    return tuple(grasps)


def _nominal_pose(cfg: SystemConfig, dim: int) -> np.ndarray:
    """Return the nominal pose of R_p: (x [m], y [m], theta [rad]) planar, a 4x4 SE3 spatial.

    Raises
    ------
    ConfigError
        If the pose of the system's kind (``pose`` planar, ``position`` spatial) is
        missing.
    """
    nom = cfg.nominal
    if dim == 3:
        if nom.pose is None or len(nom.pose) != 3:
            raise ConfigError("nominal.pose", "a planar system needs pose: [x, y, theta]")
        return np.array(nom.pose, dtype=float)
    if nom.position is None:
        raise ConfigError("nominal.position", "a spatial system needs position: [x, y, z]")
    pose = np.eye(4)
    pose[:3, :3] = rpy_matrix(np.array(nom.rpy))
    pose[:3, 3] = nom.position
    return pose


def build_system(cfg: SystemConfig, base_dir: Path | str = ".") -> CooperativeSystem:
    """Build a :class:`CooperativeSystem` from a validated configuration."""
    base_dir = Path(base_dir)
    dim = 3 if cfg.task == "planar" else 6
    gravity = np.array(cfg.gravity, dtype=float)
    names = [a.name for a in cfg.arms]
    if len(set(names)) != len(names):
        raise ConfigError("arms", f"arm names must be unique, got {names}")
    arms = tuple(build_arm(k, a, gravity, base_dir) for k, a in enumerate(cfg.arms))
    obj = build_object(cfg, dim, base_dir)
    return CooperativeSystem(
        name=cfg.name, dim=dim, arms=arms, grasps=_grasps(cfg, names, obj), obj=obj,
        gravity=gravity, nominal_pose=_nominal_pose(cfg, dim),
        max_jacobian_condition=cfg.limits.max_jacobian_condition,
        rank_tolerance=cfg.limits.rank_tolerance, backend=cfg.backend,
    )


def load_system(path: str | Path) -> CooperativeSystem:
    """Load a YAML config and build its system.

    Parameters
    ----------
    path
        Path to the YAML file; relative URDF paths are resolved from its folder.
    """
    return build_system(load_config(path), Path(path).parent)
