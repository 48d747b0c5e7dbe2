"""The core's control-tick pieces (coopctl.model.compiled_tick) against the Python code.

The state fit of KinematicEstimator and the internal-wrench projector, on the compiled
backend and on the Python one, at seeded random moving states with noisy readings.
Both compute the same formulas in another order of operations (Eigen's SVD and LU
against LAPACK's gelsd and gesv), so they agree to round-off: every comparison is
normwise, ``|x_c - x_p| / |x_p|``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from coopctl.control import distribution_qp
from coopctl.control.distribution_qp import DistributionProblem, build_distribution
from coopctl.control.distribution_types import DistributionSettings
from coopctl.control.kinematic_estimate import KinematicEstimator
from coopctl.control.wrench_feedback import measured_internal_wrench
from coopctl.errors import ConfigError, ModelError, SingularConfigurationError
from coopctl.model import compiled_tick, internal
from tests.conftest import backend_pair, random_state, skip_without_the_core

#: The projector's bound: measured at most 3.1e-16 (both configs, model and measured
#: points, five states each; the worst of the default OpenBLAS kernel and Prescott).
PROJECTOR_TOL = 1e-14
#: The fit's bound, over rotation, position, twist and the arms' joints and rates:
#: measured at most 3.3e-15 on both kernels (the UR5 pair's closure after the fit is a
#: Newton IK, which stops within 1e-12 of its target: the bound leaves room for it).
FIT_TOL = 1e-12


@pytest.fixture(autouse=True)
def _needs_the_core() -> None:
    """These tests need the core (tests/conftest.py: skip_without_the_core)."""
    skip_without_the_core()


def _rel(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(x) - np.asarray(y)) / np.linalg.norm(y))


def _moved(points: tuple[np.ndarray, ...], dim: int, rng: np.random.Generator
           ) -> list[np.ndarray]:
    """The grasp points moved by about 1 cm (in the plane for a planar system)."""
    mask = np.array([1.0, 1.0, 0.0]) if dim == 3 else np.ones(3)
    return [p + 0.01 * rng.standard_normal(3) * mask for p in points]


@pytest.mark.parametrize("name", ["paper_rigid", "ur5_pair_rigid"])
def test_the_cores_projector_is_the_python_one(name: str) -> None:
    fast, ref = backend_pair(name)
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(5):
        state = random_state(ref, rng)
        tm = ref.terms(state)
        points = _moved(tm.grasp_points, ref.dim, rng)
        assert compiled_tick.compiled_projector(fast, state, tm.grasp_points) is not None
        for pts in (None, points):
            y_ref = internal.internal_projector(ref, state, tm, pts)
            y_fast = internal.internal_projector(fast, state, tm, pts)
            assert y_fast.shape == y_ref.shape == (ref.dim, 2 * ref.dim)
            worst = max(worst, _rel(y_fast, y_ref))
    assert worst < PROJECTOR_TOL


def test_the_projector_is_an_exact_left_inverse_on_the_internal_basis() -> None:
    """Independent of both codes: Y E = I on the named basis, Y G^T-range = 0."""
    fast, _ = backend_pair("ur5_pair_rigid")
    state = random_state(fast, np.random.default_rng(3))
    tm = fast.terms(state)
    y = compiled_tick.compiled_projector(fast, state, tm.grasp_points)
    assert y is not None
    e = fast.internal_basis(state, tm).grasp_wrenches
    np.testing.assert_allclose(y @ e, np.eye(6), atol=1e-12)
    # The motion part of a wrench stack (the virtual-body split of a wrench G^# w)
    # has no internal part: Y G^# = 0 (G^# from the Python code, the other backend).
    g_sharp = internal.non_squeezing_inverse(
        tm.M_o[:6, :6], tm.transports, fast.selections, [g.load_share for g in fast.grasps])
    assert np.abs(y @ g_sharp).max() < 1e-12 * np.abs(g_sharp).max()


def test_cases_the_core_does_not_cover_are_left_to_python() -> None:
    fast, ref = backend_pair("three_arm_spatial")       # three grasps: the general basis
    state = random_state(ref, np.random.default_rng(5))
    tm = ref.terms(state)
    assert compiled_tick.compiled_projector(fast, state, tm.grasp_points) is None
    np.testing.assert_array_equal(internal.internal_projector(fast, state, tm),
                                  internal.internal_projector(ref, state, tm))
    fast2, _ = backend_pair("paper_rigid")               # coincident points
    state2 = random_state(fast2, np.random.default_rng(5))
    p = fast2.terms(state2).grasp_points[0]
    assert compiled_tick.compiled_projector(fast2, state2, [p, p]) is None
    # A point nanobind cannot take (a list of two numbers) is Python's to report.
    assert compiled_tick.compiled_projector(fast2, state2, [[0.0, 1.0], p]) is None


def _readings(system: object, state: object, rng: np.random.Generator
              ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    q = [qa + 1e-4 * rng.standard_normal(qa.size) for qa in state.arm_q]   # type: ignore
    qd = [v + 1e-3 * rng.standard_normal(v.size) for v in state.arm_qd]    # type: ignore
    return q, qd


@pytest.mark.parametrize("name", ["paper_rigid", "ur5_pair_rigid", "three_arm_spatial"])
def test_the_cores_fit_is_the_python_one(name: str) -> None:
    fast, ref = backend_pair(name)
    rng = np.random.default_rng(21)
    worst = 0.0
    for _ in range(5):
        state = random_state(ref, rng)
        q, qd = _readings(ref, state, rng)
        est_fast, est_ref = KinematicEstimator(fast), KinematicEstimator(ref)
        a = est_ref.estimate(q, qd, ref.nominal_state)
        b = est_fast.estimate(q, qd, fast.nominal_state)
        assert est_fast.last_iterations == est_ref.last_iterations
        for x, y in ((b.rotation, a.rotation), (b.position, a.position), (b.twist, a.twist),
                     (np.concatenate(b.arm_q), np.concatenate(a.arm_q)),
                     (np.concatenate(b.arm_qd), np.concatenate(a.arm_qd))):
            worst = max(worst, _rel(x, y))
    assert worst < FIT_TOL


@pytest.mark.parametrize("count", [1, 2])
def test_the_cores_fit_of_a_flexible_body_is_the_python_one(count: int) -> None:
    """paper_flexible's strip with one or two free-free modes, which its two planar
    grasps' six closure rows fix with the pose (22 modes are refused: not observable
    from the joints).  The fit's elastic branch: q_e and qd_e in the Gauss-Newton and
    rate steps.  Measured at most 3.1e-13 over five states on both kernels (Prescott;
    7.5e-14 on the default kernel), since the core's least squares is a column-pivoted
    QR on these full-rank rows (2.6e-13 with the SVD before): within FIT_TOL by 3.3
    times."""
    from tests.conftest import config_dict, system_from

    cfg = config_dict("paper_flexible")
    cfg["object"]["modes"] = {"basis": "free_free", "count": count}
    system = system_from(cfg)
    fast = dataclasses.replace(system, backend="compiled")
    ref = dataclasses.replace(system, backend="python")
    rng = np.random.default_rng(21)
    worst = 0.0
    for _ in range(5):
        state = random_state(ref, rng)
        q, qd = _readings(ref, state, rng)
        assert compiled_tick.compiled_fit(fast, q, qd, [0, 1], [0, 1], fast.nominal_state,
                                          1e-12, 100) is not None   # the core's own fit
        est_fast, est_ref = KinematicEstimator(fast), KinematicEstimator(ref)
        a = est_ref.estimate(q, qd, ref.nominal_state)
        b = est_fast.estimate(q, qd, fast.nominal_state)
        assert est_fast.last_iterations == est_ref.last_iterations
        for x, y in ((b.rotation, a.rotation), (b.position, a.position), (b.twist, a.twist),
                     (b.q_e, a.q_e), (b.qd_e, a.qd_e),
                     (np.concatenate(b.arm_q), np.concatenate(a.arm_q)),
                     (np.concatenate(b.arm_qd), np.concatenate(a.arm_qd))):
            worst = max(worst, _rel(x, y))
    assert worst < FIT_TOL


def test_the_fit_on_one_arm_and_without_rates_matches_too() -> None:
    """ur5_pair_rigid with arm 2's encoders off (one weld grasp fixes the pose) and
    arm 1's rates unknown (the twist stays the guess's)."""
    fast, ref = backend_pair("ur5_pair_rigid")
    rng = np.random.default_rng(8)
    state = random_state(ref, rng)
    q, qd = _readings(ref, state, rng)
    q[1] = None          # type: ignore[call-overload]
    qd[0] = np.full(qd[0].size, np.nan)
    out = [KinematicEstimator(s, [True, False]).estimate(q, qd, s.nominal_state)
           for s in (ref, fast)]
    assert _rel(out[1].position, out[0].position) < FIT_TOL
    assert _rel(out[1].rotation, out[0].rotation) < FIT_TOL
    np.testing.assert_array_equal(out[1].twist, ref.nominal_state.twist)
    np.testing.assert_array_equal(out[0].twist, ref.nominal_state.twist)


def test_a_fit_that_does_not_converge_gives_the_python_error(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Gauss-Newton capped at one iteration: the core returns None, the Python fit then
    raises its error, the same on both backends."""
    from coopctl.control import kinematic_estimate

    fast, ref = backend_pair("paper_rigid")
    state = random_state(ref, np.random.default_rng(2))
    q, qd = _readings(ref, state, np.random.default_rng(3))
    assert compiled_tick.compiled_fit(fast, q, qd, [0, 1], [0, 1], fast.nominal_state,
                                      1e-12, 1) is None
    monkeypatch.setattr(kinematic_estimate, "MAX_ITERATIONS", 1)
    messages = []
    for system in (ref, fast):
        with pytest.raises(ModelError, match="fit no object pose") as err:
            KinematicEstimator(system).estimate(q, qd, system.nominal_state)
        messages.append(str(err.value))
    assert messages[0] == messages[1]


