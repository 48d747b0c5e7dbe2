"""The Kalman filter's time-varying start kept with its design (coopctl.control.kalman_start).

The observer reads the kept gains instead of running the recursion in the loop; it must
give the recursion's estimates bit for bit, keep doing so when it leaves the kept start
(a skipped sample, a cap on the kept gains), and the recursion itself must be the
textbook one (a scalar filter's closed form).
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from coopctl.config.loop_builder import build_closed_loop
from coopctl.config.parsing import load_config
from coopctl.control import kalman_start
from coopctl.control.observer import GAIN_CONVERGENCE, KalmanDesign, StateObserver
from tests.conftest import CONFIGS


@cache
def _design() -> KalmanDesign:
    ctrl = build_closed_loop(load_config(CONFIGS / "paper_flexible.yaml"), CONFIGS).controller
    obs = ctrl.sensed.observer   # type: ignore[attr-defined]
    assert obs is not None
    return obs.design   # type: ignore[no-any-return]


def _run(obs: StateObserver, steps: list[int], seed: int = 0) -> list[np.ndarray]:
    """Feed readings sampled at ``steps`` (tick indices), a delay of one tick."""
    dsg, rng = obs.design, np.random.default_rng(seed)
    h, out = dsg.period, []
    for k in steps:
        obs.record_input((k - 1) * h, 0.1 * rng.standard_normal(dsg.B.shape[1]))
        y = dsg.y0 + 1e-3 * rng.standard_normal(dsg.C.shape[0])
        out.append(obs.estimate(k * h, y, (k - 1) * h))
    return out


def test_the_design_keeps_its_start_until_it_converges() -> None:
    dsg = _design()
    assert 10 < len(dsg.start) < kalman_start.START_MAX and dsg.start_end is None
    scale = np.abs(dsg.M).max()
    assert np.abs(dsg.start[-1] - dsg.M).max() <= GAIN_CONVERGENCE * scale
    assert np.abs(dsg.start[-2] - dsg.M).max() > GAIN_CONVERGENCE * scale


@pytest.mark.parametrize("steps", [list(range(1, 301)),
                                   # a skipped sample in the start, then one per tick
                                   [*range(1, 21), *range(22, 301)]],
                         ids=["every tick", "a sample skipped"])
def test_the_kept_start_gives_the_recursions_estimates_bit_for_bit(steps: list[int]) -> None:
    dsg = _design()
    kept, online = StateObserver(dsg), StateObserver(replace(dsg, start=(), start_end=None))
    for a, b in zip(_run(kept, steps), _run(online, steps), strict=True):
        np.testing.assert_array_equal(a, b)
    assert kept.P is None and online.P is None   # both on the steady gain by the end


def test_the_covariance_read_during_the_start_is_the_recursions() -> None:
    dsg = _design()
    kept, online = StateObserver(dsg), StateObserver(replace(dsg, start=(), start_end=None))
    for n in (1, 5):
        _run(kept, list(range(1, n + 1))), _run(online, list(range(1, n + 1)))
        p_kept, p_online = kept.P, online.P
        assert p_kept is not None and p_online is not None
        np.testing.assert_array_equal(p_kept, p_online)
        kept, online = StateObserver(dsg), StateObserver(replace(dsg, start=(),
                                                                 start_end=None))
    # Setting it (a restart at a new design point) carries the start on from there.
    kept.P = 2.0 * dsg.P0
    online.P = 2.0 * dsg.P0
    for a, b in zip(_run(kept, list(range(1, 50))), _run(online, list(range(1, 50))),
                    strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_capped_start_goes_on_with_the_recursion(monkeypatch: pytest.MonkeyPatch) -> None:
    dsg = _design()
    monkeypatch.setattr(kalman_start, "START_MAX", 5)
    gains, end = kalman_start.start_gains(dsg.A, dsg.C, dsg.Q, dsg.R, dsg.M, dsg.P0,
                                          GAIN_CONVERGENCE)
    assert len(gains) == 5 and end is not None
    for a, b in zip(gains, dsg.start[:5], strict=True):
        np.testing.assert_array_equal(a, b)
    capped = replace(dsg, start=gains, start_end=end)
    steps = list(range(1, 301))
    for a, b in zip(_run(StateObserver(capped), steps), _run(StateObserver(dsg), steps),
                    strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_recursion_is_a_scalar_filters_closed_form() -> None:
    """x+ = a x + w, y = x + v: P- = a^2 P+ + q, K = P- / (P- + r), P+ = (1 - K) P-,
    converging to the steady K of the scalar Riccati equation."""
    a, q, r, p0 = 0.9, 0.01, 0.04, 1.0
    # The steady a-priori P solves P = a^2 P r / (P + r) + q: a quadratic in P.
    coeffs = [1.0, r - a * a * r - q, -q * r]
    p_ss = max(np.roots(coeffs).real)
    m = np.array([[p_ss / (p_ss + r)]])
    gains, end = kalman_start.start_gains(np.array([[a]]), np.eye(1), np.array([[q]]),
                                          np.array([[r]]), m, np.array([[p0]]), 1e-12)
    assert end is None
    prior = p0
    for g in gains:
        k = prior / (prior + r)
        assert g[0, 0] == pytest.approx(k, rel=1e-14)
        prior = a * a * (1.0 - k) * prior + q
    assert gains[-1][0, 0] == pytest.approx(m[0, 0], rel=1e-12)
