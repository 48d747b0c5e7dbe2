"""The closed loop's typed results: one :class:`TickRecord` a tick, :class:`RunMetrics`."""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import coopctl.sim.loop as loop
import coopctl.sim.metrics as metrics_module
from coopctl.app.files import json_ready
from coopctl.control.controller import Controller, Gains
from coopctl.control.distribution_types import DistributionSettings
from coopctl.control.tick import TickStatus
from coopctl.control.trajectory import MinimumJerk
from coopctl.errors import ConfigError
from coopctl.model.equilibrium import static_equilibrium
from coopctl.sim.loop import close_loop
from coopctl.sim.metrics import RunMetrics, metrics_from_arrays
from coopctl.sim.plant import Plant
from coopctl.sim.result import ClosedLoopResult, TickRecord
from tests.conftest import shipped

TICKS = 12
SERIES = tuple(f.name for f in dataclasses.fields(TickRecord))


def _run(ticks: int = TICKS) -> ClosedLoopResult:
    """paper_rigid, torque limits on, a small move: ``ticks`` ticks of 1 ms."""
    system = shipped("paper_rigid")
    _, start = static_equilibrium(system, system.nominal_pose)
    lim = np.full(6, 300.0)
    ctrl = Controller(system, Gains(kp=400.0, kd=40.0),
                      DistributionSettings(w_effort=1e-6, tau_min=-lim, tau_max=lim),
                      np.array([50.0, 0.0, 0.0]))
    goal = system.nominal_pose + np.array([0.1, 0.0, 0.1])
    return close_loop(Plant(system, start), ctrl,
                      MinimumJerk(system.nominal_pose, goal, 0.0, 1.0), ticks * 1e-3, 1e-3)


@cache
def _result() -> ClosedLoopResult:
    return _run()


def test_each_tick_is_one_complete_record() -> None:
    """A record a tick, frozen; the series are read-only tuples of the records' fields."""
    res = _result()
    assert res.complete and len(res.records) == TICKS
    assert all(type(r) is TickRecord for r in res.records)
    for name in SERIES:
        column = getattr(res, name)
        assert isinstance(column, tuple) and len(column) == TICKS
        assert all(a is getattr(r, name) for a, r in zip(column, res.records, strict=True))
        with pytest.raises(AttributeError):
            setattr(res, name, [])
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.records[0].t = 1.0  # type: ignore[misc]
    np.testing.assert_allclose(res.t, 1e-3 * np.arange(TICKS), atol=1e-12)
    assert all(type(s) is TickStatus for s in res.status)


def test_an_interrupt_half_way_through_a_tick_leaves_no_partial_row(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C while the 5th tick's record is being built (its pose error and torques
    done, its status not yet): 4 ticks kept, every series and array 4 rows long."""
    calls = []

    def status(value: str) -> TickStatus:
        calls.append(value)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return TickStatus(value)

    monkeypatch.setattr(loop, "TickStatus", status)
    res = _run()
    assert not res.complete and res.stop_reason is not None
    assert res.stop_reason.startswith("interrupted: Ctrl-C")
    assert len(res.records) == 4
    assert {len(getattr(res, name)) for name in SERIES} == {4}
    arrays = res.arrays()
    assert {v.shape[0] for k, v in arrays.items() if v.ndim and not k.startswith("tau_m")} \
        == {4}
    assert res.metrics()["ticks"] == 4


def test_the_npz_gets_the_status_strings(tmp_path: Path) -> None:
    """TickStatus members become their plain strings in the arrays and the saved npz,
    and plain-str keys of the metrics' ``qp_status``."""
    res = _result()
    arrays = res.arrays()
    assert arrays["status"].dtype.kind == "U"
    assert arrays["status"].tolist() == [s.value for s in res.status] == ["optimal"] * TICKS
    series: dict[str, Any] = dict(arrays)
    np.savez_compressed(tmp_path / "t.npz", **series)
    with np.load(tmp_path / "t.npz") as npz:
        assert npz["status"].tolist() == ["optimal"] * TICKS
        loaded = {k: npz[k] for k in npz.files}
    for qp_status in (res.metrics().qp_status, metrics_from_arrays(loaded).qp_status):
        assert qp_status == {"optimal": TICKS}
        assert all(type(k) is str for k in qp_status)
    assert json.dumps(json_ready(res.metrics())["qp_status"]) == f'{{"optimal": {TICKS}}}'