def test_exact_readings_give_the_state_back() -> None:
    fast, ref = backend_pair("paper_rigid")
    state = random_state(ref, np.random.default_rng(4))
    out = compiled_tick.compiled_fit(fast, list(state.arm_q), list(state.arm_qd), [0, 1],
                                     [0, 1], fast.nominal_state, 1e-12, 30)
    assert out is not None and out.iterations >= 2
    # The exact readings of a closed state give that state back, closed again.
    fitted = out.state
    assert fitted.owner == fast.owner_id
    np.testing.assert_allclose(fitted.pose, state.pose, atol=1e-12)
    np.testing.assert_allclose(fitted.twist, state.twist, atol=1e-12)
    for a, b in zip(fitted.arm_q + fitted.arm_qd, state.arm_q + state.arm_qd, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-10)


#: The QP's arrays and the measured internal wrench: measured at most 3.6e-15 (five
#: states per config and rate setting, the worst of both kernels).
QP_TOL = 1e-13


def _states(fast: object, ref: object, rng: np.random.Generator) -> tuple[object, object]:
    """The same random moving state made by each system (a state belongs to its maker)."""
    st = random_state(ref, rng)   # type: ignore[arg-type]
    args = (st.pose if ref.dim == 3 else st.placement.se3(), st.twist)   # type: ignore
    return fast.state_at(*args), ref.state_at(*args)   # type: ignore[attr-defined]


