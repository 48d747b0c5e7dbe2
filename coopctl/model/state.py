"""Values of the closed chain's algorithms: a state, the model terms, their results.

Immutable value types (docs/conventions.md for frames and units): a consistent
:class:`SystemState`, the :class:`ClosedChainTerms` at it, the
:class:`DirectDynamicsResult` of joint torques.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from coopctl.model.pose import Pose
from coopctl.model.spatial import Array


@dataclass(frozen=True)
class SystemState:
    """A consistent state of the closed chain.

    Attributes
    ----------
    rotation
        Orientation of R_p in the world, shape (3, 3).
    position
        Origin of R_p in the world [m], shape (3,).
    twist
        Twist of R_p, task coordinates, world axes [m/s, rad/s], shape (d,).
    q_e, qd_e
        Elastic coordinates and their rates, shape (N,).
    arm_q, arm_qd
        Joint positions and velocities of each arm, each shape (m_i,).
    owner
        The identity of the system that made the state, or None.

    A state is a value: what :meth:`CooperativeSystem.state_at` computed on the way
    that the same system's ``terms`` needs again stays in the system's workspace
    (:class:`~coopctl.model.workspace.SystemData`), not on the state.
    """

    rotation: Array
    position: Array
    twist: Array
    q_e: Array
    qd_e: Array
    arm_q: tuple[Array, ...]
    arm_qd: tuple[Array, ...]
    #: The system that made the state (its :attr:`CooperativeSystem.owner_id`; None
    #: for a state built by hand, which any system accepts).  A string, so it survives
    #: ``dataclasses.replace``, pickling and deep copies: a system refuses another's
    #: state even then.
    owner: str | None = field(default=None, repr=False, compare=False)

    @property
    def placement(self) -> Pose:
        """The pose of R_p in the world as a :class:`~coopctl.model.pose.Pose`."""
        return Pose(self.rotation, self.position, int(self.twist.shape[0]))

    @property
    def pose(self) -> Array:
        """(x, y, theta) for a planar system, else the 4x4 homogeneous matrix."""
        if self.twist.shape[0] == 3:
            # Pose.array's (x, y, atan2(R_10, R_00)), without building the Pose.
            r = self.rotation
            return np.array([self.position[0], self.position[1],
                             math.atan2(r[1, 0], r[0, 0])])
        return self.placement.array()

    @property
    def nu(self) -> Array:
        """Generalised velocity ``[V_p; qd_e]``, shape (d + N,)."""
        return np.concatenate([self.twist, self.qd_e])


@dataclass(frozen=True)
class ClosedChainTerms:
    """Every matrix of the closed-chain model at one state (task coordinates).

    Shapes use d (task), N (elastic), c (grasp components), a (actuators).

    Attributes
    ----------
    W_L
        ``W L`` (d+N, c).
    A_x
        Arms' Cartesian inertia at the grasps, block diagonal (c, c).
    c_x
        Arms' Cartesian bias (c,).
    h_L
        ``L^T h``: grasp accelerations at zero nudot (c,).
    Ja_invT
        ``J_a^-T`` block diagonal (c, a).
    W_s
        System Jacobian ``W_L J_a^-T`` (d+N, a).
    M_o, b_o
        Object mass matrix (d+N, d+N) and bias (d+N,).
    M_sys, b_sys
        System matrix ``M_o + W_L A_x W_L^T`` and bias ``b_o + W_L (A_x h_L + c_x)``.
    J, Jdot_qd
        Per arm, the grasp Jacobian restricted to L_i (c_i, m_i) and ``L_i^T Jdot qd``.
    grasp_points
        Per grasp, world position of the (deformed) grasp point [m] (3,).
    transports
        Per grasp, the task block of its wrench transport to R_p's origin (d, d).
    """

    W_L: Array
    A_x: Array
    c_x: Array
    h_L: Array
    Ja_invT: Array
    W_s: Array
    M_o: Array
    b_o: Array
    M_sys: Array
    b_sys: Array
    J: tuple[Array, ...]
    Jdot_qd: tuple[Array, ...]
    grasp_points: tuple[Array, ...]
    transports: tuple[Array, ...]


@dataclass(frozen=True)
class DirectDynamicsResult:
    """Output of :meth:`CooperativeSystem.direct_dynamics`.

    Attributes
    ----------
    object_acceleration
        ``Vdot_p``: time derivative of R_p's twist, world axes, shape (d,).
    elastic_acceleration
        ``qdd_e``, shape (N,).
    grasp_wrenches
        Per arm, the wrench the arm applies on the object along L_i, world
        axes, about the grasp point [N, N m], shape (c_i,).
    joint_accelerations
        Per arm, ``qdd_i``, shape (m_i,).
    """

    object_acceleration: Array
    elastic_acceleration: Array
    grasp_wrenches: tuple[Array, ...]
    joint_accelerations: tuple[Array, ...]
