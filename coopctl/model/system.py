"""The closed chain: n arms holding one object (paper eqs. 9-26).

Conventions (docs/conventions.md): world frame 0; task dimension
``d`` = 3 (planar: vx, vy, wz) or 6; twists ``[v; w]`` of a frame's origin in
world axes and their time derivatives; grasp wrenches applied by arm i on the
object, world axes, about grasp point i, ``c_i`` components along L_i; joint
torques ``tau`` hold the actuated joints only, arm by arm.

With ``nu = [V_p; qd_e]`` (d + N), the arms' Cartesian inertia ``A_x``
(block diagonal) and bias ``c_x``, the stacked grasp map ``W_L = W L`` and
``h_L = L^T h``:

``(M_o + W_L A_x W_L^T) nudot + b_o + W_L (A_x h_L + c_x) = W_L J_a^-T tau = W_s tau``
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np
import pinocchio as pin
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy.linalg.lapack import dlange

from coopctl.errors import (
    ConfigError,
    DimensionError,
    ModelError,
    SingularConfigurationError,
    SingularSystemError,
)
from coopctl.model import linalg
from coopctl.model.arms import Arm, arm_terms, solve_ik_placement
from coopctl.model.checks import check_finite, check_rotation, mass_matrix_error
from coopctl.model.grasp import DIRECTIONS, Grasp
from coopctl.model.internal import InternalBasis, internal_wrench_basis, non_squeezing_inverse
from coopctl.model.inverse_dynamics import STRATEGIES, Strategy
from coopctl.model.objects.base import ObjectModel
from coopctl.model.spatial import Array, rot_z, task_selection

ObjectClass = Literal["rigid", "articulated", "flexible"]
Distribution = Literal["non_squeezing", "pseudo_inverse"]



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
    """

    rotation: Array
    position: Array
    twist: Array
    q_e: Array
    qd_e: Array
    arm_q: tuple[Array, ...]
    arm_qd: tuple[Array, ...]
    # What CooperativeSystem.state_at computed on the way that the same system's
    # terms() needs again: the system itself (the cache is valid for it only: a
    # controller's model differs from the plant's) and per grasp the object's grasp
    # map (W_i, h_i, r_i) at this state and the inverse of the arm's grasp Jacobian
    # restricted to L_i (its condition checked).  Not an init argument, so
    # dataclasses.replace() and states built by hand start without it (terms then
    # computes everything); not pickled or deep-copied either.
    _grasp_cache: tuple[CooperativeSystem, tuple[tuple[Array, Array, Array, Array], ...]] \
        | None = field(default=None, init=False, repr=False, compare=False)
    # The system that made the state (its CooperativeSystem.owner_id; None for a state
    # built by hand, which any system accepts).  An init field and a string, so it
    # survives dataclasses.replace(), pickling and deep copies (unlike the cache): a
    # system refuses another's state even then.
    _owner: str | None = field(default=None, repr=False, compare=False)

    def __getstate__(self) -> dict[str, Any]:
        """Pickle (and deep-copy) the state's values, without the evaluation cache."""
        out = dict(self.__dict__)
        out["_grasp_cache"] = None
        return out

    @property
    def pose(self) -> Array:
        """(x, y, theta) for a planar system, else the 4x4 homogeneous matrix."""
        if self.twist.shape[0] == 3:
            th = float(np.arctan2(self.rotation[1, 0], self.rotation[0, 0]))
            return np.array([self.position[0], self.position[1], th])
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = self.rotation, self.position
        return out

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


@dataclass(frozen=True)
class ReducedModel:
    """The two-step model of a flexible object (paper eqs. 27-31, typos fixed).

    ``A Vdot_p + c = J_sys^-T tau`` and
    ``qdd_e = A_ee^-1 (J_e^-T tau - A_er Vdot_p - c_e)``, with the system
    matrix blocks ``[[A_rr, A_re], [A_er, A_ee]] = M_o + W_L A_x W_L^T`` and
    ``[c_r; c_e] = b_o + W_L (A_x h_L + c_x)``.

    Attributes
    ----------
    A
        ``A_rr - A_re A_ee^-1 A_er`` (d, d), symmetric positive definite.
    c
        ``c_r - A_re A_ee^-1 c_e`` (d,).
    J_sys_invT
        ``J_p^-T - A_re A_ee^-1 J_e^-T`` (d, a).
    A_ee, A_er, c_e, J_e_invT
        The elastic blocks, for the back-substitution of eq. 27.
    """

    A: Array
    c: Array
    J_sys_invT: Array
    A_ee: Array
    A_er: Array
    c_e: Array
    J_e_invT: Array
    _A_inv_J: Array | None = None
    _A_inv_c: Array | None = None

    def object_acceleration(self, tau: Array) -> Array:
        """Eq. 28 solved: ``Vdot_p = A^-1 (J_sys^-T tau - c)``, shape (d,)."""
        if self._A_inv_J is not None and self._A_inv_c is not None:
            return np.asarray(self._A_inv_J @ tau - self._A_inv_c, dtype=float)
        return np.asarray(np.linalg.solve(self.A, self.J_sys_invT @ tau - self.c), dtype=float)

    def torques(self, object_acceleration: Array) -> Array:
        """Least-norm ``tau`` with ``A Vdot_p + c = J_sys^-T tau``, shape (a,)."""
        if self._A_inv_J is not None and self._A_inv_c is not None:
            return np.asarray(np.linalg.pinv(self._A_inv_J) @ (object_acceleration
                                                                 + self._A_inv_c), dtype=float)
        return np.asarray(np.linalg.pinv(self.J_sys_invT)
                          @ (self.A @ object_acceleration + self.c), dtype=float)

    def elastic_acceleration(self, object_acceleration: Array, tau: Array) -> Array:
        """Eq. 27: ``qdd_e`` for a given ``Vdot_p`` (d,) and ``tau`` (a,)."""
        rhs = self.J_e_invT @ tau - self.A_er @ object_acceleration - self.c_e
        return np.asarray(sla.cho_solve(sla.cho_factor(self.A_ee), rhs), dtype=float)


