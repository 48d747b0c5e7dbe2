"""Direct dynamic model: the accelerations and grasp wrenches of joint torques.

``M_sys nudot + b_sys = W_s tau`` solved by Cholesky for ``nudot = [Vdot_p; qdd_e]``
(every class: ``M_sys`` is symmetric positive definite), then the grasp wrenches
``f = J_a^-T tau - A_x vdot - c_x`` with ``vdot = W_L^T nudot + h_L`` and each arm's
joint accelerations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from coopctl.errors import ConfigError, DimensionError
from coopctl.model import linalg
from coopctl.model.checks import mass_matrix_error
from coopctl.model.compiled import compiled_direct
from coopctl.model.spatial import Array
from coopctl.model.state import ClosedChainTerms, DirectDynamicsResult, SystemState

if TYPE_CHECKING:
    from coopctl.model.system import CooperativeSystem


def checked_torques(system: CooperativeSystem, tau: Array) -> Array:
    """Return actuated joint torques as a float array, checked.

    Parameters
    ----------
    system
        The system (its number of actuators a).
    tau
        Actuated joint torques [N m or N], shape (a,).

    Returns
    -------
    numpy.ndarray
        ``tau`` as float64 [N m or N], shape (a,).

    Raises
    ------
    DimensionError
        If ``tau`` is not of shape (a,).
    ConfigError
        If an entry is NaN or infinite.
    """
    t = np.asarray(tau, dtype=float)
    if t.shape != (system.n_actuated,):
        raise DimensionError("tau", (system.n_actuated,), t.shape)
    if not linalg.all_finite(t):
        raise _not_finite(t)
    return t


def _not_finite(t: Array) -> ConfigError:
    """Return the error that names the entries of ``t`` that are NaN or infinite."""
    bad = np.flatnonzero(~np.isfinite(t)).tolist()
    return ConfigError(
        "tau", f"entries {bad} are NaN or infinite ({t[bad].tolist()}); pass finite "
        "joint torques [N m or N], one per actuated joint")


def direct_dynamics(system: CooperativeSystem, state: SystemState, tau: Array,
                    terms: ClosedChainTerms | None = None,
                    external: Array | None = None) -> DirectDynamicsResult:
    """Return the accelerations and grasp wrenches produced by joint torques ``tau``.

    Parameters
    ----------
    system
        The system.
    state
        A consistent state from ``system.state_at``.
    tau
        Actuated joint torques [N m or N], shape (a,).
    terms
        Precomputed ``system.terms`` at ``state`` (optional).
    external
        A generalised force on ``[V_p; q_e]`` (d + N,) [N, N m]: a wrench on the object
        at R_p's origin, world axes, in its first d entries (a push); None: none.

    Returns
    -------
    DirectDynamicsResult
        ``Vdot_p``, ``qdd_e``, the grasp wrenches and the joint accelerations.
    """
    system.check_state(state)
    if system.uses_compiled:
        ws = system.data
        fast = ws.direct
        if fast is not None and terms is None and external is None:
            # The common call, with the fewest steps: the core reads tau and the state
            # as they are, or leaves them to the checked path below.
            res = fast(state, tau, None)
            if res is not None:
                return res
        t = checked_torques(system, tau)
        res = compiled_direct(system, state, t, external, terms, ws)
        if res is None:
            raise _not_finite(t)
        return res
    t = checked_torques(system, tau)
    tm = system.terms(state) if terms is None else terms
    try:
        chol = linalg.cho_factor(tm.M_sys)
    except np.linalg.LinAlgError:
        raise mass_matrix_error(tm.M_sys) from None
    rhs = tm.W_s @ t - tm.b_sys
    if external is not None:
        ext = np.asarray(external, dtype=float)
        if ext.shape != rhs.shape:
            raise DimensionError("external", rhs.shape, ext.shape)
        rhs = rhs + ext
    nudot = linalg.cho_solve(chol, rhs)
    return grasp_solution(system, tm, t, nudot)


def grasp_solution(system: CooperativeSystem, tm: ClosedChainTerms, tau: Array,
                   nudot: Array) -> DirectDynamicsResult:
    """Return the grasp wrenches and joint accelerations that go with ``nudot``.

    Parameters
    ----------
    system
        The system.
    tm
        Its terms at the state.
    tau
        Actuated joint torques [N m or N], shape (a,).
    nudot
        ``[Vdot_p; qdd_e]``, world axes, shape (d + N,).

    Returns
    -------
    DirectDynamicsResult
        ``nudot`` split, each arm's grasp wrench ``J_a^-T tau - A_x vdot - c_x``
        and joint accelerations ``J_i^-1 (vdot_i - Jdot_i qd_i)``.
    """
    vdot = tm.W_L.T @ nudot + tm.h_L
    f = tm.Ja_invT @ tau - tm.A_x @ vdot - tm.c_x
    wrenches: list[Array] = []
    qdds: list[Array] = []
    for k, cs in enumerate(system.layout.component_slices):
        wrenches.append(f[cs])
        qdds.append(linalg.solve(tm.J[k], vdot[cs] - tm.Jdot_qd[k]))
    return DirectDynamicsResult(
        object_acceleration=nudot[: system.dim],
        elastic_acceleration=nudot[system.dim:],
        grasp_wrenches=tuple(wrenches),
        joint_accelerations=tuple(qdds),
    )
