"""The closed-chain model against an independent reference and exact identities."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import coopctl
from tests.conftest import CONFIGS, arm_powers, config_dict, random_state, shipped
from tests.reference.closed_chain import ReferenceChain

# Both sides are direct linear solves of well-conditioned systems
# (cond(M_sys) < 1e4 here) in double precision: 1e-8 relative leaves four
# orders of magnitude for round-off while catching any modelling error.
REF_RTOL = 1e-8


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


@pytest.mark.parametrize("name", ["paper_rigid", "ur5_pair_rigid"])
def test_direct_dynamics_matches_constrained_pinocchio_tree(name: str) -> None:
    system = shipped(name)
    ref = ReferenceChain(config_dict(name), CONFIGS)
    rng = np.random.default_rng(2015)
    worst_acc = worst_f = 0.0
    for _ in range(50):
        state = random_state(system, rng)
        tau = 20.0 * rng.normal(size=system.n_actuated)
        res = system.direct_dynamics(state, tau)
        out = ref.solve(state.rotation, state.position, state.twist,
                        list(state.arm_q), list(state.arm_qd), tau)
        # The state coopctl built closes the reference's loops to round-off.
        assert out.position_residual < 1e-10
        assert out.velocity_residual < 1e-10
        worst_acc = max(worst_acc, _rel(res.object_acceleration, out.object_acceleration))
        worst_f = max(worst_f, _rel(np.concatenate(res.grasp_wrenches),
                                    np.concatenate(out.grasp_wrenches)))
    assert worst_acc < REF_RTOL
    assert worst_f < REF_RTOL


def _power_terms(system: coopctl.CooperativeSystem, state: coopctl.SystemState,
                 res: coopctl.DirectDynamicsResult) -> tuple[float, float]:
    """dE/dt from Pinocchio (arms) and rigid-body kinematics (object), and its scale."""
    terms = arm_powers(system, state, res.joint_accelerations)
    m, com, ic = system.obj.rigid_inertia()
    sel = np.eye(6)[[0, 1, 5]] if system.dim == 3 else np.eye(6)
    tw = sel.T @ state.twist
    acc = sel.T @ res.object_acceleration
    c = state.rotation @ com
    w, wd = tw[3:], acc[3:]
    v_c = tw[:3] + np.cross(w, c)
    a_c = acc[:3] + np.cross(wd, c) + np.cross(w, np.cross(w, c))
    i_w = state.rotation @ ic @ state.rotation.T
    terms += [m * float(v_c @ a_c), float(w @ i_w @ wd), -m * float(system.gravity @ v_c)]
    return sum(terms), sum(abs(t) for t in terms)


@pytest.mark.parametrize("name", ["paper_rigid", "ur5_pair_rigid"])
def test_power_balance(name: str) -> None:
    """dE/dt of arms + object equals the actuators' power tau . qd_a (1e-9 relative)."""
    system = shipped(name)
    rng = np.random.default_rng(7)
    for _ in range(30):
        state = random_state(system, rng, speed=1.0)
        tau = 30.0 * rng.normal(size=system.n_actuated)
        res = system.direct_dynamics(state, tau)
        de_dt, scale = _power_terms(system, state, res)
        qd_a = np.concatenate([qd[np.array(a.actuated)] for qd, a in
                               zip(state.arm_qd, system.arms, strict=True)])
        power = float(tau @ qd_a)
        assert abs(de_dt - power) <= 1e-9 * max(scale, abs(power))


_SETTINGS = settings(max_examples=25, deadline=None,
                     suppress_health_check=[HealthCheck.function_scoped_fixture])


