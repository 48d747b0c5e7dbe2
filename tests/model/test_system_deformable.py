"""The closed chain with deformable objects: power balance, classes, two-step model."""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import coopctl
from coopctl.model.objects.flexible import FlexibleBody
from tests.conftest import arm_powers, config_dict, random_state, shipped, system_from

# Eigen-solves, Riccati and closed-loop figures asserted to round-off-based bounds:
# .ci/run runs these again under another BLAS kernel.
pytestmark = pytest.mark.numeric

DEFORMABLE = ["paper_flexible", "paper_articulated", "ur5_pair_beam"]


def _object_power(system: coopctl.CooperativeSystem, state: coopctl.SystemState,
                  acc: np.ndarray, qdd_e: np.ndarray) -> list[float]:
    """d/dt of the object's kinetic, gravity and elastic energy, from its body-axes
    mass matrix, first moment and elastic energy, each differentiated along qd_e by
    the 4th-order central difference (h = 1e-4: exact for paper_flexible's and the
    beam's quadratic/linear terms, ~1e-16 relative truncation for the articulated
    object's exact part kinematics, whose terms are trigonometric in q_e) -- none of
    the bias terms under test."""
    body = system.obj
    assert isinstance(body, FlexibleBody)
    sel = np.eye(6)[[0, 1, 5]] if system.dim == 3 else np.eye(6)
    tw, a6 = sel.T @ state.twist, sel.T @ acc
    rot = state.rotation
    v_b, w_b = rot.T @ tw[:3], rot.T @ tw[3:]
    eta = state.qd_e
    nu_b = np.concatenate([v_b, w_b, eta])
    nud_b = np.concatenate([rot.T @ a6[:3] - np.cross(w_b, v_b), rot.T @ a6[3:], qdd_e])
    h = 1e-4

    def rate(f: Callable[[np.ndarray], Any]) -> Any:
        q = state.q_e
        return (8 * (f(q + h * eta) - f(q - h * eta)) - (f(q + 2 * h * eta)
                                                           - f(q - 2 * h * eta))) / (12 * h)

    mdot = rate(body.body_mass_matrix)
    m_b = body.body_mass_matrix(state.q_e)
    kinetic = [float(nu_b @ m_b @ nud_b), float(0.5 * nu_b @ mdot @ nu_b)]
    m = body.rigid_inertia()[0]
    s = body.first_moment(state.q_e)
    sdot = rate(body.first_moment)
    g = system.gravity
    gravity = [-m * float(g @ tw[:3]), -float(g @ np.cross(tw[3:], rot @ s)),
               -float(g @ rot @ sdot)]
    elastic = [float(rate(body.elastic_energy))]
    return kinetic + gravity + elastic


@pytest.mark.parametrize("name", DEFORMABLE)
def test_power_balance_with_elastic_motion(name: str) -> None:
    """dE/dt (kinetic + gravity + elastic, arms and object) = tau . qd_a -
    qd_e^T D_ee qd_e at random states with q_e, qd_e non-zero, relative to the terms:
    to 1e-9, or 0.1 eps cond(M_sys) where the system matrix is ill-conditioned.
    Measured worst: paper_flexible 1.5e-10 (default OpenBLAS kernel), 2.6e-10
    (Prescott), 2.7e-10 (SandyBridge), i.e. at most 1.3% of eps cond(M_sys) = 2.1e-8,
    so its bound is 2.1e-9 (7x); paper_articulated and ur5_pair_beam 3.6e-13 at most
    (their bound 1e-9).  A missing or wrong power term shows at 1e-6 or more."""
    system = shipped(name)
    body = system.obj
    assert isinstance(body, FlexibleBody)
    rng = np.random.default_rng(17)
    for _ in range(15):
        state = random_state(system, rng, speed=0.5)
        tau = 10 * rng.normal(size=system.n_actuated)
        res = system.direct_dynamics(state, tau)
        terms = arm_powers(system, state, res.joint_accelerations)
        terms += _object_power(system, state, res.object_acceleration, res.elastic_acceleration)
        dissipation = float(state.qd_e @ body.damping @ state.qd_e)
        qd_a = np.concatenate([qd[np.array(a.actuated)] for qd, a in
                               zip(state.arm_qd, system.arms, strict=True)])
        power = float(tau @ qd_a)
        scale = sum(abs(t) for t in terms) + abs(power) + dissipation
        rel = max(1e-9, 0.1 * np.finfo(float).eps * np.linalg.cond(system.terms(state).M_sys))
        assert abs(sum(terms) - (power - dissipation)) <= rel * scale


