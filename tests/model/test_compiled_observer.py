"""The core's steady-gain observer step (``src/core/observer.cpp``) against numpy's.

:class:`coopctl.control.observer.StateObserver` with ``compiled=True`` and with
``compiled=False`` on paper_flexible's Kalman design, fed the same readings and inputs:
through the start's time-varying gains (numpy on both), then the steady gain, with the
encoders' delay, skipped samples and repeated ones.  The same products summed in another
order (Eigen's against OpenBLAS's), so the estimates agree to round-off.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from coopctl.config.loop_builder import build_closed_loop
from coopctl.config.parsing import load_config
from coopctl.control.flexible_controller import FlexibleController
from coopctl.control.observer import KalmanDesign, StateObserver
from coopctl.model import compiled_tick
from tests.conftest import CONFIGS, skip_without_the_core

#: Estimates of the two observers, relative to the largest entry (at least 1): measured
#: at most 5.3e-14 (default OpenBLAS kernel) and 5.7e-14 (Prescott) over 400 ticks, 281
#: of them on the steady gain.  The random inputs drive the disturbance estimate to a
#: few hundred N, whose products lose a few digits; the filter is stable, so the
#: round-off does not grow.  The bound leaves 17 times the worst.
OBSERVER_TOL = 1e-12


@pytest.fixture(autouse=True)
def _needs_the_core() -> None:
    """These tests need the core (tests/conftest.py: skip_without_the_core)."""
    skip_without_the_core()


@cache
def _design() -> KalmanDesign:
    ctrl = build_closed_loop(load_config(CONFIGS / "paper_flexible.yaml"), CONFIGS).controller
    assert isinstance(ctrl, FlexibleController) and ctrl.sensed is not None
    assert ctrl.sensed.observer is not None
    return ctrl.sensed.observer.design


def test_the_cores_steady_step_is_numpys(monkeypatch: pytest.MonkeyPatch) -> None:
    """400 ticks, a sample every tick with a two-tick delay, except a skipped sample
    (no new reading for a tick, then one two ticks after the last) and a repeated one:
    the estimates agree within OBSERVER_TOL, and the core's step ran on the steady
    ticks (every tick after the design's start gains, the repeated one excepted)."""
    design = _design()
    fast = StateObserver(design, compiled=True)
    ref = StateObserver(design, compiled=False)
    calls = {"core": 0}
    real = compiled_tick.CoreObserver.step

    def counted(self: compiled_tick.CoreObserver, *args: object) -> object:
        calls["core"] += 1
        return real(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(compiled_tick.CoreObserver, "step", counted)
    rng = np.random.default_rng(3)
    period, delay = design.period, 2
    ny, a = design.C.shape[0], design.B.shape[1]
    worst, steady = 0.0, 0
    start = len(design.start)
    for k in range(400):
        t = k * period
        sample = max(0, k - delay)
        if k == 250:
            sample -= 1          # no new sample this tick: the last one again
        if k == 300:
            continue             # a tick without readings: the next sample skips one
        y = design.y0 + 1e-3 * rng.standard_normal(ny)
        z_fast = fast.estimate(t, y, sample * period)
        z_ref = ref.estimate(t, y, sample * period)
        worst = max(worst, float(np.max(np.abs(z_fast - z_ref)) /
                                 max(1.0, float(np.max(np.abs(z_ref))))))
        u = rng.standard_normal(a)
        fast.record_input(t, u)
        ref.record_input(t, u)
        steady += k > start + delay + 1
    assert worst < OBSERVER_TOL
    assert fast.P is None and ref.P is None   # both on the steady gain
    assert calls["core"] >= steady - 3
    assert float(np.max(np.abs(fast.z - ref.z))) <= OBSERVER_TOL * max(
        1.0, float(np.max(np.abs(ref.z))))
    assert fast.k == ref.k and sorted(fast.inputs) == sorted(ref.inputs)


def test_readings_of_another_size_are_numpys_error() -> None:
    """A reading vector of the wrong length is left to numpy, which raises."""
    design = _design()
    obs = StateObserver(design, compiled=True)
    y = design.y0.copy()
    for k in range(len(design.start) + 5):
        obs.estimate(k * design.period, y, k * design.period)
        obs.record_input(k * design.period, np.zeros(design.B.shape[1]))
    with pytest.raises(ValueError):
        obs.estimate(1.0, np.zeros(design.y0.size + 1), 1.0)
