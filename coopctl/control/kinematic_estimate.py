"""The closed chain's state from the arms' encoders: joint rates, then the object.

What a cell measures of its kinematics is each arm's joint positions (encoders),
sampled at ``joint_time`` (:class:`~coopctl.control.readings.Readings`).  Two steps
give the controller a :class:`~coopctl.model.state.SystemState`:

* :class:`~coopctl.control.joint_rates.JointRateFilter`: each joint's rate [rad/s,
  m/s], the backward difference of successive samples through a first-order
  low-pass;
* :class:`KinematicEstimator`: the object's pose and elastic coordinates ``q_e`` by
  Gauss-Newton on the grasp closure (each read arm's grasp frame, by forward
  kinematics, against the object's grasp frame as a function of (pose, ``q_e``),
  along the grasp's transmitted rows ``L_i``), then the twist and ``qd_e`` by least
  squares on the arms' grasp twists ``J_i qd_i``; the result is the system's own
  consistent state there (:meth:`~coopctl.model.system.CooperativeSystem.state_at`).

The Jacobian of grasp i's frame error on (pose deviation ``xi``, ``q_e``) is minus its
rows of ``W_i^T`` (the grasp rates ``V_i = W_i^T nu`` of :mod:`coopctl.model.closure`,
the pose retracted as :meth:`~coopctl.model.pose.Pose.retract` does).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from coopctl.errors import ConfigError, DimensionError, ModelError
from coopctl.model import linalg
from coopctl.model.arms import Arm
from coopctl.model.compiled_tick import FittedState, compiled_fit
from coopctl.model.pose import Pose
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState
from coopctl.model.system import CooperativeSystem

#: Gauss-Newton stops when its step's norm [m, rad, elastic coordinate] falls below
#: this: with quadratic convergence the error left is of the step's square, below
#: round-off, while the step itself stays above round-off (1e-16) so the test is met.
STEP_TOLERANCE = 1e-12

#: Gauss-Newton iteration limit.  Warm-started at the previous tick's estimate it needs
#: 1 or 2 iterations; from the nominal state to a pose 3 cm and 0.15 rad off, 3 to 5
#: (measured).  Thirty leaves room for noisy readings (linear convergence at a rate of
#: the residual's size); more means readings no pose fits, which is an error.
MAX_ITERATIONS = 30

#: Relative singular-value threshold of the rank check: the stacked rows' entries are
#: of order one (unit directions, lever arms [m], mode shapes), a structural zero is
#: round-off (1e-16), a real direction far above 1e-9.
RANK_TOLERANCE = 1e-9


def grasp_support(arm: Arm) -> NDArray[np.bool_]:
    """Return, per joint of ``arm`` (m_i,), whether its grasp frame's placement depends on it.

    The joints from the root to the grasp frame's parent joint (Pinocchio's
    ``model.supports``); a joint after it moves no part of the grasp.
    """
    model = arm.model
    parent = model.frames[model.getFrameId(arm.grasp_frame)].parentJoint
    out = np.zeros(arm.n_joints, dtype=bool)
    for j in model.supports[parent]:
        if j > 0:
            jm = model.joints[j]
            out[jm.idx_v:jm.idx_v + jm.nv] = True
    return out


def encoder_mask(system: CooperativeSystem, encoders: Sequence[bool | Sequence[bool]] | None
                 ) -> tuple[tuple[bool, ...], ...]:
    """Return the per-arm, per-joint mask of enabled encoders of ``system``'s arms.

    ``encoders``: per arm, one flag for all its joints or one per joint (m_i), True:
    read; None: every encoder.  A mask of the wrong length is a ConfigError
    (``plant.sensors.encoders``).
    """
    if encoders is None:
        return tuple((True,) * arm.n_joints for arm in system.arms)
    if len(encoders) != len(system.arms):
        raise ConfigError("plant.sensors.encoders",
                          f"{len(encoders)} entries for {len(system.arms)} arms; give one per "
                          "arm")
    out = []
    for flags, arm in zip(encoders, system.arms, strict=True):
        per_joint = (bool(flags),) * arm.n_joints if isinstance(flags, (bool, np.bool_)) \
            else tuple(bool(f) for f in flags)
        if len(per_joint) != arm.n_joints:
            raise ConfigError("plant.sensors.encoders",
                              f"arm '{arm.name}': {len(per_joint)} flags for its "
                              f"{arm.n_joints} joints")
        out.append(per_joint)
    return tuple(out)


def readings_mask(system: CooperativeSystem, positions: Sequence[Array | None]
                  ) -> tuple[tuple[bool, ...], ...]:
    """Return the encoder mask one tick's readings show (None arm: off; NaN joint: off)."""
    return tuple((False,) * arm.n_joints if q is None
                 else tuple(bool(v) for v in np.isfinite(np.asarray(q, dtype=float)))
                 for q, arm in zip(positions, system.arms, strict=True))