def test_classes_and_dimensions() -> None:
    flex = shipped("paper_flexible")
    assert flex.object_class == "flexible"
    assert flex.terms(flex.nominal_state).W_s.shape == (25, 3)
    art = shipped("paper_articulated")
    cls, rank, _ = art.classify()
    assert cls == "articulated" and rank == 6
    assert art.terms(art.nominal_state).W_s.shape == (6, 6)
    assert shipped("paper_rigid").object_class == "rigid"
    assert shipped("ur5_pair_beam").object_class == "flexible"


_SET = settings(max_examples=15, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@_SET
@given(seed=st.integers(0, 2**32 - 1))
def test_articulated_round_trip_imposes_elastic_accelerations(seed: int) -> None:
    """ID(Vdot_p, qdd_e) then DD recovers both (1e-9 relative): W_s is square."""
    system = shipped("paper_articulated")
    rng = np.random.default_rng(seed)
    state = random_state(system, rng)
    acc, qdd = rng.normal(size=3), 10 * rng.normal(size=3)
    tau = system.inverse_dynamics(state, acc, elastic_acceleration=qdd)
    res = system.direct_dynamics(state, tau)
    np.testing.assert_allclose(res.object_acceleration, acc, atol=1e-9 * np.abs(acc).max())
    np.testing.assert_allclose(res.elastic_acceleration, qdd, atol=1e-9 * np.abs(qdd).max())
    # Zero elastic acceleration imposed: vibration cancelled at this instant.
    tau0 = system.inverse_dynamics(state, acc, elastic_acceleration=np.zeros(3))
    assert np.abs(system.direct_dynamics(state, tau0).elastic_acceleration).max() < 1e-9


@_SET
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(["paper_flexible",
                                                             "ur5_pair_beam"]))
def test_flexible_two_step_round_trip(seed: int, name: str) -> None:
    """ID through the reduced model (eqs. 27-31), then DD: Vdot_p back, and DD's
    elastic accelerations equal eq. 27's back-substitution.

    Tolerance: the forward-error bound of a backward-stable SPD solve,
    eps cond(M_sys) |nudot| (measured: at most 2% of it; 4e-9 relative to the terms
    of eq. 28 that cancel for paper_flexible, 2e-13 for ur5_pair_beam).  The flexible
    inverse is ill-conditioned by physics.  With 22 modes the
    strip's apparent mass at the grasp is small, so arm 1's torque mostly accelerates
    its own links and the local bending: at paper_flexible's nominal pose
    sigma_min(A^-1 J_sys^-T) = 7e-6 and holding the strip takes ~8e5 N m (the rigid
    bar: 90-140 N m), and eq. 28 cancels about five digits."""
    system = shipped(name)
    rng = np.random.default_rng(seed)
    state = random_state(system, rng)
    acc = rng.normal(size=system.dim)
    tm = system.terms(state)
    tau = system.inverse_dynamics(state, acc, terms=tm)
    res = system.direct_dynamics(state, tau, tm)
    red = system.reduced_model(state, tm)
    nudot = np.concatenate([res.object_acceleration, res.elastic_acceleration])
    bound = np.finfo(float).eps * np.linalg.cond(tm.M_sys) * np.linalg.norm(nudot)
    assert np.linalg.norm(res.object_acceleration - acc) <= bound
    qdd = red.elastic_acceleration(acc, tau)
    assert np.linalg.norm(res.elastic_acceleration - qdd) <= bound
    # The reduced inertia is symmetric positive definite (the paper solves with it).
    assert np.linalg.eigvalsh(red.A)[0] > 0


