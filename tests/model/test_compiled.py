"""The compiled core (coopctl.model._core) against the Python backend it re-implements.

Both evaluate the same formulas (coopctl/model/terms.py, direct_dynamics.py) in
another order of floating-point operations, with another Cholesky (Eigen's LLT
against LAPACK's potrf) and LU (Eigen's against gesv), so they agree to round-off,
not to the bit.  Every comparison is normwise: ``|x_c - x_p| / |x_p|`` over the whole
vector or matrix, the measure a backward-stable solve bounds by a multiple of
``cond * eps``.  The arms' terms come from the same Pinocchio algorithms in the same
library and agree to the bit.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

import coopctl
from coopctl.errors import (
    ConfigError,
    DimensionError,
    SingularConfigurationError,
    SingularSystemError,
)
from coopctl.model import compiled
from coopctl.model.arms import arm_terms
from coopctl.model.state import SystemState
from tests.conftest import backend_pair, random_pose, random_state, shipped, skip_without_the_core

CONFIGS = ["paper_rigid", "paper_articulated", "paper_flexible", "three_arm_spatial",
           "ur5_pair_rigid", "ur5_pair_beam"]
#: Largest normwise deviation accepted between the backends: the issue's bar.  Measured
#: over five seeded moving states per config, on the default OpenBLAS kernel and on
#: Prescott with one thread (the larger of the two): the terms at most 5.0e-15 (b_sys
#: of ur5_pair_beam), the solves of the rigid and articulated configs at most 1.8e-14
#: (paper_articulated's grasp wrenches), ur5_pair_beam's 1.5e-13 (grasp wrenches).
TOL = 1e-12
#: Where M_sys is ill-conditioned (paper_flexible: cond 9.1e7, its stiff modes' mass),
#: two backward-stable solves of the same system differ by up to about cond * eps: the
#: Python backend's own LU solve and an SVD least-squares solve of its terms differ by
#: 1.9e-10 at the first state, the backends by 3.0e-10 (nudot).  The solve-derived
#: quantities (nudot, grasp wrenches, joint accelerations) are held to 10 times that
#: floor, measured per state, or TOL.
FLOOR_FACTOR = 10.0
#: Inverse dynamics of the deformable configs (the two-step solution, eqs. 27-31, with
#: ill-conditioned elastic rows): measured 2.4e-9 (paper_flexible) and 7.1e-11
#: (ur5_pair_beam); bounds 20 and 7 times that.
INVERSE_TOL = {"paper_flexible": 5e-8, "ur5_pair_beam": 5e-10}


def _floor(system: coopctl.CooperativeSystem, state: SystemState, tau: np.ndarray) -> float:
    """Normwise deviation of the Python backend's LU solve (LAPACK gesv) from an SVD solve of the
    same terms: the conditioning floor of ``nudot`` at ``state``."""
    tm = system.terms(state)
    rhs = tm.W_s @ tau - tm.b_sys
    chol = np.linalg.solve(tm.M_sys, rhs)
    svd = np.linalg.lstsq(tm.M_sys, rhs, rcond=None)[0]
    return float(np.linalg.norm(chol - svd) / np.linalg.norm(svd))


def _rel(a: object, b: object) -> float:
    """Normwise relative deviation of ``a`` from ``b`` (arrays or tuples of them)."""
    x = np.concatenate([np.ravel(v) for v in (a if isinstance(a, tuple) else (a,))])
    y = np.concatenate([np.ravel(v) for v in (b if isinstance(b, tuple) else (b,))])
    return float(np.linalg.norm(x - y) / np.linalg.norm(y))


@pytest.fixture(autouse=True)
def _needs_the_core() -> None:
    """These tests need the core (tests/conftest.py: skip_without_the_core)."""
    skip_without_the_core()


_pair = backend_pair


def test_the_core_is_built_and_matches_the_installed_pinocchio() -> None:
    """The README's install builds the core (CI shows it here), against this Pinocchio."""
    core, why = compiled.core_status()
    assert core is not None, why
    import pinocchio as pin

    assert core.pinocchio_version == pin.__version__
    assert shipped("paper_rigid").uses_compiled  # backend: auto picks it


