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

import numpy as np
import pinocchio as pin

from coopctl.control.readings import Readings
from coopctl.errors import (
    ConfigError,
    SimulationDivergedError,
    SingularConfigurationError,
    UnreachableGraspError,
)
from coopctl.model import linalg
from coopctl.model.checks import mass_matrix_error
from coopctl.model.pose import Pose
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState
from coopctl.model.system import CooperativeSystem
from coopctl.sim.sensor_specs import SensorSet, oracle_sensors
from coopctl.sim.sensors import SensorBank
from coopctl.sim.signals import Measurement, Push, Sensing
from coopctl.sim.trajectory import StepRecord, Trajectory

#: The default sensing: no delay, no noise (the controller sees the true state).
_PERFECT_SENSING = Sensing()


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
    sensors
        The cell's sensors (:class:`~coopctl.sim.sensor_specs.SensorSet`), which
        :meth:`read` samples; None: the ``oracle`` set with ``sensing``'s delay and
        noise (the plant's own state, for comparison studies and model checks;
        labelled ``oracle`` in every result).
    initial_torque
        The torque (a,) [N m] the cell holds its initial state with before the first
        tick: what the first force/torque readings see; None: zero.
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
                 sensing: Sensing = _PERFECT_SENSING, seed: int = 0, energy_bound: float = 1e3,
                 newton_tolerance: float = 1e-11, max_newton: int = 20,
                 sensors: SensorSet | None = None, initial_torque: Array | None = None
                 ) -> None:
        self.system = system
        self.state = initial
        self.t = 0.0
        self.pushes = tuple(pushes)
        self.torque_noise = float(torque_noise)
        self.sensing = sensing
        self.energy_bound = float(energy_bound)
        if not (isinstance(max_newton, int) and max_newton >= 1):
            raise ConfigError("max_newton", f"the Newton iteration limit must be an integer "
                              f">= 1, got {max_newton!r}")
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
        self._energy = (initial, self.energy0)
        self.work = 0.0
        self.dissipated = 0.0
        self._history: list[tuple[float, SystemState]] = [(0.0, initial)]
        self.last_iterations = 0
        if sensors is not None and sensors.kind == "oracle":
            self.sensing = sensing = sensors.oracle
        #: The sensors :meth:`read` samples (the oracle set when none were given).
        self.sensors = oracle_sensors(sensing) if sensors is None else sensors
        self._bank = None if self.sensors.kind == "oracle" else \
            SensorBank(system, self.sensors, seed)
        if self._bank is not None:
            held = np.zeros(system.n_actuated) if initial_torque is None else \
                system.checked_torques(initial_torque)
            self._bank.record(0.0, initial, held, self._force(0.0))

    # ------------------------------------------------------------- kinematics
    def _advance_pose(self, state: SystemState, twist: Array, h: float) -> Array | pin.SE3:
        return state.placement.retract(h * np.asarray(twist)).value()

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

    def external_wrench(self, t: float) -> Array:
        """Return the pushes' generalised force at time ``t`` [s] (d + N,) [N, N m]."""
        return self._force(t)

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
        d = self._d
        tau = self._applied_torque(tau)
        s0 = self.state
        f_ext = self._force(self.t + 0.5 * dt)
        h = dt
        # The compiled core takes the same step in one call where it holds the system;
        # where it does not, or the step fails there, the Python step below (which
        # names the failure).
        fast = self.system.compiled_step(s0, tau, f_ext, h, self.newton_tolerance,
                                         self.max_newton)
        if fast is not None:
            new, it, energy = fast.state, fast.iterations, fast.energy
            self.work += h * fast.power
            self.dissipated += h * fast.damping_power
        else:
            nu0 = s0.nu
            nu1, mid, it = self._newton(s0, nu0, tau, f_ext, h)
            # The last Newton midpoint differs from the converged one by about half the
            # last update (1e-8 relative or less): use it for the actuators' work.
            num = 0.5 * (nu0 + nu1)
            q1 = s0.q_e + h * num[d:]
            pose1 = self._advance_pose(s0, num[:d], h)
            new = self._closed(pose1, nu1, q1, s0)
            self._account(mid, tau, f_ext, num, h)
            energy = self.system.energy(new)
        self.t += dt
        self.state = new
        self._energy = (new, energy)
        self.last_iterations = it
        self._check_energy(energy)
        self._remember(new, dt)
        if self._bank is not None:
            self._bank.record(self.t, new, tau, f_ext)
        return new

    def _applied_torque(self, tau: Array) -> Array:
        """Return the torque the actuators apply for a commanded ``tau`` (a,) [N m].

        Checked (finite, the system's shape), plus the white ``torque_noise``.
        """
        t = np.asarray(tau, dtype=float)
        if t.shape != (self.system.n_actuated,):
            self.system.checked_torques(t)   # raises the DimensionError naming tau
        if not linalg.all_finite(t):
            self._fail(f"the torque is NaN or infinite at t = {self.t:.6g} s: {tau}")
        tau = t
        if self.torque_noise > 0:
            tau = tau + self._rng.normal(0.0, self.torque_noise, tau.shape)
        return tau

    def _newton(self, s0: SystemState, nu0: Array, tau: Array, f_ext: Array, h: float
                ) -> tuple[Array, SystemState, int]:
        """Solve the midpoint stage equation of a step by simplified Newton.

        Parameters
        ----------
        s0, nu0
            The state at the step's start and its velocity ``[V_p; qd_e]`` (d + N,).
        tau, f_ext
            Applied torque (a,) [N m] and external wrench (d + N,) over the step.
        h
            Step [s].

        Returns
        -------
        tuple
            The velocity at the step's end (d + N,), the last iteration's midpoint
            state, and the number of iterations (model evaluations).
        """
        # Start from nu0: the Newton matrix holds the stiff part exactly.  (Extrapolating
        # the last acceleration is worse: its stiff part has the wrong phase, and a far
        # midpoint can leave the arms' reach.)
        nu1 = nu0.copy()
        w_chol = None
        it = 0
        prev = np.inf
        for it in range(1, self.max_newton + 1):  # noqa: B007
            mid, m_sys, nudot = self._midpoint(s0, nu0, nu1, tau, f_ext, h)
            resid = nu1 - nu0 - h * nudot
            if w_chol is None:
                w_chol = self._newton_matrix(m_sys, h)
            delta = linalg.cho_solve(w_chol, m_sys @ resid)
            nu1 = nu1 - delta
            if not np.all(np.isfinite(nu1)):
                self._fail(f"NaN in the generalised velocity at t = {self.t:.6g} s "
                           f"(Newton iteration {it})")
            # Round-off floor of the update: cond(M_sys) eps h |nudot|.
            scale = 1.0 + _norm(nu1) + h * _norm(nudot)
            size = _norm(delta)
            if self._converged(size, prev, scale, it):
                break
            prev = size
        else:
            if size > 1e-8 * scale:
                self._fail(f"Newton did not converge at t = {self.t:.6g} s (last update "
                           f"{size:.3g}, {size / scale:.2g} relative); {self._worst_arm(s0)}")
        return nu1, mid, it

    def _midpoint(self, s0: SystemState, nu0: Array, nu1: Array, tau: Array, f_ext: Array,
                  h: float) -> tuple[SystemState, Array, Array]:
        """Evaluate the model at the midpoint of the step from ``s0`` with end velocity ``nu1``.

        Returns
        -------
        tuple
            The midpoint state, its system mass matrix ``M_sys`` (d + N, d + N) and
            its acceleration ``nudot`` (d + N,) under ``tau`` and ``f_ext``.
        """
        d = self._d
        num = 0.5 * (nu0 + nu1)
        qm = s0.q_e + 0.5 * h * num[d:]
        mid = self._at(s0, num, qm, 0.5 * h)
        tm = self.system.terms(mid)
        rhs = tm.W_s @ tau - tm.b_sys + f_ext
        try:
            m_chol = linalg.cho_factor(tm.M_sys)
        except np.linalg.LinAlgError:
            raise mass_matrix_error(tm.M_sys) from None
        return mid, tm.M_sys, linalg.cho_solve(m_chol, rhs)

    def _newton_matrix(self, m_sys: Array, h: float) -> Array:
        """Cholesky factor of ``W = M_sys + S (h^2/4 K_ee + h/2 D_ee) S^T`` for a step ``h``."""
        d = self._d
        w_mat = m_sys.copy()
        w_mat[d:, d:] += 0.25 * h * h * self._k + 0.5 * h * self._dmp
        return linalg.cho_factor(w_mat)

    def _converged(self, size: float, prev: float, scale: float, it: int) -> bool:
        """Return whether Newton stops after iteration ``it`` (see ``newton_tolerance``).

        Parameters
        ----------
        size, prev
            Norms of this iteration's and the previous one's update.
        scale
            ``1 + |nu| + h |nudot|``, what the tolerance is relative to.
        it
            The iteration, from 1.
        """
        if size <= self.newton_tolerance * scale:
            return True
        # Simplified Newton converges linearly with rate theta = |d_k| / |d_k-1|; the
        # iterate's remaining error is then at most theta / (1 - theta) |d_k| (Hairer
        # and Wanner, Solving ODEs II, IV.8): stop when that is below the tolerance.
        theta = size / prev if it > 1 else 1.0
        if theta < 0.5 and theta / (1.0 - theta) * size <= self.newton_tolerance * scale:
            return True
        return size <= 1e-8 * scale and size > 0.5 * prev  # stagnating at the round-off floor

    def _account(self, mid: SystemState, tau: Array, f_ext: Array, num: Array,
                 h: float) -> None:
        """Add a step's actuator and external work and its damping loss [J].

        With the midpoint rule: the arms' joint rates at ``mid``, the midpoint
        velocity ``num`` (d + N,).
        """
        d = self._d
        qd_a = np.concatenate([qd[a.actuated_indices]
                               for qd, a in zip(mid.arm_qd, self.system.arms, strict=True)])
        self.work += h * (float(tau @ qd_a) + float(f_ext @ num))
        self.dissipated += h * float(num[d:] @ self._dmp @ num[d:])

    def _check_energy(self, energy: float) -> None:
        """Stop the run on a NaN energy [J] or one beyond its bound (:attr:`energy_bound`)."""
        if not math.isfinite(energy):
            self._fail(f"energy is NaN at t = {self.t:.6g} s")
        excess = energy - (self.energy0 + self.work - self.dissipated)
        if excess > self.energy_bound:
            self._fail(f"energy grew {excess:.4g} J beyond the work put in at "
                       f"t = {self.t:.6g} s (bound {self.energy_bound:g} J): the simulation "
                       "diverges; reduce dt or check the torques")

    def _remember(self, new: SystemState, dt: float) -> None:
        """Keep ``new`` in the history :meth:`measure` delays by, as long as it needs."""
        self._history.append((self.t, new))
        keep = math.ceil(self.sensing.delay / dt) + 2 if self.sensing.delay > 0 else 2
        if len(self._history) > keep:
            del self._history[: len(self._history) - keep]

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
        state, energy = self._energy
        return energy if state is self.state else self.system.energy(self.state)

    def read(self) -> Readings:
        """Return what the cell's sensors give now (:class:`~coopctl.sim.sensors.SensorBank`).

        Raises
        ------
        ConfigError
            For the ``oracle`` set, which gives states (:meth:`observed_state`).
        """
        if self._bank is None:
            raise ConfigError("plant.sensors.set", "the oracle set gives the plant's state "
                              "(observed_state), not sensor readings")
        return self._bank.read(self.t)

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
            # Noise added to (x, y, theta) planar; a world-axes twist on R_p spatial.
            pose = Pose.of(pose, self._d).retract(rng.normal(0.0, sn.pose_noise,
                                                             self._d)).array()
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
        traj.append(_step_record(plant, tau))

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


def _step_record(plant: Plant, tau: Array) -> StepRecord:
    """Return the record of ``plant``'s current state, reached holding ``tau`` (a,) [N m]."""
    st = plant.state
    return StepRecord(t=plant.t, pose=st.pose, twist=st.twist.copy(),
                      q_e=st.q_e.copy(), qd_e=st.qd_e.copy(),
                      tau=np.asarray(tau, dtype=float).copy(), energy=plant.energy,
                      work=plant.work, dissipated=plant.dissipated,
                      newton_iterations=plant.last_iterations)