def _settings(system: object, rate: bool = True) -> DistributionSettings:
    a = system.n_actuated   # type: ignore[attr-defined]
    return DistributionSettings(tau_min=-50.0, tau_max=np.linspace(40.0, 60.0, a),
                                rate_limit=300.0 if rate else None, wrench_max=100.0,
                                w_rate=1e-3)


def _assert_same_problem(fast: DistributionProblem, ref: DistributionProblem) -> float:
    """Return the worst normwise deviation; absent bounds (+-1e20) must be equal."""
    worst = 0.0
    for f in dataclasses.fields(ref):
        if f.name == "finite":
            continue
        x, y = getattr(fast, f.name), getattr(ref, f.name)
        assert x.shape == y.shape, f.name
        if f.name in ("lower", "upper"):
            absent = np.abs(y) >= 1e19
            np.testing.assert_array_equal(x[absent], y[absent])
            x, y = x[~absent], y[~absent]
        if np.linalg.norm(y) > 0:
            worst = max(worst, _rel(x, y))
        else:
            np.testing.assert_array_equal(x, y)
    return worst


@pytest.mark.parametrize("name", ["paper_rigid", "ur5_pair_rigid"])
@pytest.mark.parametrize("rate", [True, False])
def test_the_cores_qp_and_measured_wrench_are_the_python_ones(name: str, rate: bool) -> None:
    fast, ref = backend_pair(name)
    rng = np.random.default_rng(31)
    a, c, d = ref.n_actuated, ref.n_components, ref.dim
    settings = _settings(ref, rate)
    worst = 0.0
    for _ in range(5):
        s_fast, s_ref = _states(fast, ref, rng)
        acc, demand = rng.standard_normal(d), rng.standard_normal(c - d)
        prev = 30.0 * rng.standard_normal(a)
        # The compiled system's problem is the core's (one call), not a Python build.
        assert compiled_tick.compiled_distribution(
            fast, s_fast, acc, demand, prev, distribution_qp.packed_limits(settings, a, c)
        ) is not None
        p_fast = build_distribution(fast, s_fast, acc, demand, settings, prev)
        p_ref = build_distribution(ref, s_ref, acc, demand, settings, prev)
        assert p_fast.finite and not p_ref.finite   # the core checked its one array
        worst = max(worst, _assert_same_problem(p_fast, p_ref))
        wrists = [10.0 * rng.standard_normal(d) for _ in range(2)]
        joints = [q + 1e-3 * rng.standard_normal(q.size) for q in s_ref.arm_q]
        y_ref = measured_internal_wrench(ref, s_ref, wrists, joints=joints)
        y_fast = measured_internal_wrench(fast, s_fast, wrists, joints=joints)
        assert compiled_tick.compiled_measured_internal(fast, s_fast, joints,
                                                        wrists) is not None
        worst = max(worst, _rel(y_fast, y_ref))
    assert worst < QP_TOL