def test_reduced_model_reproduces_direct_dynamics() -> None:
    """A Vdot_p + c = J_sys^-T tau for DD's Vdot_p at moderate torques, 1e-9 relative to
    the largest term; and eq. 30 in the paper's explicit form agrees with the
    Cholesky-based evaluation to the cancellation it suffers (1e-6 of its terms)."""
    system = shipped("paper_flexible")
    rng = np.random.default_rng(8)
    state = random_state(system, rng)
    tau = 20 * rng.normal(size=3)
    tm = system.terms(state)
    red = system.reduced_model(state, tm)
    acc = system.direct_dynamics(state, tau, tm).object_acceleration
    lhs, rhs = red.A @ acc + red.c, red.J_sys_invT @ tau
    scale = max(np.abs(red.A @ acc).max(), np.abs(red.c).max(), np.abs(rhs).max())
    np.testing.assert_allclose(lhs, rhs, atol=1e-9 * scale)
    d = 3
    m = tm.M_sys
    a_re, a_ee = m[:d, d:], m[d:, d:]
    explicit = tm.W_s[:d] - a_re @ np.linalg.solve(a_ee, tm.W_s[d:])
    big = np.abs(tm.W_s[:d]).max()
    np.testing.assert_allclose(explicit, red.J_sys_invT, atol=1e-6 * big)


def test_flexible_refuses_imposed_elastic_accelerations() -> None:
    system = shipped("paper_flexible")
    with pytest.raises(coopctl.ModelError, match="cannot have its elastic accelerations imposed"):
        system.inverse_dynamics(system.nominal_state, np.zeros(3),
                                elastic_acceleration=np.zeros(22))


def test_locked_joints_clamp_the_strip() -> None:
    """All joints locked, planar grasps at both ends: the strip is clamped-clamped,
    whose bending frequencies have the same beta_n L as the free-free ones (44.30,
    122.13, 239.42 Hz).  With a converged (Craig-Bampton) basis: within 0.1%."""
    cfg = copy.deepcopy(config_dict("paper_flexible"))
    cfg["object"]["modes"] = {"basis": "craig_bampton", "count": 22}
    f = system_from(cfg).natural_frequencies(locked=True)
    np.testing.assert_allclose(f[:3], [44.30, 122.13, 239.42], rtol=1e-3)


def test_state_evaluation_cache_is_private_to_its_system() -> None:
    """``state_at`` on the Python backend keeps its grasp maps in the system's workspace
    for its ``terms``.  Same system: identical terms to the last bit with and without
    the kept evaluation.  Another system (+5 % density: other mode shapes) has its own
    workspace: it refuses the state (a state belongs to the system that made it), and
    its terms of a copy differ.  A pickled or replaced state is another object:
    evaluated afresh."""
    import dataclasses
    import pickle

    plant = dataclasses.replace(shipped("paper_flexible"), backend="python")
    data = copy.deepcopy(config_dict("paper_flexible"))
    data["backend"] = "python"
    data["object"]["material"]["density"] *= 1.05
    other = system_from(data)
    state = random_state(plant, np.random.default_rng(11))
    bare = coopctl.SystemState(state.rotation, state.position, state.twist, state.q_e,
                               state.qd_e, state.arm_q, state.arm_qd)
    assert plant.data.recall(state) is not None and plant.data.recall(bare) is None
    assert other.data.recall(state) is None
    cached, fresh = plant.terms(state), plant.terms(bare)
    for name in ("M_sys", "b_sys", "W_s"):
        np.testing.assert_array_equal(getattr(cached, name), getattr(fresh, name))
    with pytest.raises(coopctl.ConfigError, match="state: the state belongs to another system"):
        other.terms(state)
    assert not np.array_equal(plant.terms(bare).M_sys, other.terms(bare).M_sys)
    assert plant.data.recall(pickle.loads(pickle.dumps(state))) is None
    assert plant.data.recall(dataclasses.replace(state)) is None
    assert pickle.loads(pickle.dumps(state)).owner == state.owner == plant.owner_id
