"""A simulated cell: the direct model of the closed chain stepped in time.

Scheme: the implicit midpoint rule on the whole state, with the pose on its
Lie group (world-aligned: ``p1 = p0 + h v_m``, ``R1 = exp(h w_m) R0``, where
``(v_m, w_m)`` is the midpoint twist; never Euler angles).  With
``nu = [V_p; qd_e]`` and the midpoint ``x_m`` (``q_m = q0 + h/2 qd_e,m``):

    nu1 = nu0 + h nudot(x_m, tau),     q1 = q0 + h qd_e,m.

The stage equation is solved by simplified Newton with the matrix
``W = M_sys + S (h^2/4 K_ee + h/2 D_ee) S^T`` (``S`` selects the elastic
rows), which contains the stiff linear part exactly, so the iteration converges
in a few model evaluations whatever the modal frequencies.  The rule is second
order, A-stable, and adds no numerical dissipation: 22 modes reaching tens of
kHz stay bounded at a 1 ms step, and energy is conserved to O(h^2) without
drift.  Cost: one direct-dynamics evaluation (model terms and a Cholesky
solve) per Newton iteration, typically 2-3 a step (the iteration stops when
its estimated remaining error, from the observed contraction rate, is below the
tolerance).  The torque is held over
each step (zero-order hold, as a digital controller does); sampling a
continuous torque at the step start is itself first order, at the step's
midpoint second order.

The arms follow the object: at every step their joints come from the grasp
inverse kinematics of the new pose and deformation (closed form, or Newton
warm-started from the last step), so the loops close to round-off; nothing
drifts.  Work and dissipation are integrated with the same midpoint rule, so
the energy balance can be watched: a NaN or an energy beyond the bound stops
the run with :class:`coopctl.errors.SimulationDivergedError`, which keeps the
data so far, marked incomplete.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from coopctl.errors import (
    ConfigError,
    SimulationDivergedError,
    SingularConfigurationError,
    UnreachableGraspError,
)
from coopctl.model import linalg
from coopctl.model.checks import mass_matrix_error
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem, SystemState

if TYPE_CHECKING:
    pass


@dataclass(frozen=True)
class Push:
    """An external wrench on the object for a while.

    Attributes
    ----------
    wrench
        Wrench at R_p's origin, world axes, task coordinates [N, N m], shape (d,).
    start
        Start time [s].
    duration
        Duration [s].
    """

    wrench: Array
    start: float
    duration: float

    def active(self, t: float) -> bool:
        """Return True while the push acts (start <= t < start + duration)."""
        return self.start <= t < self.start + self.duration


@dataclass(frozen=True)
class Sensing:
    """What the controller sees: the true state delayed and with white noise.

    Attributes
    ----------
    delay
        Measurement delay [s], rounded to whole steps.
    pose_noise, twist_noise, q_e_noise, qd_e_noise
        Standard deviations [m or rad, m/s or rad/s, -, 1/s].
    """

    delay: float = 0.0
    pose_noise: float = 0.0
    twist_noise: float = 0.0
    q_e_noise: float = 0.0
    qd_e_noise: float = 0.0


@dataclass(frozen=True)
class Measurement:
    """A measured state: time [s], pose ((x, y, theta) or 4x4), twist (d,), q_e, qd_e (N,)."""

    t: float
    pose: Array
    twist: Array
    q_e: Array
    qd_e: Array


@dataclass
class Trajectory:
    """Time series of a run, one row per step (the initial state first).

    Attributes
    ----------
    t
        Times [s], shape (K,).
    pose
        Object pose per step: (K, 3) planar or (K, 4, 4).
    twist, q_e, qd_e, tau
        (K, d), (K, N), (K, N), (K, a); tau is the torque applied over the step
        that ends at that row (the first row repeats the first torque).
    energy, work, dissipated
        Total energy, actuator + external work, damping loss [J], shape (K,).
    newton_iterations
        Model evaluations of each step, shape (K,).
    complete
        False if the run stopped early.
    failure
        Why it stopped, or None.
    """

    t: list[float] = field(default_factory=list)
    pose: list[Array] = field(default_factory=list)
    twist: list[Array] = field(default_factory=list)
    q_e: list[Array] = field(default_factory=list)
    qd_e: list[Array] = field(default_factory=list)
    tau: list[Array] = field(default_factory=list)
    energy: list[float] = field(default_factory=list)
    work: list[float] = field(default_factory=list)
    dissipated: list[float] = field(default_factory=list)
    newton_iterations: list[int] = field(default_factory=list)
    complete: bool = True
    failure: str | None = None

    def arrays(self) -> dict[str, Array]:
        """Return the series as numpy arrays."""
        return {k: np.asarray(getattr(self, k)) for k in (
            "t", "pose", "twist", "q_e", "qd_e", "tau", "energy", "work", "dissipated",
            "newton_iterations")}


class Plant:
    """The closed chain integrated in time (implicit midpoint, see module docstring).

    Parameters
    ----------
    system
        The plant's own model (it may differ from the controller's).
    initial
        Initial state.
    pushes
        External wrenches.
    torque_noise
        Standard deviation of white noise added to every joint torque [N m].
    sensing
        Delay and noise of :meth:`measure`.
    seed
        Seed of the noise generator: equal seeds give bit-identical runs.
    energy_bound
        Stop when the total energy exceeds its initial value plus the work put
        in plus this bound [J].
    newton_tolerance
        Stop Newton when the velocity update, or the remaining error estimated
        from the contraction rate ``theta`` of the last two updates
        (``theta / (1 - theta) |update|``, for ``theta < 1/2``), is below this
        relative to ``1 + |nu| + h |nudot|``, or when it stagnates below 1e-8 of
        that (the round-off floor of an ill-conditioned system matrix).
    max_newton
        Newton iteration limit per step.
    """

    def __init__(self, system: CooperativeSystem, initial: SystemState,
                 pushes: Sequence[Push] = (), torque_noise: float = 0.0,
                 sensing: Sensing = Sensing(), seed: int = 0, energy_bound: float = 1e3,
                 newton_tolerance: float = 1e-11, max_newton: int = 20) -> None:
        self.system = system
        self.state = initial
        self.t = 0.0
        self.pushes = tuple(pushes)
        self.torque_noise = float(torque_noise)
        self.sensing = sensing
        self.energy_bound = float(energy_bound)
        self.newton_tolerance = newton_tolerance
        self.max_newton = max_newton
        self._rng = np.random.default_rng(seed)
        self._sense_rng = np.random.default_rng([seed, 1])
        n, d = system.n_elastic, system.dim
        self._k = np.zeros((n, n)) if n == 0 else np.asarray(system.obj.stiffness)  # type: ignore[attr-defined]
        self._dmp = np.zeros((n, n)) if n == 0 else np.asarray(system.obj.damping)  # type: ignore[attr-defined]
        self._d = d
        self._n = n
        self.energy0 = system.energy(initial)
        self.work = 0.0
        self.dissipated = 0.0
        self._history: list[tuple[float, SystemState]] = [(0.0, initial)]
        self.last_iterations = 0

    # ------------------------------------------------------------- kinematics
    def _advance_pose(self, state: SystemState, twist: Array, h: float) -> Array | pin.SE3:
        tw6 = self.system.twist_6d(twist)
        rot = pin.exp3(h * tw6[3:]) @ state.rotation
        pos = state.position + h * tw6[:3]
        if self.system.dim == 3:
            return np.array([pos[0], pos[1], np.arctan2(rot[1, 0], rot[0, 0])])
        return pin.SE3(rot, pos)

    def _at(self, base: SystemState, nu: Array, q_e: Array, h: float) -> SystemState:
        """State reached from ``base`` with constant twist nu[:d] over h (elastic given)."""
        d = self._d
        pose = self._advance_pose(base, nu[:d], h)
        return self._closed(pose, nu, q_e, base)

    def _closed(self, pose: Array | pin.SE3, nu: Array, q_e: Array,
                base: SystemState) -> SystemState:
        d = self._d
        try:
            return self.system.state_at(pose, nu[:d], q_e, nu[d:], warm_start=base.arm_q)
        except (UnreachableGraspError, SingularConfigurationError) as exc:
            self._fail(f"the arms cannot follow the object at t = {self.t:.6g} s: {exc}")
            raise  # unreachable: _fail raises

    def _force(self, t: float) -> Array:
        out = np.zeros(self._d + self._n)
        for p in self.pushes:
            if p.active(t):
                out[: self._d] += p.wrench
        return out

    # ------------------------------------------------------------------ step
    def step(self, tau: Array, dt: float) -> SystemState:
        """Advance by ``dt`` [s] holding ``tau`` (a,) [N m]; return the new state.

        Raises
        ------
        SimulationDivergedError
            On NaN, a failed Newton iteration, or energy beyond the bound.
        """
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError("dt", f"the step must be finite and > 0 s, got {dt}")
        system, d = self.system, self._d
        if not np.all(np.isfinite(np.asarray(tau, dtype=float))):
            self._fail(f"the torque is NaN or infinite at t = {self.t:.6g} s: {tau}")
        tau = system.checked_torques(tau)
        if self.torque_noise > 0:
            tau = tau + self._rng.normal(0.0, self.torque_noise, tau.shape)
        s0 = self.state
        nu0 = s0.nu
        q0 = s0.q_e
        f_ext = self._force(self.t + 0.5 * dt)
        h = dt
        # Start from nu0: the Newton matrix holds the stiff part exactly.  (Extrapolating
        # the last acceleration is worse: its stiff part has the wrong phase, and a far
        # midpoint can leave the arms' reach.)
        nu1 = nu0.copy()
        w_chol = None
        it = 0
        prev = np.inf
        for it in range(1, self.max_newton + 1):  # noqa: B007
            num = 0.5 * (nu0 + nu1)
            qm = q0 + 0.5 * h * num[d:]
            mid = self._at(s0, num, qm, 0.5 * h)
            tm = system.terms(mid)
            rhs = tm.W_s @ tau - tm.b_sys + f_ext
            try:
                m_chol = linalg.cho_factor(tm.M_sys)
            except np.linalg.LinAlgError:
                raise mass_matrix_error(tm.M_sys) from None
            nudot = linalg.cho_solve(m_chol, rhs)
            resid = nu1 - nu0 - h * nudot
            if w_chol is None:
                w_mat = tm.M_sys.copy()
                w_mat[d:, d:] += 0.25 * h * h * self._k + 0.5 * h * self._dmp
                w_chol = linalg.cho_factor(w_mat)
            delta = linalg.cho_solve(w_chol, tm.M_sys @ resid)
            nu1 = nu1 - delta
            if not np.all(np.isfinite(nu1)):
                self._fail(f"NaN in the generalised velocity at t = {self.t:.6g} s "
                           f"(Newton iteration {it})")
            # Round-off floor of the update: cond(M_sys) eps h |nudot|.
            scale = 1.0 + _norm(nu1) + h * _norm(nudot)
            size = _norm(delta)
            if size <= self.newton_tolerance * scale:
                break
            # Simplified Newton converges linearly with rate theta = |d_k| / |d_k-1|; the
            # iterate's remaining error is then at most theta / (1 - theta) |d_k| (Hairer
            # and Wanner, Solving ODEs II, IV.8): stop when that is below the tolerance.
            theta = size / prev if it > 1 else 1.0
            if theta < 0.5 and theta / (1.0 - theta) * size <= self.newton_tolerance * scale:
                break
            if size <= 1e-8 * scale and size > 0.5 * prev:
                break  # stagnating at the round-off floor
            prev = size
        else:
            if size > 1e-8 * scale:
                self._fail(f"Newton did not converge at t = {self.t:.6g} s (last update "
                           f"{size:.3g}, {size / scale:.2g} relative); {self._worst_arm(s0)}")
        # The last Newton midpoint differs from the converged one by about half the
        # last update (1e-8 relative or less): use it for the actuators' work.
        num = 0.5 * (nu0 + nu1)
        q1 = q0 + h * num[d:]
        pose1 = self._advance_pose(s0, num[:d], h)
        new = self._closed(pose1, nu1, q1, s0)
        qd_a = np.concatenate([qd[a.actuated_indices] for qd, a in zip(mid.arm_qd, system.arms,
                                                                  strict=True)])
        self.work += h * (float(tau @ qd_a) + float(f_ext @ num))
        self.dissipated += h * float(num[d:] @ self._dmp @ num[d:])
        self.t += dt
        self.state = new
        self.last_iterations = it
        energy = system.energy(new)
        if not np.isfinite(energy):
            self._fail(f"energy is NaN at t = {self.t:.6g} s")
        excess = energy - (self.energy0 + self.work - self.dissipated)
        if excess > self.energy_bound:
            self._fail(f"energy grew {excess:.4g} J beyond the work put in at "
                       f"t = {self.t:.6g} s (bound {self.energy_bound:g} J): the simulation "
                       "diverges; reduce dt or check the torques")
        self._history.append((self.t, new))
        keep = int(np.ceil(self.sensing.delay / dt)) + 2 if self.sensing.delay > 0 else 2
        if len(self._history) > keep:
            del self._history[: len(self._history) - keep]
        return new

    def _worst_arm(self, state: SystemState) -> str:
        """Which arm is closest to a singular configuration, as advice for a failure."""
        worst, name = 0.0, ""
        for k, g in enumerate(self.system.grasps):
            arm = self.system.arms[g.arm]
            jac = arm.grasp_jacobian(state.arm_q[g.arm])[self.system.grasp_rows[k]]
            cond = float(np.linalg.cond(jac))
            if cond > worst:
                worst, name = cond, arm.name
        return (f"the worst-conditioned arm is '{name}' (grasp Jacobian condition number "
                f"{worst:.3g}, against about 2-10 in the workspace's middle): near a "
                "singular configuration the cell is leaving its workspace; otherwise "
                "reduce dt")

    def _fail(self, message: str) -> None:
        raise SimulationDivergedError(message, self.t)

    @property
    def energy(self) -> float:
        """Total energy of the current state [J]."""
        return self.system.energy(self.state)

    def observed_state(self, joints: bool = True) -> SystemState:
        """Return the state the controller sees, as a :class:`SystemState`.

        It is the true state when sensing is perfect (no delay, no noise), else
        :meth:`measure`'s object state, with the arms' joints re-solved on it
        (``joints=True``: what encoders on a rigid grasp would give) or, for a
        controller that reads only the object, those of the delayed true state.
        """
        sn = self.sensing
        if sn.delay <= 0 and not (sn.pose_noise > 0 or sn.twist_noise > 0
                                  or sn.q_e_noise > 0 or sn.qd_e_noise > 0):
            return self.state
        m = self.measure()
        n = self.system.n_elastic
        if joints:
            try:
                return self.system.state_at(m.pose, m.twist, m.q_e if n else None,
                                            m.qd_e if n else None,
                                            warm_start=self.state.arm_q)
            except (UnreachableGraspError, SingularConfigurationError) as exc:
                self._fail(f"the measured state at t = {self.t:.6g} s is out of the arms' "
                           f"reach: {exc}; lower plant.sensing.pose_noise")
        past = self._delayed()[1]
        rot, pos = self.system.pose_parts(m.pose)
        return SystemState(rot, pos, m.twist, m.q_e, m.qd_e, past.arm_q, past.arm_qd)

    def _delayed(self) -> tuple[float, SystemState]:
        """Return the latest kept state at least ``sensing.delay`` old, and its time [s]."""
        target = self.t - self.sensing.delay
        t_m, st = self._history[0]
        for t_k, s_k in self._history:
            if t_k <= target + 1e-12:
                t_m, st = t_k, s_k
        return t_m, st

    def measure(self) -> Measurement:
        """Measure the state the controller sees: delayed by ``sensing.delay``, plus noise."""
        t_m, st = self._delayed()
        sn, rng = self.sensing, self._sense_rng
        n = self.system.n_elastic
        pose = np.array(st.pose, dtype=float)
        if sn.pose_noise > 0:
            if self.system.dim == 3:
                pose = pose + rng.normal(0.0, sn.pose_noise, 3)
            else:
                dx = rng.normal(0.0, sn.pose_noise, 6)
                pose[:3, 3] += dx[:3]
                pose[:3, :3] = pin.exp3(dx[3:]) @ pose[:3, :3]
        noise = lambda s, k: rng.normal(0.0, s, k) if s > 0 else np.zeros(k)  # noqa: E731
        return Measurement(t_m, pose, st.twist + noise(sn.twist_noise, self._d),
                           st.q_e + noise(sn.q_e_noise, n), st.qd_e + noise(sn.qd_e_noise, n))


def _norm(v: Array) -> float:
    """Euclidean norm of a vector (``numpy.linalg.norm``'s value, without its dispatch)."""
    return math.sqrt(float(v @ v))


def run(plant: Plant, torque: Callable[[float, SystemState], Array], duration: float,
        dt: float) -> Trajectory:
    """Step ``plant`` for ``duration`` [s] with ``torque(t, state)`` held over each step.

    Raises
    ------
    ConfigError
        Naming ``dt`` (not finite and > 0) or ``duration`` (not finite and >= 0),
        before any step.
    SimulationDivergedError
        With ``.trajectory`` holding the data up to the failure (``complete`` False).
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError("dt", f"the step must be finite and > 0 s, got {dt}")
    if not (math.isfinite(duration) and duration >= 0):
        raise ConfigError("duration", f"must be finite and >= 0 s (0: the initial state "
                          f"only), got {duration}")
    traj = Trajectory()
    n_steps = int(round(duration / dt))

    def record(tau: Array) -> None:
        st = plant.state
        traj.t.append(plant.t)
        traj.pose.append(np.array(st.pose))
        traj.twist.append(st.twist.copy())
        traj.q_e.append(st.q_e.copy())
        traj.qd_e.append(st.qd_e.copy())
        traj.tau.append(np.asarray(tau, dtype=float).copy())
        traj.energy.append(plant.energy)
        traj.work.append(plant.work)
        traj.dissipated.append(plant.dissipated)
        traj.newton_iterations.append(plant.last_iterations)

    tau0 = np.asarray(torque(plant.t, plant.state), dtype=float)
    record(tau0)
    tau = tau0
    for k in range(n_steps):
        if k:
            tau = np.asarray(torque(plant.t, plant.state), dtype=float)
        try:
            plant.step(tau, dt)
        except SimulationDivergedError as exc:
            traj.complete = False
            traj.failure = str(exc)
            exc.trajectory = traj
            raise
        record(tau)
    return traj
