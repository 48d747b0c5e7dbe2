"""Values of the closed chain's algorithms: a state, the model terms, their results.

Immutable value types (docs/conventions.md for frames and units): a consistent
:class:`SystemState`, the :class:`ClosedChainTerms` at it, the
:class:`DirectDynamicsResult` of joint torques.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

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

    @classmethod
    def of_buffer(cls, out: Array, slices: tuple[tuple[slice, ...], tuple[slice, ...],
                                                 tuple[slice, ...], int],
                  owner: str | None) -> SystemState:
        """Return the state whose parts are views of one array (the core's layout).

        ``out`` is laid out as :attr:`SystemLayout.step_slices
        <coopctl.model.layout.SystemLayout.step_slices>` gives in ``slices``: R (9,
        row-major), p, V_p, q_e, qd_e, each arm's q, each arm's qd.  The same state as
        the constructor's, without its per-field checks of a frozen dataclass (the core's
        step and fit make one a tick).
        """
        (r, p, tw, qe, qde), qs, qds, _ = slices
        state = object.__new__(cls)
        state.__dict__.update(rotation=out[r].reshape(3, 3), position=out[p], twist=out[tw],
                              q_e=out[qe], qd_e=out[qde], arm_q=tuple([out[s] for s in qs]),
                              arm_qd=tuple([out[s] for s in qds]), owner=owner)
        return state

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


#: Where a :class:`DirectDynamicsResult` keeps its parts in its one array: the
#: object's slice, the elastic slice, per grasp its wrench's and its arm's joint
#: accelerations' (:attr:`SystemLayout.direct_slices
#: <coopctl.model.layout.SystemLayout.direct_slices>`).
DirectSlices = tuple[slice, slice, tuple[slice, ...], tuple[slice, ...]]


class DirectDynamicsResult:
    """Output of :meth:`CooperativeSystem.direct_dynamics`.

    Attributes
    ----------
    object_acceleration
        ``Vdot_p``: time derivative of R_p's twist, world axes, shape (d,).
    elastic_acceleration
        ``qdd_e``, shape (N,).
    grasp_wrenches
        Per grasp, the wrench its arm applies on the object along L_i, world axes,
        about the grasp point [N, N m], shape (c_i,).
    joint_accelerations
        Per grasp, its arm's ``qdd_i``, shape (m_i,).

    The four are views of one array ``[Vdot_p; qdd_e; f_1 .. f_n; qdd_1 .. qdd_n]``,
    made when read (as Pinocchio's ``constraintDynamics`` returns one ``ddq`` that the
    caller slices): a result never shares memory with another (copies included), and
    the attributes cannot be rebound.  Compare results by their arrays
    (``numpy.array_equal``); ``==`` is identity.
    """

    __slots__ = ("_values", "_slices")

    _values: Array
    _slices: DirectSlices

    def __init__(self, object_acceleration: ArrayLike, elastic_acceleration: ArrayLike,
                 grasp_wrenches: Sequence[ArrayLike],
                 joint_accelerations: Sequence[ArrayLike]) -> None:
        parts = [_vector(object_acceleration, "object_acceleration"),
                 _vector(elastic_acceleration, "elastic_acceleration")]
        n_obj, n_el = parts[0].size, parts[1].size
        wrenches = [_vector(f, "grasp_wrenches") for f in grasp_wrenches]
        qdds = [_vector(a, "joint_accelerations") for a in joint_accelerations]
        bounds = np.cumsum([n_obj + n_el] + [x.size for x in wrenches + qdds]).tolist()
        cuts = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        n_w = len(wrenches)
        object.__setattr__(self, "_values", np.concatenate(parts + wrenches + qdds))
        object.__setattr__(self, "_slices", (slice(0, n_obj), slice(n_obj, n_obj + n_el),
                                             tuple(cuts[:n_w]), tuple(cuts[n_w:])))

    @classmethod
    def of_values(cls, values: Array, slices: DirectSlices) -> DirectDynamicsResult:
        """Return the result whose parts are ``values`` (one array) at ``slices``.

        ``values``: owned by the result from now on (not copied).
        """
        res = object.__new__(cls)
        _set_values(res, values)   # the slots' own setters: __setattr__ refuses
        _set_slices(res, slices)
        return res

    def __setattr__(self, name: str, value: object) -> None:
        """Refuse: a result is a value."""
        raise AttributeError(f"DirectDynamicsResult is immutable: cannot set {name!r}")

    def __delattr__(self, name: str) -> None:
        """Refuse: a result is a value."""
        raise AttributeError(f"DirectDynamicsResult is immutable: cannot delete {name!r}")

    def __copy__(self) -> DirectDynamicsResult:
        """Return a copy with its own array (results never share memory)."""
        return DirectDynamicsResult.of_values(self._values.copy(), self._slices)

    @property
    def object_acceleration(self) -> Array:
        """``Vdot_p`` (d,) [m/s^2, rad/s^2], world axes."""
        return self._values[self._slices[0]]

    @property
    def elastic_acceleration(self) -> Array:
        """``qdd_e`` (N,)."""
        return self._values[self._slices[1]]

    @property
    def grasp_wrenches(self) -> tuple[Array, ...]:
        """Per grasp, its arm's wrench on the object (c_i,) [N, N m], world axes."""
        v = self._values
        return tuple([v[s] for s in self._slices[2]])

    @property
    def joint_accelerations(self) -> tuple[Array, ...]:
        """Per grasp, its arm's joint accelerations (m_i,) [rad/s^2 or m/s^2]."""
        v = self._values
        return tuple([v[s] for s in self._slices[3]])

    def __reduce__(self) -> tuple[object, tuple[Array, DirectSlices]]:
        """Pickle as its one array and its slices."""
        return (DirectDynamicsResult.of_values, (self._values, self._slices))

    def __repr__(self) -> str:
        """Show the four parts, as a dataclass shows its fields."""
        return (f"DirectDynamicsResult(object_acceleration={self.object_acceleration!r}, "
                f"elastic_acceleration={self.elastic_acceleration!r}, "
                f"grasp_wrenches={self.grasp_wrenches!r}, "
                f"joint_accelerations={self.joint_accelerations!r})")


def _vector(x: ArrayLike, name: str) -> Array:
    """Return ``x`` as a 1-D float64 array; a ValueError naming ``name`` if it is not 1-D."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"DirectDynamicsResult: {name} must be 1-D (one entry per "
                         f"coordinate), got shape {a.shape}")
    return a


#: The slots' own setters (``DirectDynamicsResult.__setattr__`` refuses).
_set_values = vars(DirectDynamicsResult)["_values"].__set__
_set_slices = vars(DirectDynamicsResult)["_slices"].__set__
