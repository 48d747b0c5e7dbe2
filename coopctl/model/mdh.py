"""Khalil-Kleinfinger modified Denavit-Hartenberg tables as Pinocchio models.

Frame j is reached from its antecedent j-1 by
``Rot_z(gamma) Trans_z(b) Rot_x(alpha) Trans_x(d) Rot_z(theta) Trans_z(r)``;
``sigma`` is 0 for a revolute joint (variable theta), 1 for a prismatic joint
(variable r) and 2 for a fixed frame.  Inertial parameters follow Khalil's
convention: the inertia tensor (XX..ZZ) and first moments (MX, MY, MZ) are
about the origin of frame j, in frame j axes; M is the mass.  The chain is
serial (antecedent of j is j-1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from coopctl.errors import ConfigError
from coopctl.model.spatial import Array


@dataclass(frozen=True)
class MDHRow:
    """One row of a modified-DH table plus the link's inertial parameters.

    Lengths in [m], angles in [rad], mass in [kg], first moments in [kg m],
    inertia in [kg m^2] about the origin of frame j, frame j axes.
    """

    sigma: int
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


def _rx(a: float) -> Array:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(a: float) -> Array:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _se3(rot: Array, trans: Array) -> pin.SE3:
    return pin.SE3(np.asarray(rot, dtype=float), np.asarray(trans, dtype=float))


def mdh_transform(row: MDHRow, q: float = 0.0) -> pin.SE3:
    """Placement of frame j in frame j-1 for joint value ``q``.

    Parameters
    ----------
    row
        The table row of frame j.
    q
        Joint value (added to theta for revolute, to r for prismatic joints).
    """
    theta = row.theta + (q if row.sigma == 0 else 0.0)
    r = row.r + (q if row.sigma == 1 else 0.0)
    return (
        _se3(_rz(row.gamma), np.zeros(3))
        * _se3(np.eye(3), np.array([0.0, 0.0, row.b]))
        * _se3(_rx(row.alpha), np.zeros(3))
        * _se3(np.eye(3), np.array([row.d, 0.0, 0.0]))
        * _se3(_rz(theta), np.zeros(3))
        * _se3(np.eye(3), np.array([0.0, 0.0, r]))
    )


def khalil_inertia(row: MDHRow, where: str) -> pin.Inertia:
    """Convert Khalil's inertial parameters (about frame origin) to a Pinocchio inertia.

    Raises
    ------
    ConfigError
        If the mass is negative, the centre of mass is undefined, or the
        inertia about the centre of mass is not positive semi-definite or
        violates the triangle inequality.
    """
    if row.M < 0.0:
        raise ConfigError(f"{where}.M", f"mass must be >= 0 kg, got {row.M}")
    first = np.array([row.MX, row.MY, row.MZ])
    j_o = np.array(
        [[row.XX, row.XY, row.XZ], [row.XY, row.YY, row.YZ], [row.XZ, row.YZ, row.ZZ]]
    )
    if row.M == 0.0:
        if np.any(first != 0.0) or np.any(j_o != 0.0):
            nonzero = [k for k in ("MX", "MY", "MZ", "XX", "XY", "XZ", "YY", "YZ", "ZZ")
                       if getattr(row, k) != 0.0]
            raise ConfigError(
                f"{where}.M", "a massless link must have zero first moments and inertia; "
                f"nonzero: {', '.join(nonzero)} (give the link a mass, or zero them)"
            )
        return pin.Inertia.Zero()
    com = first / row.M
    # Parallel-axis theorem: J_o = J_c + M (|c|^2 I - c c^T).
    j_c = j_o - row.M * (float(com @ com) * np.eye(3) - np.outer(com, com))
    # XX..ZZ are about the frame origin: the tensor checked is about the centre of mass
    # MX..MZ / M, so a first moment can make it non-physical as well.
    check_inertia_tensor(j_c, f"{where} (XX, XY, XZ, YY, YZ, ZZ less the parallel-axis term "
                         "of M and MX, MY, MZ: the inertia about the centre of mass)")
    try:
        return pin.Inertia(row.M, com, j_c)
    except RuntimeError as exc:   # Pinocchio refuses a moment that is negative by round-off
        raise ConfigError(
            where, f"the inertia about the centre of mass (XX, XY, XZ, YY, YZ, ZZ less the "
            f"parallel-axis term of M and MX, MY, MZ) is not positive in double precision "
            f"for Pinocchio ({exc}); give principal moments that are positive, not zero "
            "less round-off") from None


def check_inertia_tensor(inertia: Array, field: str) -> None:
    """Check that an inertia tensor about a centre of mass is physical.

    Raises
    ------
    ConfigError
        If it is not symmetric, not positive semi-definite, or its principal
        moments violate the triangle inequality ``I1 + I2 >= I3``.
    """
    inertia = np.asarray(inertia, dtype=float)
    if inertia.shape != (3, 3) or not np.allclose(inertia, inertia.T, atol=1e-12):
        raise ConfigError(field, "inertia tensor must be a symmetric 3x3 matrix")
    eig = np.linalg.eigvalsh(inertia)
    scale = max(float(np.max(np.abs(eig))), 1e-300)
    tol = 1e-9 * scale
    if eig[0] < -tol:
        raise ConfigError(
            field, f"inertia tensor must be positive semi-definite, eigenvalues {eig.tolist()}"
        )
    if eig[0] + eig[1] < eig[2] - tol:
        raise ConfigError(
            field,
            f"principal moments {eig.tolist()} kg m^2 violate the triangle inequality "
            "I1 + I2 >= I3: no rigid body has this inertia; for a planar model give "
            "XX = YY = ZZ (only ZZ plays a part in planar motion)",
        )


def build_mdh_model(
    rows: Sequence[MDHRow],
    base: pin.SE3,
    gravity: Array,
    name: str,
    joint_names: Sequence[str] | None = None,
    field: str | None = None,
) -> tuple[pin.Model, str]:
    """Build a Pinocchio model of a serial arm from a modified-DH table.

    Parameters
    ----------
    rows
        Table rows, frame 1 first.  The last row must be a fixed frame
        (sigma = 2): it becomes the grasp frame.
    base
        Placement of the arm's frame 0 in the world frame.
    gravity
        Gravity acceleration in world axes [m/s^2], shape (3,).
    name
        Arm name, prefixed to joint and frame names.
    joint_names
        Optional names of the movable joints, one per non-fixed row.
    field
        The config key of the arm in errors (``arms[0]``); default ``arms.<name>``.

    Returns
    -------
    (model, grasp_frame_name)
    """
    if not rows:
        raise ConfigError(f"arms.{name}.mdh", "the table has no rows")
    if rows[-1].sigma != 2:
        raise ConfigError(
            f"arms.{name}.mdh",
            "the last row must be a fixed frame (sigma = 2): it is the grasp frame",
        )
    movable = [k for k, r in enumerate(rows) if r.sigma in (0, 1)]
    if joint_names is not None and len(joint_names) != len(movable):
        raise ConfigError(
            f"arms.{name}.joint_names",
            f"{len(joint_names)} names given for {len(movable)} movable joints",
        )
    model = pin.Model()
    model.name = name
    model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
    parent_joint = 0
    parent_frame = 0
    # Placement of the current row's antecedent frame in its parent joint frame.
    pending = base
    jn = 0
    grasp_name = ""
    for k, row in enumerate(rows):
        where = f"{field if field is not None else f'arms.{name}'}.mdh[{k}]"
        if row.sigma not in (0, 1, 2):
            raise ConfigError(f"{where}.sigma", f"must be 0, 1 or 2, got {row.sigma}")
        inertia = khalil_inertia(row, where)
        if row.sigma == 2:
            placement = pending * mdh_transform(row)
            fname = f"{name}_frame{k + 1}"
            if k == len(rows) - 1:
                fname = f"{name}_grasp"
                grasp_name = fname
            fid = model.addFrame(
                pin.Frame(fname, parent_joint, parent_frame, placement, pin.FrameType.OP_FRAME)
            )
            parent_frame = fid
            if inertia.mass > 0.0:
                model.appendBodyToJoint(parent_joint, inertia, placement)
            pending = placement
            continue
        joint_model: pin.JointModel = pin.JointModelRZ() if row.sigma == 0 else pin.JointModelPZ()
        # The joint moves about/along z_j after the row's constant transform.
        offset = pending * mdh_transform(row, 0.0)
        jname = joint_names[jn] if joint_names is not None else f"{name}_joint{k + 1}"
        jn += 1
        parent_joint = model.addJoint(parent_joint, joint_model, offset, jname)
        model.appendBodyToJoint(parent_joint, inertia, pin.SE3.Identity())
        parent_frame = model.addBodyFrame(f"{name}_link{k + 1}", parent_joint,
                                          pin.SE3.Identity(), parent_frame)
        pending = pin.SE3.Identity()
    return model, grasp_name
