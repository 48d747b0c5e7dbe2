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

import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from coopctl.errors import ConfigError, DimensionError, ModelError
from coopctl.model.arms import Arm
from coopctl.model.checks import check_finite, check_rotation
from coopctl.model.classification import ObjectClass, classify
from coopctl.model.closure import close_chain
from coopctl.model.compiled import CompiledStep, compiled_step, resolve_backend
from coopctl.model.direct_dynamics import checked_torques, direct_dynamics
from coopctl.model.grasp import Grasp
from coopctl.model.internal import (
    InternalBasis,
    internal_basis,
    internal_projector,
    internal_wrench,
)
from coopctl.model.inverse_dynamics import STRATEGIES, Strategy
from coopctl.model.layout import SystemLayout
from coopctl.model.modes import locked_modes, natural_frequencies
from coopctl.model.objects.base import ObjectModel
from coopctl.model.pose import Pose
from coopctl.model.reduced import ReducedModel, reduced_model
from coopctl.model.spatial import Array
from coopctl.model.state import ClosedChainTerms, DirectDynamicsResult, SystemState
from coopctl.model.terms import evaluate_terms
from coopctl.model.workspace import SystemData

Distribution = Literal["non_squeezing", "pseudo_inverse"]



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
    backend
        Who evaluates the closed chain's terms, direct dynamics, closure
        (:meth:`state_at`) and the plant's step (:meth:`compiled_step`): ``compiled``
        (the C++ core, :mod:`coopctl.model.compiled`), ``python`` (the reference
        implementation) or ``auto`` (the core where it is built).  Both give the same
        numbers to round-off.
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
    backend: str = "auto"
    #: The identity its states carry (:attr:`SystemState.owner`), set at construction.
    owner_id: str = field(init=False, repr=False, compare=False)
    _compiled: bool = field(init=False, repr=False, compare=False)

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
        # The identity its states carry (SystemState.owner): kept by pickling and copies
        # of this system, new for every system built (dataclasses.replace included).
        object.__setattr__(self, "owner_id", f"{self.name}#{uuid.uuid4().hex}")
        object.__setattr__(self, "_compiled", resolve_backend(self.backend) == "compiled")

    @property
    def uses_compiled(self) -> bool:
        """True when the compiled core evaluates this system (:attr:`backend`)."""
        return bool(self._compiled)

    def check_state(self, state: SystemState, name: str = "state") -> None:
        """Raise a ConfigError naming ``name`` if ``state`` was made by another system."""
        if not isinstance(state, SystemState):
            raise ConfigError(name, f"expected a SystemState (from state_at), got "
                              f"{type(state).__name__}")
        owner = state.owner
        if owner is not None and owner != self.owner_id:
            raise ConfigError(name, f"the state belongs to another system "
                              f"('{owner.split('#')[0]}', not this '{self.name}' object); a "
                              "state is valid only for the system whose state_at made it: "
                              "build it with this system's state_at")

    # ------------------------------------------------------------ workspace
    def create_data(self) -> SystemData:
        """Return a new workspace for this system's algorithms (as ``model.createData()``).

        Pass it as ``data`` to :meth:`state_at`, :meth:`terms` and :meth:`energy` to
        evaluate from several threads, one workspace each.
        """
        return SystemData(tuple(arm.create_data() for arm in self.arms), self.owner_id)

    def workspace(self, data: SystemData | None) -> SystemData:
        """Return ``data``, checked to be this system's, or the system's own when None.

        Raises
        ------
        ConfigError
            (``data``) for another system's workspace.
        """
        if data is None:
            return self.data
        if not isinstance(data, SystemData) or data.owner != self.owner_id:
            raise ConfigError("data", "the workspace belongs to another system; make this "
                              "system's with its create_data()")
        return data

    @cached_property
    def data(self) -> SystemData:
        """The workspace the methods use when none is passed (made on first use)."""
        return self.create_data()

    def __getstate__(self) -> dict[str, Any]:
        """Pickle the description and its derived constants, not the workspace."""
        out = dict(self.__dict__)
        out.pop("data", None)
        return out

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Unpickle, choosing the backend again where the copy lands.

        Another machine or environment may lack the core.
        """
        self.__dict__.update(state)
        object.__setattr__(self, "_compiled", resolve_backend(self.backend) == "compiled")

    # ----------------------------------------------------------- dimensions
    @property
    def n_elastic(self) -> int:
        """Number of elastic coordinates N."""
        return int(self.obj.n_elastic)

    @cached_property
    def n_actuated(self) -> int:
        """Number of actuators a."""
        return sum(a.n_actuated for a in self.arms)

    @cached_property
    def n_components(self) -> int:
        """Number of grasp wrench components c."""
        return sum(g.n_components for g in self.grasps)

    @cached_property
    def layout(self) -> SystemLayout:
        """Where each grasp and arm sits in the stacked vectors (:mod:`~coopctl.model.layout`)."""
        return SystemLayout.of(self.dim, self.arms, self.grasps, self.n_elastic)

    @property
    def selections(self) -> tuple[Array, ...]:
        """Per grasp, its transmitted directions ``L_i``, world axes, shape (d, c_i).

        ``L_i @ f_i`` is grasp i's wrench in task coordinates for its components
        ``f_i`` [N, N m] (:attr:`SystemLayout.selections
        <coopctl.model.layout.SystemLayout.selections>`).
        """
        return self.layout.selections

    @property
    def grasp_rows(self) -> tuple[NDArray[np.intp], ...]:
        """Per grasp, the 6-D twist rows of its transmitted directions, shape (c_i,)."""
        return self.layout.grasp_rows

    @property
    def twist_selection(self) -> Array:
        """The selection ``P`` (d, 6) from 6-D twists to task coordinates."""
        return self.layout.twist_selection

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
        p = Pose.of(pose, self.dim)
        if (self.dim == 6 or isinstance(pose, pin.SE3)) and np.all(np.isfinite(p.rotation)):
            # A 4x4 matrix or an SE3 (NaN: named by state_at's finite check).
            bottom = None if isinstance(pose, pin.SE3) else np.asarray(pose, float)[3]
            check_rotation("pose", p.rotation, bottom)
        return p.rotation, p.position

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
        data: SystemData | None = None,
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
        data
            The workspace (:meth:`create_data`); default the system's own
            (:attr:`data`).  It keeps the grasp evaluations for :meth:`terms`.

        Returns
        -------
        SystemState
            The consistent state (:func:`coopctl.model.closure.close_chain`, which
            lists the errors: a non-finite or malformed argument, an unreachable
            grasp, an ill-conditioned grasp Jacobian).
        """
        return close_chain(self, pose, twist, q_e, qd_e, warm_start, data)

    def obj_grasp_rotation(self, rotation: Array, q_e: Array, grasp: Grasp) -> Array:
        """World orientation of grasp frame ``grasp`` (object rotation times rest offset)."""
        rot_fn = self._grasp_rotation_fn
        if rot_fn is not None:
            return np.asarray(rot_fn(rotation, q_e, grasp.node), dtype=float) @ grasp.rotation
        return rotation @ grasp.rotation

    @cached_property
    def nominal_state(self) -> SystemState:
        """The state at the nominal pose, at rest."""
        return self.state_at(self.nominal_pose)

    # ---------------------------------------------------------------- model
    def terms(self, state: SystemState, data: SystemData | None = None) -> ClosedChainTerms:
        """Evaluate the closed-chain model (eqs. 11-24) at ``state``.

        Parameters
        ----------
        state
            A state this system's :meth:`state_at` made (or one built by hand).
        data
            The workspace (:meth:`create_data`); default the system's own
            (:attr:`data`).  The methods that take ``terms`` evaluate them in the
            system's own workspace when none are given.

        Raises
        ------
        ConfigError
            (``state``) for a state another system's :meth:`state_at` made.
        """
        return evaluate_terms(self, state, data)

    # --------------------------------------------------------- classification
    def classify(self, state: SystemState | None = None) -> tuple[ObjectClass, int, float]:
        """Return the class, rank and condition number of W_s at ``state`` (default nominal).

        :func:`coopctl.model.classification.classify`.
        """
        return classify(self, state)

    @cached_property
    def object_class(self) -> ObjectClass:
        """Class of the object from W_s at the nominal state."""
        return self.classify()[0]

    # ------------------------------------------------------- direct dynamics
    def checked_torques(self, tau: Array) -> Array:
        """Return ``tau`` (a,) [N m or N] as float64, checked.

        :func:`coopctl.model.direct_dynamics.checked_torques`.
        """
        return checked_torques(self, tau)

    def direct_dynamics(
        self, state: SystemState, tau: Array, terms: ClosedChainTerms | None = None,
        external: Array | None = None,
    ) -> DirectDynamicsResult:
        """Return the accelerations and grasp wrenches of joint torques ``tau`` (a,).

        :func:`coopctl.model.direct_dynamics.direct_dynamics`; ``terms``: precomputed
        :meth:`terms` at ``state`` (optional); ``external``: a generalised force
        (d + N,) (a push on the object).
        """
        return direct_dynamics(self, state, tau, terms, external)

    def compiled_step(self, state: SystemState, tau: Array, f_ext: Array, h: float,
                      newton_tolerance: float, max_newton: int) -> CompiledStep | None:
        """Take one implicit-midpoint plant step in the compiled core, or return None.

        :func:`coopctl.model.compiled.compiled_step` (:class:`coopctl.sim.plant.Plant`'s
        step, the closure and the energy in one C++ call).  None on the Python backend,
        for an object or closure the core does not hold, and where the step fails: the
        caller's Python step then names the failure.
        """
        if not self._compiled:
            return None
        return compiled_step(self, state, tau, f_ext, h, newton_tolerance, max_newton,
                             self.data)

    # --------------------------------------------------- internal wrenches
    def internal_basis(
        self, state: SystemState, terms: ClosedChainTerms | None = None
    ) -> InternalBasis:
        """Return the named internal-wrench basis at ``state``.

        :func:`coopctl.model.internal.internal_basis`.
        """
        return internal_basis(self, state, terms)

    def internal_projector(self, state: SystemState, tm: ClosedChainTerms,
                           points: Sequence[Array] | None = None) -> Array:
        """Return ``Y = E^+ (I - G^# G)`` (k, c): internal part of a grasp-wrench stack.

        :func:`coopctl.model.internal.internal_projector` (``points``: measured grasp
        points to evaluate it at instead of the model's).
        """
        return internal_projector(self, state, tm, points)

    def internal_wrench(
        self, state: SystemState, tau: Array, terms: ClosedChainTerms | None = None
    ) -> Array:
        """Return the internal wrench (k,) [N, N m] that ``tau`` produces, named basis.

        :func:`coopctl.model.internal.internal_wrench`.
        """
        return internal_wrench(self, state, tau, terms)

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
        self.check_state(state)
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
        """Return the reduced model of eqs. 27-31 at ``state`` (:mod:`~coopctl.model.reduced`)."""
        return reduced_model(self, state, terms)

    def natural_frequencies(self, state: SystemState | None = None,
                            locked: bool = False) -> Array:
        """Elastic natural frequencies [Hz] about ``state`` (:mod:`~coopctl.model.modes`)."""
        return natural_frequencies(self, state, locked)

    def locked_modes(self, state: SystemState | None = None) -> tuple[Array, Array]:
        """Frequencies [Hz] (k,) and shapes (d + N, k) with every joint locked.

        :func:`coopctl.model.modes.locked_modes`.
        """
        return locked_modes(self, state)

    # ---------------------------------------------------------------- energy
    def energy(self, state: SystemState, data: SystemData | None = None) -> float:
        """Total energy [J]: kinetic and gravity of arms and object (+ elastic).

        ``data`` is the workspace (:meth:`create_data`), default the system's own.
        """
        ws = self.workspace(data)
        e = 0.0
        for k, arm in enumerate(self.arms):
            e += arm.kinetic_energy(state.arm_q[k], state.arm_qd[k], ws.arm_data[k])
            e += arm.potential_energy(state.arm_q[k], ws.arm_data[k])
        return e + self.obj.energy(
            state.rotation, state.position, self.twist_6d(state.twist), state.q_e,
            state.qd_e, self.gravity,
        )
