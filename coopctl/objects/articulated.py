"""Articulated objects: rigid parts joined by compliant joints, as an FE model.

Each part is one node, placed at the part's attachment point (the grasp point
when an arm holds it, else its centre of mass), with the part's rigid spatial
inertia about that node as the node's mass block.  A joint at point J between
parts a and b is a spring (and optional dashpot) on the relative motion at J,
linearised about rest: ``delta u = u_a + theta_a x (J - X_a) - u_b -
theta_b x (J - X_b)`` and ``delta theta = theta_a - theta_b`` (R_p axes),
with one stiffness per direction.  The result reduces through the same
free-free modal path as a finite-element body.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._spatial import Array, skew
from ..errors import ConfigError
from ..mdh import check_inertia_tensor
from .fem import FEModel


@dataclass(frozen=True)
class RigidPart:
    """One rigid part.

    Attributes
    ----------
    name
        Part name.
    mass
        [kg].
    com
        Centre of mass in R_p at rest [m], shape (3,).
    inertia
        Inertia about the centre of mass, R_p axes [kg m^2], shape (3, 3).
    node
        Attachment point (the FE node) in R_p [m], shape (3,).
    """

    name: str
    mass: float
    com: Array
    inertia: Array
    node: Array


@dataclass(frozen=True)
class CompliantJoint:
    """A spring-damper between two parts.

    Attributes
    ----------
    parts
        Indices of the two parts.
    position
        Joint point in R_p [m], shape (3,).
    stiffness
        Per direction [N/m, N m/rad]: (kx, ky, krz) planar, or
        (kx, ky, kz, krx, kry, krz) spatial.
    damping
        Per direction [N s/m, N m s/rad], same layout, or None.
    """

    parts: tuple[int, int]
    position: Array
    stiffness: Array
    damping: Array | None = None


def _node_mass(part: RigidPart, planar: bool, field: str) -> Array:
    if not np.isfinite(part.mass) or part.mass <= 0:
        raise ConfigError(f"{field}.mass", f"must be a positive mass in kg, got {part.mass}")
    check_inertia_tensor(part.inertia, f"{field}.inertia")
    c = np.asarray(part.com, float) - np.asarray(part.node, float)
    cx = skew(c)
    m = part.mass
    blk = np.block([[m * np.eye(3), -m * cx], [m * cx, part.inertia - m * cx @ cx]])
    if planar:
        idx = [0, 1, 5]
        return np.asarray(blk[np.ix_(idx, idx)], dtype=float)
    return np.asarray(blk, dtype=float)


def articulated_model(parts: Sequence[RigidPart], joints: Sequence[CompliantJoint],
                      planar: bool) -> tuple[FEModel, Array]:
    """Mass, stiffness (and physical damping) of parts joined by compliant joints.

    Returns
    -------
    (FEModel, damping)
        The FE model (one node a part) and the physical damping matrix
        (n_dof, n_dof) [N s/m ...], zero where no joint damping is given.
    """
    dpn = 3 if planar else 6
    n = len(parts)
    if n < 2:
        raise ConfigError("object.parts", "an articulated object needs at least two parts")
    mass = np.zeros((n * dpn, n * dpn))
    for k, p in enumerate(parts):
        mass[k * dpn:(k + 1) * dpn, k * dpn:(k + 1) * dpn] = _node_mass(
            p, planar, f"object.parts[{k}]")
    stiff = np.zeros_like(mass)
    damp = np.zeros_like(mass)
    nodes = np.array([np.asarray(p.node, float) for p in parts])
    for j, jt in enumerate(joints):
        field = f"object.joints[{j}]"
        a, b = jt.parts
        if a == b or not (0 <= a < n and 0 <= b < n):
            raise ConfigError(f"{field}.parts", f"must name two different parts, got {jt.parts}")
        k_dir = np.asarray(jt.stiffness, float)
        if k_dir.shape != (dpn,) or np.any(k_dir <= 0) or not np.all(np.isfinite(k_dir)):
            raise ConfigError(f"{field}.stiffness",
                              f"need {dpn} positive stiffnesses (one per direction), got "
                              f"{k_dir.tolist()}")
        # Relative motion at J: C (6 x n*6) in full 6-D, then restricted to the plane.
        c6 = np.zeros((6, n * 6))
        for sign, part in ((1.0, a), (-1.0, b)):
            arm = np.asarray(jt.position, float) - nodes[part]
            blk = np.zeros((6, 6))
            blk[:3, :3] = np.eye(3)
            blk[:3, 3:] = -skew(arm)
            blk[3:, 3:] = np.eye(3)
            c6[:, part * 6:(part + 1) * 6] = sign * blk
        if planar:
            idx = np.array([0, 1, 5])
            cols = np.array([[6 * k + i for i in idx] for k in range(n)]).ravel()
            c = c6[np.ix_(idx, cols)]
        else:
            c = c6
        stiff += c.T @ np.diag(k_dir) @ c
        if jt.damping is not None:
            d_dir = np.asarray(jt.damping, float)
            if d_dir.shape != (dpn,) or np.any(d_dir < 0):
                raise ConfigError(f"{field}.damping", f"need {dpn} non-negative values")
            damp += c.T @ np.diag(d_dir) @ c
    return FEModel(mass, stiff, nodes, dpn), damp