@dataclass(frozen=True, eq=False)
class CooperativeSystem:
    """n rigid arms holding one object.

    Attributes
    ----------
    name
        System name.
    dim
        Task dimension d: 3 (planar, x-y plane) or 6.
    arms
        The arms.
    grasps
        One grasp per arm, in arm order.
    obj
        The held object.
    gravity
        Gravity in world axes [m/s^2], shape (3,).
    nominal_pose
        Nominal pose of R_p: (x, y, theta) or a 4x4 matrix.
    max_jacobian_condition
        Largest grasp-Jacobian condition number accepted at a state.
    rank_tolerance
        Relative singular-value threshold for the rank of W_s.
    """

    name: str
    dim: int
    arms: tuple[Arm, ...]
    grasps: tuple[Grasp, ...]
    obj: ObjectModel
    gravity: Array
    nominal_pose: Array
    max_jacobian_condition: float = 1e6
    rank_tolerance: float = 1e-9
    #: The identity its states carry (``SystemState._owner``), set at construction.
    owner_id: str = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Check the description (dimension, grasps, gravity, load shares)."""
        if self.dim not in (3, 6):
            raise ModelError(f"task dimension must be 3 or 6, got {self.dim}")
        if len(self.grasps) != len(self.arms):
            raise ModelError(f"{len(self.arms)} arms but {len(self.grasps)} grasps")
        grav = np.asarray(self.gravity, dtype=float)
        if grav.shape != (3,):
            raise DimensionError("gravity", (3,), grav.shape)
        if not np.all(np.isfinite(grav)):
            raise ConfigError("gravity", f"must be finite [m/s^2], got {grav.tolist()}")
        for g in self.grasps:
            arm = self.arms[g.arm]
            sel = g.task_selection(self.dim)
            if sel.shape[1] != arm.n_joints:
                raise ModelError(
                    f"arm '{arm.name}' has {arm.n_joints} joints but its grasp transmits "
                    f"{sel.shape[1]} components: the model needs non-redundant arms "
                    "(square grasp Jacobian J_i); change the grasp type or the arm"
                )
        total = sum(g.load_share for g in self.grasps)
        if abs(total - 1.0) > 1e-9 or any(g.load_share <= 0 for g in self.grasps):
            raise ModelError(
                f"grasp load shares must be positive and sum to 1, got "
                f"{[g.load_share for g in self.grasps]}"
            )
        # The identity its states carry (SystemState._owner): kept by pickling and copies
        # of this system, new for every system built (dataclasses.replace included).
        object.__setattr__(self, "owner_id", f"{self.name}#{uuid.uuid4().hex}")

    def _check_state(self, state: SystemState, name: str = "state") -> None:
        """Raise a ConfigError naming ``name`` if ``state`` was made by another system."""
        if not isinstance(state, SystemState):
            raise ConfigError(name, f"expected a SystemState (from state_at), got "
                              f"{type(state).__name__}")
        owner = state._owner
        if owner is not None and owner != self.owner_id:
            raise ConfigError(name, f"the state belongs to another system "
                              f"('{owner.split('#')[0]}', not this '{self.name}' object); a "
                              "state is valid only for the system whose state_at made it: "
                              "build it with this system's state_at")

    # ----------------------------------------------------------- dimensions
    @property
    def n_elastic(self) -> int:
        """Number of elastic coordinates N."""
        return int(self.obj.n_elastic)

    @property
    def n_actuated(self) -> int:
        """Number of actuators a."""
        return sum(a.n_actuated for a in self.arms)

    @property
    def n_components(self) -> int:
        """Number of grasp wrench components c."""
        return sum(g.n_components for g in self.grasps)

    @cached_property
    def selections(self) -> tuple[Array, ...]:
        """Per grasp, its transmitted directions ``L_i`` in task coordinates.

        Returns
        -------
        tuple of numpy.ndarray
            One per grasp, in :attr:`grasps` order: ``L_i`` (:meth:`Grasp.task_selection
            <coopctl.model.grasp.Grasp.task_selection>`), world axes, shape (d, c_i).
            ``L_i @ f_i`` is grasp i's wrench in task coordinates for its components
            ``f_i`` [N, N m].
        """
        return tuple(g.task_selection(self.dim) for g in self.grasps)

    @cached_property
    def grasp_rows(self) -> tuple[NDArray[np.intp], ...]:
        """Per grasp, the 6-D twist rows of its transmitted directions.

        Returns
        -------
        tuple of numpy.ndarray
            One integer array per grasp, in :attr:`grasps` order, shape (c_i,): the row
            (0-2 translation, 3-5 rotation, world axes) of a 6-D twist or wrench along
            each of ``L_i``'s columns (each a unit vector), in the grasp's order.
        """
        return tuple(np.array([DIRECTIONS[d] for d in g.directions]) for g in self.grasps)

    @cached_property
    def _nu_rows(self) -> NDArray[np.intp]:
        """Rows of the 6-D generalised velocity [V; qd_e] kept by the task."""
        rows = [0, 1, 5] if self.dim == 3 else list(range(6))
        return np.array(rows + list(range(6, 6 + self.n_elastic)))

    @cached_property
    def twist_selection(self) -> Array:
        """The selection ``P`` from 6-D twists to task coordinates.

        Returns
        -------
        numpy.ndarray
            ``P`` (:func:`coopctl.model.spatial.task_selection`), shape (d, 6): rows vx,
            vy, wz of ``[v; w]`` for a planar task, the identity for a spatial one.
            ``P.T`` embeds a task twist or wrench in 6-D, world axes.
        """
        return task_selection(self.dim)

    @cached_property
    def _nu_ix(self) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """``np.ix_`` of :attr:`_nu_rows`: the task block of a 6-D object matrix."""
        nr = self._nu_rows
        return nr[:, None], nr[None, :]

    @cached_property
    def _grasp_ix(self) -> tuple[tuple[NDArray[np.intp], NDArray[np.intp]], ...]:
        """Per grasp, ``np.ix_`` of (task rows of nu, L_i's rows): W_i's block in W_L."""
        nr = self._nu_rows
        return tuple((nr[:, None], rows[None, :]) for rows in self.grasp_rows)

    @cached_property
    def _task_ix(self) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """``np.ix_`` of the task rows of a 6-D twist, twice: a transport's task block."""
        rows = self._nu_rows[: self.dim]
        return rows[:, None], rows[None, :]

    @cached_property
    def _component_slices(self) -> tuple[slice, ...]:
        """Per grasp, its components' slice in the stacked grasp vectors."""
        out, off = [], 0
        for g in self.grasps:
            out.append(slice(off, off + g.n_components))
            off += g.n_components
        return tuple(out)

    @cached_property
    def _actuated_slices(self) -> tuple[slice, ...]:
        """Per grasp, its arm's actuators' slice in the stacked torque vector."""
        out, off = [], 0
        for g in self.grasps:
            a = self.arms[g.arm].n_actuated
            out.append(slice(off, off + a))
            off += a
        return tuple(out)

    @cached_property
    def _grasp_eyes(self) -> tuple[Array, ...]:
        """Per grasp, the identity of its (square) Jacobian's size."""
        return tuple(np.eye(g.n_components) for g in self.grasps)

    @cached_property
    def _grasp_rotation_fn(self) -> Any:
        """The object's ``grasp_rotation`` (deformed grasp frames), or None."""
        return getattr(self.obj, "grasp_rotation", None)

    # ---------------------------------------------------------------- state
    def pose_parts(self, pose: Array | pin.SE3) -> tuple[Array, Array]:
        """Split an object pose into the rotation and the origin of R_p.

        Parameters
        ----------
        pose
            (x, y, theta) [m, rad] for a planar system, else a 4x4 homogeneous matrix
            or a :class:`pinocchio.SE3`, world frame.

        Returns
        -------
        rotation : numpy.ndarray
            Orientation of R_p in the world, shape (3, 3).
        position : numpy.ndarray
            Origin of R_p in the world [m], shape (3,) (z = 0 for (x, y, theta)).

        Raises
        ------
        DimensionError
            For a pose array of the wrong shape.
        ConfigError
            For a finite rotation that is not one (or a wrong bottom row).
        """
        if isinstance(pose, pin.SE3):
            rot = np.array(pose.rotation)
            if np.all(np.isfinite(rot)):
                check_rotation("pose", rot)
            return rot, np.array(pose.translation)
        arr = np.asarray(pose, dtype=float)
        if self.dim == 3:
            if arr.shape != (3,):
                raise DimensionError("pose", (3,), arr.shape)
            return rot_z(float(arr[2])), np.array([arr[0], arr[1], 0.0])
        if arr.shape != (4, 4):
            raise DimensionError("pose", (4, 4), arr.shape)
        if np.all(np.isfinite(arr)):  # NaN: named by state_at's finite check
            check_rotation("pose", arr[:3, :3], arr[3])
        return arr[:3, :3].copy(), arr[:3, 3].copy()

    def twist_6d(self, twist: Array) -> Array:
        """Embed a task-coordinate twist in 6-D.

        Parameters
        ----------
        twist
            Twist in task coordinates [m/s, rad/s], world axes, shape (d,).

        Returns
        -------
        numpy.ndarray
            ``P.T @ twist`` (:attr:`twist_selection`): ``[v; w]`` [m/s, rad/s], world
            axes, zeros in the directions outside the task, shape (6,).
        """
        return np.asarray(self.twist_selection.T @ twist, dtype=float)

    def state_at(
        self,
        pose: Array | pin.SE3,
        twist: Array | None = None,
        q_e: Array | None = None,
        qd_e: Array | None = None,
        warm_start: Sequence[Array] | None = None,
    ) -> SystemState:
        """Return the closed-chain state with the object at ``pose`` moving with ``twist``.

        Parameters
        ----------
        pose
            Pose of R_p: (x, y, theta) [m, rad] for a planar system, a 4x4
            homogeneous matrix or ``pinocchio.SE3`` otherwise.
        twist
            Twist of R_p, world axes, shape (d,); default zero.
        q_e, qd_e
            Elastic coordinates and rates, shape (N,); default zero.
        warm_start
            Per-arm joint guesses for Newton IK; default the configured q_init.

        Raises
        ------
        ConfigError
            (``pose``, ``twist``, ``q_e``, ``qd_e``) for NaN or infinite entries, or a
            spatial pose whose rotation is not one (:data:`ROTATION_TOLERANCE`).
        DimensionError
            For an argument of the wrong shape.
        UnreachableGraspError
            If an arm cannot reach its grasp.
        SingularConfigurationError
            If an arm's grasp Jacobian is too ill-conditioned.
        """
        n = self.n_elastic
        rot, pos = self.pose_parts(pose)
        tw = np.zeros(self.dim) if twist is None else np.asarray(twist, dtype=float)
        if tw.shape != (self.dim,):
            raise DimensionError("twist", (self.dim,), tw.shape)
        qe = np.zeros(n) if q_e is None else np.asarray(q_e, dtype=float)
        qde = np.zeros(n) if qd_e is None else np.asarray(qd_e, dtype=float)
        if qe.shape != (n,):
            raise DimensionError("q_e", (n,), qe.shape)
        if qde.shape != (n,):
            raise DimensionError("qd_e", (n,), qde.shape)
        tw6 = self.twist_6d(tw)
        nu6 = np.concatenate([tw6, qde])
        # One sum for the common case; the per-argument check only when it is not finite.
        if not math.isfinite(float(nu6 @ nu6 + qe @ qe + pos @ pos)
                             + float(np.ravel(rot) @ np.ravel(rot))):
            pose_arr = (pose.homogeneous if isinstance(pose, pin.SE3)
                        else np.asarray(pose, dtype=float))
            check_finite(("pose", pose_arr), ("twist", tw), ("q_e", qe), ("qd_e", qde))
        arm_q: list[Array] = []
        arm_qd: list[Array] = []
        cache: list[tuple[Array, Array, Array, Array]] = []
        for k, g in enumerate(self.grasps):
            arm = self.arms[g.arm]
            w6, h6, r = self.obj.grasp_map(rot, tw6, qe, qde, g.position, g.node)
            grot = self.obj_grasp_rotation(rot, qe, g)
            # L_i's columns are unit vectors on the task rows: L_i^T P^T P x = x[rows].
            rows = self.grasp_rows[k]
            ws = None if warm_start is None else warm_start[k]
            q = solve_ik_placement(arm, grot, pos + r, rows, ws)
            jac = arm.grasp_jacobian(q)[rows]
            lu, piv, j_inv = self._checked_inverse(arm, jac, k)
            v_grasp = (w6.T @ nu6)[rows]
            arm_q.append(q)
            arm_qd.append(linalg.lu_solve(lu, piv, v_grasp))
            cache.append((w6, h6, r, j_inv))
        state = SystemState(rot, pos, tw, qe, qde, tuple(arm_q), tuple(arm_qd),
                            _owner=self.owner_id)
        object.__setattr__(state, "_grasp_cache", (self, tuple(cache)))
        return state

    def obj_grasp_rotation(self, rotation: Array, q_e: Array, grasp: Grasp) -> Array:
        """World orientation of grasp frame ``grasp`` (object rotation times rest offset)."""
        rot_fn = self._grasp_rotation_fn
        if rot_fn is not None:
            return np.asarray(rot_fn(rotation, q_e, grasp.node), dtype=float) @ grasp.rotation
        return rotation @ grasp.rotation

    def _check_condition(
        self, arm: Arm, jac: Array, j_inv: NDArray[Any] | None = None
    ) -> None:
        """Raise if the grasp Jacobian's 1-norm condition number exceeds the limit."""
        try:
            inv = np.linalg.inv(jac) if j_inv is None else j_inv
        except np.linalg.LinAlgError:
            raise SingularConfigurationError(
                arm.name, float("inf"), self.max_jacobian_condition) from None
        # 1-norms (largest absolute column sums) by LAPACK's dlange, as
        # np.abs(a).sum(axis=0).max() to the last bit, in one call each.
        cond = float(dlange("1", jac)) * float(dlange("1", inv))
        if not np.isfinite(cond) or cond > self.max_jacobian_condition:
            raise SingularConfigurationError(arm.name, cond, self.max_jacobian_condition)

    def _checked_inverse(self, arm: Arm, jac: Array, k: int) -> tuple[Array, Array, Array]:
        """LU factors and inverse of grasp ``k``'s Jacobian, its condition checked.

        One LAPACK ``gesv`` gives the inverse for the 1-norm condition number
        of :meth:`_check_condition` and the factors for the solves that follow.
        """
        try:
            lu, piv, inv = linalg.lu_inverse(jac, self._grasp_eyes[k])
        except np.linalg.LinAlgError:
            raise SingularConfigurationError(
                arm.name, float("inf"), self.max_jacobian_condition) from None
        self._check_condition(arm, jac, inv)
        return lu, piv, inv

    @cached_property
    def nominal_state(self) -> SystemState:
        """The state at the nominal pose, at rest."""
        return self.state_at(self.nominal_pose)

    # ---------------------------------------------------------------- model
    def terms(self, state: SystemState) -> ClosedChainTerms:
        """Evaluate the closed-chain model (eqs. 11-24) at ``state``.

        Raises
        ------
        ConfigError
            (``state``) for a state another system's :meth:`state_at` made.
        """
        self._check_state(state)
        tw6 = self.twist_6d(state.twist)
        m6, b6 = self.obj.mass_and_bias(state.rotation, tw6, state.q_e, state.qd_e,
                                        self.gravity)
        nr = self._nu_rows
        m_o = m6[self._nu_ix]
        b_o = b6[nr]
        n_nu, n_c = nr.size, self._component_slices[-1].stop
        # The stacked W_L, h_L, c_x and the block-diagonal A_x, J_a^-T, filled in place.
        w_l = np.empty((n_nu, n_c))
        h_l = np.empty(n_c)
        c_x = np.empty(n_c)
        a_x_all = np.zeros((n_c, n_c))
        ja = np.zeros((n_c, self._actuated_slices[-1].stop))
        js, jdots, points, transports = [], [], [], []
        cache = state._grasp_cache[1] if (state._grasp_cache is not None
                                           and state._grasp_cache[0] is self) else None
        for k, g in enumerate(self.grasps):
            arm = self.arms[g.arm]
            rows = self.grasp_rows[k]
            cs, acs = self._component_slices[k], self._actuated_slices[k]
            at = arm_terms(arm, state.arm_q[g.arm], state.arm_qd[g.arm])
            jac = at.J[rows]
            jdot = at.Jdot_qd[rows]
            if cache is None:
                w6, h6, r = self.obj.grasp_map(
                    state.rotation, tw6, state.q_e, state.qd_e, g.position, g.node
                )
                _, _, j_inv = self._checked_inverse(arm, jac, k)
            else:
                # state_at evaluated the same grasp map and inverted the same Jacobian
                # (Arm.grasp_jacobian equals arm_terms' J to the last bit).
                w6, h6, r, j_inv = cache[k]
            w_l[:, cs] = w6[self._grasp_ix[k]]
            h_l[cs] = h6[rows]
            j_inv_t = j_inv.T
            a_x = j_inv_t @ at.A @ j_inv
            a_x_all[cs, cs] = 0.5 * (a_x + a_x.T)
            c_x[cs] = j_inv_t @ at.c - a_x @ jdot
            ja[cs, acs] = j_inv_t[:, arm.actuated_indices]
            js.append(jac)
            jdots.append(jdot)
            points.append(state.position + r)
            transports.append(w6[self._task_ix].T)
        w_s = w_l @ ja
        m_sys = m_o + w_l @ a_x_all @ w_l.T
        b_sys = b_o + w_l @ (a_x_all @ h_l + c_x)
        return ClosedChainTerms(
            W_L=w_l, A_x=a_x_all, c_x=c_x, h_L=h_l, Ja_invT=ja, W_s=w_s,
            M_o=m_o, b_o=b_o, M_sys=0.5 * (m_sys + m_sys.T), b_sys=b_sys,
            J=tuple(js), Jdot_qd=tuple(jdots), grasp_points=tuple(points),
            transports=tuple(transports),
        )

    # --------------------------------------------------------- classification
    def classify(self, state: SystemState | None = None) -> tuple[ObjectClass, int, float]:
        """Class of the held object from W_s at ``state`` (default nominal).

        Returns
        -------
        (class, rank, condition number)
            Rank counts singular values above ``rank_tolerance * sigma_max``.
            ``"rigid"``: a > d + N and full row rank (redundant actuation,
            internal wrenches in null(W_s)); ``"articulated"``: a = d + N =
            rank (W_s inverts); ``"flexible"``: a < d + N (two-step solution).

        Raises
        ------
        SingularSystemError
            If W_s has fewer than min(a, d + N) independent rows.
        """
        st = self.nominal_state if state is None else state
        w_s = self.terms(st).W_s
        sv = np.linalg.svd(w_s, compute_uv=False)
        rank = int(np.sum(sv > self.rank_tolerance * sv[0])) if sv.size else 0
        cond = float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0 else float("inf")
        rows, a = w_s.shape
        if rank < min(rows, a):
            raise SingularSystemError(
                f"W_s ({rows} x {a}) has rank {rank} < {min(rows, a)} at this state "
                f"(singular values {sv.tolist()}): the actuators cannot act on every "
                "object coordinate; check passive joints and grasp types"
            )
        if a > rows:
            return "rigid", rank, cond
        if a == rows:
            return "articulated", rank, cond
        return "flexible", rank, cond

    @cached_property
    def object_class(self) -> ObjectClass:
        """Class of the object from W_s at the nominal state."""
        return self.classify()[0]

    # ------------------------------------------------------- direct dynamics
    def checked_torques(self, tau: Array) -> Array:
        """Return actuated joint torques as a float array, checked.

        Parameters
        ----------
        tau
            Actuated joint torques [N m or N], shape (a,).

        Returns
        -------
        numpy.ndarray
            ``tau`` as float64 [N m or N], shape (a,).

        Raises
        ------
        DimensionError
            If ``tau`` is not of shape (a,).
        ConfigError
            If an entry is NaN or infinite.
        """
        t = np.asarray(tau, dtype=float)
        if t.shape != (self.n_actuated,):
            raise DimensionError("tau", (self.n_actuated,), t.shape)
        if not np.all(np.isfinite(t)):
            bad = np.flatnonzero(~np.isfinite(t)).tolist()
            raise ConfigError(
                "tau", f"entries {bad} are NaN or infinite ({t[bad].tolist()}); pass finite "
                "joint torques [N m or N], one per actuated joint")
        return t

    def direct_dynamics(
        self, state: SystemState, tau: Array, terms: ClosedChainTerms | None = None
    ) -> DirectDynamicsResult:
        """Accelerations and grasp wrenches produced by joint torques ``tau``.

        Parameters
        ----------
        state
            A consistent state from :meth:`state_at`.
        tau
            Actuated joint torques [N m or N], shape (a,).
        terms
            Precomputed :meth:`terms` at ``state`` (optional).
        """
        self._check_state(state)
        t = self.checked_torques(tau)
        tm = self.terms(state) if terms is None else terms
        try:
            chol = linalg.cho_factor(tm.M_sys)
        except np.linalg.LinAlgError:
            raise mass_matrix_error(tm.M_sys) from None
        nudot = linalg.cho_solve(chol, tm.W_s @ t - tm.b_sys)
        return self._complete(state, tm, t, nudot)

    def _complete(
        self, state: SystemState, tm: ClosedChainTerms, tau: Array, nudot: Array
    ) -> DirectDynamicsResult:
        vdot = tm.W_L.T @ nudot + tm.h_L
        f = tm.Ja_invT @ tau - tm.A_x @ vdot - tm.c_x
        wrenches: list[Array] = []
        qdds: list[Array] = []
        for k, cs in enumerate(self._component_slices):
            wrenches.append(f[cs])
            qdds.append(linalg.solve(tm.J[k], vdot[cs] - tm.Jdot_qd[k]))
        return DirectDynamicsResult(
            object_acceleration=nudot[: self.dim],
            elastic_acceleration=nudot[self.dim:],
            grasp_wrenches=tuple(wrenches),
            joint_accelerations=tuple(qdds),
        )

    # --------------------------------------------------- internal wrenches
    def _grasp_inverse(self, state: SystemState, tm: ClosedChainTerms) -> Array:
        d = self.dim
        return non_squeezing_inverse(
            tm.M_o[:d, :d], tm.transports, self.selections,
            [g.load_share for g in self.grasps],
        )

    def internal_basis(
        self, state: SystemState, terms: ClosedChainTerms | None = None
    ) -> InternalBasis:
        """Return the named internal-wrench basis at ``state`` (:mod:`coopctl.model.internal`).

        Raises
        ------
        ModelError
            If the object is not redundantly held (no internal wrenches).
        """
        tm = self.terms(state) if terms is None else terms
        d = self.dim
        g_mat = tm.W_L[:d]
        names, e = internal_wrench_basis(
            d, g_mat, tm.grasp_points, self.selections, state.rotation
        )
        lam = self._internal_torques(tm, e)
        return InternalBasis(names, e, lam)

    def _internal_torques(self, tm: ClosedChainTerms, e: Array) -> Array:
        """Torques Lambda with W_s Lambda = 0 and J_a^-T Lambda = E (least squares)."""
        null = sla.null_space(tm.W_s, rcond=self.rank_tolerance)
        coef = np.linalg.lstsq(tm.Ja_invT @ null, e, rcond=None)[0]
        return np.asarray(null @ coef, dtype=float)

    def internal_projector(self, state: SystemState, tm: ClosedChainTerms) -> Array:
        """Return ``Y = E^+ (I - G^# G)``, the internal coordinates of a grasp-wrench stack.

        Shape (k, c): applied to the stacked grasp wrenches (world axes, about the grasp
        points) it gives their internal part in the named basis [N, N m].
        """
        d = self.dim
        g_mat = tm.W_L[:d]
        g_sharp = self._grasp_inverse(state, tm)
        _, e = internal_wrench_basis(d, g_mat, tm.grasp_points, self.selections,
                                     state.rotation)
        proj = np.eye(g_mat.shape[1]) - g_sharp @ g_mat
        # E has full column rank: its pseudo-inverse is (E^T E)^-1 E^T.
        return np.asarray(np.linalg.solve(e.T @ e, e.T @ proj), dtype=float)

    def _require_internal(self) -> None:
        if self.n_elastic != 0 or self.object_class != "rigid":
            raise ModelError(
                f"internal wrenches are defined for a redundantly held rigid object; "
                f"this system's object class is '{self.object_class}'"
            )

    def internal_wrench(
        self, state: SystemState, tau: Array, terms: ClosedChainTerms | None = None
    ) -> Array:
        """Return the internal part of the grasp wrenches ``tau`` produces, in the named basis.

        Returns
        -------
        numpy.ndarray
            Coordinates along :meth:`internal_basis` ``.names`` [N or N m], shape (k,).
        """
        self._require_internal()
        self._check_state(state)
        tm = self.terms(state) if terms is None else terms
        res = self.direct_dynamics(state, tau, tm)
        f = np.concatenate(res.grasp_wrenches)
        return self.internal_projector(state, tm) @ f

    # ------------------------------------------------------ inverse dynamics
    def inverse_dynamics(
        self,
        state: SystemState,
        object_acceleration: Array,
        elastic_acceleration: Array | None = None,
        internal_wrench: Array | None = None,
        distribution: Distribution = "non_squeezing",
        terms: ClosedChainTerms | None = None,
    ) -> Array:
        """Return the joint torques that produce the requested accelerations (eqs. 25-26).

        One strategy per object class, chosen once (:mod:`coopctl.model.inverse_dynamics`):
        rigid (a > d), the motion part and the internal demand; articulated (W_s
        square), both accelerations imposed; flexible (a < d + N), the two-step
        solution (eqs. 27-31) imposes ``Vdot_p`` and the elastic accelerations
        follow; when a > d the spare freedom minimises the elastic accelerations (at
        rest: the holding torque).

        Parameters
        ----------
        state
            Consistent state.
        object_acceleration
            ``Vdot_p``, world axes, shape (d,).
        elastic_acceleration
            ``qdd_e`` (N,), imposed for an articulated object.
        internal_wrench
            Demanded internal wrench in the :meth:`internal_basis` (k,) for a
            rigid (redundant) system; default zero.
        distribution
            ``"non_squeezing"``: the motion part ``tau_m`` makes grasp
            wrenches with zero internal part (virtual-body split), and
            ``tau = tau_m + Lambda F_int``.  ``"pseudo_inverse"``: the paper's
            eq. 26, ``tau = W_s^+ F_motion + Lambda F_int``, whose motion part
            squeezes the object in general.

        Returns
        -------
        numpy.ndarray
            Actuated joint torques, shape (a,).
        """
        d = self.dim
        self._check_state(state)
        acc = np.asarray(object_acceleration, dtype=float)
        if acc.shape != (d,):
            raise DimensionError("object_acceleration", (d,), acc.shape)
        check_finite(("object_acceleration", acc))
        tm = self.terms(state) if terms is None else terms
        return self._inverse_strategy(self, state, tm, acc, elastic_acceleration,
                                      internal_wrench, distribution)

    @cached_property
    def _inverse_strategy(self) -> Strategy:
        """The inverse dynamic model of this system's object class, chosen once.

        See :mod:`coopctl.model.inverse_dynamics`.
        """
        return STRATEGIES[self.object_class]

    def reduced_model(self, state: SystemState,
                      terms: ClosedChainTerms | None = None) -> ReducedModel:
        """Return the reduced model ``A Vdot_p + c = J_sys^-T tau`` of eqs. 27-31 at ``state``."""
        tm = self.terms(state) if terms is None else terms
        d = self.dim
        m, b, w_s = tm.M_sys, tm.b_sys, tm.W_s
        a_er, a_ee = m[d:, :d], m[d:, d:]
        if a_ee.size == 0:
            return ReducedModel(m, b, w_s, a_ee, a_er, b[d:], w_s[d:])
        # Eq. 29-31 by their Schur-complement identities: the rigid block of M_sys^-1
        # is A^-1, so A^-1 J_sys^-T and A^-1 c are the rigid rows of M_sys^-1 W_s and
        # M_sys^-1 b.  Solving with M_sys's Cholesky factor avoids the cancellation in
        # eq. 30's difference J_p^-T - A_re A_ee^-1 J_e^-T (here up to 5 digits).
        try:
            chol = sla.cho_factor(m)
        except np.linalg.LinAlgError:
            raise mass_matrix_error(m) from None
        a = w_s.shape[1]
        rhs = np.hstack([np.eye(m.shape[0])[:, :d], w_s, b[:, None]])
        sol = sla.cho_solve(chol, rhs)[:d]
        a_inv, g_mat, g0 = sol[:, :d], sol[:, d:d + a], sol[:, d + a]
        a_mat = np.linalg.inv(0.5 * (a_inv + a_inv.T))
        return ReducedModel(
            A=0.5 * (a_mat + a_mat.T), c=a_mat @ g0, J_sys_invT=a_mat @ g_mat, A_ee=a_ee,
            A_er=a_er, c_e=b[d:], J_e_invT=w_s[d:], _A_inv_J=g_mat, _A_inv_c=g0,
        )

    def natural_frequencies(self, state: SystemState | None = None,
                            locked: bool = False) -> Array:
        """Elastic natural frequencies of the closed chain [Hz], ascending.

        Linearised about ``state`` (default nominal) with gravity off and zero
        torque: ``M_sys dnudot + [0; K_ee dq_e] = 0``, every joint free (the d
        rigid coordinates are a zero-frequency mechanism and are left out).
        With ``locked=True`` every joint is locked: the grasps are fixed in
        space (``W_L^T nu = 0``) and only the object's mass counts.

        Returns
        -------
        numpy.ndarray
            N frequencies (free) or the non-zero ones on the locked subspace.
        """
        st = self.nominal_state if state is None else state
        n, d = self.n_elastic, self.dim
        if n == 0:
            return np.zeros(0)
        tm = self.terms(st)
        k_full = np.zeros((d + n, d + n))
        k_ee = getattr(self.obj, "stiffness", None)
        if k_ee is None:
            raise ModelError("the object has no stiffness: no natural frequencies")
        k_full[d:, d:] = k_ee
        if locked:
            z = sla.null_space(tm.W_L.T)
            lam = sla.eigh(z.T @ k_full @ z, z.T @ tm.M_o @ z, eigvals_only=True)
            return np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi)
        lam = sla.eigh(k_full, tm.M_sys, eigvals_only=True)
        lam = np.sort(lam)[d:]
        return np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi)

    def locked_modes(self, state: SystemState | None = None) -> tuple[Array, Array]:
        """Elastic modes of the closed chain with every joint locked.

        The grasps are fixed in space (``W_L^T dnu = 0``); gravity off.  Each shape
        is a displacement ``dnu = [dxi (d); dq_e (N)]`` of the object frame (world
        axes) and the elastic coordinates, mass-normalised on ``M_o``.

        Returns
        -------
        tuple of numpy.ndarray
            Frequencies [Hz] (k,), ascending, and shapes (d + N, k).
        """
        st = self.nominal_state if state is None else state
        n, d = self.n_elastic, self.dim
        k_ee = getattr(self.obj, "stiffness", None)
        if n == 0 or k_ee is None:
            raise ModelError("the object has no elastic coordinates: no locked modes")
        tm = self.terms(st)
        k_full = np.zeros((d + n, d + n))
        k_full[d:, d:] = k_ee
        z = sla.null_space(tm.W_L.T)
        lam, vec = sla.eigh(z.T @ k_full @ z, z.T @ tm.M_o @ z)
        # Signs fixed independently of the LAPACK kernel (linalg.canonical_signs).
        return np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi), linalg.canonical_signs(z @ vec)

    # ---------------------------------------------------------------- energy
    def energy(self, state: SystemState) -> float:
        """Total energy [J]: kinetic and gravity of arms and object (+ elastic)."""
        e = 0.0
        for k, arm in enumerate(self.arms):
            e += arm.kinetic_energy(state.arm_q[k], state.arm_qd[k])
            e += arm.potential_energy(state.arm_q[k])
        return e + self.obj.energy(
            state.rotation, state.position, self.twist_6d(state.twist), state.q_e,
            state.qd_e, self.gravity,
        )
