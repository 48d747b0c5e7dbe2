"""The core's control-tick pieces (coopctl.model.compiled_tick) against the Python code.

The state fit of KinematicEstimator and the internal-wrench projector, on the compiled
backend and on the Python one, at seeded random moving states with noisy readings.
Both compute the same formulas in another order of operations (Eigen's SVD and LU
against LAPACK's gelsd and gesv), so they agree to round-off: every comparison is
normwise, ``|x_c - x_p| / |x_p|``.
"""

from __future__ import annotations

import numpy as np
import pytest

from coopctl.control.kinematic_estimate import KinematicEstimator
from coopctl.errors import ModelError
from coopctl.model import compiled_tick, internal
from tests.conftest import backend_pair, random_state, skip_without_the_core

#: The projector's bound: measured at most 2.0e-16 (both configs, model and measured
#: points, five states each) on the default OpenBLAS kernel and on Prescott.
PROJECTOR_TOL = 1e-14
#: The fit's bound, over rotation, position, twist and the arms' joints and rates:
#: measured at most 5.1e-15 (ur5_pair_rigid's joint rates, a Newton IK after the fit).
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
    # The exact readings of a closed state give that state back.
    np.testing.assert_allclose(out.pose, state.pose, atol=1e-12)
    np.testing.assert_allclose(out.twist, state.twist, atol=1e-12)