@pytest.mark.numeric
@pytest.mark.parametrize("name", CONFIGS)
def test_backends_agree_at_random_moving_states(name: str) -> None:
    """Terms, direct dynamics (object and elastic accelerations, grasp wrenches, joint
    accelerations) and inverse-dynamics torques, at five seeded random moving states
    (random pose, twist, and for a deformable object every mode excited)."""
    fast, ref = _pair(name)
    rng = np.random.default_rng(17)
    worst: dict[str, float] = {}
    for _ in range(5):
        pose = random_pose(ref, rng)
        st = random_state(ref, rng)
        args = (pose, st.twist, st.q_e, st.qd_e)
        s_f, s_p = fast.state_at(*args), ref.state_at(*args)
        t_f, t_p = fast.terms(s_f), ref.terms(s_p)
        for field in TERM_FIELDS:
            worst[field] = max(worst.get(field, 0.0),
                               _rel(getattr(t_f, field), getattr(t_p, field)))
        tau = 10.0 * rng.normal(size=ref.n_actuated)
        d_f, d_p = fast.direct_dynamics(s_f, tau), ref.direct_dynamics(s_p, tau)
        solve_tol = max(TOL, FLOOR_FACTOR * _floor(ref, s_p, tau))
        for key, a, b in (
            ("nudot", (d_f.object_acceleration, d_f.elastic_acceleration),
             (d_p.object_acceleration, d_p.elastic_acceleration)),
            ("grasp_wrenches", d_f.grasp_wrenches, d_p.grasp_wrenches),
            ("joint_accelerations", d_f.joint_accelerations, d_p.joint_accelerations),
        ):
            dev = _rel(a, b)
            worst[key] = max(worst.get(key, 0.0), dev)
            assert dev <= solve_tol, f"{name}: {key} differs by {dev:.3g} > {solve_tol:.3g}"
        # The same solve from given terms equals the one-call solve to the bit.
        d_g = fast.direct_dynamics(s_f, tau, t_f)
        for a, b in ((d_g.object_acceleration, d_f.object_acceleration),
                     (d_g.elastic_acceleration, d_f.elastic_acceleration),
                     *zip(d_g.grasp_wrenches, d_f.grasp_wrenches, strict=True),
                     *zip(d_g.joint_accelerations, d_f.joint_accelerations, strict=True)):
            assert np.array_equal(a, b)
        acc = rng.normal(size=ref.dim)
        el = rng.normal(size=ref.n_elastic) if name == "paper_articulated" else None
        dev = _rel(fast.inverse_dynamics(s_f, acc, el), ref.inverse_dynamics(s_p, acc, el))
        worst["inverse_tau"] = max(worst.get("inverse_tau", 0.0), dev)
        assert dev <= INVERSE_TOL.get(name, TOL), f"{name}: inverse torques differ by {dev:.3g}"
    print(f"\n{name}: " + ", ".join(f"{k} {v:.2g}" for k, v in worst.items()))
    bad = {k: v for k, v in worst.items() if k in TERM_FIELDS and not v <= TOL}
    assert not bad, f"{name}: terms differ beyond {TOL:g}: {bad} (all: {worst})"


TERM_FIELDS = ("M_sys", "b_sys", "W_s", "W_L", "A_x", "c_x", "h_L", "Ja_invT", "M_o", "b_o",
               "J", "Jdot_qd", "transports", "grasp_points")


