"""A rigid held object: mass, centre of mass and inertia tensor.

Equations of motion of R_p's origin (not the centre of mass), world axes,
with ``c = R c_p`` the vector from R_p's origin to the centre of mass:

``M_o = [[m I, -m [c]x], [m [c]x, I_c - m [c]x [c]x]]``,
``b_o = [m w x (w x c) - m g; c x (m w x (w x c) - m g) + w x I_c w]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopctl.errors import ConfigError
from coopctl.model.mdh import check_inertia_tensor
from coopctl.model.spatial import Array, cross, skew, twist_transport


@dataclass(frozen=True)
class RigidObject:
    """A rigid body held by the arms.

    Attributes
    ----------
    mass
        Mass [kg].
    com
        Centre of mass in the object frame R_p [m], shape (3,).
    inertia
        Inertia tensor about the centre of mass, R_p axes [kg m^2], shape (3, 3).
    """

    mass: float
    com: Array
    inertia: Array

    def __post_init__(self) -> None:
        """Check the mass (positive, finite) and the inertia tensor."""
        if not np.isfinite(self.mass) or self.mass <= 0.0:
            raise ConfigError("object.mass", f"must be a positive mass in kg, got {self.mass}")
        check_inertia_tensor(self.inertia, "object.inertia")

    @property
    def n_elastic(self) -> int:
        """A rigid object has no elastic coordinates."""
        return 0

    def rigid_inertia(self) -> tuple[float, Array, Array]:
        """Mass, centre of mass (R_p) and inertia about it (R_p axes)."""
        return self.mass, np.asarray(self.com, dtype=float), np.asarray(self.inertia, dtype=float)

    def mass_matrix(self, rotation: Array, q_e: Array) -> Array:
        """Spatial inertia about R_p's origin, world axes, shape (6, 6)."""
        c = rotation @ self.com
        cx = skew(c)
        ic = rotation @ self.inertia @ rotation.T
        m = self.mass
        out = np.empty((6, 6))
        out[:3, :3] = m * np.eye(3)
        out[:3, 3:] = -m * cx
        out[3:, :3] = m * cx
        out[3:, 3:] = ic - m * cx @ cx
        return out

    def bias(
        self, rotation: Array, twist: Array, q_e: Array, qd_e: Array, gravity: Array
    ) -> Array:
        """Centrifugal, gyroscopic and gravity wrench about R_p's origin, shape (6,)."""
        c = rotation @ self.com
        w = twist[3:]
        ic = rotation @ self.inertia @ rotation.T
        f = self.mass * cross(w, cross(w, c)) - self.mass * gravity
        return np.concatenate([f, cross(c, f) + cross(w, ic @ w)])

    def mass_and_bias(self, rotation: Array, twist: Array, q_e: Array, qd_e: Array,
                      gravity: Array) -> tuple[Array, Array]:
        """``(M_o, b_o)`` together."""
        return self.mass_matrix(rotation, q_e), self.bias(rotation, twist, q_e, qd_e, gravity)

    def grasp_map(
        self, rotation: Array, twist: Array, q_e: Array, qd_e: Array, position: Array,
        node: int | None,
    ) -> tuple[Array, Array, Array]:
        """``W_i = S_ip^T`` (6, 6), ``h_i = [w x (w x r); 0]`` and ``r_i`` (world axes)."""
        r = rotation @ position
        w = twist[3:]
        h = np.zeros(6)
        h[:3] = cross(w, cross(w, r))
        return twist_transport(r).T, h, r

    def energy(self, rotation: Array, position: Array, twist: Array, q_e: Array,
               qd_e: Array, gravity: Array) -> float:
        """Kinetic plus gravity energy [J] (zero potential at the world origin)."""
        c = rotation @ self.com
        v_c = twist[:3] + cross(twist[3:], c)
        w = twist[3:]
        ic = rotation @ self.inertia @ rotation.T
        return float(
            0.5 * self.mass * v_c @ v_c + 0.5 * w @ ic @ w - self.mass * gravity @ (position + c)
        )
