"""The core's QP solves and its rigid tick on sensors (``src/core/qp.cpp``, ``rigid_tick.cpp``).

:class:`coopctl.model.compiled_tick.CoreDistribution` against the Python
:class:`~coopctl.control.distribution.TorqueDistributor` on the Python backend (qpsolvers'
ProxSuite binding), and the rigid controller's one-call tick against the Python tick,
fed the same recorded readings.  Both run ProxSuite's dense ProxQP with the same
settings, warm starts and chunks, on problems that agree to round-off
(tests/model/test_compiled_tick.py), so their solutions agree far inside the solver's
tolerance; statuses, failures and active sets are the same.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import coopctl
from coopctl.config.loop_builder import build_closed_loop
from coopctl.control.distribution import TorqueDistributor
from coopctl.control.distribution_types import DistributionSettings
from coopctl.model import compiled_tick
from tests.conftest import CONFIGS, backend_pair, random_state, skip_without_the_core

#: Torques of the two backends' solves, relative to the largest torque of the tick
#: (at least 1 N m), and the internal wrenches likewise: measured at most 3.2e-12 (both
#: configs, rate limit on and off, 40 ticks each; 1.3e-12 on the default OpenBLAS
#: kernel, 3.2e-12 on Prescott).  Both run the same ProxQP iterations from problems that
#: agree to round-off, so the solutions agree far inside the solver's 1e-9 tolerance;
#: the bound leaves 30 times the worst.
SOLVE_TOL = 1e-10
#: The tick on sensors, torques, measured internal wrenches, the QP's demand and the
#: estimate's twist and position, over 300 recorded ticks of paper_rigid's and
#: ur5_pair_rigid's runs: measured at most 2.8e-14 (paper_rigid; the UR5 pair 9.7e-15)
#: on both kernels.  Each tick's QP is of the kind above, so the bound is SOLVE_TOL's
#: worst with three times its margin left for the ticks' chaining (each torque is the
#: next tick's rate-limit centre, each estimate the next fit's start).
TICK_TOL = 1e-11


@pytest.fixture(autouse=True)
def _needs_the_core() -> None:
    """These tests need the core (tests/conftest.py: skip_without_the_core)."""
    skip_without_the_core()


def _settings(rate: bool, **kw: object) -> DistributionSettings:
    """A 1 s cap (no time failures), with or without a rate limit."""
    base: dict[str, object] = {"time_limit": 1.0, "tolerance": 1e-9}
    if rate:
        base["rate_limit"] = 1e5   # 100 N m a 1 ms period: active at times
    return DistributionSettings(**{**base, **kw})  # type: ignore[arg-type]


def _rel(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.max(np.abs(x - y)) / max(1.0, float(np.max(np.abs(y)))))


@pytest.mark.parametrize(("name", "limit"), [("paper_rigid", 60.0), ("ur5_pair_rigid", 25.0)])
@pytest.mark.parametrize("rate", [True, False])
def test_the_cores_solves_are_the_python_ones(name: str, limit: float, rate: bool) -> None:
    """Forty ticks at seeded moving states, accelerations and demands (torque limits at
    which more than half the ticks hold a torque at a bound; one NaN demand): the same
    statuses, failures, active sets and details; torques, internal wrenches and
    residuals within SOLVE_TOL (each tick from the Python one's previous torque, the
    rate limit's centre).

    Where the motion is infeasible both name it; the relaxed attempt is not compared.
    Its problem (the motion weighted by ``w_motion_slack`` = 1e6) has dual residuals at
    the round-off of the 1e-9 tolerance, and whether ProxQP meets it within the
    iteration cap depends on the build's rounding: the wheel's AVX2 kernels met it after
    56 iterations on one such state, the core's portable build not in 1000.  Its rule,
    relaxed or fallback and never NaN, is tested on the core in
    tests/control/test_distribution.py."""
    fast, ref = backend_pair(name)
    d_fast = TorqueDistributor(fast, _settings(rate, tau_min=-limit, tau_max=limit))
    d_ref = TorqueDistributor(ref, _settings(rate, tau_min=-limit, tau_max=limit))
    assert d_fast.core is not None and d_ref.core is None
    rng = np.random.default_rng(5)
    k = fast.n_components - fast.dim
    worst, statuses, compared, bounded = 0.0, set(), 0, 0
    for i in range(40):
        s_ref = random_state(ref, rng)
        s_fast = fast.state_at(s_ref.pose, s_ref.twist, s_ref.q_e, s_ref.qd_e,
                               warm_start=s_ref.arm_q)
        acc = rng.standard_normal(fast.dim) * 2.0
        demand = rng.standard_normal(k) * 10.0
        if i == 20:
            demand[0] = np.nan
        r_fast = d_fast.solve(s_fast, acc, demand)
        r_ref = d_ref.solve(s_ref, acc, demand)
        # The times are perf_counter's and the thread's CPU clock's: a few tens of
        # microseconds a tick (measured at most 0.3 ms, a fresh set-up's), never
        # negative; the CPU time within the wall time but for the clocks' resolution.
        for r in (r_fast, r_ref):
            assert 0.0 <= r.solve_cpu_time <= r.solve_time + 1e-4 and r.solve_time < 0.05
        # The rate limit's centre of the next tick: the Python one's on both.
        d_fast.last_safe = d_ref.last_safe.copy()
        statuses.add(r_ref.status)
        if r_ref.failure.startswith("infeasible"):
            # The main problem's infeasibility is the same; the relaxed one's outcome
            # is the build's (the docstring).
            assert r_fast.failure.startswith("infeasible") and r_fast.status != "optimal"
            assert np.all(np.isfinite(r_fast.tau))
            continue
        assert (r_fast.status, r_fast.failure, r_fast.detail) == (
            r_ref.status, r_ref.failure, r_ref.detail)
        assert r_fast.active_torque_limits == r_ref.active_torque_limits
        assert r_fast.active_wrench_bounds == r_ref.active_wrench_bounds
        np.testing.assert_array_equal(r_fast.demand, r_ref.demand)
        worst = max(worst, _rel(r_fast.tau, r_ref.tau),
                    _rel(r_fast.internal_wrench, r_ref.internal_wrench))
        assert r_fast.motion_residual == pytest.approx(r_ref.motion_residual, abs=1e-6)
        compared += 1
        bounded += bool(r_ref.active_torque_limits)
    assert worst < SOLVE_TOL
    assert {"optimal", "fallback"} <= statuses and compared >= 35 and bounded >= 20
    assert d_fast.setup_calls >= 1 and d_fast.chunk_cost > 0.0


def test_the_cores_time_cap_is_a_named_failure() -> None:
    """A tick whose cap (1 ns of CPU time) is gone at its first check: neither the main
    nor the relaxed solve runs a chunk, the tick falls back to the last safe torque
    with ``time_limit+time_limit``, and its CPU time is a few clock readings (below
    30 us, where one chunk of this problem takes about 100 us)."""
    system = backend_pair("paper_rigid")[0]
    dist = TorqueDistributor(system, DistributionSettings(tau_min=-30.0, tau_max=30.0,
                                                          time_limit=1.0))
    first = dist.solve(system.nominal_state, np.zeros(3), np.zeros(3))
    assert first.status == "optimal"
    # Both solver objects set up (an infeasible motion relaxes), then the tiny cap.
    dist.solve(system.nominal_state, np.array([300.0, -200.0, 100.0]), np.zeros(3))
    safe = dist.last_safe.copy()
    capped = TorqueDistributor(system, DistributionSettings(
        tau_min=-30.0, tau_max=30.0, time_limit=1e-9))
    assert capped.core is not None
    capped._core = dist.core   # the set-up objects, the tiny cap  # noqa: SLF001
    capped.last_safe = safe
    res = capped.solve(system.nominal_state, np.zeros(3), np.zeros(3))
    assert res.status == "fallback" and res.failure == "time_limit+time_limit"
    np.testing.assert_array_equal(res.tau, safe)
    assert capped.failure_counts["time_limit"] == 2
    assert res.solve_cpu_time < 3e-5


def test_no_chunk_of_the_cores_solves_starts_past_the_cap() -> None:
    """A tolerance no solve meets (1e-16) under a 0.3 ms cap, each solve capped at 1000
    iterations (milliseconds of chunks): the tick stops at the cap, ``time_limit`` on
    both attempts, and its CPU time passes the cap by at most the longest chunk (a
    started chunk runs to its end; none starts past the cap)."""
    system = backend_pair("paper_rigid")[0]
    dist = TorqueDistributor(system, DistributionSettings(
        tau_min=-30.0, tau_max=30.0, time_limit=3e-4, tolerance=1e-16))
    for _ in range(5):
        res = dist.solve(system.nominal_state, np.zeros(3), np.array([50.0, 5.0, 2.0]))
        assert res.status == "fallback" and res.failure == "time_limit+time_limit"
        assert res.solve_cpu_time <= 3e-4 + dist.chunk_cost + 2e-5   # + a few readings
        assert np.all(np.isfinite(res.tau))


def test_the_cores_iteration_cap_and_setup_are_counted() -> None:
    """One outer iteration a solve (the problem takes three): both attempts hit the cap
    (``iteration_limit`` twice) and the tick falls back to the last safe torque (zero);
    each of the two solver objects was set up at its first solve."""
    system = backend_pair("paper_rigid")[0]
    dist = TorqueDistributor(system, DistributionSettings(max_iter=1, time_limit=1.0))
    res = dist.solve(system.nominal_state, np.array([3.0, -2.0, 1.0]),
                     np.array([500.0, 50.0, 20.0]))
    assert res.status == "fallback"
    assert res.failure == "iteration_limit+iteration_limit"
    assert dist.setup_calls == 2
    np.testing.assert_array_equal(res.tau, np.zeros(system.n_actuated))   # the last safe


def _recorded(name: str, ticks: int) -> tuple[dict[str, object],
                                             list[tuple[float, object, object]]]:
    """A config (as read) and the readings and references of its first ticks.

    The closed loop run by hand (plant step per tick, the shipped controller on the
    core), each tick's readings kept.
    """
    import yaml

    cfg = yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())
    cfg["backend"] = "compiled"
    parsed = coopctl.parse_config(cfg)
    setup = build_closed_loop(parsed, CONFIGS)
    plant, controller, reference = setup.plant, setup.controller, setup.reference
    kept = []
    for _ in range(ticks):
        t = plant.t
        ref = reference.at(t)
        readings = plant.read()
        kept.append((t, readings, ref))
        res = controller.sense(t, readings, ref)
        for _ in range(setup.substeps):
            plant.step(res.tau, setup.period / setup.substeps)
    return cfg, kept


def _controllers(cfg: dict[str, object]) -> tuple[object, object]:
    """The config's controller on the core and on the Python backend."""
    fast = build_closed_loop(coopctl.parse_config({**cfg, "backend": "compiled"}),
                             CONFIGS).controller
    ref = build_closed_loop(coopctl.parse_config({**cfg, "backend": "python"}),
                            CONFIGS).controller
    assert fast.system.uses_compiled and not ref.system.uses_compiled
    return fast, ref


def _after_two_ticks() -> tuple[object, object, tuple[float, object, object]]:
    """paper_rigid's controllers on both backends after two recorded ticks, and the
    third tick's time, readings and reference."""
    cfg, kept = _recorded("paper_rigid", 3)
    fast, ref = _controllers(cfg)
    for t, readings, reference in kept[:2]:
        fast.sense(t, readings, reference)
        ref.sense(t, readings, reference)
    return fast, ref, kept[2]


@pytest.mark.parametrize("name", ["paper_rigid", "ur5_pair_rigid"])
def test_the_cores_tick_on_sensors_is_the_python_tick(name: str,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """300 recorded ticks of a rigid config on the cell's sensors (encoders and wrists,
    with noise and delay), fed to the controller on the core and to the one on the
    Python backend, with two ticks of a joint off (NaN) at ticks 100 and 101, which go
    the Python way: every other tick after the first goes through the core's one call,
    the rate filter's and the integral's state handed over both ways; the same
    statuses and active sets, torques, measured internal wrenches and estimates within
    TICK_TOL, and the same rates and integral at the end."""
    cfg, kept = _recorded(name, 300)
    fast, ref = _controllers(cfg)
    calls = {"core": 0}
    real = compiled_tick.CoreDistribution.sense

    def counted(self: object, *args: object) -> object:
        out = real(self, *args)  # type: ignore[arg-type]
        calls["core"] += out is not None
        return out

    monkeypatch.setattr(compiled_tick.CoreDistribution, "sense", counted)
    worst = 0.0
    for i, (t, readings, reference) in enumerate(kept):
        if i in (100, 101):
            joints = list(readings.joint_positions)
            joints[0] = np.array(joints[0], dtype=float)
            joints[0][-1] = np.nan
            readings = dataclasses.replace(readings, joint_positions=tuple(joints))
        r_fast = fast.sense(t, readings, reference)
        r_ref = ref.sense(t, readings, reference)
        assert (r_fast.status, r_fast.failure) == (r_ref.status, r_ref.failure)
        assert r_fast.active_torque_limits == r_ref.active_torque_limits
        assert r_fast.active_wrench_bounds == r_ref.active_wrench_bounds
        np.testing.assert_array_equal(r_fast.demand, r_ref.demand)
        worst = max(worst, _rel(r_fast.tau, r_ref.tau),
                    _rel(fast.measured_internal_wrench, ref.measured_internal_wrench),
                    _rel(fast.commanded_demand, ref.commanded_demand),
                    _rel(fast.estimate_guess.twist, ref.estimate_guess.twist),
                    _rel(fast.estimate_guess.position, ref.estimate_guess.position))
    # The first tick configures the sensing; the two with a joint off run in Python.
    assert calls["core"] == len(kept) - 3
    assert worst < TICK_TOL
    for r_f, r_r in zip(fast.rate_filter.rates, ref.rate_filter.rates, strict=True):
        assert _rel(r_f, r_r) < TICK_TOL
    np.testing.assert_allclose(fast.internal_integral.integral, ref.internal_integral.integral,
                               rtol=TICK_TOL, atol=1e-12)
    assert fast.estimator.last_iterations >= 1


def test_readings_the_core_does_not_take_go_the_python_way() -> None:
    """A tick with a joint off (NaN) or a wrist without a reading is the Python tick's:
    the same torques as the Python backend's controller, the error of a missing wrist
    under an integral gain included (paper_rigid's k_i is 20 1/s)."""
    fast, ref, (t, readings, reference) = _after_two_ticks()
    joints = list(readings.joint_positions)
    joints[0] = np.array(joints[0], dtype=float)
    joints[0][2] = np.nan
    off = dataclasses.replace(readings, joint_positions=tuple(joints))
    r_fast, r_ref = fast.sense(t, off, reference), ref.sense(t, off, reference)
    assert _rel(r_fast.tau, r_ref.tau) < TICK_TOL
    no_wrist = dataclasses.replace(readings, wrist_wrenches=(None, readings.wrist_wrenches[1]))
    for controller in (fast, ref):
        if controller.internal_integral.gain > 0:
            with pytest.raises(coopctl.ConfigError, match="internal_ki"):
                controller.sense(t, no_wrist, reference)
        else:
            assert controller.sense(t, no_wrist, reference).status == "optimal"


@pytest.mark.parametrize("how", ["deepcopy", "copy"])
def test_a_copied_rate_filter_keeps_its_own_state(how: str) -> None:
    """A deep or shallow copy of a rate filter whose state the core's buffer holds: the
    core's update of the original (in place, then adopted) leaves the copy's rates as
    they were, and the copy's own buffer then holds its state, sharing no memory."""
    import copy

    from coopctl.control.joint_rates import JointRateFilter

    rf = JointRateFilter([3, 3], 20.0)
    for k in range(3):
        rf.update([np.full(3, 0.1 * k), np.full(3, -0.2 * k)], 1e-3 * k)
    buf = rf.core_state()
    assert buf is not None
    twin = getattr(copy, how)(rf)
    before = twin.rates
    buf[:] = 7.0   # what a core tick writes: new samples, rates and time
    buf[-1] = 5e-3
    rf.adopt_core_state()
    np.testing.assert_array_equal(np.concatenate(rf.rates), np.full(6, 7.0))
    for r_t, r_b in zip(twin.rates, before, strict=True):
        np.testing.assert_array_equal(r_t, r_b)
    own = twin.core_state()
    assert own is not None and not np.shares_memory(own, buf)
    np.testing.assert_array_equal(own[6:12], np.concatenate(before))


def test_the_integral_the_core_updates_is_a_new_array_each_tick() -> None:
    """The integral an earlier core tick gave keeps its values (the core changes its
    own buffer in place, the integral is copied out), and a copy of the integral
    shares no buffer with it."""
    import copy

    cfg, kept = _recorded("paper_rigid", 40)
    fast, ref = _controllers(cfg)
    held = []
    for t, readings, reference in kept:
        fast.sense(t, readings, reference)
        ref.sense(t, readings, reference)
        held.append((fast.internal_integral.integral, fast.internal_integral.integral.copy()))
    assert fast.internal_integral.integral is not held[-2][0]
    for now, then in held:
        np.testing.assert_array_equal(now, then)
    twin = copy.copy(fast.internal_integral)
    assert "_core_kept" not in twin.__dict__
    np.testing.assert_allclose(fast.internal_integral.integral, ref.internal_integral.integral,
                               rtol=TICK_TOL, atol=1e-12)


def test_a_guess_of_other_sizes_goes_the_python_way() -> None:
    """A hand-built warm start whose elastic part has another size is not handed to the
    core (its fit would read past it): the tick is the Python tick's, whose error
    names it, as on the Python backend."""
    fast, ref, (t, readings, reference) = _after_two_ticks()
    for controller in (fast, ref):
        guess = controller.estimate_guess
        controller.estimate_guess = dataclasses.replace(guess, q_e=np.zeros(1),
                                                        qd_e=np.zeros(1))
    assert fast._sense_in_core(t, readings, reference) is None
    errors = []
    for controller in (fast, ref):
        with pytest.raises(ValueError) as info:
            controller.sense(t, readings, reference)
        errors.append(type(info.value))
    assert errors[0] is errors[1]


def test_new_gains_reach_the_cores_tick() -> None:
    """The core tick's fixed input is kept per gains object: new gains (a frozen
    value, replaced) give the Python tick's torques under those gains."""
    cfg, kept = _recorded("paper_rigid", 30)
    fast, ref = _controllers(cfg)
    for i, (t, readings, reference) in enumerate(kept):
        if i == 15:
            for controller in (fast, ref):
                controller.gains = dataclasses.replace(controller.gains,
                                                       kp=np.asarray(controller.gains.kp) * 2)
        r_fast, r_ref = fast.sense(t, readings, reference), ref.sense(t, readings, reference)
        assert _rel(r_fast.tau, r_ref.tau) < TICK_TOL
    assert fast.__dict__["_plan_kept"][1] is fast.gains