@pytest.mark.parametrize("name", ["paper_rigid", "ur5_pair_rigid"])
def test_the_cores_arm_terms_are_pinocchios(name: str) -> None:
    """The core's copy of each arm model (Model.saveToString) gives the Python bindings'
    A, c, J and Jdot qd, at random moving states.

    c and J exactly: the same ``nonLinearEffects`` and frame Jacobian.  The core takes
    three passes where Python takes five (src/core/chain.cpp, ``eval_arm``), so two
    differ by round-off: A comes from ``crba`` in the WORLD convention (Python's is
    LOCAL), 2.7e-16 relative measured, bound 2e-15; Jdot qd is the acceleration at
    ddq = 0 that nonLinearEffects' ``a_gf`` gives with gravity added back, a few eps
    times |g| off ``forwardKinematics(q, qd, 0)``'s: 3.1e-15 of 1 + max|Jdot qd|
    measured (both kernels), bound 3e-14.
    """
    fast, _ = _pair(name)
    chain = compiled.chain_of(fast, fast.data)
    rng = np.random.default_rng(3)
    for i, arm in enumerate(fast.arms):
        q, qd = rng.normal(size=arm.n_joints), rng.normal(size=arm.n_joints)
        a, c, jac, jdot = chain.arm_terms(i, q, qd)
        ref = arm_terms(arm, q, qd)
        assert np.array_equal(c, ref.c)
        assert np.array_equal(jac, ref.J)
        assert np.abs(a - ref.A).max() <= 2e-15 * np.abs(ref.A).max()
        assert np.abs(jdot - ref.Jdot_qd).max() <= 3e-14 * (1 + np.abs(ref.Jdot_qd).max())
        assert np.abs(ref.Jdot_qd).max() > 0.1   # a moving state: the term is not zero


def test_a_singular_grasp_is_named_as_on_the_python_backend() -> None:
    """Arm 'left' stretched straight (q2 = 0, singular grasp Jacobian): both backends
    raise SingularConfigurationError naming the arm."""
    fast, ref = _pair("paper_rigid")
    good = ref.nominal_state
    straight = [np.array(q, dtype=float) for q in good.arm_q]
    straight[0][1:] = 0.0
    errors = []
    for system in (fast, ref):
        state = SystemState(good.rotation, good.position, good.twist, good.q_e, good.qd_e,
                            tuple(straight), good.arm_qd)
        with pytest.raises(SingularConfigurationError) as info:
            system.terms(state)
        errors.append(info.value)
    assert errors[0].arm == errors[1].arm == fast.arms[0].name
    assert errors[0].condition_number > fast.max_jacobian_condition


def test_the_backend_setting() -> None:
    """``backend`` chooses; a bad name is a named ConfigError before anything runs."""
    system = shipped("paper_rigid")
    assert not dataclasses.replace(system, backend="python").uses_compiled
    with pytest.raises(ConfigError) as info:
        dataclasses.replace(system, backend="fortran")
    assert info.value.field == "backend"
    cfg = coopctl.parse_config({**_config("paper_rigid"), "backend": "python"})
    assert cfg.backend == "python"
    with pytest.raises(ConfigError) as info:
        coopctl.parse_config({**_config("paper_rigid"), "backend": "fast"})
    assert info.value.field == "backend"


