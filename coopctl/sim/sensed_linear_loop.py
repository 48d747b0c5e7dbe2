r"""The flexible class's closed loop on a cell's sensors, linearised.

Plant, sensors and :meth:`FlexibleController.sense
<coopctl.control.flexible_controller.FlexibleController.sense>` as one discrete
linear system about a hold, ``x_{k+1} = A x_k + c``, ``tau_k = F x_k + f``, one tick
a step (:func:`coopctl.config.loop_builder.linearize_sensed_loop` builds it):

- the plant, its own (mismatched) model with all its modes, about its static
  equilibrium at the hold, sampled at the control period (:class:`SensedPlant`);
- its readings on its own model (:func:`~coopctl.control.measurement_model.linear_measurement`):
  the enabled joints' encoders and the wrist force/torque sensors in their frames
  (which depend on the torque held over the tick that ended at the sample too), and
  any strain gauges (``S_p q_e`` on the plant's own FE and all its modes), sampled
  every tick, read ``D`` ticks later through a shift register of readings;
- the controller as ``sense`` runs once its observer's gain has converged
  (:class:`SensedLaw`): the joint-rate low-pass, the joint loop
  ``tau_ff + Kp (q_ref - q_enc) + Kd (qd_ref - qd_filt)``, the observer on its
  steady gain (estimate at the sample time, predicted to now with the torques
  since), the LQR on the torque increments with the integral of the estimate's pose
  deviation, the cancellation of the estimated disturbance wrench;
- the controller's model error (its equilibrium, readings and holding torque are
  not the plant's) as the constant terms ``c``, ``f``.

The state (:class:`SensedLayout`): ``[dx, y_{k-1..k-D}, q_{s-1}, v, z_s,
u_{k-1..k-D-1}, zeta, u_lqr]``: the plant's deviation; the readings not yet read
(less the plant's at its equilibrium) and the actuated encoders of the last sample
read; the filtered rates; the observer's estimate at that sample and the torques
since (less the controller's holding torque); the pose integral; the LQR's increment.

Not modelled: the limits QP (the loop holds while no limit is active), the
sensors' noise (zero mean) and quantisation, torque noise, pushes, and the
observer's time-varying start (its Kalman recursion from ``P0``; for ``D > 0`` the
first ``D`` ticks, when the sensors repeat the sample at t = 0).  From
:attr:`SensedLinearLoop.x0`, a zero estimate on the steady gain, the start is
harsher than a run's: on paper_flexible's 5 mm excitation it asks 3.9 kN m of the
wrist, where a run (its estimate corrected in a few ticks) peaks at its 100 N m limit
(:meth:`SensedLinearLoop.starting_with` starts from another estimate).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from coopctl.control.flexible_controller import FlexibleController
from coopctl.control.linearization import Linearization, zero_order_hold
from coopctl.control.lqr import DiscreteLQR
from coopctl.control.measurement_model import MeasurementSpec, linear_measurement
from coopctl.control.observer import KalmanDesign
from coopctl.control.trajectory import ReferencePoint, pose_error
from coopctl.errors import ConfigError, ModelError
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState
from coopctl.model.system import CooperativeSystem
from coopctl.sim.linear_loop import LinearResponse, loop_response

#: Slack [ticks] on a delay that is a whole number of periods.
DELAY_SLACK = 1e-9


def delay_ticks(delay: float, period: float) -> int:
    """Return the age [ticks] of a reading ``delay`` [s] late, the sensors sampled every tick.

    The sensors read the latest sample at least ``delay`` old
    (:class:`~coopctl.sim.sensors.SensorBank`): ``ceil(delay / period)``, to within
    :data:`DELAY_SLACK` (``round`` for a whole number of periods).
    """
    return max(0, math.ceil(delay / period - DELAY_SLACK))


def sampled_plant(lin: Linearization, period: float, plant_step: str) -> tuple[Array, Array]:
    """Return the one-tick map ``(A_p, B_p)`` of ``lin`` at ``period`` [s].

    ``"exact"``: zero-order hold; ``"midpoint"``: an implicit-midpoint step, the
    plant's scheme (as :func:`coopctl.config.loop_builder.linearize_loop`).
    """
    if plant_step == "exact":
        return zero_order_hold(lin.A, lin.B, period)
    if plant_step != "midpoint":
        raise ConfigError("plant_step", f"must be 'exact' or 'midpoint', got '{plant_step}'")
    half = np.eye(lin.A.shape[0]) - 0.5 * period * lin.A
    a_p = np.linalg.solve(half, np.eye(half.shape[0]) + 0.5 * period * lin.A)
    return np.asarray(a_p, dtype=float), np.asarray(np.linalg.solve(half, period * lin.B),
                                                    dtype=float)


@dataclass(frozen=True)
class SensedPlant:
    """The plant and its readings about the hold, one tick of the control period.

    Attributes
    ----------
    A_p, B_p
        ``dx' = A_p dx + B_p (tau - tau_p)``, (2 (d + N_p),) * 2 and (2 (d + N_p), a);
        ``dx`` in :class:`~coopctl.control.linearization.Linearization` coordinates
        about the plant's static equilibrium at the hold.
    tau_p
        The plant's holding torque there (a,) [N m].
    C_y, D_y, y_p
        A tick's readings ``y = y_p + C_y dx + D_y (tau_prev - tau_p)`` (ny,),
        ``tau_prev`` the torque held over the tick that ended at the sample; in
        :meth:`~coopctl.control.measurement_model.MeasurementSpec.vector`'s order
        (encoders [rad], then each wrist's wrench in its sensor's frame [N, N m], then
        the strain gauges [m/m]).
    delay, period
        The readings' age when the controller gets them [ticks]; the tick [s].
    x0, tau_start
        The plant's initial state as a deviation (2 (d + N_p),); the torque the sample
        at t = 0 holds (a,) [N m] (zeros: none before the run).
    stiffness, q_static, pose
        The plant's modal stiffness K_ee (N_p, N_p) [1/s^2] and static deflection at
        the hold (N_p,); the hold (task coordinates (3,) or 4x4, world frame).
    """

    A_p: Array
    B_p: Array
    tau_p: Array
    C_y: Array
    D_y: Array
    y_p: Array
    delay: int
    x0: Array
    tau_start: Array
    stiffness: Array
    q_static: Array
    pose: Array
    period: float

    def deviation(self, state: SystemState) -> Array:
        """Return a plant state as ``dx``: pose - hold [m, rad], ``q_e - q_static``, twist, qd_e."""
        return np.concatenate([-pose_error(self.pose, state.pose), state.q_e - self.q_static,
                               state.twist, state.qd_e])


def sensed_plant(system: CooperativeSystem, spec: MeasurementSpec, lin: Linearization,
                 period: float, delay: int, initial: SystemState, plant_step: str = "exact"
                 ) -> SensedPlant:
    """Return the plant ``system`` about ``lin`` (its equilibrium at the hold), with readings.

    ``spec``: the channels (the controller's; same arms, grasps and gauge nodes, the
    gauges read on this system's own modes); ``delay`` [ticks];
    ``initial``: the plant's initial state; ``plant_step``: :func:`sampled_plant`'s.
    """
    spec.check(system)
    a_p, b_p = sampled_plant(lin, period, plant_step)
    meas = linear_measurement(system, spec, lin)
    stiffness = np.asarray(system.obj.stiffness)  # type: ignore[attr-defined]
    plant = SensedPlant(a_p, b_p, np.array(lin.tau, dtype=float), meas.C, meas.D,
                        meas.y0.copy(), int(delay), np.zeros(a_p.shape[0]),
                        np.zeros(system.n_actuated), stiffness, lin.state.q_e.copy(),
                        np.array(lin.state.pose, dtype=float), float(period))
    return replace(plant, x0=plant.deviation(initial))


@dataclass(frozen=True)
class SensedLaw:
    """:meth:`FlexibleController.sense` at a hold, its observer on the steady-state gain.

    Attributes
    ----------
    kp, kd, rate_gain
        The joint loop's gains (a,) [N m/rad, N m s/rad]; the joint-rate low-pass's
        ``alpha = 1 - exp(-2 pi f_c h)``.
    encoder_rows
        The rows of the readings with the actuated joints' encoders (a,).
    q_ref, qd_ref, tau_ff
        At the reference state: the actuated joints (a,) [rad], their rates [rad/s],
        the feedforward [N m] (at a hold, the controller's holding torque).
    tau_eq
        The controller's torque at its design point (a,) [N m]: the observer's inputs
        are ``tau - tau_eq``.
    kalman, wrench_torque, lqr
        The observer; the torque (a, nw) cancelling its disturbance estimate (nw = d,
        or 0 without one); the LQR on the torque increments (None: none).
    """

    kp: Array
    kd: Array
    rate_gain: float
    encoder_rows: tuple[int, ...]
    q_ref: Array
    qd_ref: Array
    tau_ff: Array
    tau_eq: Array
    kalman: KalmanDesign
    wrench_torque: Array
    lqr: DiscreteLQR | None


def encoder_rows(system: CooperativeSystem, spec: MeasurementSpec) -> tuple[int, ...]:
    """Return the rows of ``spec``'s readings with the actuated joints' encoders (a,).

    Raises ConfigError (``plant.sensors.encoders.off``) if one is off.
    """
    rows, start = [], 0
    for arm, mask in zip(system.arms, spec.encoder_mask, strict=True):
        on = [int(i) for i in np.flatnonzero(mask)]
        for j in arm.actuated_indices:
            if not mask[j]:
                raise ConfigError("plant.sensors.encoders.off",
                                  f"arm '{arm.name}' has an actuated joint without its "
                                  "encoder: the joint loop needs every actuated joint's")
            rows.append(start + on.index(int(j)))
        start += len(on)
    return tuple(rows)


def sensed_law(controller: FlexibleController, reference: ReferencePoint) -> SensedLaw:
    """Return the law ``controller.sense`` runs at the hold ``reference``.

    Raises ModelError if it was designed at another pose, ConfigError if it has no
    cell's sensors or an actuated joint's encoder is off.
    """
    spec, point = controller.sensing, controller.design_point
    if spec is None or point.sensed is None:
        raise ConfigError("plant.sensors.set", "the controller was built without a cell's "
                          "sensors; set plant.sensors.set: cell")
    if np.abs(pose_error(reference.pose, point.pose)).max() > 0 or np.any(reference.twist):
        raise ModelError("the controller was designed at another pose than the hold")
    ref = controller.reference_state(reference, point.equilibrium.arm_q)
    tau_ff = controller.system.inverse_dynamics(ref, reference.acceleration)
    kalman = point.sensed.kalman
    nw = kalman.A.shape[0] - kalman.n_state
    alpha = 1.0 - np.exp(-2.0 * np.pi * spec.rate_cutoff * controller.period)
    return SensedLaw(controller.kp.copy(), controller.kd.copy(), float(alpha),
                     encoder_rows(controller.system, spec), controller.actuated(ref.arm_q),
                     controller.actuated(ref.arm_qd), np.asarray(tau_ff, dtype=float),
                     np.array(point.equilibrium_torque, dtype=float), kalman,
                     np.array(point.sensed.wrench_torque[:, :nw], dtype=float), point.lqr)


@dataclass(frozen=True)
class SensedLayout:
    """Where each part of the state lies (module docstring): readings (D ny,), inputs ((D+1) a,).

    ``readings`` holds the readings of ticks k-1, ..., k-D, ``inputs`` the torques of
    ticks k-1, ..., k-D-1 (:meth:`slot`); ``integral`` is empty without a pose
    integral, ``lqr`` without an LQR.
    """

    plant: slice
    readings: slice
    encoders: slice
    rates: slice
    estimate: slice
    inputs: slice
    integral: slice
    lqr: slice

    @classmethod
    def of(cls, sizes: tuple[int, ...]) -> SensedLayout:
        """Return the layout of parts of ``sizes``, in the attributes' order."""
        ends = np.cumsum((0, *sizes))
        return cls(*(slice(int(ends[i]), int(ends[i + 1])) for i in range(len(sizes))))

    @property
    def size(self) -> int:
        """The state's size n."""
        return self.lqr.stop

    @staticmethod
    def slot(part: slice, i: int, width: int) -> slice:
        """Return the ``i``-th (from 0) block of ``width`` entries of ``part``."""
        return slice(part.start + i * width, part.start + (i + 1) * width)


@dataclass(frozen=True)
class SensedLinearLoop:
    """``x_{k+1} = A x_k + c``, ``tau_k = F x_k + f``: the sensed closed loop.

    Attributes
    ----------
    A, c
        Shapes (n, n) and (n,); the state of :attr:`layout`.
    F, f
        Shapes (a, n) and (a,): the tick's torque [N m].
    x0
        The initial state (n,): the plant's initial deviation; the readings before the
        run, of the plant at its initial state under :attr:`SensedPlant.tau_start`;
        the encoders' last sample the one at t = 0 (the first rate zero); the other
        controller states zero (estimate, rates, torques, integral, increment).
    layout, plant, law
        Where each part lies in ``x``; what the loop was closed from.
    """

    A: Array
    c: Array
    F: Array
    f: Array
    x0: Array
    layout: SensedLayout
    plant: SensedPlant
    law: SensedLaw

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``A`` (modulus < 1: stable)."""
        return np.asarray(np.linalg.eigvals(self.A), dtype=complex)

    @property
    def spectral_radius(self) -> float:
        """The largest modulus of :attr:`poles`."""
        return float(np.abs(self.poles).max())

    def starting_with(self, estimate: Array) -> SensedLinearLoop:
        """Return the loop with the observer's initial estimate ``estimate`` (nz,) in x0."""
        x0 = self.x0.copy()
        x0[self.layout.estimate] = estimate
        return replace(self, x0=x0)

    def response(self, ticks: int) -> LinearResponse:
        """Run ``ticks`` ticks from :attr:`x0` (as :meth:`LinearClosedLoop.response`)."""
        p = self.plant
        n = p.stiffness.shape[0]
        return loop_response(self.A, self.c, self.F, self.f, self.x0, ticks,
                             p.A_p.shape[0] // 2 - n, p.stiffness, p.period)


def _observer(law: SensedLaw, lay: SensedLayout, y_s: Array, var: Callable[[slice], Array],
              const: Callable[[Array], Array], delay: int) -> tuple[Array, Array]:
    """Return the observer's estimate at the sample time (corrected) and predicted now.

    ``z-_s = A z_{s-1} + B u_{s-1}``, ``z_s = z-_s + M (y_s - y0 - C z-_s - D u_{s-1})``
    (``s = k - D``), then ``z_k = A^D z_s + sum_j A^(D-1-j) B u_{s+j}``; every
    quantity a map (rows, n + 1) of ``[x; 1]``.
    """
    kal, a = law.kalman, law.kp.size
    u_past = [var(lay.slot(lay.inputs, i, a)) for i in range(delay + 1)]
    prior = kal.A @ var(lay.estimate) + kal.B @ u_past[delay]
    z_s = prior + kal.M @ (y_s - const(kal.y0) - kal.C @ prior - kal.D @ u_past[delay])
    z_now = z_s
    for i in range(delay - 1, -1, -1):   # u_{k-1-i}, from the sample's tick on
        z_now = kal.A @ z_now + kal.B @ u_past[i]
    return z_s, z_now


def close_sensed_loop(plant: SensedPlant, law: SensedLaw) -> SensedLinearLoop:
    """Close ``law`` around ``plant`` (module docstring).

    A tick in ``sense``'s order: the sample ``D`` ticks old (this tick's for
    ``D = 0``), the rates from its encoders, the observer, the joint loop, the LQR
    and the pose integral, the disturbance's cancellation; then the plant's step and
    the registers shifted.  Each quantity is its map (rows, n + 1) of ``[x; 1]``.
    """
    nxp, a = plant.B_p.shape
    ny, dl, h = plant.C_y.shape[0], plant.delay, plant.period
    kal, lq = law.kalman, law.lqr
    nxc, nz = kal.n_state, kal.A.shape[0]
    ni = 0 if lq is None else lq.K_x.shape[1] - nxc
    lay = SensedLayout.of((nxp, dl * ny, a, a, nz, (dl + 1) * a, ni, 0 if lq is None else a))
    n, rows = lay.size, list(law.encoder_rows)

    def var(part: slice) -> Array:   # the entries ``part`` of x
        return np.eye(n + 1)[part]

    def const(value: Array) -> Array:   # the constant ``value``
        return np.outer(value, np.eye(n + 1)[n])

    def reading(i: int) -> Array:   # the reading of tick k-1-i
        return var(lay.slot(lay.readings, i, ny))

    dx, u_last = var(lay.plant), var(lay.slot(lay.inputs, 0, a))
    y_now = plant.C_y @ dx + plant.D_y @ (u_last + const(law.tau_eq - plant.tau_p))
    y_s = y_now if dl == 0 else reading(dl - 1)
    q_s = y_s[rows]
    rates = (1.0 - law.rate_gain) * var(lay.rates) \
        + (law.rate_gain / h) * (q_s - var(lay.encoders))
    z_s, z_now = _observer(law, lay, y_s + const(plant.y_p), var, const, dl)
    tau = (const(law.tau_ff + law.kp * (law.q_ref - plant.y_p[rows]) + law.kd * law.qd_ref)
           - law.kp[:, None] * q_s - law.kd[:, None] * rates)
    dxc, tail = z_now[:nxc], []
    if lq is not None:
        zeta = var(lay.integral)
        u_lqr = (np.eye(a) - lq.K_u) @ var(lay.lqr) - lq.K_x @ np.vstack([dxc, zeta])
        tau = tau + u_lqr
        tail = [zeta + h * dxc[:ni], u_lqr]
    if nz > nxc:
        tau = tau + law.wrench_torque @ z_now[nxc:]
    step = np.vstack([plant.A_p @ dx + plant.B_p @ (tau - const(plant.tau_p))]
                     + ([y_now] if dl else []) + [reading(i) for i in range(dl - 1)]
                     + [q_s, rates, z_s, tau - const(law.tau_eq)]
                     + [var(lay.slot(lay.inputs, i, a)) for i in range(dl)] + tail)
    x0 = np.zeros(n)
    x0[lay.plant] = plant.x0
    y_start = plant.C_y @ plant.x0 + plant.D_y @ (plant.tau_start - plant.tau_p)
    x0[lay.readings] = np.tile(y_start, dl)
    x0[lay.encoders] = y_start[rows]
    return SensedLinearLoop(step[:, :-1], step[:, -1], tau[:, :-1], tau[:, -1], x0, lay, plant, law)
