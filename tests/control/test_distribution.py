"""The QP torque distribution: motion first, internal wrench second, limits always."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
import qpsolvers

import coopctl
from coopctl.control.distribution import TorqueDistributor
from coopctl.control.distribution_qp import build_distribution
from coopctl.control.distribution_types import DistributionSettings
from tests.conftest import CONFIGS, random_state, shipped

SOLVERS = ["proxqp", "osqp"]


def _settings(**kwargs: Any) -> DistributionSettings:
    """Settings with a 1 s time cap.  These tests check what the QP solves (statuses,
    torques, active sets), not how long a solve may take; at the default cap (one
    1 ms control period of CPU time) a slow solve, such as the infeasibility
    detection before a relaxed tick, can hit it on a loaded machine and fall back.
    The cap itself is tested below with its default and with a fake clock."""
    return DistributionSettings(**{"time_limit": 1.0, **kwargs})


@pytest.mark.parametrize("solver", SOLVERS)
def test_unconstrained_qp_is_the_inverse_dynamics(solver: str) -> None:
    """With no active limit and a negligible effort weight (1e-9), the QP's torques are
    the non-squeezing inverse dynamics with the internal demand: a = c here, so the
    demand is met exactly.  Tolerance 1e-6 relative (solver tolerance 1e-9)."""
    system = shipped("paper_rigid")
    dist = TorqueDistributor(system, _settings(solver=solver, w_effort=1e-9))
    rng = np.random.default_rng(1)
    for _ in range(10):
        state = random_state(system, rng)
        acc, demand = rng.normal(size=3), np.array([50.0, 5.0, -2.0]) * rng.uniform(0, 2)
        res = dist.solve(state, acc, demand)
        ref = system.inverse_dynamics(state, acc, internal_wrench=demand)
        assert res.status == "optimal"
        np.testing.assert_allclose(res.tau, ref, atol=1e-6 * np.abs(ref).max())
        np.testing.assert_allclose(res.internal_wrench, demand, atol=1e-6 * 50)


def _recorded(n: int) -> list[tuple[coopctl.SystemState, np.ndarray, np.ndarray]]:
    system = shipped("paper_rigid")
    rng = np.random.default_rng(7)
    return [(random_state(system, rng), rng.normal(size=3),
             np.array([rng.uniform(0, 200), rng.normal(0, 10), rng.normal(0, 2)]))
            for _ in range(n)]


def test_osqp_and_proxqp_agree_on_100_problems() -> None:
    """Same torques to 1e-6 on 100 recorded QPs, half of them with active torque limits
    (+-60 N m against holding torques of 40-140 N m and squeeze demands up to 200 N)."""
    system = shipped("paper_rigid")
    lim = np.full(6, 60.0)
    settings = {s: _settings(solver=s, w_effort=1e-4, tau_min=-lim, tau_max=lim)
                for s in SOLVERS}
    dists = {s: TorqueDistributor(system, settings[s]) for s in SOLVERS}
    active = 0
    for state, acc, demand in _recorded(100):
        tm = system.terms(state)
        out = {s: dists[s].solve(state, acc, demand, tm) for s in SOLVERS}
        assert out["proxqp"].status == out["osqp"].status
        np.testing.assert_allclose(out["osqp"].tau, out["proxqp"].tau, atol=1e-6)
        active += bool(out["proxqp"].active_torque_limits)
    assert active >= 10
    # The hot path built each solver object once: later ticks only update it.
    for s in SOLVERS:
        assert dists[s].setup_calls <= 2  # main problem, and the relaxed one if it was needed
        assert dists[s].counts["optimal"] + dists[s].counts["relaxed"] == 100


@pytest.mark.parametrize("solver", SOLVERS)
def test_no_rebuild_on_the_hot_path(solver: str) -> None:
    system = shipped("paper_rigid")
    dist = TorqueDistributor(system, _settings(solver=solver))
    for state, acc, demand in _recorded(30):
        dist.solve(state, acc, demand)
    assert dist.setup_calls == 1


@pytest.mark.parametrize("solver", SOLVERS)
def test_limits_give_up_force_before_motion(solver: str) -> None:
    """Torque limits too tight for a 300 N squeeze: the motion equality still holds to
    1e-6, the internal wrench falls short, and the result names the active limits."""
    system = shipped("paper_rigid")
    state = system.nominal_state
    acc, demand = np.zeros(3), np.array([300.0, 0.0, 0.0])
    hold = system.inverse_dynamics(state, acc)
    lim = np.abs(hold) + 15.0
    dist = TorqueDistributor(system, _settings(
        solver=solver, w_effort=1e-6, tau_min=-lim, tau_max=lim))
    res = dist.solve(state, acc, demand)
    assert res.status == "optimal"
    tm = system.terms(state)
    assert res.motion_residual <= 1e-6 * np.abs(tm.b_sys).max()
    assert res.internal_wrench[0] < 0.9 * demand[0]
    assert res.active_torque_limits
    assert np.all(np.abs(res.tau) <= lim + 1e-6)


@pytest.mark.parametrize("solver", SOLVERS)
def test_wrench_bounds_hold(solver: str) -> None:
    """Bounds of +-80 N on every grasp force component: respected to 1e-6 even under a
    200 N squeeze demand, which then falls short."""
    system = shipped("paper_rigid")
    state = system.nominal_state
    big = np.full(6, 1e3)
    bounds = np.array([80.0, 80.0, 1e3, 80.0, 80.0, 1e3])
    dist = TorqueDistributor(system, _settings(
        solver=solver, tau_min=-big, tau_max=big, wrench_min=-bounds, wrench_max=bounds))
    res = dist.solve(state, np.zeros(3), np.array([200.0, 0.0, 0.0]))
    res_dd = system.direct_dynamics(state, res.tau)
    f = np.concatenate(res_dd.grasp_wrenches)
    assert np.all(np.abs(f) <= bounds + 1e-6)
    assert res.active_wrench_bounds
    assert res.internal_wrench[0] < 200.0


@pytest.mark.parametrize("solver", SOLVERS)
def test_infeasible_motion_relaxes_and_never_returns_nan(solver: str) -> None:
    """Limits of 1 N m cannot even hold the cell: the motion equality is relaxed into a
    weighted term (status 'relaxed', counted), the torques stay within limits and finite."""
    system = shipped("paper_rigid")
    lim = np.ones(6)
    dist = TorqueDistributor(system, _settings(solver=solver, tau_min=-lim,
                                                          tau_max=lim))
    res = dist.solve(system.nominal_state, np.zeros(3), np.zeros(3))
    assert res.status == "relaxed" and dist.counts["relaxed"] == 1
    assert np.all(np.isfinite(res.tau)) and np.all(np.abs(res.tau) <= 1 + 1e-6)


def test_exported_problem_solved_by_qpsolvers_matches() -> None:
    """A tick's problem exported to qpsolvers (how any other backend solves it,
    offline) gives, through qpsolvers' own ProxQP, the persistent solver's torques
    to 1e-6."""
    system = shipped("paper_rigid")
    state, acc, demand = _recorded(1)[0]
    prob = build_distribution(system, state, acc, demand, DistributionSettings())
    x = qpsolvers.solve_problem(prob.to_qpsolvers(), solver="proxqp", eps_abs=1e-10).x
    res = TorqueDistributor(system, _settings()).solve(state, acc, demand)
    np.testing.assert_allclose(res.tau, x, atol=1e-6)


def test_bad_settings() -> None:
    with pytest.raises(coopctl.ConfigError, match=r"distribution\.w_internal: weights must"):
        DistributionSettings(w_internal=-1.0)
    with pytest.raises(coopctl.ConfigError,
                       match=r"distribution\.tau_min: lower limit above upper limit at index 2"):
        DistributionSettings(tau_min=np.array([0, 0, 5.0]), tau_max=np.array([1, 1, 1.0]))
    with pytest.raises(coopctl.ConfigError,
                       match=r"distribution\.solver: 'gurobi' cannot run in the loop: use "
                             r"one of \['proxqp', 'osqp'\]"):
        DistributionSettings(solver="gurobi")
    with pytest.raises(coopctl.ConfigError, match=r"distribution\.tau_max: shape \(3,\)"):
        TorqueDistributor(shipped("paper_rigid"),
                          DistributionSettings(tau_max=np.ones(3)))
    with pytest.raises(coopctl.ConfigError, match="redundantly held rigid object"):
        TorqueDistributor(shipped("paper_flexible"), DistributionSettings())


@pytest.mark.parametrize("solver", SOLVERS)
def test_friction_cone_sets_the_squeeze(solver: str) -> None:
    """Grasps held by friction (mu = 0.3, normal along each grasp frame's x axis): with
    no squeeze demanded, each grasp still carries half the bar's weight (9.81 N)
    tangentially, so the QP squeezes with exactly 9.81 / 0.3 = 32.7 N (1e-6), and
    every cone holds."""
    system = shipped("paper_rigid")
    state = system.nominal_state
    dist = TorqueDistributor(system, _settings(solver=solver, friction=0.3,
                                                          min_normal=5.0))
    res = dist.solve(state, np.zeros(3), np.zeros(3))
    f = system.direct_dynamics(state, res.tau).grasp_wrenches
    for k, g in enumerate(system.grasps):
        n = system.obj_grasp_rotation(state.rotation, state.q_e, g)[:2, 0]
        t = np.array([-n[1], n[0]])
        fn, ft = float(n @ f[k][:2]), float(t @ f[k][:2])
        assert fn >= 5.0 - 1e-6 and abs(ft) <= 0.3 * fn + 1e-6
    assert res.internal_wrench[0] == pytest.approx(2.0 * 9.81 / 2 / 0.3, abs=1e-6)


@pytest.mark.parametrize("solver", SOLVERS)
def test_torque_rate_limits(solver: str) -> None:
    """A squeeze demand stepping from 0 to 200 N: with 2000 N m/s rate limits at 1 ms, no
    torque moves more than 2 N m a tick (1e-6), and the squeeze ramps up over the
    following ticks instead of jumping."""
    system = shipped("paper_rigid")
    state = system.nominal_state
    dist = TorqueDistributor(system, _settings(
        solver=solver, rate_limit=np.full(6, 2000.0), period=1e-3))
    prev = dist.solve(state, np.zeros(3), np.zeros(3)).tau
    dist.last_safe = system.inverse_dynamics(state, np.zeros(3))
    prev = dist.last_safe.copy()
    squeeze = []
    for _ in range(20):
        res = dist.solve(state, np.zeros(3), np.array([200.0, 0.0, 0.0]))
        assert np.abs(res.tau - prev).max() <= 2.0 + 1e-6
        prev = res.tau
        squeeze.append(res.internal_wrench[0])
    assert squeeze[0] < 100.0 and np.all(np.diff(squeeze) >= -1e-6)


def test_bad_constraint_settings() -> None:
    with pytest.raises(coopctl.ConfigError, match=r"distribution\.rate_limit: .* > 0"):
        DistributionSettings(rate_limit=np.zeros(6))
    with pytest.raises(coopctl.ConfigError, match=r"distribution\.friction: must be > 0"):
        DistributionSettings(friction=0.0)
    with pytest.raises(coopctl.ConfigError, match=r"distribution\.min_normal: must be >= 0"):
        DistributionSettings(friction=0.5, min_normal=-1.0)


@pytest.mark.parametrize("solver", SOLVERS)
def test_scalar_limits_are_per_joint_limits(solver: str) -> None:
    """A number as a limit holds for every actuated joint (``tau_min``, ``tau_max``,
    ``rate_limit``) or grasp-wrench component (``wrench_min``, ``wrench_max``), as the
    config's scalar ``tau_limit`` does: the same QPs, bit for bit, as the per-joint
    arrays, over 20 recorded problems with active limits (+-60 N m), and the same
    torques to 1e-9 N m (two solver objects on equal data can differ in the last bit
    with memory alignment)."""
    system = shipped("paper_rigid")
    a, c = system.n_actuated, system.n_components
    common: dict[str, Any] = {"solver": solver, "w_effort": 1e-4, "time_limit": 1.0}
    scalar = DistributionSettings(**common, tau_min=-60.0, tau_max=60.0, wrench_min=-500.0,
                                  wrench_max=500.0, rate_limit=1e5)
    arrays = DistributionSettings(**common, tau_min=np.full(a, -60.0), tau_max=np.full(a, 60.0),
                                  wrench_min=np.full(c, -500.0), wrench_max=np.full(c, 500.0),
                                  rate_limit=np.full(a, 1e5))
    d_scalar, d_arrays = TorqueDistributor(system, scalar), TorqueDistributor(system, arrays)
    for name in ("tau_min", "tau_max", "rate_limit", "wrench_min", "wrench_max"):
        np.testing.assert_array_equal(getattr(d_scalar.settings, name), getattr(arrays, name))
    active = 0
    for state, acc, demand in _recorded(20):
        p_s = build_distribution(system, state, acc, demand, scalar)
        p_a = build_distribution(system, state, acc, demand, arrays)
        np.testing.assert_array_equal(p_s.lower, p_a.lower)
        np.testing.assert_array_equal(p_s.upper, p_a.upper)
        r_s, r_a = d_scalar.solve(state, acc, demand), d_arrays.solve(state, acc, demand)
        assert r_s.status == r_a.status
        np.testing.assert_allclose(r_s.tau, r_a.tau, rtol=0, atol=1e-9)
        active += bool(r_a.active_torque_limits)
    assert active >= 2
    # The config's scalar tau_limit and the Python scalar give one controller.
    from coopctl.app.overrides import resolve_config

    cfg = resolve_config(CONFIGS / "paper_rigid.yaml",
                         ["controller.distribution.tau_limit=60.0"])
    from_yaml = coopctl.controller_from_config(system, cfg.controller)
    from_python = coopctl.Controller(system, coopctl.Gains(),
                                     DistributionSettings(tau_min=-60.0, tau_max=60.0),
                                     internal_demand=np.zeros(3))
    for name in ("tau_min", "tau_max"):
        np.testing.assert_array_equal(getattr(from_python.settings, name),
                                      getattr(from_yaml.settings, name))
    with pytest.raises(coopctl.ConfigError, match=r"distribution\.rate_limit: shape \(2,\)"):
        TorqueDistributor(system, _settings(rate_limit=np.ones(2)))
    with pytest.raises(coopctl.ConfigError, match=r"tau_min: shape \(3,\) does not match"):
        DistributionSettings(tau_min=-np.ones(3), tau_max=np.ones(6))


# --- reliability: no input hangs the QP, every failure is named (issue: reliability) ---

@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("where", ["demand", "state"])
def test_non_finite_problem_never_reaches_the_solver(solver: str, where: str) -> None:
    """A NaN internal-wrench demand or a NaN twist in the state (set after every
    validation, as a diverging state would) used to loop forever inside ProxQP: it
    is now the named failure ``non_finite``, no solver is called, the last safe
    torque (finite) is returned with the ``fallback`` status and the detail names the
    arrays.  (Each such solve returns at once; ProxQP's hang was unbounded.)"""

    system = shipped("paper_rigid")
    dist = TorqueDistributor(system, _settings(solver=solver))
    state = system.nominal_state
    good = dist.solve(state, np.zeros(3), np.array([50.0, 0.0, 0.0]))
    assert good.status == "optimal" and good.failure == ""
    demand = np.array([np.nan if where == "demand" else 50.0, 0.0, 0.0])
    if where == "state":
        state = coopctl.SystemState(state.rotation, state.position,
                                    np.array([np.nan, 0.0, 0.0]), state.q_e, state.qd_e,
                                    state.arm_q, state.arm_qd)
    res = dist.solve(state, np.zeros(3), demand)
    assert res.status == "fallback" and res.failure == "non_finite"
    assert "hold NaN or infinite values" in res.detail and ("q" in res.detail)
    np.testing.assert_array_equal(res.tau, good.tau)
    assert dist.failure_counts["non_finite"] == 1 and dist.counts["fallback"] == 1


@pytest.mark.parametrize("solver", SOLVERS)
def test_iteration_cap_is_a_named_failure_down_the_chain(solver: str) -> None:
    """With ``max_iter=1`` neither the motion-constrained nor the relaxed QP converges
    on a squeeze demand at the torque limits: both attempts are the named failure
    ``iteration_limit`` (counted), the tick falls back to the last safe torque."""
    system = shipped("paper_rigid")
    dist = TorqueDistributor(system, _settings(
        solver=solver, max_iter=1, tau_min=-30.0, tau_max=30.0))
    res = dist.solve(system.nominal_state, np.array([3.0, -2.0, 1.0]),
                     np.array([500.0, 50.0, 20.0]))
    assert res.status == "fallback"
    assert res.failure == "iteration_limit+iteration_limit"
    assert dist.failure_counts["iteration_limit"] == 2
    assert np.all(np.isfinite(res.tau))


def test_caps_are_given_to_the_solvers() -> None:
    """The caps reach the backends: ProxQP runs chunks of ten outer iterations (at
    most 200 inner ones), OSQP calls of the iterations that fit before the cap (all of
    ``max_iter`` here), each solver object set up by its first solve; the default
    time cap of a tick is one control period.  On the Python backend, whose solvers are
    qpsolvers' objects (the core's own solver: tests/model/test_compiled_qp.py)."""
    system = dataclasses.replace(shipped("paper_rigid"), backend="python")
    assert DistributionSettings(period=2e-3).solve_time_limit == 2e-3
    assert DistributionSettings(time_limit=3e-3).solve_time_limit == 3e-3
    prox = TorqueDistributor(system, DistributionSettings(max_iter=7))
    prox.solve(system.nominal_state, np.zeros(3), np.zeros(3))
    qp = prox._main._obj
    assert qp.settings.max_iter == 7 and qp.settings.max_iter_in == 200  # type: ignore[attr-defined]
    osqp = TorqueDistributor(system, DistributionSettings(solver="osqp", max_iter=30))
    osqp.solve(system.nominal_state, np.zeros(3), np.zeros(3))
    settings = osqp._main._obj._solver.get_settings()  # type: ignore[attr-defined]
    assert settings.max_iter == 30


@pytest.mark.parametrize("solver", SOLVERS)
def test_time_cap_is_a_named_failure_and_no_chunk_starts_past_it(
        solver: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A tick's solves share one CPU-time budget: with the thread's CPU clock faked
    to advance 0.4 ms per reading and a 1 ms cap, the motion-constrained attempt
    stops at the first check that a chunk would end past the cap, the relaxed one
    has no time left, and the tick falls back with ``time_limit+time_limit``.  A
    chunk of this problem never starts after the deadline (counted by the fake
    clock: every solver call is preceded by a check that passed).  On the Python
    backend, whose solvers read Python's clock (the core's cap:
    tests/model/test_compiled_qp.py)."""
    system = dataclasses.replace(shipped("paper_rigid"), backend="python")
    dist = TorqueDistributor(system, DistributionSettings(
        solver=solver, time_limit=1e-3, tau_min=-30.0, tau_max=30.0))
    first = dist.solve(system.nominal_state, np.zeros(3), np.zeros(3))
    assert first.status == "optimal" and first.solve_cpu_time >= 0.0
    clock = {"t": 0.0}

    def fake() -> float:
        clock["t"] += 4e-4
        return clock["t"]

    import coopctl.control.distribution as dist_module
    monkeypatch.setattr(dist_module.time, "thread_time", fake)
    res = dist.solve(system.nominal_state, np.array([3.0, -2.0, 1.0]),
                     np.array([500.0, 50.0, 20.0]))
    assert res.status == "fallback" and res.failure == "time_limit+time_limit"
    assert dist.failure_counts["time_limit"] == 2
    np.testing.assert_array_equal(res.tau, first.tau)   # the last safe torque
    assert res.solve_cpu_time <= 1e-2   # a few fake readings (0.4 ms each), no long loop


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"tau_max": np.nan}, "distribution.tau_max: NaN"),
    ({"tau_min": np.array([0.0, np.nan, 0.0])}, "distribution.tau_min: NaN"),
    ({"rate_limit": np.nan}, "distribution.rate_limit: NaN"),
    ({"wrench_min": [np.nan] * 6}, "distribution.wrench_min: NaN"),
    ({"wrench_max": np.nan}, "distribution.wrench_max: NaN"),
    ({"tolerance": np.nan}, "distribution.tolerance: must be finite"),
    ({"max_iter": 0}, "distribution.max_iter: must be a whole number >= 1"),
    ({"max_iter": 2.5}, "distribution.max_iter: must be a whole number"),
    ({"time_limit": np.nan}, "distribution.time_limit: must be finite"),
    ({"time_limit": 0.0}, "distribution.time_limit: must be finite and > 0"),
])
def test_settings_refuse_nan_limits(kwargs: dict[str, object], key: str) -> None:
    """The Python API refuses what the config refuses: a NaN torque limit, rate limit
    or wrench bound used to be accepted silently (and reach the QP)."""
    with pytest.raises(coopctl.ConfigError, match=key.replace(".", r"\.")):
        DistributionSettings(**kwargs)  # type: ignore[arg-type]