def test_without_the_core_auto_falls_back_and_compiled_says_why(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the core is not built: ``auto`` runs on Python, ``compiled`` is an error
    that names what is missing and both ways on."""
    why = "the compiled core coopctl.model._core is not built (test)"
    monkeypatch.setattr(compiled, "core_status", lambda: (None, why))
    system = shipped("paper_rigid")
    compiled._warn_once.cache_clear()
    with pytest.warns(RuntimeWarning, match="Python backend"):
        assert not dataclasses.replace(system, backend="auto").uses_compiled
    compiled._warn_once.cache_clear()
    with pytest.raises(ConfigError) as info:
        dataclasses.replace(system, backend="compiled")
    assert info.value.field == "backend"
    assert why in str(info.value) and "backend: python" in str(info.value)


@pytest.mark.parametrize("error", [ModuleNotFoundError, OSError])
def test_an_unusable_core_is_named_with_the_fix(monkeypatch: pytest.MonkeyPatch,
                                               error: type[Exception]) -> None:
    """The reason core_status gives when the module is missing (not built) or does not
    load (built against libraries that changed since); ``auto`` warns of the latter."""
    import importlib

    def missing(name: str) -> object:
        raise error(f"cannot load '{name}'")

    compiled.core_status.cache_clear()
    monkeypatch.setattr(importlib, "import_module", missing)
    try:
        core, why = compiled.core_status()
    finally:
        compiled.core_status.cache_clear()
    assert core is None
    assert "pip install -c constraints.txt -e ." in why
    if error is ModuleNotFoundError:
        assert "C++17 compiler" in why
    else:
        assert "does not load" in why and "built against" in why
    monkeypatch.setattr(compiled, "core_status", lambda: (None, why))
    compiled._warn_once.cache_clear()
    with pytest.warns(RuntimeWarning, match="Python backend"):
        assert compiled.resolve_backend("auto") == "python"
    compiled._warn_once.cache_clear()


def test_errors_on_the_compiled_path_are_the_python_backends() -> None:
    """A wrong-size external force, a system matrix that is not positive definite (given
    terms) and a singular grasp in direct_dynamics: the same coopctl error either way."""
    fast, ref = _pair("paper_rigid")
    tau = np.zeros(ref.n_actuated)
    for system in (fast, ref):
        state = system.nominal_state
        with pytest.raises(DimensionError) as info:
            system.direct_dynamics(state, tau, None, np.ones(1))
        assert info.value.name == "external"
        tm = system.terms(state)
        bad = dataclasses.replace(tm, M_sys=-tm.M_sys)
        with pytest.raises(SingularSystemError):
            system.direct_dynamics(state, tau, bad)
        straight = [np.array(q, dtype=float) for q in state.arm_q]
        straight[0][1:] = 0.0
        hand = SystemState(state.rotation, state.position, state.twist, state.q_e,
                           state.qd_e, tuple(straight), state.arm_qd)
        with pytest.raises(SingularConfigurationError):
            system.direct_dynamics(hand, tau)


def test_a_used_system_and_workspace_pickle_and_copy() -> None:
    """The core's chain lives in the workspace and is remade after pickling or copying; an
    unpickled system chooses its backend again."""
    fast, _ = _pair("paper_flexible")
    state = fast.nominal_state
    tau = np.zeros(fast.n_actuated)
    before = fast.direct_dynamics(state, tau)
    assert fast.data.core is not None
    again = pickle.loads(pickle.dumps(fast))
    assert again.uses_compiled and again.data.core is None
    ws = copy.deepcopy(fast.data)
    assert ws.core is None and pickle.loads(pickle.dumps(fast.data)).core is None
    st = again.state_at(again.nominal_pose)
    after = again.direct_dynamics(st, tau)
    assert np.array_equal(after.object_acceleration, before.object_acceleration)


def _config(name: str) -> dict[str, object]:
    from tests.conftest import config_dict

    return config_dict(name)


def test_direct_results_own_their_memory_and_huge_torques_pass() -> None:
    """The core writes each direct solution into a new array: a later call leaves an
    earlier result as it was.  Torques of 1e160 N m (whose squares overflow) are
    finite and solved, to 1e-12 of the largest entry as any torque; an infinite one
    is named."""
    fast, ref = _pair("paper_rigid")
    state = fast.nominal_state
    tau = np.array([1.0, -2.0, 0.5, 3.0, 0.0, -1.0])[: fast.n_actuated]
    first = fast.direct_dynamics(state, tau)
    kept = [np.array(first.object_acceleration), *map(np.array, first.grasp_wrenches),
            *map(np.array, first.joint_accelerations)]
    fast.direct_dynamics(state, -5.0 * tau)
    now = [first.object_acceleration, *first.grasp_wrenches, *first.joint_accelerations]
    assert all(np.array_equal(a, b) for a, b in zip(kept, now, strict=True))
    huge = np.full(fast.n_actuated, 1e160)
    big_f = fast.direct_dynamics(state, huge).object_acceleration
    big_p = ref.direct_dynamics(ref.nominal_state, huge).object_acceleration
    assert np.all(np.isfinite(big_f))
    assert np.abs(big_f - big_p).max() <= 1e-12 * np.abs(big_p).max()
    with pytest.raises(ConfigError, match=r"tau: entries \[0\] are NaN or infinite"):
        fast.direct_dynamics(state, np.r_[np.inf, huge[1:]])
    # The same on the other compiled paths: given terms, and an object whose terms
    # come from Python (paper_articulated).
    given = fast.direct_dynamics(state, huge, fast.terms(state)).object_acceleration
    assert np.array_equal(given, big_f)
    art, art_ref = _pair("paper_articulated")
    tau_a = np.full(art.n_actuated, 1e160)
    a_f = art.direct_dynamics(art.nominal_state, tau_a).object_acceleration
    a_p = art_ref.direct_dynamics(art_ref.nominal_state, tau_a).object_acceleration
    assert np.abs(a_f - a_p).max() <= 1e-12 * np.abs(a_p).max()
    with pytest.raises(ConfigError, match=r"tau: entries \[1\] are NaN or infinite"):
        art.direct_dynamics(art.nominal_state, np.r_[tau_a[:1], np.nan, tau_a[2:]])


def test_direct_dynamics_reads_the_state_as_it_is_given() -> None:
    """The core reads the state's arrays and ``tau`` by the buffer protocol, strides and
    all.  A strided view, a list of torques, integer torques and a float32 state give
    the numbers of the float64 call to the bit; a wrong ``tau`` and a state whose arrays
    are not 1-D are named."""
    fast, _ = _pair("ur5_pair_rigid")
    rng = np.random.default_rng(3)
    state = fast.state_at(fast.nominal_pose, 0.2 * rng.normal(size=fast.dim))
    tau = np.round(10.0 * rng.normal(size=fast.n_actuated))
    want = fast.direct_dynamics(state, tau)

    def same(res: coopctl.DirectDynamicsResult) -> bool:
        return (np.array_equal(res.object_acceleration, want.object_acceleration)
                and all(np.array_equal(a, b) for a, b in zip(
                    res.joint_accelerations + res.grasp_wrenches,
                    want.joint_accelerations + want.grasp_wrenches, strict=True)))

    strided = SystemState(np.asfortranarray(state.rotation), state.position,
                          np.repeat(state.twist, 2)[::2], state.q_e, state.qd_e,
                          tuple(np.repeat(q, 3)[::3] for q in state.arm_q), state.arm_qd)
    assert same(fast.direct_dynamics(strided, tau))
    assert same(fast.direct_dynamics(state, tau.tolist()))
    assert same(fast.direct_dynamics(state, tau.astype(int)))
    # float32: the same numbers as float64 arrays holding the float32 values.
    f32 = [a.astype(np.float32) for a in (state.rotation, state.twist)]
    q32 = tuple(q.astype(np.float32) for q in state.arm_q)
    low = SystemState(f32[0], state.position, f32[1], state.q_e, state.qd_e, q32,
                      state.arm_qd)
    up = SystemState(f32[0].astype(float), state.position, f32[1].astype(float),
                     state.q_e, state.qd_e, tuple(q.astype(float) for q in q32),
                     state.arm_qd)
    a, b = fast.direct_dynamics(low, tau), fast.direct_dynamics(up, tau)
    assert np.array_equal(a.object_acceleration, b.object_acceleration)
    assert np.array_equal(a.joint_accelerations[1], b.joint_accelerations[1])
    # Unaligned float64 (fields of a packed record) and big-endian arrays.
    rec = np.zeros(1, dtype=[("flag", "u1"), ("tau", "f8", (tau.size,)),
                             ("twist", "f8", (fast.dim,))])
    rec["tau"][0], rec["twist"][0] = tau, state.twist
    assert not rec["tau"][0].flags.aligned
    packed = SystemState(state.rotation, state.position, rec["twist"][0], state.q_e,
                         state.qd_e, state.arm_q, state.arm_qd)
    assert same(fast.direct_dynamics(packed, rec["tau"][0]))
    assert same(fast.direct_dynamics(state, tau.astype(">f8")))
    with pytest.raises(DimensionError) as info:
        fast.direct_dynamics(state, tau[:-1])
    assert info.value.name == "tau"
    flat = SystemState(state.rotation, state.position, state.twist[None, :], state.q_e,
                       state.qd_e, state.arm_q, state.arm_qd)
    flat_r = SystemState(state.rotation.reshape(-1), state.position, state.twist,
                         state.q_e, state.qd_e, state.arm_q, state.arm_qd)
    for bad in (flat, flat_r):
        with pytest.raises(ConfigError, match="state: its twist, q_e, qd_e and joint "
                                              r"arrays must be 1-D and its rotation \(3, 3\)"):
            fast.direct_dynamics(bad, tau)
