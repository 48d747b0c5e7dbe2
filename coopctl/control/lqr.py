"""Linearisation of the closed chain and an LQR on its rigid and elastic coordinates.

:func:`linearize` gives ``xdot = A dx + B dtau`` about a state ``x0`` held by
torques ``tau0``, with ``x = [xi (d), q_e (N), V (d), qd_e (N)]``: ``xi`` the
pose error on SE(2)/SE(3) in world-aligned axes (``p = p0 + xi_v``,
``R = exp(xi_w) R0``), then the elastic coordinates and the generalised
velocity.  ``d nudot / d tau = M_sys^-1 W_s`` is exact; the other columns are
central differences of :meth:`CooperativeSystem.direct_dynamics` (the arms
re-solved by inverse kinematics at every perturbed pose).  The rigid-elastic
coupling is in it, so the design also holds in the flexible case (a < d + N).

:func:`design_lqr` calls python-control's ``lqr`` on it, :func:`design_discrete_lqr`
its ``dlqr`` on the sampled model, both through :func:`_solve_lqr`: the pair is
checked to be stabilisable by Popov-Belevitch-Hautus rank tests (a controllability
matrix would overflow at these frequencies), the Riccati equation is scaled to the
units its weights and its solution imply, refused when its condition number exceeds
:data:`RICCATI_CONDITION_BOUND`, and the solution is checked (stable poles, relative
residual); every failure is a :class:`~coopctl.errors.ModelError` saying what to
change.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg as sla
from numpy.typing import NDArray

from coopctl.errors import ConfigError, ModelError
from coopctl.model.spatial import Array
from coopctl.model.system import CooperativeSystem, SystemState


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


def perturbed_state(system: CooperativeSystem, state: SystemState, dx: Array) -> SystemState:
    """Return the consistent state a small state deviation away from ``state``.

    Parameters
    ----------
    system
        The cooperative system.
    state
        The state perturbed (from ``system.state_at``).
    dx
        The deviation ``[xi; dq_e; dnu]``, shape (2 (d + N),): ``xi`` the pose
        deviation in task coordinates [m, rad] (world axes; the rotation part
        applied on the left, ``exp(xi_w) R``), ``dq_e`` that of the elastic
        coordinates, ``dnu`` that of the generalised velocity ``[V_p; qd_e]``
        (``V_p`` in task coordinates [m/s, rad/s], world axes).

    Returns
    -------
    SystemState
        ``system.state_at`` of the perturbed pose, twist and elastic state, the
        arms' joints solved warm-started at ``state``'s.
    """
    d, n = system.dim, system.n_elastic
    xi, dq, dv = dx[:d], dx[d:d + n], dx[d + n:]
    xi6 = system.twist_selection.T @ xi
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
        st = perturbed_state(system, state, dx)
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
        """Return the torque correction (a,) [N m] for this tick."""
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


def _labels(lin: Linearization, idx: list[int]) -> list[str]:
    """Return, for every coordinate of ``x``, the change of setting that weighs it more.

    The coordinates are those of ``x = [xi, q_e, V, qd_e]``; the labels are for
    :func:`_solve_lqr`'s messages.
    """
    d, n = lin.dim, lin.n_elastic
    elastic = [("raise lqr.elastic_weight" if i in idx else f"weigh mode {i} (lqr.modes)")
               for i in range(n)]
    return (["raise lqr.pose_weight"] * d + elastic + ["raise lqr.velocity_weight"] * d
            + elastic)


@dataclass(frozen=True)
class LQRSettings:
    """Weights of the elastic LQR (see :func:`coopctl.control.lqr.design_discrete_lqr`).

    Attributes
    ----------
    pose_weight, velocity_weight
        On the pose error [1/m^2, 1/rad^2] and the twist [s^2/m^2].
    elastic_weight
        On the elastic energy of the weighted modes [1/J].
    torque_weight, rate_weight
        On the torque [1/(N m)^2] and on its increment per tick [1/(N m)^2].
    modes
        Indices (from 0) of the weighted elastic coordinates; None: all.
    redesign_distance
        How far [m, rad] the reference may move from the design pose before the
        static equilibrium and the LQR are computed anew.
    integral_weight
        On the pose error's integral [1/(m^2 s^2)]; 0: none.
    """

    pose_weight: float = 10.0
    velocity_weight: float = 0.1
    elastic_weight: float = 1000.0
    torque_weight: float = 1e-3
    rate_weight: float = 0.3
    modes: list[int] | None = None
    redesign_distance: float = 0.02
    integral_weight: float = 0.0


def design_discrete_lqr(lin: Linearization, period: float, settings: LQRSettings,
                        stiffness: Array | None = None) -> DiscreteLQR:
    """Design python-control's ``dlqr`` on the zero-order-hold discretisation of ``lin``.

    ``settings`` gives the weights (:class:`LQRSettings`: ``pose_weight``,
    ``velocity_weight``, ``elastic_weight``, ``torque_weight``, ``rate_weight``,
    ``modes``, ``integral_weight``; its ``redesign_distance`` is the controller's),
    ``period`` [s] the sampling period.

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

    The pair handed to ``dlqr`` (sampled, with the integral and torque states) is
    solved as :func:`_solve_lqr` describes: checked for stabilisability, scaled,
    refused when ill-conditioned, the result checked.  Stabilisability is checked on
    that pair, not on ``lin``: sampling can lose controllability (two modes whose
    frequencies differ by a multiple of ``1 / period``) and the augmented states add
    modes at ``lambda = 1``; a mode is named by the frequency of the mode of ``lin``
    it samples (``exp(lambda_c period) = lambda``).

    Raises
    ------
    ConfigError
        For a negative weight, a mode index out of range or a period <= 0.
    ModelError
        If the sampled pair is not stabilisable or a mode on the stability boundary
        has no weight (names their frequencies), if the Riccati equation's condition
        number exceeds :data:`RICCATI_CONDITION_BOUND`, or if python-control gives no
        solution that passes the checks.
    """
    s = settings
    pose_weight, velocity_weight, elastic_weight = s.pose_weight, s.velocity_weight, \
        s.elastic_weight
    torque_weight, rate_weight, integral_weight = s.torque_weight, s.rate_weight, \
        s.integral_weight
    modes = s.modes
    if not np.isfinite(period) or period <= 0:
        raise ConfigError("controller.rate", f"the control period must be > 0, got {period}")
    for name, v in (("rate_weight", rate_weight), ("integral_weight", integral_weight)):
        if not np.isfinite(v) or v < 0:
            raise ConfigError(f"controller.lqr.{name}", f"must be >= 0, got {v}")
    q_mat, idx = _cost(lin, pose_weight, velocity_weight, elastic_weight, torque_weight, modes,
                       stiffness)
    labels = _labels(lin, idx)
    nx, nu = lin.B.shape
    d = lin.dim
    a_d, b_d = zero_order_hold(lin.A, lin.B, period)
    if integral_weight > 0:
        sel = np.zeros((d, nx))
        sel[:, :d] = np.eye(d)
        a_d = np.block([[a_d, np.zeros((nx, d))], [period * sel, np.eye(d)]])
        b_d = np.vstack([b_d, np.zeros((d, nu))])
        q_mat = sla.block_diag(q_mat, integral_weight * np.eye(d))
        labels += ["raise lqr.integral_weight"] * d
        nx += d
    r_mat = torque_weight * np.eye(nu)
    sampled = np.asarray(np.linalg.eigvals(lin.A), dtype=complex)
    if rate_weight == 0:
        k, poles = _solve_lqr(a_d, b_d, q_mat, r_mat, labels, period, sampled)
        return DiscreteLQR(k, np.eye(nu), period, poles)
    a_a = np.block([[a_d, b_d], [np.zeros((nu, nx)), np.eye(nu)]])
    b_a = np.vstack([b_d, np.eye(nu)])
    k, poles = _solve_lqr(a_a, b_a, sla.block_diag(q_mat, r_mat), rate_weight * np.eye(nu),
                          labels + ["raise lqr.torque_weight"] * nu, period, sampled)
    return DiscreteLQR(k[:, :nx], k[:, nx:], period, poles)


def uncontrollable_modes(lin: Linearization, weights: Array, tolerance: float = 1e-9
                         ) -> list[float]:
    """Frequencies [Hz] of the modes the cost weights that the torques cannot move.

    PBH test: eigenvalue ``lam`` with left eigenvector ``w`` is uncontrollable when
    ``|w^H B| <= tolerance |w| |B|``; only modes the state weights see count.  A
    diagnostic: the designs refuse what is not stabilisable, weighted or not, and
    accept uncontrollable modes that are asymptotically stable (:func:`_solve_lqr`).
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

    python-control ``lqr`` on ``(lin.A, lin.B)``, solved as :func:`_solve_lqr`
    describes (stabilisability check, scaling, condition bound, checked result).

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
        If the pair is not stabilisable or a mode on the stability boundary has no
        weight (names their frequencies), if the Riccati equation's condition number
        exceeds :data:`RICCATI_CONDITION_BOUND`, or if python-control gives no
        solution that passes the checks.
    """
    q_mat, idx = _cost(lin, pose_weight, velocity_weight, elastic_weight, torque_weight, modes,
                       None)
    k_gain, poles = _solve_lqr(lin.A, lin.B, q_mat, torque_weight * np.eye(lin.B.shape[1]),
                               _labels(lin, idx), None, None)
    return LQRDesign(k_gain, poles)


# --- The Riccati solves ---------------------------------------------------------------

#: Refusal bound on the condition number ``kappa`` of a design's Riccati equation
#: (:func:`_condition`).  Over 420 designs on paper_flexible's controller model (the
#: 120-design weight grid of docs/results.md and 300 random weight sets spanning up to 20
#: orders of magnitude), on four OpenBLAS kernels, the gain python-control gave and
#: the doubling estimate's differed by at most ``16 eps kappa`` relative, so at the
#: bound a gain keeps about 4 significant digits (``16 eps kappa = 3.5e-5``).  The
#: weight grid reaches ``kappa = 1.2e8``, the example of docs/results.md ``2.7e7``, the shipped
#: design ``1.6e6``; 122 of the random sets lie beyond the bound (refused alike on
#: every kernel).  Within it, scipy's ordered QZ failed on a first attempt 0 to 5
#: times per kernel (from ``kappa = 4.1e6``; that example on Prescott), and
#: never on all the attempts of :func:`_solve_lqr`.
RICCATI_CONDITION_BOUND = 1e10
#: Largest relative residual (:func:`_residual`) a solution may leave: measured at most
#: 2.4e-11 on the 298 designs above within the condition bound.
RICCATI_RESIDUAL_BOUND = 1e-8
#: PBH rank test: ``[A - lam I, B]`` (or ``[A - lam I; Q]``) is rank deficient when its
#: smallest singular value is at most this times its largest.
RANK_TOLERANCE = 1e-9
#: A mode is asymptotically stable when ``Re lam < -STABILITY_MARGIN ||A~||_2``
#: (continuous, ``A~`` the scaled matrix) or ``|lam| < 1 - STABILITY_MARGIN``
#: (discrete); well above the ``sqrt(eps) = 1.5e-8`` by which a double eigenvalue's
#: computed copies split.
STABILITY_MARGIN = 1e-6
_BALANCE_SWEEPS = 100
_DOUBLINGS = 100
_DOUBLING_TOLERANCE = 1e-14
_DETECTABILITY_NUDGE = 1e-8
CArray = NDArray[Any]   # complex eigenvalues


def _pow2(x: Array) -> Array:
    """Return the nearest powers of two: scaling by them is exact in binary floating point."""
    return np.asarray(2.0 ** np.round(np.log2(x)), dtype=float)


def _scaled(a: Array, b: Array, q: Array, r: Array, t: Array, s: Array
            ) -> tuple[Array, Array, Array, Array]:
    """``(T^-1 A T, T^-1 B S, T Q T, S R S)`` for diagonal ``T = diag(t)``, ``S = diag(s)``."""
    return (a * t / t[:, None], b * s / t[:, None], q * t[:, None] * t, r * s[:, None] * s)


def _prescale(a: Array, b: Array, q: Array, r: Array) -> tuple[Array, Array]:
    """Scales in the units the weights imply: ``t`` of the states, ``s`` of the inputs.

    A weighted coordinate gets ``t_i = q_ii^-1/2`` and an input ``s_j = r_jj^-1/2``
    (so ``Q~`` and ``R~`` have unit diagonals); an unweighted coordinate gets the scale
    that balances its row and column of ``[A~ B~]`` (Osborne's iteration with the
    weighted scales held, ``t_i^2 = (sum_j |a_ij| t_j + sum_k |b_ik| s_k) /
    sum_j |a_ji| / t_j`` over ``j != i``).  All are rounded to powers of two.
    """
    qd = np.diag(q)
    weighted = qd > 0
    t = np.ones(a.shape[0])
    t[weighted] = _pow2(1.0 / np.sqrt(qd[weighted]))
    s = _pow2(1.0 / np.sqrt(np.diag(r)))
    off = np.abs(a)
    np.fill_diagonal(off, 0.0)
    drive = np.abs(b) @ s
    free = np.flatnonzero(~weighted)
    for _ in range(_BALANCE_SWEEPS if free.size else 0):
        changed = False
        for i in free:
            row = float(off[i] @ t + drive[i])
            col = float(off[:, i] @ (1.0 / t))
            if row > 0 and col > 0:
                new = float(_pow2(np.sqrt(row / col)))
                changed |= new != t[i]
                t[i] = new
        if not changed:
            break
    return t, s


def _rank_deficient(m: Array) -> bool:
    sv = sla.svdvals(m)
    return bool(sv[-1] <= RANK_TOLERANCE * sv[0])


def _mode_frequencies(lam: CArray, period: float | None, sampled: CArray | None
                      ) -> list[float]:
    """Return the frequencies [Hz] of eigenvalues ``lam``.

    Continuous: ``|Im lam| / 2 pi``; discrete: that of the continuous eigenvalue
    ``lambda_c`` in ``sampled`` with ``exp(lambda_c period) = lam``, or
    ``|arg lam| / (2 pi period)`` for a state the sampled model does not have
    (integral, torque).
    """
    out = []
    for mu in lam:
        if period is None:
            out.append(abs(mu.imag) / (2 * np.pi))
            continue
        if sampled is not None and sampled.size:
            gap = np.abs(np.exp(sampled * period) - mu)
            j = int(np.argmin(gap))
            if gap[j] <= 1e-6 * max(1.0, abs(mu)):
                out.append(abs(sampled[j].imag) / (2 * np.pi))
                continue
        out.append(abs(np.angle(mu)) / (2 * np.pi * period))
    return sorted({float(round(f, 9)) for f in out})


def _check_modes(a: Array, b: Array, at: Array, qt: Array, period: float | None,
                 sampled: CArray | None) -> None:
    """Refuse an unstabilisable pair, or a boundary mode that no weight sees.

    Refuse a pair that is not stabilisable, or a mode on the stability boundary that
    no weight sees (then no stabilising Riccati solution exists).

    PBH rank tests at every eigenvalue ``lam`` that is not asymptotically stable
    (:data:`STABILITY_MARGIN`): uncontrollable when ``[A - lam I, c_B B]`` is rank
    deficient, unseen when ``[A - lam I; c_Q Q]`` is (:data:`RANK_TOLERANCE`), with
    ``c_B``, ``c_Q`` bringing ``B`` and ``Q`` to the norm of ``A`` (their scale only says
    how expensive the inputs or how small the weights are).  Controllability is a
    property of the pair alone: it is tested on ``(a, b)`` balanced by
    ``scipy.linalg.matrix_balance``; observability in the weights' units
    (``at``, ``qt`` of :func:`_prescale`).  A sampled pair is tested in its delta form
    ``((A - I) / h, B / h)`` at ``(lam - 1) / h``, the same ranks, whose entries keep
    the size of the continuous model's where ``A - I`` and ``B`` are ``O(h)`` (at
    ``h = 1 ms`` the integral states' test otherwise reads 1e-8 against 5e-6).
    """
    n, m = b.shape
    lam = np.linalg.eigvals(at)
    eye = np.eye(n)
    if period is None:
        a_c, b_c, a_o, shift = a, b, at, lam
        marginal = lam.real >= -STABILITY_MARGIN * np.linalg.norm(at, 2)
        boundary = np.abs(lam.real) <= STABILITY_MARGIN * np.linalg.norm(at, 2)
        where = "Re(lambda) >= 0"
    else:
        a_c, b_c, a_o, shift = (a - eye) / period, b / period, (at - eye) / period, \
            (lam - 1.0) / period
        marginal = np.abs(lam) >= 1.0 - STABILITY_MARGIN
        boundary = np.abs(np.abs(lam) - 1.0) <= STABILITY_MARGIN
        where = f"|lambda| >= 1 at the period {period:g} s"
    pair = np.zeros((n + m, n + m))
    pair[:n, :n], pair[:n, n:] = a_c, b_c
    _, (d, _) = sla.matrix_balance(pair, permute=False, separate=True)
    a_c, b_c = a_c * d[:n] / d[:n, None], b_c * d[n:] / d[:n, None]

    def brought(x: Array, to: Array) -> Array:
        return np.asarray(x * ((float(np.linalg.norm(to, 2)) or 1.0)
                               / (float(np.linalg.norm(x, 2)) or 1.0)))

    drive, seen = brought(b_c, a_c), brought(qt, a_o)
    stuck, unseen = [], []
    for k in np.flatnonzero(marginal):
        if _rank_deficient(np.hstack([a_c - shift[k] * eye, drive])):
            stuck.append(lam[k])
        elif boundary[k] and _rank_deficient(np.vstack([a_o - shift[k] * eye, seen])):
            unseen.append(lam[k])
    if stuck:
        names = _mode_frequencies(np.array(stuck), period, sampled)
        raise ModelError(
            f"LQR cannot be designed: the modes at {names} Hz are uncontrollable from the "
            "actuated joints and not asymptotically stable "
            f"({where}), so no gain stabilises them whatever the weights: give them damping "
            "(object.damping) or leave them out of the design model (controller.modes)")
    if unseen:
        names = _mode_frequencies(np.array(unseen), period, sampled)
        raise ModelError(
            f"LQR cannot be designed: the modes at {names} Hz lie on the stability boundary "
            "(undamped or rigid) and no weight sees them, so "
            "the Riccati equation has no stabilising solution: weigh them (lqr.modes, "
            "lqr.pose_weight, lqr.velocity_weight) or give them damping (object.damping)")


def _doubling(a: Array, g: Array, h: Array) -> Array | None:
    r"""Run the structure-preserving doubling iteration (Chu, Fan, Lin 2005).

    The iteration starts from the symplectic form ``(A_0, G_0, H_0)``:

    .. math::

        W_k = I + G_k H_k,\quad A_{k+1} = A_k W_k^{-1} A_k,\quad
        G_{k+1} = G_k + A_k W_k^{-1} G_k A_k^T,\quad
        H_{k+1} = H_k + A_k^T H_k W_k^{-1} A_k.

    ``H_k`` is the cost of ``2^k`` ticks; it converges quadratically to the Riccati
    solution once ``2^k`` exceeds the slowest closed-loop time constant.  Only
    products and linear solves: no eigenvalue ordering, so no threshold decided by
    round-off.  None when it does not converge or overflows.
    """
    eye = np.eye(a.shape[0])
    with np.errstate(all="ignore"):
        for _ in range(_DOUBLINGS):
            try:
                w = eye + g @ h
                wa = np.linalg.solve(w, a)
                wg = np.linalg.solve(w, g)
            except np.linalg.LinAlgError:
                return None
            h_next = h + a.T @ h @ wa
            g = g + a @ wg @ a.T
            a = a @ wa
            h_next, g = 0.5 * (h_next + h_next.T), 0.5 * (g + g.T)
            if not (np.isfinite(h_next).all() and np.isfinite(g).all()
                    and np.isfinite(a).all()):
                return None
            if np.linalg.norm(h_next - h) <= _DOUBLING_TOLERANCE * np.linalg.norm(h_next):
                return np.asarray(h_next)
            h = h_next
    return None


def _cayley(a: Array, g: Array, h: Array) -> tuple[Array, Array, Array]:
    r"""Return the continuous Riccati equation as a symplectic form with the same solution.

    The continuous Riccati equation ``A^T X + X A - X G X + H = 0`` as a symplectic
    form with the same solution (Chu, Fan, Lin 2005), ``gamma = ||[A G; H A^T]||_F``
    (above every eigenvalue of the Hamiltonian):

    .. math::

        A_\gamma = A - \gamma I,\quad W = A_\gamma + G A_\gamma^{-T} H,\quad
        A_0 = I + 2\gamma W^{-1},\quad G_0 = 2\gamma A_\gamma^{-1} G W^{-T},\quad
        H_0 = 2\gamma W^{-T} H A_\gamma^{-1}.
    """
    n = a.shape[0]
    gamma = float(np.linalg.norm(np.block([[a, g], [h, a.T]]))) or 1.0
    a_inv = np.linalg.inv(a - gamma * np.eye(n))
    w_inv = np.linalg.inv(a - gamma * np.eye(n) + g @ a_inv.T @ h)
    return (np.eye(n) + 2 * gamma * w_inv, 2 * gamma * a_inv @ g @ w_inv.T,
            2 * gamma * w_inv.T @ h @ a_inv)


def _closed_loop(at: Array, bt: Array, rt: Array, x: Array, discrete: bool) -> Array:
    """Return ``A - B K`` with the gain of the Riccati solution ``x``.

    ``K = (R + B^T X B)^-1 B^T X A`` (discrete) or ``R^-1 B^T X`` (continuous).
    """
    if discrete:
        return np.asarray(at - bt @ np.linalg.solve(rt + bt.T @ x @ bt, bt.T @ x @ at))
    return np.asarray(at - bt @ np.linalg.solve(rt, bt.T @ x))


def _stable(poles: Array | CArray, discrete: bool) -> bool:
    poles = np.asarray(poles)
    if not np.isfinite(poles).all():
        return False
    return bool(np.abs(poles).max() < 1.0) if discrete else bool(poles.real.max() < 0.0)


def _estimate(at: Array, bt: Array, qt: Array, rt: Array, discrete: bool) -> Array | None:
    """Estimate the stabilising Riccati solution by doubling, or return None.

    Doubling is :func:`_doubling`, after :func:`_cayley` for the continuous equation.
    Its finite horizons converge to the smallest solution, which misses unstable modes
    no weight sees; when its closed loop is not stable the iteration is repeated with
    ``Q~ + 1e-8 I`` (detectable), an estimate for the scaling and the condition only.
    """
    g = bt @ np.linalg.solve(rt, bt.T)
    g = 0.5 * (g + g.T)
    for h0 in (qt, qt + _DETECTABILITY_NUDGE * np.eye(qt.shape[0])):
        try:
            x = _doubling(at, g, h0) if discrete else _doubling(*_cayley(at, g, h0))
            if x is not None and _stable(np.linalg.eigvals(_closed_loop(at, bt, rt, x,
                                                                        discrete)), discrete):
                return x
        except (ValueError, ArithmeticError):   # LinAlgError is a ValueError
            pass
    return None


@dataclass(frozen=True)
class _Conditioning:
    """What :func:`_condition` finds.

    That is ``kappa``, the slowest closed-loop pole's time constant ``tau`` [s] and the
    share of each coordinate in its eigenvector.
    """

    kappa: float
    tau: float
    share: Array


def _condition(at: Array, bt: Array, qt: Array, rt: Array, x: Array | None,
               period: float | None) -> _Conditioning:
    r"""Compute the condition number of the Riccati equation in the scaled coordinates.

    .. math::

        \kappa = \max(1, \|A\|_2, \|B R^{-1} B^T\|_2, \|Q\|_2)\, \|P\|_2,
        \qquad P - \Phi^T P \Phi = I \;\; (\Phi^T P + P \Phi = -I),

    ``Phi`` the closed loop of the estimate ``x`` (the 1 only in the discrete case,
    for the identity blocks of its pencil).  ``||P||_2 = max over unit x_0 of
    sum_k ||Phi^k x_0||^2`` is the inverse separation between the closed loop's
    poles and their mirror images (``1 / (1 - |lambda|^2)`` for one normal pole): the
    ordered QZ that solves the equation must tell them apart against round-off of
    the size of the data.  Computed from the data alone (estimate by doubling,
    Lyapunov solve), so the same on every machine to round-off; ``inf`` without an
    estimate.
    """
    n = at.shape[0]
    if x is None:
        return _Conditioning(float("inf"), float("inf"), np.full(n, 1.0 / n))
    discrete = period is not None
    phi = _closed_loop(at, bt, rt, x, discrete)
    try:
        with warnings.catch_warnings():
            # A pole pair near the boundary is what kappa measures; scipy warns of it.
            warnings.filterwarnings("ignore", "Input \"a\" has an eigenvalue pair",
                                    RuntimeWarning)
            if discrete:
                p = sla.solve_discrete_lyapunov(phi.T, np.eye(n))
            else:
                p = sla.solve_continuous_lyapunov(phi.T, -np.eye(n))
    except (ValueError, ArithmeticError):
        p = np.full((n, n), np.inf)
    g = bt @ np.linalg.solve(rt, bt.T)
    nu = max(1.0 if discrete else 0.0, *(float(np.linalg.norm(m, 2)) for m in (at, g, qt)))
    kappa = nu * float(np.linalg.norm(p, 2)) if np.isfinite(p).all() else float("inf")
    lam, vec = np.linalg.eig(phi)
    if discrete:
        j = int(np.argmax(np.abs(lam)))
        assert period is not None
        tau = -period / float(np.log(np.abs(lam[j])))
    else:
        j = int(np.argmax(lam.real))
        tau = -1.0 / float(lam[j].real)
    share = np.abs(vec[:, j]) ** 2
    return _Conditioning(kappa, tau, share / share.sum())


def _residual(at: Array, bt: Array, qt: Array, rt: Array, x: Array, discrete: bool
              ) -> float:
    """Return the relative residual of the Riccati equation.

    That is ``||Res||_F`` over the sum of the Frobenius norms of its terms,
    ``Res = A^T X A - X - A^T X B (R + B^T X B)^-1 B^T X A + Q`` (discrete) or
    ``A^T X + X A - X B R^-1 B^T X + Q`` (continuous).
    """
    if discrete:
        axa = at.T @ x @ at
        cross = at.T @ x @ bt
        quad = cross @ np.linalg.solve(rt + bt.T @ x @ bt, cross.T)
        terms = (axa, x, quad, qt)
        res = axa - x - quad + qt
    else:
        ax = at.T @ x
        quad = x @ bt @ np.linalg.solve(rt, bt.T @ x)
        terms = (ax, ax.T, quad, qt)
        res = ax + ax.T - quad + qt
    return float(np.linalg.norm(res) / sum(float(np.linalg.norm(m)) for m in terms))


def _solve_lqr(a: Array, b: Array, q: Array, r: Array, labels: list[str],
               period: float | None, sampled: CArray | None) -> tuple[Array, CArray]:
    """Solve ``(a, b, q, r)`` with python-control's ``dlqr`` or ``lqr``, well posed.

    python-control's ``dlqr`` (``period`` given) or ``lqr`` on ``(a, b, q, r)``,
    well posed: gain ``K`` of ``u = -K x`` and closed-loop poles.

    1. Scale (:func:`_prescale`): ``x = T0 x~``, ``u = S u~``, so that
       ``A~ = T0^-1 A T0``, ``B~ = T0^-1 B S``, ``Q~ = T0 Q T0``, ``R~ = S R S``.
    2. Refuse, by name, modes no gain can stabilise and boundary modes no weight
       sees (:func:`_check_modes`).
    3. Estimate the solution by doubling (:func:`_estimate`) and rescale the states
       by it, ``T = T0 diag(X~)^-1/2`` (powers of two): ``X`` in those units has a unit
       diagonal, the best diagonal scaling of the solution to within a factor n.
       With the weights' scales alone the velocities of paper_flexible's design
       came out 1e4 too large (cost-to-go 4e8 in their units), and its documented
       example failed in the ordered QZ on some OpenBLAS kernels and not on others.
    4. Refuse if ``kappa`` (:func:`_condition`) exceeds
       :data:`RICCATI_CONDITION_BOUND`, naming the weights to change.
    5. Solve the scaled problem, map back ``K = S K~ T^-1`` (the poles are those of
       ``T^-1 (A - B K) T``, the same), and accept it when the poles are stable and
       the relative residual (:func:`_residual`) is at most
       :data:`RICCATI_RESIDUAL_BOUND`.  scipy's ordered QZ keeps or rejects each
       swap of eigenvalues by a threshold test that a few ulps decide when the
       closed loop has poles close to the stability boundary (a 30 s time constant
       at 1 kHz): the same pencil passes on one kernel and fails on another.  So up
       to six exactly equivalent scalings (``T``, ``T`` times alternating powers of
       two, inputs by ``diag(R~ + B~^T X~ B~)^-1/2``, ``T0``) are tried in a fixed
       order; all give the same gain to about ``16 eps kappa``.

    Uncontrollable modes that are asymptotically stable are accepted, weighted or
    not: no input changes their share of the cost, the equation stays well posed,
    and its weight still shapes the gain through their coupling to the controllable
    coordinates (the coordinates are not the modes' eigenvectors).

    Raises
    ------
    ModelError
        As said in 2, 4, and if no attempt passes the checks; never a scipy or
        LAPACK error.
    """
    discrete = period is not None
    t0, s0 = _prescale(a, b, q, r)
    at, bt, qt, rt = _scaled(a, b, q, r, t0, s0)
    _check_modes(a, b, at, qt, period, sampled)
    x0 = _estimate(at, bt, qt, rt, discrete)
    t, s_g = t0, s0
    x = None
    if x0 is not None:
        dx = np.diag(x0)
        up = dx > 1e-14 * dx.max() if dx.max() > 0 else np.zeros(dx.size, bool)
        factor = np.ones(dx.size)
        factor[up] = _pow2(1.0 / np.sqrt(dx[up]))
        t = t0 * factor
        x = x0 * factor[:, None] * factor
        at, bt, qt, rt = _scaled(a, b, q, r, t, s0)
        if discrete:
            s_g = s0 * _pow2(1.0 / np.sqrt(np.diag(rt + bt.T @ x @ bt)))
    cond = _condition(at, bt, qt, rt, x, period)
    if not cond.kappa <= RICCATI_CONDITION_BOUND:
        share: dict[str, float] = {}
        for lab, v in zip(labels, cond.share, strict=True):
            share[lab] = share.get(lab, 0.0) + float(v)
        slow = max(share, key=lambda k: share[k])
        why = ("its solution could not even be estimated (the doubling did not converge): "
               "bring the weights closer together" if x is None else
               f"its slowest closed-loop pole (time constant {cond.tau:.3g} s) moves mostly "
               f"the coordinates that this weighs: {slow}, or bring the other weights "
               "closer to it")
        raise ModelError(
            f"LQR cannot be designed: its Riccati equation is ill-conditioned, condition "
            f"number {cond.kappa:.3g} > RICCATI_CONDITION_BOUND = "
            f"{RICCATI_CONDITION_BOUND:.0e} (the scaled data's norm times the closed "
            f"loop's summed squared response; beyond the bound double precision leaves "
            f"the gain no reliable digits); {why}")
    n = a.shape[0]
    alt = 2.0 ** (np.arange(n) % 2)
    attempts = [(t, s0), (t * alt, s0), (t, s_g), (t / alt, s_g),
                (t * 2.0 ** (np.arange(n) // 2 % 2), s0), (t0, s0)]
    tried: list[tuple[Array, Array]] = []
    errors: list[str] = []
    # python-control takes about 2 s to import (it loads matplotlib.pyplot): only
    # a design pays for it, not a run that designs no LQR.
    import control

    for t_k, s_k in attempts:
        if any(np.array_equal(t_k, u) and np.array_equal(s_k, v) for u, v in tried):
            continue
        tried.append((t_k, s_k))
        at, bt, qt, rt = _scaled(a, b, q, r, t_k, s_k)
        try:
            solve = control.dlqr if discrete else control.lqr
            k_s, x_s, poles = solve(at, bt, qt, rt)
            k_s, x_s, poles = (np.asarray(k_s, float), np.asarray(x_s, float),
                               np.asarray(poles))
            res = _residual(at, bt, qt, rt, x_s, discrete)
        except (ValueError, ArithmeticError, control.ControlArgument) as exc:
            errors.append(str(exc).split(";")[0])
            continue
        if not _stable(poles, discrete):
            errors.append("closed loop not stable")
        elif not res <= RICCATI_RESIDUAL_BOUND:
            errors.append(f"relative residual {res:.2g} > {RICCATI_RESIDUAL_BOUND:.0e}")
        else:
            return (np.asarray(s_k[:, None] * k_s / t_k, dtype=float),
                    np.asarray(poles))
    raise ModelError(
        f"LQR cannot be designed: python-control's {'dlqr' if discrete else 'lqr'} gave "
        f"no usable solution on {len(tried)} equivalent scalings ({errors[-1]}) although "
        f"the condition number {cond.kappa:.3g} is within RICCATI_CONDITION_BOUND; "
        "bring the weights closer together (lower lqr.pose_weight or lqr.elastic_weight, "
        "raise lqr.torque_weight, lqr.rate_weight or lqr.integral_weight)")
