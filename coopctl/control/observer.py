r"""A steady-state Kalman filter on the controller's linearised closed chain.

The model is the closed chain linearised at a design point
(:func:`~coopctl.control.linearization.linearize`), sampled at the control period
(zero-order hold) and augmented with a constant disturbance wrench ``w`` on the
object (d values at R_p's origin, world axes), so that its estimate absorbs a model
error (integral action):

.. math::

    z = [dx; w], \quad z_{k+1} = A z_k + B u_k + G \eta_k, \quad
    y_k = y_0 + C z_k + D u_k + v_k,

with ``u = tau - tau0`` the applied torque's deviation, ``dx`` the state deviation
(pose error, elastic coordinates, twist, elastic rates), ``y`` the readings of
:class:`~coopctl.control.measurement_model.MeasurementSpec` (encoders, wrist
force/torque) and ``v`` their noise, of covariance ``R`` from the sensors' noise.
The process noise ``eta`` is an unmodelled torque on every actuated joint, an
unmodelled acceleration on every velocity coordinate and the disturbance's random
walk (:class:`ObserverSettings`).

The steady-state gain is that of python-control's ``dlqr`` on the dual pair
``(A^T, C^T)`` (the Riccati equation ``dlqe`` solves), through
:func:`~coopctl.control.riccati.solve_lqr`'s scaling and checks: its a-priori
covariance ``P`` gives the predictor gain ``L = A P C^T (C P C^T + R)^{-1}`` and the
filter gain ``M = A^{-1} L``, so that the correction is
``z+ = z- + M (y - y0 - C z- - D u)``.  Before that, every mode of the pair is tested
for observability (Popov-Belevitch-Hautus, on the noise-scaled output): a sensor set
that cannot see a mode is refused with the mode named.

A reading ``delay`` old is handled by prediction: the filter's estimate lives at
the readings' sample time; each tick it is corrected there and then propagated to
the present through the model with the torques the controller has since applied
(:class:`StateObserver`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from coopctl.control import kalman_start
from coopctl.control.linearization import Linearization
from coopctl.control.measurement_model import LinearMeasurement
from coopctl.control.riccati import solve_lqr
from coopctl.control.stabilisability import CArray
from coopctl.errors import ConfigError, ModelError
from coopctl.model.compiled_tick import CoreObserver, core_observer
from coopctl.model.spatial import Array

#: The time-varying start of :class:`StateObserver` switches to the steady-state gain
#: when its gain is within this (relative, max norm) of it.
GAIN_CONVERGENCE = 1e-6
#: PBH test of observability: ``[(A - lam I) / h; C~]`` (``C~ = R^-1/2 C``), its rows
#: and columns scaled to unit norm (the rank is kept), is rank deficient when its
#: smallest singular value is at most this times its largest.
OBSERVABILITY_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ObserverSettings:
    """The observer's process noise, the model's uncertainty it trusts the sensors over.

    Attributes
    ----------
    torque_noise
        Standard deviation of an unmodelled torque on each actuated joint over a tick
        [N m].
    acceleration_noise
        Standard deviation of an unmodelled acceleration on every velocity coordinate
        over a tick [m/s^2, rad/s^2; 1/s^2 scaled modal units].
    disturbance_rate
        Intensity of the disturbance wrench's random walk [N/sqrt(s), N m/sqrt(s)]:
        how fast the estimate may follow a changing disturbance.
    disturbance
        Whether to estimate the disturbance wrench (and cancel it, giving integral
        action).
    initial_pose_std, initial_elastic_std, initial_twist_std, initial_elastic_rate_std,
    initial_disturbance_std
        Standard deviations of the initial estimate's error [m or rad, modal units,
        m/s or rad/s, modal units/s, N or N m]: the filter starts with this diagonal
        covariance and runs the Kalman recursion until its gain has converged to the
        steady state's (:data:`GAIN_CONVERGENCE`), so that a wrong initial estimate is
        corrected at once rather than at the steady gain's pace.
    force_model_std, moment_model_std
        The model's own error in predicting a wrist force [N] and moment [N m], added
        in quadrature to the sensors' noise: the controller's few modes do not carry
        the cell's higher ones, which the force/torque sensors see.  On paper_flexible
        with the sensors' own 0.046 N and 0.003 N m a run grows at 450-480 Hz after
        0.8 s; with 2 N and 0.1 N m the linear loop on the simulator's midpoint step
        still grows (spectral radius 1.000549 at 479.7 Hz: the plant's 4.99 kHz mode
        as that step samples it); with 10 N and 0.5 N m it is stable on both the exact
        and the midpoint step (0.999572, 0.999923: ``coopctl describe --loop``).
    strain_model_std
        The same for a strain gauge's reading [m/m]: a strain is a curvature, in which
        the cell's higher modes weigh more than in a displacement.
    """

    torque_noise: float = 1.0
    acceleration_noise: float = 0.05
    disturbance_rate: float = 20.0
    disturbance: bool = True
    initial_pose_std: float = 0.01
    initial_elastic_std: float = 0.01
    initial_twist_std: float = 0.01
    initial_elastic_rate_std: float = 0.01
    initial_disturbance_std: float = 10.0
    force_model_std: float = 10.0
    moment_model_std: float = 0.5
    strain_model_std: float = 1e-5

    def initial_covariance(self, dim: int, n_elastic: int, nz: int) -> Array:
        """Return the initial estimate's covariance (nz, nz), diagonal, in ``z``'s units."""
        std = ([self.initial_pose_std] * dim + [self.initial_elastic_std] * n_elastic
               + [self.initial_twist_std] * dim + [self.initial_elastic_rate_std] * n_elastic)
        std += [self.initial_disturbance_std] * (nz - len(std))
        return np.diag(np.asarray(std, dtype=float) ** 2)

    def __post_init__(self) -> None:
        """Check the noise levels: finite, >= 0, the torque's > 0."""
        for name in ("torque_noise", "acceleration_noise", "disturbance_rate",
                     "initial_pose_std", "initial_elastic_std", "initial_twist_std",
                     "initial_elastic_rate_std", "initial_disturbance_std",
                     "force_model_std", "moment_model_std", "strain_model_std"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise ConfigError(f"controller.observer.{name}", f"must be >= 0, got {v}")
        if self.torque_noise <= 0:
            raise ConfigError("controller.observer.torque_noise",
                              f"must be > 0 (the filter trusts its model fully otherwise), "
                              f"got {self.torque_noise}")


@dataclass(frozen=True)
class KalmanDesign:
    """A steady-state Kalman filter (module docstring).

    Attributes
    ----------
    A, B
        The augmented sampled model (nz, nz), (nz, a); ``nz = 2(d+N) + d`` with the
        disturbance, ``2(d+N)`` without.
    C, D
        The readings' map (ny, nz), (ny, a).
    y0
        The readings at the design point (ny,).
    M
        The steady-state filter gain (nz, ny).
    Q, R
        The process noise's covariance (nz, nz) and the readings' (ny, ny).
    P0
        The initial estimate's covariance (nz, nz).
    start, start_cov
        The time-varying start from ``P0`` (:mod:`~coopctl.control.kalman_start`):
        its gains and posterior covariances.
    error_poles
        Eigenvalues of the estimation error's map ``(I - M C) A`` (modulus < 1).
    n_state
        ``2(d+N)``: the leading entries of ``z`` are the state deviation.
    period
        The control period [s].
    """

    A: Array
    B: Array
    C: Array
    D: Array
    y0: Array
    M: Array
    Q: Array
    R: Array
    P0: Array
    error_poles: CArray
    n_state: int
    period: float
    #: The time-varying start's gains from ``P0``, readings one tick apart
    #: (:mod:`~coopctl.control.kalman_start`); () when not computed.
    start: tuple[Array, ...] = ()
    #: Each of :attr:`start`'s posterior covariances; the last None when the start
    #: converged within it (else the recursion goes on from it).
    start_cov: tuple[Array | None, ...] = ()


def _augmented(lin: Linearization, b_wrench: Array, meas: LinearMeasurement, period: float,
               disturbance: bool) -> tuple[Array, Array, Array, Array]:
    """Return the sampled model augmented with the disturbance: ``A, B, C, D``."""
    nx, nu = lin.B.shape
    d = b_wrench.shape[1]
    big = sla.expm(np.block([[lin.A, lin.B, b_wrench],
                             [np.zeros((nu + d, nx + nu + d))]]) * period)
    a_d, b_d, bw_d = big[:nx, :nx], big[:nx, nx:nx + nu], big[:nx, nx + nu:]
    if not disturbance:
        return a_d, b_d, meas.C, meas.D
    a_z = np.block([[a_d, bw_d], [np.zeros((d, nx)), np.eye(d)]])
    return a_z, np.vstack([b_d, np.zeros((d, nu))]), np.hstack([meas.C, meas.E]), meas.D


def _coordinate_names(lin: Linearization, nz: int) -> list[str]:
    """Name every coordinate of ``z`` for the messages."""
    d, n = lin.dim, lin.n_elastic
    names = ([f"pose error {i}" for i in range(d)] + [f"mode {i}" for i in range(n)]
             + [f"twist {i}" for i in range(d)] + [f"mode {i} rate" for i in range(n)])
    return names + [f"disturbance wrench {i}" for i in range(nz - len(names))]


def _equilibrated(m: Array) -> Array:
    """Return ``m`` with its columns, then its rows, scaled to unit norm (same rank).

    Scaling the rows or the columns of ``[A - lam I; C]`` by invertible diagonal
    matrices keeps its rank; it keeps a weakly coupled state (a disturbance wrench
    entering through ``h M^-1``) from looking dependent beside the stiff modes'
    ``omega^2`` entries.
    """
    col = np.linalg.norm(m, axis=0)
    m = m / np.where(col > 0, col, 1.0)
    row = np.linalg.norm(m, axis=1)
    return np.asarray(m / np.where(row > 0, row, 1.0)[:, None])


def check_observable(a: Array, c: Array, period: float, names: list[str]) -> None:
    """Refuse a sampled pair ``(a, c)`` with a mode the output does not see.

    Parameters
    ----------
    a, c
        The sampled model (nz, nz) and its noise-scaled output map (ny, nz).
    period
        The sampling period [s].
    names
        Per coordinate of the state, its name.

    Raises
    ------
    ModelError
        Naming the unobservable mode: its frequency [Hz] and the coordinates its
        eigenvector is mostly made of.
    """
    lam, vecs = np.linalg.eig(a)
    delta = (a - np.eye(a.shape[0])) / period
    for k, mu in enumerate(lam):
        sv = sla.svdvals(_equilibrated(np.vstack([delta - (mu - 1.0) / period
                                                  * np.eye(a.shape[0]), c])))
        if sv[-1] <= OBSERVABILITY_TOLERANCE * sv[0]:
            v = np.abs(vecs[:, k])
            main = [names[i] for i in np.argsort(v)[::-1][:2] if v[i] > 0.1 * v.max()]
            freq = abs(np.angle(mu)) / (2 * np.pi * period)
            raise ModelError(
                f"the sensors cannot observe the mode at {freq:.4g} Hz (mostly "
                f"{' and '.join(main)}): the controller acts on it; add a sensor that sees "
                "it (plant.sensors: the encoders of the other arm, a wrist force/torque "
                "sensor) or drop it from the controller (controller.modes.count)")


def design_observer(lin: Linearization, b_wrench: Array, meas: LinearMeasurement,
                    noise_std: Array, settings: ObserverSettings, period: float
                    ) -> KalmanDesign:
    """Design the steady-state Kalman filter of the module docstring.

    Parameters
    ----------
    lin
        The controller's model linearised at the design point (open loop: ``u`` is
        the whole applied torque's deviation).
    b_wrench
        ``d xdot / d w`` (2(d+N), d): how a wrench on the object at R_p's origin,
        world axes, accelerates the state (``[0; M_sys^-1 [I; 0]]``).
    meas
        The readings' linear map at the same point.
    noise_std
        Standard deviation of every reading (ny,).
    settings
        The process noise.
    period
        The control period [s].

    Raises
    ------
    ModelError
        If a mode is unobservable (:func:`check_observable`) or the Riccati equation
        has no usable solution.
    """
    s = settings
    a_z, b_z, c_z, d_z = _augmented(lin, b_wrench, meas, period, s.disturbance)
    nx, nz = lin.A.shape[0], a_z.shape[0]
    names = _coordinate_names(lin, nz)
    r_inv_sqrt = 1.0 / np.asarray(noise_std, dtype=float)
    check_observable(a_z, c_z * r_inv_sqrt[:, None], period, names)
    m = nx // 2
    g_acc = np.zeros((nz, m))
    g_acc[m:nx] = np.eye(m) * period
    q = (s.torque_noise ** 2) * b_z @ b_z.T + (s.acceleration_noise ** 2) * g_acc @ g_acc.T
    if s.disturbance:
        q[nx:, nx:] += (s.disturbance_rate ** 2) * period * np.eye(nz - nx)
    q = 0.5 * (q + q.T)
    r = np.diag(np.asarray(noise_std, dtype=float) ** 2)
    labels = [f"raise controller.observer.acceleration_noise or torque_noise (the model's "
              f"trust in {nm})" for nm in names]
    sampled = np.asarray(np.linalg.eigvals(lin.A), dtype=complex)
    try:
        k_dual, _ = solve_lqr(a_z.T, c_z.T, q, r, labels, period, sampled)
    except ModelError as exc:   # the dual of an LQR: its words are the filter's here
        raise ModelError(
            "the sensors observe the state too weakly for a Kalman filter (its Riccati "
            f"equation, solved as the dual LQR: {exc}); add a sensor that sees the named "
            "coordinates (plant.sensors: the other arm's encoders, a wrist force/torque "
            "sensor), lower the model-error floors (controller.observer.force_model_std, "
            "moment_model_std, strain_model_std) or drop modes from the controller "
            "(controller.modes.count)") from None
    gain = np.asarray(np.linalg.solve(a_z, k_dual.T), dtype=float)
    poles = np.asarray(np.linalg.eigvals((np.eye(nz) - gain @ c_z) @ a_z), dtype=complex)
    if np.abs(poles).max() >= 1.0:
        raise ModelError("the observer's estimation error is not stable on its own model; "
                         "raise controller.observer.torque_noise")
    p0 = s.initial_covariance(lin.dim, lin.n_elastic, nz)
    start, cov = kalman_start.start_gains(a_z, c_z, q, r, gain, p0, GAIN_CONVERGENCE)
    return KalmanDesign(a_z, b_z, c_z, d_z, meas.y0.copy(), gain, q, r, p0, poles, nx, period,
                        start, cov)


class StateObserver:
    """The running filter: its estimate at the readings' time, predicted to the present.

    Parameters
    ----------
    design
        The filter.
    initial
        The initial estimate of ``z`` (nz,); default zero (the design point at rest,
        no disturbance).
    compiled
        Run the steady-gain ticks (once the start's gains have converged, readings one
        or more ticks after the last) in one call to the compiled core
        (:class:`~coopctl.model.compiled_tick.CoreObserver`; the same products, summed
        in another order); False: numpy, as every tick before.
    """

    def __init__(self, design: KalmanDesign, initial: Array | None = None,
                 compiled: bool = False) -> None:
        self.design = design
        self._core: CoreObserver | None = None
        self._compiled = compiled
        nz = design.A.shape[0]
        self.z = np.zeros(nz) if initial is None else np.array(initial, dtype=float)
        #: The tick index of :attr:`z` (None before the first correction).
        self.k: int | None = None
        #: The torque deviations (a,) [N m] applied from each tick on (by tick index).
        self.inputs: dict[int, Array] = {}
        self._zero = np.zeros(design.B.shape[1])
        self._P: Array | None = design.P0.copy()
        #: The next of the design's kept start gains (``design.start``), or None once
        #: off them (the recursion on ``_P`` then runs here).
        self._next: int | None = 0

    @property
    def P(self) -> Array | None:  # noqa: N802 (the covariance's usual name)
        """The time-varying start's covariance; None once the gain has converged.

        ``P0`` before the first correction, then each correction's posterior.  Set it
        to carry a start on (or None for the steady gain): the recursion goes on from
        it.
        """
        i = self._next
        if i is None:
            return self._P
        # On the design's kept start: P0, or the last kept correction's posterior
        # (copies: the design's arrays are shared by its observers).
        cov = self.design.P0 if i == 0 else self.design.start_cov[i - 1]
        return None if cov is None else cov.copy()

    @P.setter
    def P(self, value: Array | None) -> None:  # noqa: N802
        self._P, self._next = value, None

    def _tick(self, t: float) -> int:
        return round(t / self.design.period)

    def _propagate(self, z: Array, k_from: int, k_to: int) -> Array:
        """Return ``z`` carried from tick ``k_from`` to ``k_to`` by the model and the inputs."""
        a, b, inputs, zero = self.design.A, self.design.B, self.inputs, self._zero
        for k in range(k_from, k_to):
            z = a @ z + b @ inputs.get(k, zero)
        return z

    def estimate(self, t: float, y: Array, t_sample: float) -> Array:
        """Return the estimate of ``z`` at time ``t`` from readings taken at ``t_sample``.

        A reading newer than the last one corrects the filter at its sample time;
        the estimate is then predicted to ``t`` with the inputs recorded by
        :meth:`record_input`.

        Parameters
        ----------
        t
            The present [s] (a tick of the control period).
        y
            The readings (ny,) in :meth:`~coopctl.control.measurement_model.
            MeasurementSpec.vector`'s order: encoder positions [rad], then each wrist's
            wrench in its sensor's frame [N, N m], then the strain gauges' [m/m].
        t_sample
            When they were sampled [s] (a tick, ``t`` less the sensors' delay).

        Returns
        -------
        numpy.ndarray
            ``z = [dx; w]`` (nz,): the state deviation from the design point
            (:mod:`coopctl.control.linearization`'s coordinates) and the disturbance
            wrench on the object [N, N m] (R_p's origin, world axes).
        """
        dsg = self.design
        k_s, k_now = self._tick(t_sample), self._tick(t)
        if self._compiled and self.k is not None and k_s > self.k and k_now >= k_s \
                and self._next is None and self._P is None:
            fast = self._core_step(y, k_s, k_now)
            if fast is not None:
                return fast
        if self.k is None or k_s > self.k:
            z = self.z if self.k is None else self._propagate(self.z, self.k, k_s)
            # A wrench read at tick k_s acts under the torque held over the period
            # that ended there, tick k_s - 1's.
            u = self.inputs.get(k_s - 1, self._zero)
            innovation = y - dsg.y0 - dsg.C @ z - dsg.D @ u
            self.z = z + self._gain(k_s) @ innovation
            self.k = k_s
            self._forget_before(k_s)
        return self._propagate(self.z, self.k, k_now)

    def _forget_before(self, k_s: int) -> None:
        """Drop the inputs recorded before tick ``k_s`` (no correction needs them now)."""
        inputs = self.inputs   # recorded in tick order: the old ones come first
        while inputs and next(iter(inputs)) < k_s:
            del inputs[next(iter(inputs))]

    def _core_step(self, y: Array, k_s: int, k_now: int) -> Array | None:
        """Return :meth:`estimate`'s prediction by the core's steady-gain step, or None.

        The same steps as :meth:`estimate` with the steady gain ``M`` (what
        :meth:`_gain` gives once the recursion has converged); None where the core is
        not built or ``y`` is not (ny,).
        """
        dsg = self.design
        if self._core is None:
            self._core = core_observer(dsg.A, dsg.B, dsg.C, dsg.D, dsg.M, dsg.y0)
            if self._core is None:
                self._compiled = False
                return None
        y_in = np.asarray(y, dtype=float)
        if y_in.shape != dsg.y0.shape:
            return None
        k, inputs, zero = self.k, self.inputs, self._zero
        assert k is not None
        us = np.concatenate([inputs.get(j, zero) for j in range(k, k_now)]) \
            if k_now > k else zero[:0]
        z_s, z_now = self._core.step(self.z, us, k_s - k, inputs.get(k_s - 1, zero), y_in)
        self.z, self.k = z_s, k_s
        self._forget_before(k_s)
        return z_now

    def _gain(self, k_s: int) -> Array:
        """Return this correction's gain: the Kalman recursion's until it has converged."""
        dsg = self.design
        i = self._next
        if i is not None:
            # The design's kept start, while the readings come one tick apart.
            one_tick = self.k is None if i == 0 else (self.k is not None and k_s - self.k == 1)
            if i < len(dsg.start) and one_tick:
                if i + 1 < len(dsg.start):
                    self._next = i + 1
                else:   # its last gain: the recursion goes on from where it left off
                    end = dsg.start_cov[i]
                    self._P, self._next = (None if end is None else end.copy()), None
                return dsg.start[i]
            self.P = self.P   # leave it: the recursion from the covariance it reached
        p = self._P
        if p is None:
            return dsg.M
        if self.k is not None:   # the prediction of P over the ticks since the last
            for _ in range(k_s - self.k):
                p = kalman_start.predict(dsg.A, dsg.Q, p)
        gain, self._P = kalman_start.correction(dsg.C, dsg.R, dsg.M, p, GAIN_CONVERGENCE)
        return gain

    def record_input(self, t: float, u: Array) -> None:
        """Record the torque deviation ``u`` (a,) [N m] applied from time ``t`` [s] on."""
        self.inputs[self._tick(t)] = np.array(u, dtype=float)
