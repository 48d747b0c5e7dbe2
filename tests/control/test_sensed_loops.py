"""Closed loops on a cell's sensors: the shipped paper cases, nonlinear runs.

Every controller here reads only the encoders and the wrist force/torque sensors (the
configs' default sensors, at their data-sheet noise, 1 ms late); "actual" figures are
the plant's.  The oracle runs (the plant's own state) are the comparison.  Figures
measured on this machine's default OpenBLAS kernel; each bound states its margin.
"""

from __future__ import annotations

import copy
from functools import cache
from typing import Any

import numpy as np
import pytest

from coopctl.config.loop_builder import (
    build_closed_loop,
    linearize_sensed_loop,
    run_closed_loop,
)
from coopctl.config.parsing import parse_config
from coopctl.control.flexible_controller import FlexibleController
from coopctl.sim.loop import close_loop
from coopctl.sim.metrics import settling_time
from coopctl.sim.result import ClosedLoopResult
from tests.conftest import CONFIGS, config_dict

pytestmark = pytest.mark.numeric


def _run(name: str, **changes: Any) -> ClosedLoopResult:
    """Run a shipped config with ``section__key`` (or dotted path as tuple) changes."""
    data = copy.deepcopy(config_dict(name))
    for key, value in changes.items():
        node = data
        *path, last = key.split("__")
        for part in path:
            node = node.setdefault(part, {})
        if value is None:
            node.pop(last, None)
        else:
            node[last] = value
    return run_closed_loop(parse_config(data), CONFIGS)


@cache
def _flexible(kind: str) -> ClosedLoopResult:
    if kind == "lqg":
        return _run("paper_flexible", run__duration=0.8)
    return _run("paper_flexible", run__duration=0.8, plant__sensors={"set": "oracle"})


def _decay(res: ClosedLoopResult) -> float | None:
    return settling_time(np.asarray(res.t), np.asarray(res.elastic_energy), 0.01)


def _holds_limits(res: ClosedLoopResult, tau_limit: list[float],
                  rate_limit: list[float] | None, period: float = 1e-3) -> None:
    tau = np.asarray(res.tau)
    lim = np.asarray(tau_limit)
    assert np.all(np.abs(tau) <= lim * (1 + 1e-9)), np.abs(tau).max(axis=0)
    if rate_limit is not None:
        step = np.abs(np.diff(tau, axis=0)).max(axis=0)
        assert np.all(step <= np.asarray(rate_limit) * period * (1 + 1e-9)), step


def test_lqg_on_sensors_damps_the_strip_as_the_oracle_lqr_does() -> None:
    """Must-show 1: paper_flexible as shipped (encoders and wrist F/T, 1 ms late; the
    drives' limits 250, 250, 100 N m and 25, 25, 10 N m a tick), the first mode
    excited by 5 mm.

    Measured: the energy at 1 % of its start from 0.436 s with the observer (LQG) over
    a 1 s run, and with the LQR on the plant's own state (the oracle, same limits)
    within 2 times of it.  The collocated joint loop alone on the encoders, 1 ms
    late, with the shipped gains (kd 20: kd 100 made it unstable at 301 Hz, radius
    1.000872) is stable but slow: its linear loop's spectral radius is 0.999997, a
    time constant of 397 s, so its decay takes more than 10 x the LQG's.  The limits
    hold at every tick.  Bounds: the LQG's decay below 0.55 s and below 2 x the
    oracle's; the joint loop's slowest time constant above 10 x the LQG's decay.
    """
    lqg, oracle = _flexible("lqg"), _flexible("oracle")
    assert lqg.sensors == "cell" and oracle.sensors == "oracle"
    assert lqg.complete and oracle.complete
    t_lqg, t_oracle = _decay(lqg), _decay(oracle)
    assert t_lqg is not None and t_oracle is not None
    assert t_lqg < 0.55 and t_lqg <= 2.0 * t_oracle
    _holds_limits(lqg, [250.0, 250.0, 100.0], [2.5e4, 2.5e4, 1.0e4])
    active = np.asarray(lqg.metrics()["torque_limit_active_fraction"])
    assert active.max() < 0.1   # joint 3 at its limit on a few % of the ticks
    data = copy.deepcopy(config_dict("paper_flexible"))
    del data["controller"]["lqr"]
    alone = linearize_sensed_loop(build_closed_loop(parse_config(data), CONFIGS))
    rho = alone.spectral_radius
    assert rho < 1.0 and -1e-3 / np.log(rho) > 10 * t_lqg, rho