def test_a_problem_that_is_not_finite_is_named_on_both_backends() -> None:
    """A NaN commanded acceleration: the same arrays named, and no solver called."""
    fast, ref = backend_pair("paper_rigid")
    states = _states(fast, ref, np.random.default_rng(6))
    acc = np.array([np.nan, 0.0, 0.0])
    named = [distribution_qp.non_finite_parts(build_distribution(
        s, st, acc, np.zeros(3), _settings(s), np.zeros(6)))   # type: ignore[arg-type]
        for s, st in zip((fast, ref), states, strict=True)]
    assert named[0] == named[1] and "b" in named[0] and "q" in named[0]


def test_friction_cones_are_built_in_python_on_the_cores_terms() -> None:
    fast, ref = backend_pair("paper_rigid")
    s_fast, s_ref = _states(fast, ref, np.random.default_rng(7))
    settings = dataclasses.replace(_settings(ref), friction=0.5, min_normal=1.0)
    acc, demand = np.array([0.1, -0.2, 0.3]), np.array([5.0, 0.0, 0.0])
    p_fast = build_distribution(fast, s_fast, acc, demand, settings, np.zeros(6))
    p_ref = build_distribution(ref, s_ref, acc, demand, settings, np.zeros(6))
    assert p_fast.C.shape[0] == p_ref.C.shape[0] > 6 + 6
    assert _assert_same_problem(p_fast, p_ref) < QP_TOL


