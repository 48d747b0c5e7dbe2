"""Arm terms from Pinocchio and the grasp-frame inverse kinematics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import coopctl
from tests.conftest import shipped


def test_jdot_qd_matches_finite_difference_of_jacobian() -> None:
    """Jdot qd = d/dt (J(q(t))) qd at q(t) = q + t qd; central differences, h = 1e-6:
    truncation O(h^2) ~ 1e-12, round-off ~ 1e-16 / h ~ 1e-10: tolerance 1e-7."""
    system = shipped("ur5_pair_rigid")
    arm = system.arms[0]
    rng = np.random.default_rng(0)
    q, qd = rng.uniform(-1, 1, 6), rng.normal(size=6)
    terms = coopctl.arm_terms(arm, q, qd)
    h = 1e-6
    jp, jm = arm.grasp_jacobian(q + h * qd), arm.grasp_jacobian(q - h * qd)
    fd = (jp - jm) / (2 * h) @ qd
    # With qdd = 0, d/dt (J qd) is the classical acceleration of the frame origin.
    np.testing.assert_allclose(terms.Jdot_qd, fd, atol=1e-7)


def test_bias_is_rnea_at_zero_acceleration() -> None:
    arm = shipped("paper_rigid").arms[1]
    q, qd = np.array([0.4, 1.2, -0.3]), np.array([0.5, -1.0, 2.0])
    t = coopctl.arm_terms(arm, q, qd)
    data = arm.model.createData()
    qdd = np.array([0.1, 0.2, -0.3])
    np.testing.assert_allclose(t.A @ qdd + t.c, pin.rnea(arm.model, data, q, qd, qdd),
                               atol=1e-12)


def test_closed_form_ik_agrees_with_newton() -> None:
    system = shipped("paper_rigid")
    arm = system.arms[0]
    target = pin.SE3(pin.utils.rotate("z", 0.2), np.array([0.25, 0.62, 0.0]))
    q_cf = coopctl.solve_ik(arm, target, np.array([0, 1, 5]))
    assert q_cf[1] < 0  # elbow branch honoured
    newton = coopctl.Arm(arm.name, arm.model, arm.grasp_frame, arm.actuated,
                         coopctl.IKSettings(method="newton", q_init=tuple(q_cf + 0.05)))
    q_n = coopctl.solve_ik(newton, target, np.array([0, 1, 5]))
    np.testing.assert_allclose(q_n, q_cf, atol=1e-10)
    placed = arm.grasp_placement(q_cf)
    np.testing.assert_allclose(placed.translation, target.translation, atol=1e-14)


def test_state_velocities_are_consistent() -> None:
    """J_i qd_i equals the object's twist at grasp i (world axes), 1e-12."""
    system = shipped("ur5_pair_rigid")
    twist = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.2])
    state = system.state_at(system.nominal_pose, twist)
    for k, arm in enumerate(system.arms):
        v_arm = arm.grasp_jacobian(state.arm_q[k]) @ state.arm_qd[k]
        r = arm.grasp_placement(state.arm_q[k]).translation - state.position
        v_obj = np.concatenate([twist[:3] + np.cross(twist[3:], r), twist[3:]])
        np.testing.assert_allclose(v_arm, v_obj, atol=1e-12)