def test_run_metrics_is_a_read_only_mapping_of_the_old_dict() -> None:
    """The same keys in the same order and the same values as the dict the metrics were
    (``_metrics_dict``, from the same arrays), read as a Mapping."""
    arrays = _result().arrays()
    old = metrics_module._metrics_dict(arrays)
    m = metrics_from_arrays(arrays)
    assert isinstance(m, RunMetrics) and isinstance(m, Mapping)
    assert list(m) == list(m.keys()) == list(old) and len(m) == len(old) == 30
    assert all(m[k] is old[k] or m[k] == old[k] for k in old)
    assert m == old and dict(m) == old and m.to_dict() == old
    assert m["ticks"] == m.ticks == TICKS and "pose_rms" in m and "nope" not in m
    assert m.get("nope") is None and m.get("nope", 3) == 3 and m.get("ticks") == TICKS
    with pytest.raises(KeyError):
        m["nope"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.ticks = 0  # type: ignore[misc]
    assert m.tau_limit_ratio is not None and m.tau_limit_ratio_max is not None
    # to_dict is a copy: changing it leaves the metrics as they were.
    d = m.to_dict()
    d["pose_rms"].append(1.0)  # type: ignore[attr-defined]
    assert m["pose_rms"] == old["pose_rms"]


def test_metrics_json_round_trip_equals_the_old_dict() -> None:
    """metrics.json text from RunMetrics is the old dict's, key order included; read back
    it gives equal metrics (extras too)."""
    for res in (_result(), ClosedLoopResult(dt=1e-3)):
        arrays = res.arrays()
        m = metrics_from_arrays(arrays)
        text = json.dumps(json_ready(m), indent=2)
        assert text == json.dumps(json_ready(metrics_module._metrics_dict(arrays)), indent=2)
        assert json.dumps(json_ready(m.to_dict()), indent=2) == text
        back = RunMetrics.from_dict(json.loads(text))
        assert back == json.loads(text) and back.extra == {}
    run = m.extended(model_range={"ok": True}, missing_files=[])
    loaded = json.loads(json.dumps(json_ready(run)))
    assert RunMetrics.from_dict(loaded) == run and list(RunMetrics.from_dict(loaded)) == list(run)
    with pytest.raises(ConfigError, match="missing"):
        RunMetrics.from_dict({"ticks": 0})


def test_extended_adds_extras_after_the_fields_and_replaces_fields_in_place() -> None:
    """The run folder's keys: ``model_range`` and ``missing_files`` after the fields,
    ``complete`` and ``stop_reason`` replaced where they are; the original unchanged."""
    m = _result().metrics()
    out = m.extended(model_range={"a": 1}).extended(missing_files=["x.png"], complete=False,
                                                    stop_reason="write failed: x.png")
    keys = list(out)
    assert keys == [*m, "model_range", "missing_files"]
    assert out["complete"] is False and out.complete is False and m.complete is True
    assert out["stop_reason"] == "write failed: x.png" and m.stop_reason is None
    assert out["missing_files"] == ["x.png"] and out.extra == {"model_range": {"a": 1},
                                                               "missing_files": ["x.png"]}
    assert list(out.to_dict()) == keys and "model_range" not in m
    fields: dict[str, Any] = {k: m[k] for k in m}
    with pytest.raises(ConfigError, match="ticks"):
        RunMetrics(**fields, extra={"ticks": 1})


def test_an_empty_result_has_empty_series_and_metrics() -> None:
    """No tick: empty lists, (0, ...) arrays, zero ticks and None statistics."""
    res = ClosedLoopResult(dt=1e-3)
    assert res.t == () and res.status == () and res.arrays()["tau"].shape == (0, 0)
    m = res.metrics()
    assert m["ticks"] == 0 and m["pose_rms"] is None and m["qp_status"] == {}


def _rigid_run(mismatch: dict[str, Any] | None) -> ClosedLoopResult:
    """paper_rigid (50 N squeeze, the 0.1 m / 0.1 rad move, 1.5 s), plant mismatched."""
    from coopctl.config.loop_builder import run_closed_loop
    from coopctl.config.parsing import parse_config
    from tests.conftest import CONFIGS, config_dict

    data = config_dict("paper_rigid")
    # The QP on the plant's state, open loop on the model (the oracle set, no F/T
    # integral): the wrist-sensor loop is tests/control/test_sensed_loops.py's.
    data.setdefault("plant", {})["sensors"] = {"set": "oracle"}
    data["controller"]["gains"]["internal_ki"] = 0.0
    if mismatch is not None:
        data["plant"]["mismatch"] = mismatch
    return run_closed_loop(parse_config(data), CONFIGS)


@pytest.mark.slow
def test_the_recorded_internal_wrench_is_the_plants_not_the_controllers() -> None:
    """The "actual" internal wrench is the plant's grasp wrenches projected on its basis.

    Perfect model: the plant's and the controller's prediction agree to 2e-9 N (both are
    linear in the same torques on the same model, by different factorisations; measured
    1.9e-10 on the default and the Prescott kernels).  10 % mass mismatch
    and 5 mm grasp offsets (issue 16, must-show 5, open loop on the model): the
    prediction still says the demand, the plant's squeeze is off by a quarter newton.
    Measured over the last 0.2 s: plant minus demand (+0.233, -0.371, -0.442) [N, N, N m],
    the estimate minus demand (-3.6e-5, -2.4e-5, +2.0e-5) (the QP's tracking error), the
    same on both kernels;
    asserted: the plant off by more than 0.1 in every direction, the estimate within
    1e-3 of the demand.
    """
    same = _rigid_run(None)
    a = same.arrays()
    np.testing.assert_allclose(a["internal_wrench"], a["internal_wrench_estimate"], atol=2e-9)
    off = _rigid_run({"mass_scale": 1.1,
                      "grasp_offsets": [[0.005, 0.0, 0.0], [0.0, 0.005, 0.0]]})
    b = off.arrays()
    last = b["t"] >= b["t"][-1] - 0.2
    actual = b["internal_wrench"][last].mean(axis=0) - b["internal_demand"][last].mean(axis=0)
    predicted = (b["internal_wrench_estimate"][last].mean(axis=0)
                 - b["internal_demand"][last].mean(axis=0))
    print("plant - demand", actual, "estimate - demand", predicted)
    assert np.all(np.abs(actual) > 0.1)
    assert np.all(np.abs(predicted) < 1e-3)


def _flexible_run(**edits: Any) -> ClosedLoopResult:
    """paper_flexible with ``edits`` ({"a.b": value}) applied to its config."""
    from coopctl.app.overrides import set_key
    from coopctl.config.loop_builder import run_closed_loop
    from coopctl.config.parsing import parse_config
    from tests.conftest import CONFIGS, config_dict

    data = config_dict("paper_flexible")
    # The loop's guards on the state-feedback law (the oracle set: plant.sensing's
    # delay) without the drives' limits; on the cell's sensors:
    # tests/control/test_sensed_loops.py.
    data["plant"]["sensors"] = {"set": "oracle"}
    del data["controller"]["distribution"]
    data["controller"]["gains"]["joint_kd"] = 100.0   # the law's measured joint PD
    for key, value in edits.items():
        set_key(data, key.replace("__", "."), value)
    return run_closed_loop(parse_config(data), CONFIGS)


@pytest.mark.slow
def test_a_run_whose_vibration_grows_ends_as_diverged() -> None:
    """paper_flexible with a 2 ms sensing delay is unstable (issue 16: 0.17 J to 163 J in
    0.2 s, and it used to end ``complete``): now it stops as diverged once the vibration
    energy passes 100 times its first tick's, keeping the ticks so far."""
    res = _flexible_run(plant__sensing__delay=0.002)
    assert not res.complete
    assert res.stop_reason is not None and res.stop_reason.startswith(
        "diverged: the vibration energy")
    e = np.asarray(res.elastic_energy)
    assert e[-1] > 100 * e[0] and np.all(e[:-1] <= 100 * e[0])
    assert res.t[-1] < 0.5   # measured: stops at t = 0.216 s of the 1.5 s (17.5 J > 17.11 J)


@pytest.mark.slow
def test_the_flexible_class_holds_its_torque_limits() -> None:
    """paper_flexible with ``tau_limit = 300`` (issue 16: the torque reached 1.99 times the
    limit, exit 0): the limits QP holds every tick within the limits, names joint 2 as
    active, and the loop settles as without the limit.  Measured: 300 N m peak (455
    unlimited), active 0.25 % of the ticks, decay time 0.463 s (0.453 s unlimited)."""
    res = _flexible_run(controller__distribution__tau_limit=300.0)
    assert res.complete
    tau = np.asarray(res.tau)
    assert np.abs(tau).max() <= 300.0
    m = res.metrics()
    assert m["active_torque_limits"] == [2]
    assert m["elastic_decay_time"] is not None and m["elastic_decay_time"] < 0.6


def test_a_controller_that_does_not_hold_its_limits_ends_as_diverged() -> None:
    """A torque beyond the controller's limits ends the run as diverged, naming the joint
    (here the flexible controller's limiter swapped for one without limits)."""
    from coopctl.app.overrides import set_key
    from coopctl.config.loop_builder import build_closed_loop
    from coopctl.config.parsing import parse_config
    from coopctl.control.torque_limits import TorqueLimiter
    from tests.conftest import CONFIGS, config_dict

    data = config_dict("paper_flexible")
    data["plant"]["sensors"] = {"set": "oracle"}   # its torque peaks at 455 N m
    data["controller"]["distribution"] = {"tau_limit": 300.0}
    set_key(data, "run.duration", 0.05)
    setup = build_closed_loop(parse_config(data), CONFIGS)
    setup.controller.limiter = TorqueLimiter(DistributionSettings())
    res = close_loop(setup.plant, setup.controller, setup.reference, setup.duration,
                     setup.period, substeps=setup.substeps)
    assert not res.complete and res.stop_reason is not None
    assert re.match(r"diverged: torque 2 = -?\d+(\.\d+)? N m is beyond its (upper|lower) "
                    r"limit -?300 N m at t = ", res.stop_reason)
    assert np.abs(np.asarray(res.tau)[-1]).max() > 300.0


def test_an_energy_bound_from_the_config_is_used() -> None:
    """``run.max_elastic_energy`` below the first tick's energy stops the run at tick 1."""
    res = _flexible_run(run__max_elastic_energy=0.01, run__duration=0.01)
    assert not res.complete and len(res.t) == 1
    assert res.stop_reason is not None and "(run.max_elastic_energy)" in res.stop_reason


def _run_with_limit(name: str, limit: Any = None) -> ClosedLoopResult:
    from coopctl.app.overrides import set_key
    from coopctl.config.loop_builder import run_closed_loop
    from coopctl.config.parsing import parse_config
    from tests.conftest import CONFIGS, config_dict

    data = config_dict(name)
    # The state-feedback laws (the oracle set), as before the sensors: no drive limits
    # but the one tested, no F/T integral (the sensed cases: test_sensed_loops.py).
    data.setdefault("plant", {})["sensors"] = {"set": "oracle"}
    data["controller"]["gains"] = {**data["controller"].get("gains", {}), "internal_ki": 0.0}
    if name == "paper_flexible":
        data["controller"].pop("distribution", None)
    if limit is not None:
        set_key(data, "controller.distribution.tau_limit", [float(x) for x in limit])
    return run_closed_loop(parse_config(data), CONFIGS)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper_flexible"])
def test_limits_at_sixty_percent_of_the_peak_hold_at_every_tick(name: str) -> None:
    """The oracle set's state-feedback law with every joint limited to 60 % of its
    unconstrained peak: every applied torque within its limit at every tick (the rigid
    QP to its tolerance, 1e-6 relative; the other classes exactly), the run complete,
    the metrics naming the joints that were held.  The three classes on the cell's
    sensors, the default, are tests/control/test_sensed_loops.py's
    ``test_tight_limits_hold_in_every_class``; here the flexible class's oracle law,
    which that test does not run (the rigid and articulated oracle cases were dropped
    from this test as the sensed test repeats them).  Measured (unlimited -> limited),
    default kernel:
    paper_rigid pose_max y 3.8e-7 -> 0.351 m (the QP gives up the motion for the 50 N
    squeeze at the limits: every tick has a joint at a limit, bounded but not tracking);
    paper_articulated pose_max theta 4.4e-6 -> 2.2e-3 rad, decay 0.594 -> 0.603 s
    (11 % of the ticks limited); paper_flexible decay 0.453 -> 0.463 s (0.85 %)."""
    free = _run_with_limit(name)
    peak = np.abs(np.asarray(free.tau)).max(axis=0)
    held = _run_with_limit(name, 0.6 * peak)
    assert held.complete, held.stop_reason
    tau = np.abs(np.asarray(held.tau))
    assert np.all(tau <= 0.6 * peak * (1 + 1e-6))
    active = held.metrics()["active_torque_limits"]
    assert len(active) > 0
    assert set(active) == set(np.flatnonzero(np.isclose(tau, 0.6 * peak, rtol=1e-6).any(axis=0)))