def test_rigid_internal_wrench_is_closed_on_the_wrist_sensors() -> None:
    """Must-show 5: paper_rigid, 50 N squeeze after the 0.1 m / 0.1 rad move, 10 % mass
    error and 5 mm grasp offsets in the plant, wrist F/T at the ATI Delta's noise.

    The plant's internal wrench averaged over the last 0.2 s: with the F/T integral
    (internal_ki = 20/s, as shipped) (-0.0001 N, -0.033 N, +0.001 N m) off the demand
    (measured), without it (+0.309 N, -0.332 N, -0.436 N m).  Bounds 0.05 N and
    0.05 N m with it (the issue's), 0.2 without (it must be the model's error).
    """
    mismatch = {"mass_scale": 1.1, "grasp_offsets": [[0.005, 0.0, 0.0], [0.0, 0.005, 0.0]]}
    out = {}
    for ki in (20.0, 0.0):
        res = _run("paper_rigid", plant__mismatch=mismatch, controller__gains__internal_ki=ki)
        assert res.complete and res.sensors == "cell"
        t = np.asarray(res.t)
        late = t >= t[-1] - 0.2 + 1e-9
        err = (np.asarray(res.internal_wrench)[late]
               - np.asarray(res.internal_demand)[late]).mean(axis=0)
        out[ki] = err
    assert np.all(np.abs(out[20.0]) < 0.05), out[20.0]
    assert np.all(np.abs(out[0.0]) > 0.2), out[0.0]


#: Must-show 6: 60 % of each case's peak torque on the cell's sensors with no limits
#: (measured: paper_rigid 48.17, 34.16, 7.86, 56.78, 24.90, 8.03 N m; paper_articulated
#: 224.74, 66.93, 207.40, 224.95, 67.03, 207.35; paper_flexible 57.99, 114.53, 172.50).
SIXTY_PERCENT = {
    "paper_rigid": [28.9, 20.5, 4.7, 34.1, 14.9, 4.8],
    "paper_articulated": [134.8, 40.2, 124.4, 135.0, 40.2, 124.4],
    "paper_flexible": [34.8, 68.7, 103.5],
}


@pytest.mark.parametrize("name", sorted(SIXTY_PERCENT))
def test_tight_limits_hold_in_every_class(name: str) -> None:
    """Must-show 6: limits at 60 % of the unconstrained peak, on the cell's sensors.

    Every torque within its limits at every tick and the run complete (stable); the
    metrics name the joints held at a limit.  Measured, with the tight limits against
    without: paper_rigid pose error up to 0.224 m against 2.3e-4 m (60 % of the
    peak cannot hold the 2 kg bar against gravity with the 50 N squeeze: the QP
    relaxes the motion, every joint at a limit on 60-100 % of the ticks, and the bar
    sags, still accelerating at the end of the 1.5 s run);
    paper_articulated 1.8 mrad against 0.23 mrad, decay 0.597 s against 0.586 s;
    paper_flexible decay 0.445 s against 0.426 s.
    """
    lim = SIXTY_PERCENT[name]
    duration = {"paper_flexible": 0.8}.get(name)
    changes: dict[str, Any] = {"controller__distribution__tau_limit": lim,
                               "controller__distribution__rate_limit": None}
    if duration:
        changes["run__duration"] = duration
    res = _run(name, **changes)
    assert res.complete and res.sensors == "cell"
    _holds_limits(res, lim, None)
    m = res.metrics()
    assert m["active_torque_limits"]   # some joint was held at its limit
    if name == "paper_rigid":
        # The sag is a slowed fall, not a hold, so its depth at the end of the run
        # depends on when the saturated QP's active set first gives way, which moves
        # with round-off: 0.224 m here (both kernels), 0.308 m on a CI machine
        # (Prescott).  What the limited torques still guarantee is that the fall is
        # slow: a mean acceleration 2 e / T^2 below 0.05 g (measured 0.020 g and
        # 0.028 g; a free fall, as with no arm force, is 1 g, 11 m in the run).
        sag = 2.0 * max(m["pose_max"][:2]) / res.t[-1] ** 2
        assert sag < 0.05 * 9.81
    if name == "paper_articulated":
        assert m["elastic_decay_time"] is not None and m["elastic_decay_time"] < 0.7
    if name == "paper_flexible":
        assert m["elastic_decay_time"] is not None and m["elastic_decay_time"] < 0.55


def test_observer_is_redesigned_with_the_gain_schedule() -> None:
    """paper_flexible on the cell's sensors, a 0.05 m move with redesign_distance 0.02 m:
    three design points (each with its observer), the estimate carried from one to the
    next; the run completes, the final pose error below 0.02 m (measured 3.3e-3 m) and the
    estimated elastic coordinates finite throughout."""
    data = copy.deepcopy(config_dict("paper_flexible"))
    data["run"] = {"duration": 0.6}
    data["reference"] = {"type": "minimum_jerk", "goal": [0.05, 0.0, 0.0], "duration": 0.5}
    data["plant"]["initial"] = {"equilibrium": True}
    setup = build_closed_loop(parse_config(data), CONFIGS)
    res = close_loop(setup.plant, setup.controller, setup.reference, setup.duration,
                     setup.period)
    loop = setup.controller
    assert isinstance(loop, FlexibleController) and loop.sensing is not None
    assert len(loop.design_times) == 3 and loop.design_point.sensed is not None
    assert res.complete and res.sensors == "cell"
    est = np.asarray(res.q_e_estimate)
    assert est.shape == (600, 4) and np.all(np.isfinite(est))
    assert np.abs(np.asarray(res.pose_error)[-1]).max() < 0.02
