"""The interface every held object fills for the closed-chain model.

An object has a reference frame R_p (pose ``(R, p)`` in the world) and
``N >= 0`` elastic coordinates ``q_e``.  Its generalised velocity is
``nu = [V_p; qd_e]`` with ``V_p = [v_p; w_p]`` the twist of R_p's origin in
world axes.  It provides, in 6-D (spatial) coordinates:

* ``mass_matrix``: M_o (6+N, 6+N);
* ``bias``: b_o (6+N,), Coriolis, centrifugal, gravity, stiffness and damping,
  so that ``M_o nudot + b_o = sum_i W_i F_i``;
* ``grasp_map``: for grasp point i, ``W_i`` (6+N, 6) with
  ``V_i = W_i^T nu`` and ``h_i`` (6,) with ``Vdot_i = W_i^T nudot + h_i``.

A planar system restricts these to its task rows.
"""

from __future__ import annotations

from typing import Protocol

from coopctl.model.spatial import Array


class ObjectModel(Protocol):
    """Dynamics and grasp kinematics of a held object (see module docstring)."""

    @property
    def n_elastic(self) -> int:
        """Number of elastic coordinates N."""

    def rigid_inertia(self) -> tuple[float, Array, Array]:
        """Mass [kg], centre of mass in R_p [m] (3,), inertia about it in R_p axes (3, 3)."""

    def mass_matrix(self, rotation: Array, q_e: Array) -> Array:
        """M_o at orientation ``rotation`` (3, 3) and ``q_e`` (N,): shape (6+N, 6+N)."""

    def bias(
        self, rotation: Array, twist: Array, q_e: Array, qd_e: Array, gravity: Array
    ) -> Array:
        """b_o for twist (6,), q_e, qd_e (N,) and gravity (3,) [m/s^2]: shape (6+N,)."""

    def mass_and_bias(
        self, rotation: Array, twist: Array, q_e: Array, qd_e: Array, gravity: Array
    ) -> tuple[Array, Array]:
        """``(mass_matrix, bias)`` from one evaluation."""

    def grasp_map(
        self, rotation: Array, twist: Array, q_e: Array, qd_e: Array, position: Array,
        node: int | None,
    ) -> tuple[Array, Array, Array]:
        """``(W_i, h_i, r_i)`` for the grasp at rest position ``position`` in R_p.

        ``r_i`` is the world-axes vector from R_p's origin to the (deformed)
        grasp point [m], shape (3,).
        """

    def energy(self, rotation: Array, position: Array, twist: Array, q_e: Array,
               qd_e: Array, gravity: Array) -> float:
        """Kinetic + gravity (+ elastic) energy [J]."""
