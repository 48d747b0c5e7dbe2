"""Inverse dynamic model, one strategy per object class (paper eqs. 25-31).

Each strategy solves ``W_s tau = M_sys nudot + b_sys`` (``nudot = [Vdot_p; qdd_e]``)
for the actuated joint torques ``tau`` (a,) [N m] its own way; a system picks its
strategy once, from its object class (:meth:`CooperativeSystem.inverse_dynamics`):

* :func:`rigid_torques` (a > d, N = 0): the motion part ``tau_m`` and the demanded
  internal wrench ``F_int`` in the named basis, ``tau = tau_m + Lambda F_int``
  (eq. 26), with ``tau_m`` non-squeezing (the virtual-body split) or the paper's
  pseudo-inverse ``W_s^+ F_motion``;
* :func:`articulated_torques` (a = d + N, W_s square): both accelerations imposed,
  ``tau = W_s^-1 (M_sys nudot + b_sys)``;
* :func:`flexible_torques` (a < d + N): the two-step solution (eqs. 27-31) imposes
  ``Vdot_p``; the elastic accelerations follow, and with a > d the spare freedom
  minimises them (at rest: the holding torque).

Accelerations are in world axes (the twist's time derivative, linear part at the
object frame's origin), ``[m/s^2, rad/s^2]``, shape (d,); elastic ones (N,).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

from coopctl.errors import ConfigError, DimensionError, ModelError
from coopctl.model.checks import check_finite, mass_matrix_error
from coopctl.model.spatial import Array

if TYPE_CHECKING:
    from coopctl.model.state import ClosedChainTerms, SystemState
    from coopctl.model.system import CooperativeSystem

#: The signature every strategy has: system, state, its terms, the object
#: acceleration (d,), the elastic acceleration (N,) or None, the internal-wrench
#: demand (k,) or None, and the motion part's distribution.
Strategy = Callable[["CooperativeSystem", "SystemState", "ClosedChainTerms", Array,
                     "Array | None", "Array | None", str], Array]


def rigid_torques(system: CooperativeSystem, state: SystemState, tm: ClosedChainTerms,
                  acc: Array, elastic_acceleration: Array | None,
                  internal_wrench: Array | None, distribution: str) -> Array:
    """Return the torques of a redundantly held rigid object (eq. 26).

    ``distribution`` ``"non_squeezing"``: the motion part makes grasp wrenches with
    zero internal part; ``"pseudo_inverse"``: ``W_s^+ F_motion``, which squeezes the
    object in general.  The internal demand defaults to zero.
    """
    d, n = system.dim, system.n_elastic
    if n != 0:
        raise ModelError(
            "a deformable object held with more actuators than coordinates "
            f"(a = {system.n_actuated} > d + N = {d + n}) has no named internal-wrench "
            "basis in coopctl yet; keep more elastic coordinates (object.modes.count) "
            "or make joints passive"
        )
    if elastic_acceleration is not None and np.asarray(elastic_acceleration).size:
        raise ModelError("a rigid object has no elastic accelerations; leave "
                         "elastic_acceleration out")
    if distribution not in ("non_squeezing", "pseudo_inverse"):
        raise ConfigError(
            "distribution", f"must be 'non_squeezing' or 'pseudo_inverse', got "
            f"{distribution!r}; pass one of the two"
        )
    f_motion = tm.M_sys @ acc + tm.b_sys
    # The pseudo-inverse needs the basis' torques; the non-squeezing split only the
    # projector (one basis and one null space of W_s a call, not two).
    if distribution == "pseudo_inverse":
        basis = system.internal_basis(state, tm)
        y = _internal_demand(internal_wrench, len(basis.names))
        return np.asarray(np.linalg.pinv(tm.W_s) @ f_motion + basis.torques @ y)
    y_map = system.internal_projector(state, tm)
    y = _internal_demand(internal_wrench, y_map.shape[0])
    vdot = tm.W_L.T @ acc + tm.h_L
    f0 = -(tm.A_x @ vdot + tm.c_x)
    tau_p = np.linalg.lstsq(tm.W_s, f_motion, rcond=None)[0]
    null = sla.null_space(tm.W_s, rcond=system.rank_tolerance)
    k_mat = y_map @ tm.Ja_invT @ null
    rhs = y - y_map @ (tm.Ja_invT @ tau_p + f0)
    z = np.linalg.lstsq(k_mat, rhs, rcond=None)[0]
    return np.asarray(tau_p + null @ z, dtype=float)


def _internal_demand(internal_wrench: Array | None, k: int) -> Array:
    """Return the internal-wrench demand (k,) [N, N m], checked; None: zero."""
    y = np.zeros(k) if internal_wrench is None else np.asarray(internal_wrench, float)
    if y.shape != (k,):
        raise DimensionError("internal_wrench", (k,), y.shape)
    check_finite(("internal_wrench", y))
    return y


def _no_internal(system: CooperativeSystem, internal_wrench: Array | None) -> None:
    if internal_wrench is not None:
        raise ModelError(f"an {system.object_class} object has no internal wrenches to demand "
                         "(W_s has no null space)")


def articulated_torques(system: CooperativeSystem, state: SystemState, tm: ClosedChainTerms,
                        acc: Array, elastic_acceleration: Array | None,
                        internal_wrench: Array | None, distribution: str) -> Array:
    """Return the torques that impose both accelerations (W_s square)."""
    _no_internal(system, internal_wrench)
    n = system.n_elastic
    if n > 0 and elastic_acceleration is None:
        raise ModelError(
            "articulated object: give elastic_acceleration (N,) too; W_s is square "
            "and both accelerations are imposed"
        )
    qdde = np.zeros(n) if n == 0 else np.asarray(elastic_acceleration, float)
    if qdde.shape != (n,):
        raise DimensionError("elastic_acceleration", (n,), qdde.shape)
    check_finite(("elastic_acceleration", qdde))
    nudot = np.concatenate([acc, qdde])
    return np.asarray(np.linalg.solve(tm.W_s, tm.M_sys @ nudot + tm.b_sys))


def flexible_torques(system: CooperativeSystem, state: SystemState, tm: ClosedChainTerms,
                     acc: Array, elastic_acceleration: Array | None,
                     internal_wrench: Array | None, distribution: str) -> Array:
    """Return the two-step solution's torques (eqs. 27-31): ``Vdot_p`` imposed.

    With a = d the reduced model gives them; with a > d the rigid rows of
    ``nudot = M_sys^-1 (W_s tau - b_sys) = G tau - g`` are met (least norm), then the
    elastic accelerations ``|G_e tau - g_e|`` are minimised over the null space of
    ``G_r``: at rest this is the holding torque, which the least-norm torque is not.
    """
    _no_internal(system, internal_wrench)
    if elastic_acceleration is not None:
        raise ModelError(
            "a flexible object (a < d + N) cannot have its elastic accelerations imposed; "
            "leave elastic_acceleration out: they follow from eq. 27"
        )
    d = system.dim
    if system.n_actuated == d:
        return system.reduced_model(state, tm).torques(acc)
    try:
        m_chol = sla.cho_factor(tm.M_sys)
    except np.linalg.LinAlgError:
        raise mass_matrix_error(tm.M_sys) from None
    sol = sla.cho_solve(m_chol, np.column_stack([tm.W_s, tm.b_sys]))
    g_mat, g0 = sol[:, :-1], sol[:, -1]
    tau = np.linalg.lstsq(g_mat[:d], acc + g0[:d], rcond=None)[0]
    null = sla.null_space(g_mat[:d])
    if null.size:
        tau = tau + null @ np.linalg.lstsq(g_mat[d:] @ null, g0[d:] - g_mat[d:] @ tau,
                                           rcond=None)[0]
    return np.asarray(tau, dtype=float)


#: The strategy of each object class.
STRATEGIES: dict[str, Strategy] = {
    "rigid": rigid_torques,
    "articulated": articulated_torques,
    "flexible": flexible_torques,
}
