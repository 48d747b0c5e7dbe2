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


class _Recursion(StateObserver):
    """The observer as it was before the kept start: the Kalman recursion in the loop.

    Its ``_gain`` is a literal copy of the one it replaced, the reference the kept start
    must reproduce to the bit; its covariance is :attr:`cov`.
    """

    def __init__(self, design: KalmanDesign) -> None:
        super().__init__(replace(design, start=(), start_cov=()))
        self.cov: np.ndarray | None = design.P0.copy()

    def _gain(self, k_s: int) -> np.ndarray:
        dsg = self.design
        if self.cov is None:
            return dsg.M
        if self.k is not None:
            for _ in range(k_s - self.k):
                self.cov = dsg.A @ self.cov @ dsg.A.T + dsg.Q
        c, p = dsg.C, self.cov
        gain = np.asarray(np.linalg.solve(c @ p @ c.T + dsg.R, c @ p).T, dtype=float)
        self.cov = p - gain @ c @ p
        self.cov = 0.5 * (self.cov + self.cov.T)
        scale = max(float(np.abs(dsg.M).max()), 1e-300)
        if float(np.abs(gain - dsg.M).max()) <= GAIN_CONVERGENCE * scale:
            self.cov = None
        return gain


def _run(obs: StateObserver, steps: list[int], seed: int = 0) -> list[np.ndarray]:
    """Feed readings sampled at ``steps`` (tick indices), a delay of one tick."""
    dsg, rng = obs.design, np.random.default_rng(seed)
    h, out = dsg.period, []
    for k in steps:
        obs.record_input((k - 1) * h, 0.1 * rng.standard_normal(dsg.B.shape[1]))
        y = dsg.y0 + 1e-3 * rng.standard_normal(dsg.C.shape[0])
        out.append(obs.estimate(k * h, y, (k - 1) * h))
    return out


def _same(a: list[np.ndarray], b: list[np.ndarray]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_the_design_keeps_its_start_until_it_converges() -> None:
    dsg = _design()
    assert 10 < len(dsg.start) < kalman_start.START_MAX and dsg.start_cov[-1] is None
    assert all(p is not None for p in dsg.start_cov[:-1])
    scale = np.abs(dsg.M).max()
    assert np.abs(dsg.start[-1] - dsg.M).max() <= GAIN_CONVERGENCE * scale
    assert np.abs(dsg.start[-2] - dsg.M).max() > GAIN_CONVERGENCE * scale


@pytest.mark.parametrize("steps", [list(range(1, 301)),
                                   # a skipped sample in the start, then one per tick
                                   [*range(1, 21), *range(22, 301)]],
                         ids=["every tick", "a sample skipped"])
def test_the_kept_start_gives_the_recursions_estimates_bit_for_bit(steps: list[int]) -> None:
    dsg = _design()
    kept, reference = StateObserver(dsg), _Recursion(dsg)
    _same(_run(kept, steps), _run(reference, steps))
    assert kept.P is None and reference.cov is None   # both on the steady gain by the end


def test_the_covariance_read_during_the_start_is_the_recursions() -> None:
    dsg = _design()
    kept, reference = StateObserver(dsg), _Recursion(dsg)
    p0 = kept.P
    assert p0 is not None and p0 is not dsg.P0   # a copy: the design's is shared
    np.testing.assert_array_equal(p0, dsg.P0)
    for n in (1, 5, 30):
        kept, reference = StateObserver(dsg), _Recursion(dsg)
        _run(kept, list(range(1, n + 1)))
        _run(reference, list(range(1, n + 1)))
        p = kept.P
        assert p is not None and reference.cov is not None
        np.testing.assert_array_equal(p, reference.cov)


def test_a_restart_mid_start_carries_the_recursion_on() -> None:
    """As FlexibleController._restart_observer does: after 30 ticks the covariance is
    set (here doubled) with the tick index kept; the next corrections predict from it."""
    dsg = _design()
    kept, reference = StateObserver(dsg), _Recursion(dsg)
    steps = list(range(1, 31))
    _same(_run(kept, steps), _run(reference, steps))
    p = kept.P
    assert p is not None and reference.cov is not None and kept.k == reference.k == 29
    kept.P = 2.0 * p
    reference.cov = 2.0 * reference.cov
    later = list(range(31, 200))
    _same(_run(kept, later, seed=1), _run(reference, later, seed=1))


def test_a_capped_start_goes_on_with_the_recursion(monkeypatch: pytest.MonkeyPatch) -> None:
    dsg = _design()
    monkeypatch.setattr(kalman_start, "START_MAX", 5)
    gains, covs = kalman_start.start_gains(dsg.A, dsg.C, dsg.Q, dsg.R, dsg.M, dsg.P0,
                                           GAIN_CONVERGENCE)
    assert len(gains) == len(covs) == 5 and covs[-1] is not None
    for a, b in zip(gains, dsg.start[:5], strict=True):
        np.testing.assert_array_equal(a, b)
    capped = replace(dsg, start=gains, start_cov=covs)
    steps = list(range(1, 301))
    _same(_run(StateObserver(capped), steps), _run(_Recursion(dsg), steps))


def test_the_recursion_is_a_scalar_filters_closed_form() -> None:
    """x+ = a x + w, y = x + v: P- = a^2 P+ + q, K = P- / (P- + r), P+ = (1 - K) P-,
    converging to the steady K of the scalar Riccati equation."""
    a, q, r, p0 = 0.9, 0.01, 0.04, 1.0
    # The steady a-priori P solves P = a^2 P r / (P + r) + q: a quadratic in P.
    coeffs = [1.0, r - a * a * r - q, -q * r]
    p_ss = max(np.roots(coeffs).real)
    m = np.array([[p_ss / (p_ss + r)]])
    gains, covs = kalman_start.start_gains(np.array([[a]]), np.eye(1), np.array([[q]]),
                                           np.array([[r]]), m, np.array([[p0]]), 1e-12)
    assert covs[-1] is None
    prior = p0
    for g, post in zip(gains, covs, strict=True):
        k = prior / (prior + r)
        assert g[0, 0] == pytest.approx(k, rel=1e-14)
        if post is not None:
            assert post[0, 0] == pytest.approx((1.0 - k) * prior, rel=1e-13)
        prior = a * a * (1.0 - k) * prior + q
    assert gains[-1][0, 0] == pytest.approx(m[0, 0], rel=1e-12)