def test_a_state_of_another_system_is_refused_on_the_cores_paths() -> None:
    fast, ref = backend_pair("paper_rigid")
    foreign = ref.nominal_state
    with pytest.raises(ConfigError, match="belongs to another system"):
        build_distribution(fast, foreign, np.zeros(3), np.zeros(3), _settings(fast))
    with pytest.raises(ConfigError, match="belongs to another system"):
        measured_internal_wrench(fast, foreign, [np.zeros(3), np.zeros(3)])


def test_the_cores_fit_is_used(monkeypatch: pytest.MonkeyPatch) -> None:
    """The agreement above compares the core with Python only if the core fitted."""
    from coopctl.control import kinematic_estimate

    fits = []

    def spy(*args: object, **kwargs: object) -> object:
        out = compiled_tick.compiled_fit(*args, **kwargs)   # type: ignore[arg-type]
        fits.append(out is not None)
        return out

    monkeypatch.setattr(kinematic_estimate, "compiled_fit", spy)
    for name in ("paper_rigid", "ur5_pair_rigid", "three_arm_spatial"):
        fast, ref = backend_pair(name)
        state = random_state(ref, np.random.default_rng(1))
        q, qd = _readings(ref, state, np.random.default_rng(2))
        KinematicEstimator(fast).estimate(q, qd, fast.nominal_state)
        KinematicEstimator(ref).estimate(q, qd, ref.nominal_state)
    assert fits == [True, True, True]   # once per compiled system, never on Python


def _hand_built(state: object, **parts: object) -> object:
    """A state built by hand (no owner: any system takes it)."""
    return dataclasses.replace(state, owner=None, **parts)   # type: ignore[type-var]


def _same_error(call: object, *systems: object, message: bool = True) -> None:
    """Both backends raise the same error (with the same message, unless told not)."""
    errors = []
    for system in systems:
        with pytest.raises(Exception) as err:   # noqa: PT011 (compared below)
            call(system)   # type: ignore[operator]
        errors.append(err.value)
    assert type(errors[0]) is type(errors[1])
    assert not message or str(errors[0]) == str(errors[1])


def test_a_singular_arm_in_the_cores_qp_gives_the_python_error() -> None:
    fast, ref = backend_pair("paper_rigid")
    stretched = _hand_built(ref.nominal_state, arm_q=(np.zeros(3), np.zeros(3)))
    settings = _settings(ref)
    _same_error(lambda s: build_distribution(s, stretched, np.zeros(3), np.zeros(3),
                                             settings), fast, ref)
    with pytest.raises(SingularConfigurationError):
        build_distribution(fast, stretched, np.zeros(3), np.zeros(3), settings)


def test_arrays_of_other_shapes_give_the_python_error() -> None:
    """Per-arm sizes swapped (4 + 2 joints for 3 + 3): the packed input has the right
    length, but the core refuses it and the Python code names the error."""
    fast, ref = backend_pair("paper_rigid")
    st = ref.nominal_state
    q = np.concatenate(st.arm_q)
    odd = _hand_built(st, arm_q=(q[:4], q[4:]), arm_qd=(np.zeros(4), np.zeros(2)))
    assert compiled_tick.compiled_distribution(
        fast, odd, np.zeros(3), np.zeros(3), np.zeros(6),
        distribution_qp.packed_limits(_settings(ref), 6, 6)) is None
    # The compiled system's Python build then evaluates the terms in the core, whose
    # size check words the ValueError its own way (Pinocchio's on the Python backend).
    _same_error(lambda s: build_distribution(s, odd, np.zeros(3), np.zeros(3),
                                             _settings(s)), fast, ref, message=False)
    joints = [q[:4], q[4:]]
    wrists = [np.ones(3), np.ones(3)]
    assert compiled_tick.compiled_measured_internal(fast, st, joints, wrists) is None
    states = {id(fast): fast.nominal_state, id(ref): st}
    _same_error(lambda s: measured_internal_wrench(s, states[id(s)], wrists, joints=joints),
                fast, ref)
