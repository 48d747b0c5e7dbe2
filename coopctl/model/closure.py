"""Closing the chain: the arms' joints at an object state (paper eqs. 9-10).

Given the object's pose, twist and elastic state, each arm's joint positions put its
grasp frame where the (deformed) object holds it, and its joint rates give the grasp
point's velocity: the consistent :class:`~coopctl.model.state.SystemState` of the
closed chain.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dlange

from coopctl.errors import DimensionError, SingularConfigurationError
from coopctl.model import linalg
from coopctl.model.arms import Arm, solve_ik_placement
from coopctl.model.checks import check_finite
from coopctl.model.compiled import compiled_close
from coopctl.model.spatial import Array
from coopctl.model.state import SystemState

if TYPE_CHECKING:
    from coopctl.model.system import CooperativeSystem
    from coopctl.model.workspace import GraspEvaluation, SystemData


def close_chain(system: CooperativeSystem, pose: Array | pin.SE3, twist: Array | None,
                q_e: Array | None, qd_e: Array | None, warm_start: Sequence[Array] | None,
                data: SystemData | None) -> SystemState:
    """Return the closed-chain state with the object at ``pose`` moving with ``twist``.

    The algorithm behind :meth:`CooperativeSystem.state_at
    <coopctl.model.system.CooperativeSystem.state_at>`, whose docstring gives the
    parameters.  Each arm's joints follow from its grasp frame's pose by inverse
    kinematics and its joint rates from the grasp's velocity,
    ``qd_i = J_i^-1 L_i^T W_i^T nu``; the grasp evaluations are kept in ``data``.  On
    the compiled backend, for the objects and arms the core holds
    (:func:`coopctl.model.compiled.compiled_close`), the same closure runs in C++ and
    keeps no grasp evaluations (the core's terms need none).

    Raises
    ------
    ConfigError
        (``pose``, ``twist``, ``q_e``, ``qd_e``) for NaN or infinite entries, or a
        spatial pose whose rotation is not one (:data:`ROTATION_TOLERANCE`).
    DimensionError
        For an argument of the wrong shape.
    UnreachableGraspError
        If an arm cannot reach its grasp.
    SingularConfigurationError
        If an arm's grasp Jacobian is too ill-conditioned.
    """
    n = system.n_elastic
    ws = system.workspace(data)
    rot, pos = system.pose_parts(pose)
    tw = np.zeros(system.dim) if twist is None else np.asarray(twist, dtype=float)
    if tw.shape != (system.dim,):
        raise DimensionError("twist", (system.dim,), tw.shape)
    qe = np.zeros(n) if q_e is None else np.asarray(q_e, dtype=float)
    qde = np.zeros(n) if qd_e is None else np.asarray(qd_e, dtype=float)
    if qe.shape != (n,):
        raise DimensionError("q_e", (n,), qe.shape)
    if qde.shape != (n,):
        raise DimensionError("qd_e", (n,), qde.shape)
    tw6 = system.twist_6d(tw)
    nu6 = np.concatenate([tw6, qde])
    # One sum for the common case; the per-argument check only when it is not finite.
    if not math.isfinite(float(nu6 @ nu6 + qe @ qe + pos @ pos)
                         + float(np.ravel(rot) @ np.ravel(rot))):
        pose_arr = (pose.homogeneous if isinstance(pose, pin.SE3)
                    else np.asarray(pose, dtype=float))
        check_finite(("pose", pose_arr), ("twist", tw), ("q_e", qe), ("qd_e", qde))
    if system.uses_compiled:
        # The same closure in C++ (its failures: the Python closure below names them).
        fast = compiled_close(system, ws, rot, pos, tw, qe, qde, warm_start)
        if fast is not None:
            return fast
    arm_q: list[Array] = []
    arm_qd: list[Array] = []
    cache: list[GraspEvaluation] = []
    for k, g in enumerate(system.grasps):
        arm = system.arms[g.arm]
        w6, h6, r = system.obj.grasp_map(rot, tw6, qe, qde, g.position, g.node)
        grot = system.obj_grasp_rotation(rot, qe, g)
        # L_i's columns are unit vectors on the task rows: L_i^T P^T P x = x[rows].
        rows = system.grasp_rows[k]
        guess = None if warm_start is None else warm_start[k]
        arm_data = ws.arm_data[g.arm]
        q = solve_ik_placement(arm, grot, pos + r, rows, guess, arm_data)
        jac = arm.grasp_jacobian(q, arm_data)[rows]
        lu, piv, j_inv = checked_inverse(system, arm, jac, k)
        v_grasp = (w6.T @ nu6)[rows]
        arm_q.append(q)
        arm_qd.append(linalg.lu_solve(lu, piv, v_grasp))
        cache.append((w6, h6, r, j_inv))
    state = SystemState(rot, pos, tw, qe, qde, tuple(arm_q), tuple(arm_qd),
                        owner=system.owner_id)
    ws.remember(state, tuple(cache))
    return state



def check_condition(system: CooperativeSystem, arm: Arm, jac: Array, inv: Array) -> None:
    """Raise if the grasp Jacobian's 1-norm condition number exceeds the system's limit.

    Parameters
    ----------
    system
        The system (its ``max_jacobian_condition``).
    arm
        The arm, named in the error.
    jac
        The grasp Jacobian restricted to ``L_i``, shape (c_i, c_i).
    inv
        Its inverse, shape (c_i, c_i).

    Raises
    ------
    SingularConfigurationError
        When ``||J||_1 ||J^-1||_1`` is not finite or above the limit.
    """
    # 1-norms (largest absolute column sums) by LAPACK's dlange, as
    # np.abs(a).sum(axis=0).max() to the last bit, in one call each.
    cond = float(dlange("1", jac)) * float(dlange("1", inv))
    if not np.isfinite(cond) or cond > system.max_jacobian_condition:
        raise SingularConfigurationError(arm.name, cond, system.max_jacobian_condition)


def checked_inverse(system: CooperativeSystem, arm: Arm, jac: Array,
                    k: int) -> tuple[Array, Array, Array]:
    """Return the LU factors and inverse of grasp ``k``'s Jacobian, its condition checked.

    One LAPACK ``gesv`` gives the inverse for the 1-norm condition number
    of :func:`check_condition` and the factors for the solves that follow.

    Raises
    ------
    SingularConfigurationError
        For a singular or too ill-conditioned Jacobian.
    """
    try:
        lu, piv, inv = linalg.lu_inverse(jac, system.layout.grasp_eyes[k])
    except np.linalg.LinAlgError:
        raise SingularConfigurationError(
            arm.name, float("inf"), system.max_jacobian_condition) from None
    check_condition(system, arm, jac, inv)
    return lu, piv, inv
