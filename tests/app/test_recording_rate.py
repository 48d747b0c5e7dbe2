"""The recording scene's rate and its anti-aliasing low-pass (coopctl.app.recording_rate)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from coopctl.app.recording_rate import MIN_SCENE_RATE, finite_prefix, lowpass, scene_sampling

RATE = 1000.0  # Hz: the shipped configs' control rate


def _signal(k: int, parts: list[tuple[float, float]]) -> np.ndarray:
    """(k, 1) samples at RATE of a sum of sines (amplitude, frequency [Hz])."""
    t = np.arange(k) / RATE
    return sum(a * np.sin(2 * np.pi * f * t) for a, f in parts)[:, None]  # type: ignore[return-value]


def test_the_automatic_rate_is_eight_times_the_vibration_and_filters_the_rest() -> None:
    """1 s of a 48.5 Hz vibration (the strip's mode that 100 Hz aliased) plus a 301 Hz
    one of 1/20 its amplitude (0.25 % of the variance): 99 % of the variance lies below
    57 Hz (the DCT's leakage of a sine cut at both ends), so the automatic rate is 500 Hz
    (8 x 57 Hz rounded to whole ticks: every 2nd tick), the cutoff 125 Hz; the share
    above it is the 301 Hz part's, 1/401, to 10 % (measured 0.00268: leakage again).
    The low-pass keeps the 48.5 Hz sine to 1e-3 of its amplitude away from the ends
    (measured 3.6e-4) and takes the 301 Hz one from 0.05 to below 1e-4 there (3.2e-6);
    within the first and last 50 ticks at most the 301 Hz amplitude remains (0.047)."""
    k = 1000
    slow, fast = _signal(k, [(1.0, 48.5)]), _signal(k, [(0.05, 301.0)])
    s = scene_sampling(k, RATE, slow + fast, np.eye(1))
    assert (s.stride, s.rate, s.cutoff, s.chosen) == (2, 500.0, 125.0, "automatic")
    assert s.removed_share == pytest.approx(1 / 401, rel=0.1)
    np.testing.assert_array_equal(s.idx, np.r_[np.arange(0, k, 2), k - 1])
    inner = slice(50, k - 50)
    kept = lowpass(slow + fast, RATE, s.cutoff)
    assert np.abs(kept - slow)[inner].max() < 1e-3
    assert np.abs(lowpass(fast, RATE, s.cutoff))[inner].max() < 1e-4
    assert np.abs(kept - slow).max() <= 0.05


def test_a_given_rate_is_rounded_to_whole_ticks_and_capped_at_the_tick_rate() -> None:
    """240 Hz -> every 4th tick (250 Hz); 5 kHz -> every tick (1 kHz, cutoff 250 Hz);
    no vibration (a rigid object) -> the 100 Hz floor, nothing removed."""
    vib = _signal(100, [(1.0, 10.0)])
    assert scene_sampling(100, RATE, vib, np.eye(1), rate=240.0).rate == 250.0
    s = scene_sampling(100, RATE, vib, np.eye(1), rate=5000.0)
    assert (s.stride, s.rate, s.cutoff, s.chosen) == (1, 1000.0, 250.0, "given")
    rigid = scene_sampling(100, RATE, np.zeros((100, 0)), np.zeros((0, 0)))
    assert (rigid.rate, rigid.removed_share) == (MIN_SCENE_RATE, 0.0)
    assert rigid.idx[-1] == 99 and scene_sampling(0, RATE, np.zeros((0, 0)),
                                                  np.zeros((0, 0))).idx.size == 0


@settings(max_examples=25, deadline=None)
@given(values=arrays(np.float64, st.tuples(st.integers(3, 80), st.integers(1, 3)),
                     elements=st.floats(-1e3, 1e3)),
       offset=st.floats(-1e3, 1e3), gain=st.floats(-10.0, 10.0),
       cutoff=st.floats(1.0, 499.0))
def test_the_lowpass_is_linear_and_keeps_constants(values: np.ndarray, offset: float,
                                                   gain: float, cutoff: float) -> None:
    """lowpass(g x + c) = g lowpass(x) + c: a linear filter with gain 1 at 0 Hz, whose
    end extension (point reflection) continues a constant as itself; 1e-9 of the
    signal's size is the round-off of two filter passes."""
    tol = 1e-9 * (1.0 + abs(gain) * np.abs(values).max() + abs(offset))
    np.testing.assert_allclose(lowpass(gain * values + offset, RATE, cutoff),
                               gain * lowpass(values, RATE, cutoff) + offset, atol=tol)
    np.testing.assert_allclose(lowpass(np.full_like(values, offset), RATE, cutoff), offset,
                               atol=tol)


def test_a_non_finite_tick_does_not_poison_the_filter_or_the_rate() -> None:
    """A 40 Hz vibration turning NaN at tick 150 of 200 (a diverged run kept to its stop):
    the first 150 ticks are the filter of those 150 alone, bit for bit; the ticks from
    150 on come back as they were (NaN, then inf, then the finite 1.0 after it), never
    spread over the finite ones; the rate and the removed share are those of the finite
    prefix."""
    values = np.hstack([_signal(200, [(1.0, 40.0), (0.1, 300.0)])] * 2)
    values[150, 0] = np.nan
    values[160, 1] = np.inf
    values[170:] = 1.0
    assert finite_prefix(values) == 150 and finite_prefix(values[:150]) == 150
    out = lowpass(values, RATE, 100.0)
    np.testing.assert_array_equal(out[:150], lowpass(values[:150], RATE, 100.0))
    assert np.isfinite(out[:150]).all()
    np.testing.assert_array_equal(out[150:], values[150:])
    gram = np.eye(2)
    got = scene_sampling(200, RATE, values, gram)
    prefix = scene_sampling(150, RATE, values[:150], gram)
    assert (got.stride, got.rate, got.cutoff) == (prefix.stride, prefix.rate, prefix.cutoff)
    assert got.removed_share == prefix.removed_share and np.isfinite(got.removed_share)
