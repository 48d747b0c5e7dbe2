"""The joint-rate filter: a filtered backward difference of the encoders' samples."""

from __future__ import annotations

import numpy as np
import pytest

import coopctl
from coopctl.control.joint_rates import DEFAULT_RATE_CUTOFF, JointRateFilter

T = 1e-3   # encoder sample period [s]


def test_rate_filter_ramp_gives_its_slope() -> None:
    """A ramp: after the low-pass transient ((1 - alpha)^k = 0.28^k, 200 samples) the rate
    is the slope to 5e-13 rad/s (measured 2.9e-14, the differences' round-off); a repeated
    sample time gives the same rates back whatever the positions."""
    filt = JointRateFilter([2, 1])
    assert filt.cutoff == DEFAULT_RATE_CUTOFF == 200.0
    rates: tuple[np.ndarray | None, ...] = ()
    for k in range(200):
        t = k * T
        rates = filt.update([np.array([0.3 + 0.7 * t, -1.1 * t]), np.array([2.0])], t)
    r0, r1 = rates
    assert r0 is not None and r1 is not None
    assert np.abs(r0 - [0.7, -1.1]).max() < 5e-13 and np.abs(r1).max() == 0.0
    again = filt.update([np.array([5.0, 5.0]), np.array([9.0])], 199 * T)
    assert again[0] is not None and np.array_equal(again[0], r0)


def test_rate_filter_sine_is_the_filters_response() -> None:
    """A 5 Hz sine: after 0.2 s the rate is the steady response of the backward
    difference and the low-pass, ``G = (1 - 1/z)/T alpha / (1 - (1 - alpha)/z)``, to
    2e-11 rad/s (measured 1.2e-12); its gain is within 4e-4 of the true derivative's
    (the stated attenuation, 3.15e-4) and it lags by under 1 ms (0.90 ms)."""
    w, amp = 2 * np.pi * 5.0, 0.2
    filt = JointRateFilter([1])
    ts = np.arange(1000) * T
    out = np.array([filt.update([np.array([amp * np.sin(w * t)])], t)[0] for t in ts])[:, 0]
    alpha = 1 - np.exp(-2 * np.pi * DEFAULT_RATE_CUTOFF * T)
    z = np.exp(1j * w * T)
    g = (1 - 1 / z) / T * alpha / (1 - (1 - alpha) / z)
    steady = amp * np.abs(g) * np.sin(w * ts + np.angle(g))
    assert np.abs(out - steady)[200:].max() < 2e-11
    assert 0.0 < 1 - np.abs(g) / w < 4e-4
    assert 0.0 < (np.pi / 2 - np.angle(g)) / w < 1e-3


def test_rate_filter_passes_nan_and_arms_off() -> None:
    """A NaN joint gives a NaN rate (the others unaffected); back on, it is NaN for one
    sample (no difference yet), then the plain difference; an arm off gives None."""
    filt = JointRateFilter([2, 1])
    filt.update([np.array([0.0, 0.0]), np.array([1.0])], 0.0)
    r = filt.update([np.array([np.nan, 1e-3]), None], T)
    assert r[0] is not None and np.isnan(r[0][0]) and r[1] is None
    assert abs(r[0][1] - 1.0 * (1 - np.exp(-2 * np.pi * 200 * T))) < 1e-12
    r = filt.update([np.array([0.5, 2e-3]), np.array([1.0])], 2 * T)
    assert r[0] is not None and np.isnan(r[0][0]) and r[1] is not None and np.isnan(r[1][0])
    r = filt.update([np.array([0.5 + 3e-3, 3e-3]), np.array([1.0])], 3 * T)
    assert r[0] is not None and abs(r[0][0] - 3.0) < 1e-9 and r[1] is not None
    assert r[1][0] == 0.0
    with pytest.raises(coopctl.ConfigError, match=r"rate_cutoff: must be a finite"):
        JointRateFilter([1], cutoff=0.0)
