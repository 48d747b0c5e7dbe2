"""The closed-chain model's terms at a state (paper eqs. 11-24).

With ``nu = [V_p; qd_e]`` (d + N), the arms' Cartesian inertia ``A_x`` (block
diagonal) and bias ``c_x``, the stacked grasp map ``W_L = W L`` and ``h_L = L^T h``:
``M_sys = M_o + W_L A_x W_L^T``, ``b_sys = b_o + W_L (A_x h_L + c_x)`` and
``W_s = W_L J_a^-T``.  The arms' terms come from Pinocchio (:func:`arm_terms`).
This is the Python backend; a system on the compiled one (``backend``) evaluates the
same in C++ (:mod:`coopctl.model.compiled`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from coopctl.model.arms import arm_terms
from coopctl.model.closure import checked_inverse
from coopctl.model.compiled import compiled_terms
from coopctl.model.state import ClosedChainTerms, SystemState

if TYPE_CHECKING:
    from coopctl.model.system import CooperativeSystem
    from coopctl.model.workspace import SystemData


def evaluate_terms(system: CooperativeSystem, state: SystemState,
                   data: SystemData | None = None) -> ClosedChainTerms:
    """Evaluate the closed-chain model (eqs. 11-24) at ``state``.

    Parameters
    ----------
    system
        The system.
    state
        A state this system's ``state_at`` made (or one built by hand).
    data
        The workspace (``system.create_data()``); default the system's own
        (``system.data``).

    Returns
    -------
    ClosedChainTerms
        Every matrix of the closed-chain model at ``state``.

    Raises
    ------
    ConfigError
        (``state``) for a state another system's ``state_at`` made.
    """
    system.check_state(state)
    ws = system.workspace(data)
    if system.uses_compiled:
        return compiled_terms(system, state, ws)
    tw6 = system.twist_6d(state.twist)
    m6, b6 = system.obj.mass_and_bias(state.rotation, tw6, state.q_e, state.qd_e,
                                    system.gravity)
    nr = system.layout.nu_rows
    m_o = m6[system.layout.nu_ix]
    b_o = b6[nr]
    n_nu, n_c = nr.size, system.layout.component_slices[-1].stop
    # The stacked W_L, h_L, c_x and the block-diagonal A_x, J_a^-T, filled in place.
    w_l = np.empty((n_nu, n_c))
    h_l = np.empty(n_c)
    c_x = np.empty(n_c)
    a_x_all = np.zeros((n_c, n_c))
    ja = np.zeros((n_c, system.layout.actuated_slices[-1].stop))
    js, jdots, points, transports = [], [], [], []
    cache = ws.recall(state)
    for k, g in enumerate(system.grasps):
        arm = system.arms[g.arm]
        rows = system.grasp_rows[k]
        cs, acs = system.layout.component_slices[k], system.layout.actuated_slices[k]
        at = arm_terms(arm, state.arm_q[g.arm], state.arm_qd[g.arm], ws.arm_data[g.arm])
        jac = at.J[rows]
        jdot = at.Jdot_qd[rows]
        if cache is None:
            w6, h6, r = system.obj.grasp_map(
                state.rotation, tw6, state.q_e, state.qd_e, g.position, g.node
            )
            _, _, j_inv = checked_inverse(system, arm, jac, k)
        else:
            # state_at evaluated the same grasp map and inverted the same Jacobian
            # (Arm.grasp_jacobian equals arm_terms' J to the last bit).
            w6, h6, r, j_inv = cache[k]
        w_l[:, cs] = w6[system.layout.grasp_ix[k]]
        h_l[cs] = h6[rows]
        j_inv_t = j_inv.T
        a_x = j_inv_t @ at.A @ j_inv
        a_x_all[cs, cs] = 0.5 * (a_x + a_x.T)
        c_x[cs] = j_inv_t @ at.c - a_x @ jdot
        ja[cs, acs] = j_inv_t[:, arm.actuated_indices]
        js.append(jac)
        jdots.append(jdot)
        points.append(state.position + r)
        transports.append(w6[system.layout.task_ix].T)
    w_s = w_l @ ja
    m_sys = m_o + w_l @ a_x_all @ w_l.T
    b_sys = b_o + w_l @ (a_x_all @ h_l + c_x)
    return ClosedChainTerms(
        W_L=w_l, A_x=a_x_all, c_x=c_x, h_L=h_l, Ja_invT=ja, W_s=w_s,
        M_o=m_o, b_o=b_o, M_sys=0.5 * (m_sys + m_sys.T), b_sys=b_sys,
        J=tuple(js), Jdot_qd=tuple(jdots), grasp_points=tuple(points),
        transports=tuple(transports),
    )