@_SETTINGS
@given(seed=st.integers(0, 2**32 - 1))
def test_inverse_of_direct_recovers_tau(rigid_system: coopctl.CooperativeSystem,
                                        seed: int) -> None:
    """ID(DD(tau)) with DD's internal wrench gives tau back: a = c here, so the
    motion part and the internal part fix tau completely (1e-9 relative)."""
    system = rigid_system
    rng = np.random.default_rng(seed)
    state = random_state(system, rng)
    tau = 20.0 * rng.normal(size=system.n_actuated)
    tm = system.terms(state)
    res = system.direct_dynamics(state, tau, tm)
    y = system.internal_wrench(state, tau, tm)
    back = system.inverse_dynamics(state, res.object_acceleration, internal_wrench=y, terms=tm)
    assert np.linalg.norm(back - tau) <= 1e-9 * np.linalg.norm(tau)
    # The motion part alone reproduces the motion: same W_s tau.
    motion = system.inverse_dynamics(state, res.object_acceleration, terms=tm)
    assert np.linalg.norm(tm.W_s @ (motion - tau)) <= 1e-9 * np.linalg.norm(tm.W_s @ tau)


@_SETTINGS
@given(seed=st.integers(0, 2**32 - 1))
def test_direct_of_inverse_recovers_acceleration_and_internal(
        rigid_system: coopctl.CooperativeSystem, seed: int) -> None:
    system = rigid_system
    rng = np.random.default_rng(seed)
    state = random_state(system, rng)
    acc = rng.normal(size=system.dim)
    k = len(system.internal_basis(state).names)
    f_int = 50.0 * rng.normal(size=k)
    tau = system.inverse_dynamics(state, acc, internal_wrench=f_int)
    res = system.direct_dynamics(state, tau)
    assert np.linalg.norm(res.object_acceleration - acc) <= 1e-9 * max(1.0, np.linalg.norm(acc))
    y = system.internal_wrench(state, tau)
    assert np.linalg.norm(y - f_int) <= 1e-9 * np.linalg.norm(f_int)


def test_paper_rigid_nominal_pose_and_class() -> None:
    system = shipped("paper_rigid")
    state = system.nominal_state
    # Benchmark page: arm 1 (2.3226, -1.8338, -0.4887), arm 2 (0.8190, 1.8338, 0.4887),
    # given to 4 decimals, hence 1e-4 rad.
    np.testing.assert_allclose(state.arm_q[0], [2.3226, -1.8338, -0.4887], atol=1e-4)
    np.testing.assert_allclose(state.arm_q[1], [0.8190, 1.8338, 0.4887], atol=1e-4)
    w_s = system.terms(state).W_s
    assert w_s.shape == (3, 6)
    cls, rank, _ = system.classify()
    assert rank == 3
    assert cls == "rigid" and system.object_class == "rigid"


def test_ur5_pair_dimensions() -> None:
    system = shipped("ur5_pair_rigid")
    assert system.terms(system.nominal_state).W_s.shape == (6, 12)
    assert system.object_class == "rigid"
    assert system.classify()[1] == 6


def test_system_matrix_is_symmetric_positive_definite(
        rigid_system: coopctl.CooperativeSystem) -> None:
    rng = np.random.default_rng(3)
    tm = rigid_system.terms(random_state(rigid_system, rng))
    np.testing.assert_allclose(tm.M_sys, tm.M_sys.T, atol=1e-12)
    assert np.linalg.eigvalsh(tm.M_sys)[0] > 0.0


def test_joint_accelerations_follow_the_object() -> None:
    """The arms' grasp-frame accelerations equal the object's at each grasp (1e-9)."""
    system = shipped("ur5_pair_rigid")
    rng = np.random.default_rng(11)
    state = random_state(system, rng)
    res = system.direct_dynamics(state, 10 * rng.normal(size=12))
    for k, arm in enumerate(system.arms):
        data = arm.model.createData()
        pin.forwardKinematics(arm.model, data, state.arm_q[k], state.arm_qd[k],
                              res.joint_accelerations[k])
        pin.updateFramePlacements(arm.model, data)
        fid = arm.model.getFrameId(arm.grasp_frame)
        a_arm = pin.getFrameClassicalAcceleration(arm.model, data, fid,
                                                  pin.LOCAL_WORLD_ALIGNED).vector
        r = data.oMf[fid].translation - state.position
        w = state.twist[3:]
        a, wd = res.object_acceleration[:3], res.object_acceleration[3:]
        a_obj = np.concatenate([a + np.cross(wd, r) + np.cross(w, np.cross(w, r)), wd])
        np.testing.assert_allclose(a_arm, a_obj, atol=1e-9 * (1 + np.abs(a_obj).max()))
