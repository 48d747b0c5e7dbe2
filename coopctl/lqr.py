"""Linearisation of the closed chain and an LQR on its rigid and elastic coordinates.

:func:`linearize` gives ``xdot = A dx + B dtau`` about a state ``x0`` held by
torques ``tau0``, with ``x = [xi (d), q_e (N), V (d), qd_e (N)]``: ``xi`` the
pose error on SE(2)/SE(3) in world-aligned axes (``p = p0 + xi_v``,
``R = exp(xi_w) R0``), then the elastic coordinates and the generalised
velocity.  ``d nudot / d tau = M_sys^-1 W_s`` is exact; the other columns are
central differences of :meth:`CooperativeSystem.direct_dynamics` (the arms
re-solved by inverse kinematics at every perturbed pose).  The rigid-elastic
coupling is in it, so the design also holds in the flexible case (a < d + N).

:func:`design_lqr` calls python-control's ``lqr`` on it, after checking by the
Popov-Belevitch-Hautus test that every mode the cost weights can be moved by
the torques (a controllability matrix would overflow at these frequencies).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import pinocchio as pin
import scipy.linalg as sla

from ._spatial import Array
from .errors import ConfigError, ModelError
from .system import CooperativeSystem, SystemState


@dataclass(frozen=True)
class Linearization:
    """``xdot = A (x - x0) + B (tau - tau0)`` about a state.

    Attributes
    ----------
    A
        Shape (2(d+N), 2(d+N)).
    B
        Shape (2(d+N), a).
    state
        The linearisation point.
    tau
        The torques held there (a,).
    dim, n_elastic
        d and N.
    """

    A: Array
    B: Array
    state: SystemState
    tau: Array
    dim: int
    n_elastic: int


def _perturbed(system: CooperativeSystem, state: SystemState, dx: Array) -> SystemState:
    d, n = system.dim, system.n_elastic
    xi, dq, dv = dx[:d], dx[d:d + n], dx[d + n:]
    xi6 = system._P.T @ xi
    rot = pin.exp3(xi6[3:]) @ state.rotation
    pos = state.position + xi6[:3]
    pose: Array | pin.SE3
    if d == 3:
        pose = np.array([pos[0], pos[1], np.arctan2(rot[1, 0], rot[0, 0])])
    else:
        pose = pin.SE3(rot, pos)
    nu = state.nu + dv
    return system.state_at(pose, nu[:d], state.q_e + dq if n else None,
                           nu[d:] if n else None, warm_start=state.arm_q)


def linearize(system: CooperativeSystem, state: SystemState, tau: Array,
              step: float = 1e-6) -> Linearization:
    """Linearise the closed chain about ``state`` held by ``tau`` (see module docstring).
    A linear inner loop ``tau0 - K dx`` closes as ``A - B K``.

    Parameters
    ----------
    step
        Central-difference step on every state coordinate [m, rad, -, m/s, ...].
    """
    d, n = system.dim, system.n_elastic
    m = d + n
    nx = 2 * m

    def accel(dx: Array) -> Array:
        st = _perturbed(system, state, dx)
        res = system.direct_dynamics(st, tau)
        return np.concatenate([res.object_acceleration, res.elastic_acceleration])

    a_mat = np.zeros((nx, nx))
    a_mat[:m, m:] = np.eye(m)
    for j in range(nx):
        e = np.zeros(nx)
        e[j] = step
        a_mat[m:, j] = (accel(e) - accel(-e)) / (2 * step)
    tm = system.terms(state)
    b_mat = np.zeros((nx, system.n_actuated))
    b_mat[m:] = sla.cho_solve(sla.cho_factor(tm.M_sys), tm.W_s)
    return Linearization(a_mat, b_mat, state, np.asarray(tau, dtype=float), d, n)


@dataclass(frozen=True)
class LQRDesign:
    """An LQR gain ``dtau = -K dx`` and its closed loop.

    Attributes
    ----------
    K
        Gain, shape (a, 2(d+N)).
    closed_loop_poles
        Eigenvalues of ``A - B K`` [1/s].
    """

    K: Array
    closed_loop_poles: Array


@dataclass(frozen=True)
class DiscreteLQR:
    """A discrete LQR at the control period, optionally on the torque increments.

    Each tick ``u_k = (I - K_u) u_{k-1} - K_x dx_k`` with ``dx`` the state deviation
    (:class:`Linearization` coordinates, then the pose error's integral when the
    design has one) and ``u`` the torque added on top of the inner loop [N m].  With
    ``rate_weight = 0`` it is the plain ``u_k = -K_x dx_k`` (``K_u = I``).

    Attributes
    ----------
    K_x
        Shape (a, 2(d+N)), or (a, 2(d+N) + d) with the integral.
    K_u
        Shape (a, a).
    period
        Control period [s].
    closed_loop_poles
        Discrete closed-loop eigenvalues of the design model (modulus < 1).
    """

    K_x: Array
    K_u: Array
    period: float
    closed_loop_poles: Array

    def update(self, dx: Array, u_prev: Array) -> Array:
        """The torque correction (a,) [N m] for this tick."""
        return np.asarray(u_prev - self.K_u @ u_prev - self.K_x @ dx, dtype=float)

    def modal_damping(self) -> tuple[Array, Array]:
        """Frequencies [Hz] and damping ratios of the oscillatory closed-loop poles."""
        s = np.log(self.closed_loop_poles.astype(complex)) / self.period
        s = s[s.imag > 1e-9]
        order = np.argsort(s.imag)
        s = s[order]
        return s.imag / (2 * np.pi), -s.real / np.abs(s)


def _cost(lin: Linearization, pose_weight: float, velocity_weight: float,
          elastic_weight: float, torque_weight: float, modes: list[int] | None,
          stiffness: Array | None) -> tuple[Array, list[int]]:
    for name, v in (("pose_weight", pose_weight), ("velocity_weight", velocity_weight),
                    ("elastic_weight", elastic_weight)):
        if not np.isfinite(v) or v < 0:
            raise ConfigError(f"controller.lqr.{name}", f"must be >= 0, got {v}")
    if not np.isfinite(torque_weight) or torque_weight <= 0:
        raise ConfigError("controller.lqr.torque_weight", f"must be > 0, got {torque_weight}")
    d, n = lin.dim, lin.n_elastic
    idx = list(range(n)) if modes is None else list(modes)
    if any(not 0 <= i < n for i in idx):
        raise ConfigError("controller.lqr.modes",
                          f"mode indices must lie in [0, {n - 1}], got {idx}")
    m = d + n
    q_mat = np.zeros((2 * m, 2 * m))
    q_mat[:d, :d] = pose_weight * np.eye(d)
    q_mat[m:m + d, m:m + d] = velocity_weight * np.eye(d)
    if stiffness is None:
        stiff = np.diag(lin.A[m + d:, d:d + n]) if n else np.zeros(0)
        for i in idx:
            q_mat[d + i, d + i] = elastic_weight * max(-float(stiff[i]), 0.0)
            q_mat[m + d + i, m + d + i] = elastic_weight
    elif idx:
        k = 0.5 * (stiffness + stiffness.T)
        sel = np.ix_([d + i for i in idx], [d + i for i in idx])
        q_mat[sel] = elastic_weight * k[np.ix_(idx, idx)]
        q_mat[m + d + np.array(idx), m + d + np.array(idx)] = elastic_weight
    return q_mat, idx


def zero_order_hold(a: Array, b: Array, period: float) -> tuple[Array, Array]:
    """Zero-order-hold discretisation of ``xdot = a x + b u`` over ``period`` [s]."""
    nx, nu = b.shape
    big = sla.expm(np.block([[a, b], [np.zeros((nu, nx + nu))]]) * period)
    return big[:nx, :nx], big[:nx, nx:]


def design_discrete_lqr(lin: Linearization, period: float, pose_weight: float,
                        velocity_weight: float, elastic_weight: float, torque_weight: float,
                        rate_weight: float = 0.0, modes: list[int] | None = None,
                        stiffness: Array | None = None,
                        integral_weight: float = 0.0) -> DiscreteLQR:
    """python-control ``dlqr`` on the zero-order-hold discretisation of ``lin``.

    Cost per tick ``dx^T Q dx + u^T R u + du^T R_r du + w_i z^T z``: ``Q`` weighs the
    pose error [1/m^2], the twist [s^2/m^2] and the elastic energy of the weighted
    modes (``q^T K_ee q + qd^T qd``, mass-normalised modes, ``stiffness`` K_ee (N, N)
    or the diagonal of ``A`` when not given); ``R = torque_weight I``.  With
    ``rate_weight > 0`` the design state is augmented with the last torque and the
    input is its increment ``du`` (``R_r = rate_weight I``): the feedback then rolls
    off at high frequency, which keeps modes the design model lacks (spillover)
    from being driven.  With ``integral_weight > 0`` [1/(m^2 s^2)] the state is also
    augmented with the pose error's integral ``z`` (removes the steady offset a
    model error leaves); ``dx`` passed to :meth:`DiscreteLQR.update` then ends with
    ``z`` (d values).

    Raises
    ------
    ConfigError
        For a negative weight, a mode index out of range or a period <= 0.
    ModelError
        If a weighted mode is uncontrollable (names its frequency).
    """
    if not np.isfinite(period) or period <= 0:
        raise ConfigError("controller.rate", f"the control period must be > 0, got {period}")
    for name, v in (("rate_weight", rate_weight), ("integral_weight", integral_weight)):
        if not np.isfinite(v) or v < 0:
            raise ConfigError(f"controller.lqr.{name}", f"must be >= 0, got {v}")
    q_mat = _controllable_cost(lin, pose_weight, velocity_weight, elastic_weight,
                               torque_weight, modes, stiffness)
    nx, nu = lin.B.shape
    d = lin.dim
    a_d, b_d = zero_order_hold(lin.A, lin.B, period)
    if integral_weight > 0:
        sel = np.zeros((d, nx))
        sel[:, :d] = np.eye(d)
        a_d = np.block([[a_d, np.zeros((nx, d))], [period * sel, np.eye(d)]])
        b_d = np.vstack([b_d, np.zeros((d, nu))])
        q_mat = sla.block_diag(q_mat, integral_weight * np.eye(d))
        nx += d
    r_mat = torque_weight * np.eye(nu)
    if rate_weight == 0:
        k, poles = _dlqr(a_d, b_d, q_mat, r_mat)
        return DiscreteLQR(k, np.eye(nu), period, poles)
    a_a = np.block([[a_d, b_d], [np.zeros((nu, nx)), np.eye(nu)]])
    b_a = np.vstack([b_d, np.eye(nu)])
    k, poles = _dlqr(a_a, b_a, sla.block_diag(q_mat, r_mat), rate_weight * np.eye(nu))
    return DiscreteLQR(k[:, :nx], k[:, nx:], period, poles)


def _dlqr(a: Array, b: Array, q: Array, r: Array) -> tuple[Array, Array]:
    """python-control ``dlqr``: gain and closed-loop poles; a Riccati equation that
    cannot be solved is a ModelError naming the weights."""
    try:
        k, _, poles = control.dlqr(a, b, q, r)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ModelError(
            f"the elastic LQR cannot be designed: the discrete Riccati equation failed "
            f"({exc}); the weights span too many orders of magnitude (state weights up "
            f"to {np.abs(q).max():.3g}, input weights down to {np.abs(np.diag(r)).min():.3g}"
            "): lower lqr.pose_weight or lqr.elastic_weight, or raise lqr.torque_weight "
            "or lqr.rate_weight") from None
    return np.asarray(k, float), np.asarray(poles)


def _controllable_cost(lin: Linearization, pose_weight: float, velocity_weight: float,
                       elastic_weight: float, torque_weight: float, modes: list[int] | None,
                       stiffness: Array | None) -> Array:
    """The state weight of :func:`_cost`, after checking that every mode it weighs can be
    moved by the torques (:func:`uncontrollable_modes`); raises ModelError otherwise."""
    q_mat, _ = _cost(lin, pose_weight, velocity_weight, elastic_weight, torque_weight, modes,
                     stiffness)
    bad = uncontrollable_modes(lin, np.diag(q_mat))
    if bad:
        raise ModelError(
            f"LQR cannot be designed: the weighted modes at {bad} Hz are uncontrollable "
            "from the actuated joints; drop them from lqr.modes")
    return q_mat


def uncontrollable_modes(lin: Linearization, weights: Array, tolerance: float = 1e-9
                         ) -> list[float]:
    """Frequencies [Hz] of the modes the cost weights that the torques cannot move.

    PBH test: eigenvalue ``lam`` with left eigenvector ``w`` is uncontrollable when
    ``|w^H B| <= tolerance |w| |B|``; only modes the state weights see count.
    """
    lam, left = sla.eig(lin.A, left=True, right=False)
    scale = np.linalg.norm(lin.B)
    bad = []
    for k in range(lam.size):
        w = left[:, k]
        seen = float(np.linalg.norm(np.sqrt(weights) * w)) > 1e-12 * np.linalg.norm(w)
        if seen and np.linalg.norm(w.conj() @ lin.B) <= tolerance * np.linalg.norm(w) * scale:
            bad.append(abs(lam[k].imag) / (2 * np.pi))
    return sorted({float(round(f, 9)) for f in bad})


def design_lqr(lin: Linearization, pose_weight: float, velocity_weight: float,
               elastic_weight: float, torque_weight: float,
               modes: list[int] | None = None) -> LQRDesign:
    """LQR on the pose, the controlled elastic modes and their rates.

    Parameters
    ----------
    pose_weight, velocity_weight
        Weights on the pose error [1/m^2] and on the twist [s^2/m^2].
    elastic_weight
        Weight on the elastic energy of the controlled modes: ``q^T K_ee q`` and
        ``qd^T qd`` (mass-normalised modes).
    torque_weight
        R = torque_weight I [1/(N m)^2].
    modes
        Indices (from 0) of the elastic coordinates to weigh; default all.

    Raises
    ------
    ConfigError
        For a negative weight or a mode index out of range.
    ModelError
        If a weighted mode is uncontrollable (names its frequency).
    """
    q_mat = _controllable_cost(lin, pose_weight, velocity_weight, elastic_weight,
                               torque_weight, modes, None)
    k_gain, _, poles = control.lqr(lin.A, lin.B, q_mat, torque_weight * np.eye(lin.B.shape[1]))
    return LQRDesign(np.asarray(k_gain, dtype=float), np.asarray(poles))
