"""The control tick's model part in the compiled core: the state fit and the projector.

Two pieces of a rigid-class control tick, each one C++ call (``src/core/estimate.cpp``):

* :func:`compiled_fit`: the encoders' state estimate of
  :class:`coopctl.control.kinematic_estimate.KinematicEstimator` (Gauss-Newton on the
  grasp frames' closure error, minimum-norm least-squares steps, then the twist and the
  elastic rates by least squares), for the objects whose closure the core holds;
* :func:`compiled_projector`: :func:`coopctl.model.internal.internal_projector`'s
  ``Y = E^+ (I - G^# G)`` for a rigid object held by two full grasps (the analytic
  named basis).

Both return None where the core does not cover the case or the computation fails: the
caller then runs the Python algorithm, whose errors name the failure.  The two agree
with the Python algorithms to round-off (tests/model/test_compiled_tick.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from coopctl.model.compiled import chain_of
from coopctl.model.spatial import Array

if TYPE_CHECKING:
    from coopctl.model.state import SystemState
    from coopctl.model.system import CooperativeSystem


@dataclass(frozen=True)
class FittedState:
    """The object's state the encoders give (:func:`compiled_fit`).

    Attributes
    ----------
    pose
        In the form ``state_at`` takes: (x, y, theta) [m, rad] planar (theta
        unwrapped), a :class:`pinocchio.SE3` spatial (world frame).
    twist
        ``V_p`` (d,) [m/s, rad/s], world axes, at R_p's origin.
    q_e, qd_e
        Elastic coordinates and rates (N,).
    iterations
        Gauss-Newton iterations taken.
    """

    pose: Array | pin.SE3
    twist: Array
    q_e: Array
    qd_e: Array
    iterations: int


def compiled_fit(system: CooperativeSystem, q: Sequence[Array], qd: Sequence[Array],
                 pose_grasps: Sequence[int], rate_grasps: Sequence[int],
                 guess: SystemState, tolerance: float,
                 max_iterations: int) -> FittedState | None:
    """Fit the object's state to the arms' encoders, in one call to the core.

    Parameters
    ----------
    system
        A system on the compiled backend.
    q
        Per arm, its joints (m_i,) [rad, m], every entry finite (unread joints filled).
    qd
        Per arm, its joint rates (m_i,) [rad/s, m/s], zero where not used.
    pose_grasps
        The grasps whose frames fix the pose (their arms' supporting joints read).
    rate_grasps
        The grasps whose arms' rates give the twist (a subset of ``pose_grasps``).
    guess
        The warm start: the pose and ``q_e`` Gauss-Newton starts from, and the
        ``nu = [twist; qd_e]`` the rates correct (minimum-norm steps).
    tolerance, max_iterations
        Gauss-Newton stops when a step's norm is below ``tolerance`` [m, rad]; it gives
        up after ``max_iterations``.

    Returns
    -------
    FittedState or None
        None where the core does not hold this system's closure, on a hand-built input
        it cannot take, and where the fit fails (no convergence, NaN).
    """
    chain = chain_of(system, system.data)
    if not chain.has_closure:
        return None
    r = guess.rotation
    heading = math.atan2(r[1, 0], r[0, 0]) if system.dim == 3 else 0.0
    try:
        status, iterations, rot, pos, heading, q_e, nu = chain.fit_state(
            list(q), list(qd), list(pose_grasps), list(rate_grasps), r, guess.position,
            heading, guess.q_e, guess.nu, float(tolerance), int(max_iterations))
    except TypeError:
        return None   # an array nanobind cannot take: the Python fit reports it
    if status != 0:
        return None
    d = system.dim
    pose = np.array([pos[0], pos[1], heading]) if d == 3 else pin.SE3(rot, pos)
    return FittedState(pose, nu[:d], q_e, nu[d:], iterations)


def compiled_projector(system: CooperativeSystem, state: SystemState,
                       points: Sequence[Array]) -> Array | None:
    """Return the internal-wrench projector ``Y`` (k, c) by the core, or None.

    :func:`coopctl.model.internal.internal_projector` with the grasps at ``points``
    (world [m], (3,) each), for a rigid object held by two full grasps at distinct
    points; None otherwise, and where ``G M_v G^T`` is singular (the Python function
    raises the error that names it).
    """
    chain = chain_of(system, system.data)
    if not chain.has_internal:
        return None
    try:
        status, y = chain.internal_projector(state.rotation, state.position, list(points))
    except TypeError:
        return None   # points nanobind cannot take: the Python function reports them
    return y if status == 0 else None
