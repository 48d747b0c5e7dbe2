"""An LQR on the rigid and elastic coordinates of the linearised closed chain.

:func:`design_lqr` calls python-control's ``lqr`` on a
:class:`~coopctl.control.linearization.Linearization` (:func:`linearize`),
:func:`design_discrete_lqr` its ``dlqr`` on the sampled model
(:func:`zero_order_hold`), optionally on the torque increments and with the pose
error's integral.  Both weigh the pose error, the twist and the elastic energy of the
chosen modes, and both solve through :func:`coopctl.control.riccati.solve_lqr`: the
pair is checked to be stabilisable by Popov-Belevitch-Hautus rank tests
(:mod:`coopctl.control.stabilisability`; a controllability matrix would overflow at
these frequencies), the Riccati equation is scaled to the units its weights and its
solution imply, refused when its condition number exceeds
:data:`~coopctl.control.riccati.RICCATI_CONDITION_BOUND`, and the solution is checked
(stable poles, relative residual); every failure is a
:class:`~coopctl.errors.ModelError` saying what to change.

:class:`Linearization`, :func:`linearize` and :func:`zero_order_hold` are defined in
:mod:`coopctl.control.linearization` and importable from here too.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla

from coopctl.control.linearization import Linearization, zero_order_hold
from coopctl.control.riccati import solve_lqr
from coopctl.errors import ConfigError
from coopctl.model.spatial import Array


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

    @cached_property
    def _carry(self) -> Array:
        """``I - K_u`` (a, a): how much of the last correction is kept."""
        return np.asarray(np.eye(self.K_u.shape[0]) - self.K_u, dtype=float)

    def update(self, dx: Array, u_prev: Array) -> Array:
        """Return the torque correction (a,) [N m] for this tick."""
        return np.asarray(self._carry @ u_prev - self.K_x @ dx, dtype=float)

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


def _labels(lin: Linearization, idx: list[int]) -> list[str]:
    """Return, for every coordinate of ``x``, the change of setting that weighs it more.

    The coordinates are those of ``x = [xi, q_e, V, qd_e]``; the labels are for
    :func:`~coopctl.control.riccati.solve_lqr`'s messages.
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
    solved as :func:`~coopctl.control.riccati.solve_lqr` describes: checked for
    stabilisability, scaled, refused when ill-conditioned, the result checked.
    Stabilisability is checked on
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
        number exceeds :data:`~coopctl.control.riccati.RICCATI_CONDITION_BOUND`, or if
        python-control gives no solution that passes the checks.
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
        k, poles = solve_lqr(a_d, b_d, q_mat, r_mat, labels, period, sampled)
        return DiscreteLQR(k, np.eye(nu), period, poles)
    a_a = np.block([[a_d, b_d], [np.zeros((nu, nx)), np.eye(nu)]])
    b_a = np.vstack([b_d, np.eye(nu)])
    k, poles = solve_lqr(a_a, b_a, sla.block_diag(q_mat, r_mat), rate_weight * np.eye(nu),
                          labels + ["raise lqr.torque_weight"] * nu, period, sampled)
    return DiscreteLQR(k[:, :nx], k[:, nx:], period, poles)


def design_lqr(lin: Linearization, pose_weight: float, velocity_weight: float,
               elastic_weight: float, torque_weight: float,
               modes: list[int] | None = None) -> LQRDesign:
    """LQR on the pose, the controlled elastic modes and their rates.

    python-control ``lqr`` on ``(lin.A, lin.B)``, solved as
    :func:`~coopctl.control.riccati.solve_lqr` describes (stabilisability check,
    scaling, condition bound, checked result).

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
        exceeds :data:`~coopctl.control.riccati.RICCATI_CONDITION_BOUND`, or if
        python-control gives no solution that passes the checks.
    """
    q_mat, idx = _cost(lin, pose_weight, velocity_weight, elastic_weight, torque_weight, modes,
                       None)
    k_gain, poles = solve_lqr(lin.A, lin.B, q_mat, torque_weight * np.eye(lin.B.shape[1]),
                              _labels(lin, idx), None, None)
    return LQRDesign(k_gain, poles)
