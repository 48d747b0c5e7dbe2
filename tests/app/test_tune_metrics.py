"""The tune's metrics, worst case and front, against hand-computed values and invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopctl.app.tune_eval import screen_trial
from coopctl.app.tune_metrics import (
    METRICS,
    dominates,
    front,
    run_metrics,
    screen_metrics,
    worst,
)
from coopctl.app.tune_space import load_space
from tests.app.tune_spaces import CONFIG, small_space

BAND = np.array([2e-3, 2e-3, 1e-2])


def test_screen_metrics_of_a_hand_made_response() -> None:
    """A 5-tick response: the peak pose over the band (y: 3 mm = 1.5 bands, theta 12
    mrad = 1.2), the energy below 1 % from t = 3 ms, torque 150 N m against a 100 N m
    limit on joint 2 (ratio 1.5, 2 ticks of 5 at or beyond a limit).  Exact up to
    round-off (1e-12)."""
    t = np.arange(5) * 1e-3
    pose = np.array([[1e-3, -3e-3, 0.0], [0, 0, 12e-3], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    energy = np.array([1.0, 0.5, 0.02, 0.005, 0.001])
    tau = np.array([[10.0, 150.0], [0, 100.0], [0, -50], [0, 0], [-20.0, 0]])
    m = screen_metrics(t, pose, energy, tau, BAND, np.array([-200.0, -100.0]),
                       np.array([200.0, 100.0]), 0.999)
    assert m["pose_excursion"] == pytest.approx(1.5, rel=1e-12)
    assert m["decay_time"] == pytest.approx(3e-3, rel=1e-12)
    assert m["tau_peak"] == 150.0
    assert m["torque_ratio"] == pytest.approx(1.5, rel=1e-12)
    assert m["limit_fraction"] == pytest.approx(0.4, rel=1e-12)
    assert m["spectral_radius"] == 0.999
    # Not settled within the horizon: inf; unstable: every cost inf.
    assert screen_metrics(t, pose, np.ones(5), tau, BAND, None, None, 0.9)["decay_time"] \
        == math.inf
    bad = screen_metrics(t, pose, energy, tau, BAND, None, None, 1.0001)
    assert bad["spectral_radius"] == 1.0001
    assert all(bad[k] == math.inf for k in METRICS if k != "spectral_radius")


def test_run_metrics_read_metrics_json_and_an_incomplete_run_is_infeasible() -> None:
    metrics = {"pose_max": [1e-3, 4e-3, 5e-3], "elastic_decay_time": 0.4,
               "elastic_energy_initial": 0.02, "tau_max": [50.0, 120.0],
               "tau_limit_ratio_max": 0.96, "torque_limit_active_fraction": [0.0, 0.02],
               "internal_error_rms": [0.5, 1.5, 0.25]}
    m = run_metrics(metrics, True, BAND)
    assert m == {"pose_excursion": pytest.approx(2.0, rel=1e-12), "decay_time": 0.4,
                 "tau_peak": 120.0, "torque_ratio": 0.96, "limit_fraction": 0.02,
                 "spectral_radius": 0.0, "internal_error": 1.5}
    # Vibration that does not settle within the run: inf; no vibration at all (a rigid
    # object): nothing to damp, 0.
    assert run_metrics({**metrics, "elastic_decay_time": None}, True, BAND)["decay_time"] \
        == math.inf
    rigid = {**metrics, "elastic_decay_time": None, "elastic_energy_initial": None}
    assert run_metrics(rigid, True, BAND)["decay_time"] == 0.0
    assert all(v == math.inf for v in run_metrics(metrics, False, BAND).values())


def test_the_worst_case_is_the_largest_per_metric() -> None:
    a = dict.fromkeys(METRICS, 1.0) | {"decay_time": 0.3}
    b = dict.fromkeys(METRICS, 0.5) | {"decay_time": 0.6}
    w = worst([a, b])
    assert w["decay_time"] == 0.6 and w["pose_excursion"] == 1.0


points = st.lists(st.tuples(st.floats(0, 10), st.floats(0, 10)), min_size=1, max_size=30)


@settings(max_examples=60, deadline=None)
@given(points)
def test_the_front_is_exactly_the_non_dominated_points(pts: list[tuple[float, float]]) -> None:
    """Every point off the front is dominated by one on it; no front point is
    dominated by any point."""
    names = ("a", "b")
    items = [{"a": x, "b": y} for x, y in pts]
    on = set(front(items, names))
    assert on
    for i, p in enumerate(items):
        beaten = any(dominates(q, p, names) for q in items)
        assert (i not in on) == beaten
        if i not in on:
            assert any(dominates(items[j], p, names) for j in on)


def test_infinite_points_are_never_on_the_front() -> None:
    items = [{"a": 1.0, "b": math.inf}, {"a": 2.0, "b": 2.0}]
    assert front(items, ("a", "b")) == [1]


def test_an_unstable_variant_prunes_the_trial_with_its_reason(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Joint kd 200 N m s/rad on the cell's 1 ms late encoders makes the loop unstable
    (spectral radius 1.0011130, to 1e-6: measured the same on two kernels to 1e-9): the
    trial is pruned at the first variant, the later ones not evaluated; a design the
    LQR refuses (rate weight 1e-5: its Riccati equation ill-conditioned) is pruned
    with the design's error."""
    space = load_space(small_space(tmp_path, variants=[
        {"name": "nominal"}, {"name": "heavy", "set": ["plant.mismatch.mass_scale=1.05"]}]),
        CONFIG).model_dump(mode="json")
    res = screen_trial(str(CONFIG), ["controller.gains.joint_kd=200.0"], space)
    assert "worst" not in res and list(res["variants"]) == ["nominal"]
    assert res["pruned"].startswith("nominal: the linear loop is not stable (spectral "
                                    "radius 1.00111")
    assert res["variants"]["nominal"]["spectral_radius"] == pytest.approx(1.0011130,
                                                                          abs=1e-6)
    refused = screen_trial(str(CONFIG), ["controller.lqr.rate_weight=1e-5"], space)
    assert refused["variants"] == {}
    assert refused["pruned"].startswith("nominal: ModelError: LQR cannot be designed")
    ok = screen_trial(str(CONFIG), [], space)
    assert list(ok["variants"]) == ["nominal", "heavy"] and "pruned" not in ok