class KinematicEstimator:
    """The object's state from the arms' encoder positions and joint rates.

    See the module docstring.  An arm's grasp is read when every joint its grasp frame
    depends on (:func:`grasp_support`) has an encoder; an arm with one of them off is
    left out (its grasp frame cannot be computed), a joint after the grasp frame is
    not needed.

    Parameters
    ----------
    system
        The controller's model.
    encoders
        The enabled encoders (:func:`encoder_mask`; default all).

    Raises
    ------
    ConfigError
        (``plant.sensors.encoders``, naming the arms left out) if the read grasps do
        not determine the object's d + N coordinates (rank of their stacked rows of
        ``W_L^T`` below d + N at the nominal state).
    """

    def __init__(self, system: CooperativeSystem,
                 encoders: Sequence[bool | Sequence[bool]] | None = None) -> None:
        self.system = system
        self.encoders = encoder_mask(system, encoders)
        self.supports = tuple(grasp_support(arm) for arm in system.arms)
        self._whole = tuple(bool(np.all(sup)) for sup in self.supports)
        #: Per grasp, whether its arm's encoders give its grasp frame.
        self.read_grasps = tuple(
            bool(np.all(np.asarray(self.encoders[g.arm])[self.supports[g.arm]]))
            for g in system.grasps)
        self._arm_data = tuple(arm.create_data() for arm in system.arms)
        #: Whether every encoder is on and each grasp is held by the arm of its index
        #: (the core's fit on a whole tick's readings, :attr:`reads_everything`).
        self._plain = (all(all(m) for m in self.encoders)
                       and all(g.arm == k for k, g in enumerate(system.grasps))
                       and len(system.grasps) == len(system.arms))
        self._check_rank()
        #: Gauss-Newton iterations of the last :meth:`estimate`.
        self.last_iterations = 0

    def _check_rank(self) -> None:
        """Raise the ConfigError of the class docstring for an undetermined mask."""
        system = self.system
        n = system.dim + system.n_elastic
        nominal = system.nominal_state
        active = [k for k, ok in enumerate(self.read_grasps) if ok]
        jac = self._grasp_rows(active, nominal.rotation, nominal.q_e)
        sv = np.linalg.svd(jac, compute_uv=False) if jac.size else np.zeros(0)
        rank = int(np.sum(sv > RANK_TOLERANCE * max(1.0, float(sv.max(initial=0.0)))))
        if rank >= n:
            return
        off = [f"'{system.arms[g.arm].name}' (joints "
               f"{[j for j, on in enumerate(self.encoders[g.arm]) if not on]} off)"
               for k, g in enumerate(system.grasps) if not self.read_grasps[k]]
        coords = "pose" + (f" and {system.n_elastic} elastic coordinates" if
                           system.n_elastic else "")
        fix = (f"switch on (plant.sensors.encoders.off) arm {', '.join(off)}" if off else
               "every encoder is read already: this object's deformation is not "
               "observable from the arms' joints")
        raise ConfigError(
            "plant.sensors.encoders",
            f"the read grasps fix {rank} of the object's {n} coordinates ({coords}) at the "
            f"nominal state, so its state cannot be estimated from the encoders; {fix}")

    def _grasp_rows(self, active: Sequence[int], rotation: Array, q_e: Array) -> Array:
        """Return the read grasps' rows ``W_i^T`` stacked (sum c_i, d + N) at (R, q_e)."""
        system = self.system
        zero6, zero_n = np.zeros(6), np.zeros(system.n_elastic)
        rows = [system.obj.grasp_map(rotation, zero6, q_e, zero_n, g.position, g.node)[0][
            system.layout.grasp_ix[k]].T for k in active for g in (system.grasps[k],)]
        return np.vstack(rows) if rows else np.zeros((0, system.dim + system.n_elastic))

    def _closure_error(self, active: Sequence[int], targets: dict[int, pin.SE3], pose: Pose,
                       q_e: Array) -> tuple[Array, Array]:
        """Return the stacked frame errors (arm's minus object's) and rows ``W_i^T``."""
        system = self.system
        zero6, zero_n = np.zeros(6), np.zeros(system.n_elastic)
        errors, rows = [], []
        e6 = np.empty(6)
        for k in active:
            g = system.grasps[k]
            w6, _, r = system.obj.grasp_map(pose.rotation, zero6, q_e, zero_n, g.position,
                                            g.node)
            grot = system.obj_grasp_rotation(pose.rotation, q_e, g)
            target = targets[k]
            e6[:3] = target.translation - (pose.position + r)
            e6[3:] = pin.log3(target.rotation @ grot.T)
            errors.append(e6[system.grasp_rows[k]].copy())
            rows.append(w6[system.layout.grasp_ix[k]].T)
        return np.concatenate(errors), np.vstack(rows)

    def _filled(self, positions: Sequence[Array | None], guess: SystemState) -> list[Array]:
        """Per arm, its readings with the unread joints at the guess's values."""
        out = []
        for a, arm in enumerate(self.system.arms):
            q_in = positions[a]
            q = np.full(arm.n_joints, np.nan) if q_in is None else np.asarray(q_in, float)
            if q.shape != (arm.n_joints,):
                raise DimensionError(f"joint_positions[{a}]", (arm.n_joints,), q.shape)
            out.append(np.where(np.isfinite(q), q, guess.arm_q[a]))
        return out

    def _readable(self, values: Sequence[Array | None]) -> list[int]:
        """Return the grasps whose arm's supporting joints all have finite ``values``."""
        out = []
        for k, g in enumerate(self.system.grasps):
            v = values[g.arm]
            if not self.read_grasps[k] or v is None:
                continue
            v = np.asarray(v, dtype=float)
            # An arm whose every joint supports its grasp frame: one exact sum.
            if self._whole[g.arm] and v.ndim == 1 and v.shape == self.supports[g.arm].shape:
                finite = linalg.all_finite(v)
            else:
                finite = bool(np.all(np.isfinite(v[self.supports[g.arm]])))
            if finite:
                out.append(k)
        return out

    def estimate(self, positions: Sequence[Array | None], rates: Sequence[Array | None],
                 guess: SystemState) -> SystemState:
        """Return the closed-chain state the encoder readings give.

        Parameters
        ----------
        positions
            Per arm, its encoder readings (m_i,) [rad, m] (NaN: joint off; None: arm
            off).
        rates
            Per arm, its joint rates (m_i,) [rad/s, m/s] (:class:`JointRateFilter`;
            NaN where unknown, None for an arm off).
        guess
            The warm start (the previous estimate, or the nominal state): the
            coordinates this tick's readings do not determine keep its values (the
            least-squares steps have minimum norm).

        Returns
        -------
        SystemState
            ``system.state_at(pose, twist, q_e, qd_e)`` with the arms' joints
            warm-started at the readings (unread joints: the guess's).

        Raises
        ------
        ConfigError
            (``plant.sensors.encoders``) if no read grasp has its readings this tick.
        ModelError
            If Gauss-Newton does not converge in :data:`MAX_ITERATIONS` (readings that
            no object pose fits).
        """
        system = self.system
        system.check_state(guess, "guess")
        if len(positions) != len(system.arms) or len(rates) != len(system.arms):
            raise DimensionError("joint_positions", (len(system.arms),), (len(positions),))
        active = self._readable(positions)
        if not active:
            raise ConfigError("plant.sensors.encoders",
                              "no arm's grasp frame can be computed from this tick's encoder "
                              "readings (every read arm is off or has a joint off)")
        q = self._filled(positions, guess)
        if system.uses_compiled:   # the fit in one call to the core
            fast = self._compiled(active, q, rates, guess)
            if fast is not None:
                self.last_iterations = fast.iterations
                return fast.state
        targets = {k: system.arms[g.arm].grasp_placement(q[g.arm], self._arm_data[g.arm])
                   for k in active for g in (system.grasps[k],)}
        pose, q_e = self._fit_pose(active, targets, guess)
        twist, qd_e = self._fit_rates(active, q, rates, pose, q_e, guess)
        return system.state_at(pose.value(), twist, q_e, qd_e, warm_start=q)

    @property
    def reads_everything(self) -> bool:
        """Whether every encoder is on and grasp k is held by arm k.

        The core's one-call tick needs both (:meth:`RigidController.sense
        <coopctl.control.rigid_controller.RigidController.sense>`).
        """
        return self._plain

    def _compiled(self, active: Sequence[int], q: Sequence[Array],
                  rates: Sequence[Array | None], guess: SystemState) -> FittedState | None:
        """Return the fit of :meth:`_fit_pose` and :meth:`_fit_rates` by the core, or None."""
        use = [k for k in self._readable(rates) if k in active]
        used = {self.system.grasps[k].arm for k in use}
        qd = []
        for a, arm in enumerate(self.system.arms):
            r = rates[a]
            if r is None or a not in used:
                qd.append(np.zeros(arm.n_joints))
                continue
            qd_a = np.asarray(r, dtype=float)
            if qd_a.shape != (arm.n_joints,):
                return None   # the Python fit reports it
            qd.append(qd_a if self._whole[a] else np.where(self.supports[a], qd_a, 0.0))
        return compiled_fit(self.system, q, qd, active, use, guess, STEP_TOLERANCE,
                            MAX_ITERATIONS)

    def _fit_pose(self, active: Sequence[int], targets: dict[int, pin.SE3],
                  guess: SystemState) -> tuple[Pose, Array]:
        """Gauss-Newton on the closure error; return the pose and ``q_e``."""
        d = self.system.dim
        pose = Pose.of(guess.pose, d)
        q_e = np.array(guess.q_e, dtype=float)
        step = np.inf
        for it in range(1, MAX_ITERATIONS + 1):
            err, rows = self._closure_error(active, targets, pose, q_e)
            delta = np.asarray(np.linalg.lstsq(rows, err, rcond=None)[0], dtype=float)
            pose = pose.retract(delta[:d])
            q_e = q_e + delta[d:]
            step = float(np.linalg.norm(delta))
            if step < STEP_TOLERANCE:
                self.last_iterations = it
                return pose, q_e
            if not np.isfinite(step):
                break
        names = [self.system.arms[self.system.grasps[k].arm].name for k in active]
        raise ModelError(
            f"the encoder readings fit no object pose: Gauss-Newton's step is still {step:.3g} "
            f"after {MAX_ITERATIONS} iterations (arms {names}); check the readings against "
            "the model's arms and grasps")

    def _fit_rates(self, active: Sequence[int], q: Sequence[Array],
                   rates: Sequence[Array | None], pose: Pose, q_e: Array,
                   guess: SystemState) -> tuple[Array, Array]:
        """Least squares of ``W_i^T nu = (J_i qd_i)`` on the rows; return twist and ``qd_e``."""
        system = self.system
        use = [k for k in self._readable(rates) if k in active]
        nu = np.array(guess.nu, dtype=float)
        measured = []
        for k in use:
            a = system.grasps[k].arm
            qd = np.where(self.supports[a], np.asarray(rates[a], dtype=float), 0.0)
            jac = system.arms[a].grasp_jacobian(q[a], self._arm_data[a])
            measured.append((jac @ qd)[system.grasp_rows[k]])
        if use:
            rows = self._grasp_rows(use, pose.rotation, q_e)
            nu = nu + np.linalg.lstsq(rows, np.concatenate(measured) - rows @ nu, rcond=None)[0]
        return nu[:system.dim], nu[system.dim:]
