"""Linearisation of the closed chain and the LQR design on it."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg as sla

import coopctl
from coopctl.lqr import (
    Linearization,
    design_discrete_lqr,
    design_lqr,
    linearize,
    uncontrollable_modes,
)
from coopctl.plant import static_equilibrium
from tests.conftest import config_dict, shipped, system_from


@pytest.mark.parametrize("name", ["paper_flexible", "paper_articulated"])
def test_linearisation_has_the_natural_frequencies(name: str) -> None:
    """Gravity off, zero torque, at rest: the eigenvalues of A are +-i 2 pi f for the
    closed chain's natural frequencies (an independent eigenproblem on K_ee and M_sys)
    plus the zero ones of the free mechanism.  Central differences with step 1e-6:
    1e-6 relative."""
    cfg = config_dict(name)
    cfg["gravity"] = [0.0, 0.0, 0.0]
    cfg["object"]["damping"] = {"ratio": 0.0}
    system = system_from(cfg)
    lin = linearize(system, system.nominal_state, np.zeros(system.n_actuated))
    lam = np.linalg.eigvals(lin.A)
    f = np.sort(np.abs(lam.imag[lam.imag > 1e-3])) / (2 * np.pi)
    np.testing.assert_allclose(f, system.natural_frequencies(), rtol=1e-6)
    # d rigid-mechanism pairs at zero.
    assert int(np.sum(np.abs(lam) < 1e-3)) == 2 * system.dim


def test_input_matrix_is_the_direct_dynamics() -> None:
    """B dtau is the change of acceleration a torque change makes (exact, 1e-9)."""
    system = shipped("paper_articulated")
    tau, eq = static_equilibrium(system, system.nominal_pose)
    lin = linearize(system, eq, tau)
    dtau = np.array([1.0, -2.0, 0.5, 0.3, 0.0, -1.0])
    r0 = system.direct_dynamics(eq, tau)
    r1 = system.direct_dynamics(eq, tau + dtau)
    acc = np.concatenate([r1.object_acceleration - r0.object_acceleration,
                          r1.elastic_acceleration - r0.elastic_acceleration])
    np.testing.assert_allclose(lin.B[6:] @ dtau, acc, atol=1e-9 * np.abs(acc).max())


def test_lqr_stabilises_the_model() -> None:
    """At paper_flexible's static equilibrium the free mechanism is unstable (a real
    eigenvalue > 0: arm 2 is passive); the LQR on pose, twist and 4 modes makes every
    closed-loop pole of the linear model stable."""
    cfg = config_dict("paper_flexible")
    cfg["object"]["modes"]["count"] = 4
    system = system_from(cfg)
    tau, eq = static_equilibrium(system, system.nominal_pose)
    lin = linearize(system, eq, tau)
    assert np.linalg.eigvals(lin.A).real.max() > 0.1
    design = design_lqr(lin, pose_weight=1e4, velocity_weight=10.0, elastic_weight=30.0,
                        torque_weight=1e-3)
    assert design.K.shape == (3, 14)
    assert design.closed_loop_poles.real.max() < 0
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(lin.A - lin.B @ design.K)),
                               np.sort_complex(design.closed_loop_poles), rtol=1e-6)


def test_uncontrollable_mode_is_named() -> None:
    """Two oscillators (10 and 20 Hz), the torque moves only the first: weighting the
    second is refused with its frequency."""
    w1, w2 = 2 * np.pi * 10, 2 * np.pi * 20
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2, 0], a[3, 1] = -w1**2, -w2**2
    b = np.array([[0.0], [0.0], [1.0], [0.0]])
    lin = Linearization(a, b, shipped("paper_rigid").nominal_state, np.zeros(1), 0, 2)
    assert uncontrollable_modes(lin, np.ones(4)) == [20.0]
    with pytest.raises(coopctl.ModelError, match=r"modes at \[20\.0\] Hz are uncontrollable"):
        design_lqr(lin, 0.0, 0.0, 1.0, 1.0)
    # Weighting only the controllable mode designs fine.
    assert design_lqr(lin, 0.0, 0.0, 1.0, 1.0, modes=[0]).K.shape == (1, 4)


def test_bad_lqr_weights() -> None:
    lin = Linearization(np.zeros((2, 2)), np.ones((2, 1)), shipped("paper_rigid").nominal_state,
                        np.zeros(1), 1, 0)
    with pytest.raises(coopctl.ConfigError,
                       match=r"controller\.lqr\.pose_weight: must be >= 0"):
        design_lqr(lin, -1.0, 0.0, 0.0, 1.0)
    with pytest.raises(coopctl.ConfigError,
                       match=r"controller\.lqr\.torque_weight: must be > 0"):
        design_lqr(lin, 1.0, 0.0, 0.0, 0.0)
    with pytest.raises(coopctl.ConfigError, match=r"controller\.lqr\.modes: mode indices"):
        design_lqr(lin, 1.0, 0.0, 0.0, 1.0, modes=[3])


def _oscillator_lin() -> Linearization:
    """One 10 Hz oscillator (d = 0, N = 1) driven by one input: a minimal design model."""
    w = 2 * np.pi * 10.0
    a = np.array([[0.0, 1.0], [-w**2, -0.1]])
    b = np.array([[0.0], [1.0]])
    return Linearization(a, b, shipped("paper_rigid").nominal_state, np.zeros(1), 0, 1)


def test_discrete_lqr_plain_is_dlqr_on_the_zoh_model() -> None:
    """rate_weight = 0: K_x equals python-control's dlqr on the exact ZOH discretisation
    (an independent expm here, 1e-9 relative), K_u = I, so u_k = -K_x dx_k; the
    damping ratio of the oscillator rises above its open-loop 0.0008."""
    lin = _oscillator_lin()
    dt = 1e-3
    design = design_discrete_lqr(lin, dt, 0.0, 0.0, 1.0, 1e-4)
    big = sla.expm(np.block([[lin.A, lin.B], [np.zeros((1, 3))]]) * dt)
    k, _, _ = control.dlqr(big[:2, :2], big[:2, 2:], np.diag([(2 * np.pi * 10) ** 2, 1.0]),
                           1e-4 * np.eye(1))
    np.testing.assert_allclose(design.K_x, k, rtol=1e-9)
    np.testing.assert_array_equal(design.K_u, np.eye(1))
    dx = np.array([1e-3, 0.0])
    np.testing.assert_allclose(design.update(dx, np.array([5.0])), -design.K_x @ dx)
    _, zeta = design.modal_damping()
    assert zeta.min() > 0.0008


def test_discrete_lqr_rate_and_integral_augmentations() -> None:
    """rate_weight > 0: the closed loop of the augmented model [x; u] with
    u_k = (I - K_u) u_{k-1} - K_x x_k has the returned poles, all inside the unit
    circle; integral_weight > 0 adds d columns to K_x (here d = 3 on paper_flexible's
    4-coordinate model)."""
    lin = _oscillator_lin()
    dt = 1e-3
    design = design_discrete_lqr(lin, dt, 0.0, 0.0, 1.0, 1e-4, rate_weight=1e-2)
    big = sla.expm(np.block([[lin.A, lin.B], [np.zeros((1, 3))]]) * dt)
    a_d, b_d = big[:2, :2], big[:2, 2:]
    closed = np.block([[a_d - b_d @ design.K_x, b_d @ (np.eye(1) - design.K_u)],
                       [-design.K_x, np.eye(1) - design.K_u]])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(closed)),
                               np.sort_complex(design.closed_loop_poles), rtol=1e-8)
    assert np.abs(design.closed_loop_poles).max() < 1.0
    cfg = config_dict("paper_flexible")
    cfg["object"]["modes"] = {"basis": "craig_bampton", "count": 4}
    system = system_from(cfg)
    tau, eq = static_equilibrium(system, system.nominal_pose)
    lin_f = linearize(system, eq, tau)
    with_integral = design_discrete_lqr(lin_f, dt, 10.0, 0.1, 1e3, 1e-3, 0.3,
                                        integral_weight=1e3)
    assert with_integral.K_x.shape == (3, 14 + 3)
    assert np.abs(with_integral.closed_loop_poles).max() < 1.0
    only_first = design_discrete_lqr(lin_f, dt, 10.0, 0.1, 1e3, 1e-3, 0.3, modes=[0])
    assert only_first.K_x.shape == (3, 14)
    with pytest.raises(coopctl.ConfigError, match=r"controller\.lqr\.rate_weight"):
        design_discrete_lqr(lin, dt, 0.0, 0.0, 1.0, 1e-4, rate_weight=-1.0)
    with pytest.raises(coopctl.ConfigError, match=r"controller\.lqr\.integral_weight"):
        design_discrete_lqr(lin, dt, 0.0, 0.0, 1.0, 1e-4, integral_weight=-1.0)
    with pytest.raises(coopctl.ConfigError, match=r"controller\.rate"):
        design_discrete_lqr(lin, 0.0, 0.0, 0.0, 1.0, 1e-4)
