"""The 3-D scene's rate and the low-pass filter that keeps it free of aliasing.

A scene sampled at ``R`` frames per second shows a vibration without aliasing, and
with at least four frames a period, only up to ``R / 4``.  :func:`lowpass` removes
from the drawn elastic coordinates what lies above ``R / 4`` (a 4th-order Butterworth
filter run forward and backward: zero phase, -6 dB at the cutoff, -48 dB an octave
above; the signal extended by point reflection at each end so the ends do not ring),
and :func:`scene_sampling` chooses ``R`` (or takes the caller's): eight times the
frequency below which 99 % of the vibration's nodal displacement variance lies
(:data:`CONTENT_SHARE`), so that the cutoff ``R / 4`` is twice that frequency
(:data:`CUTOFF_MARGIN`: the filter passes it to 0.4 %); at least
:data:`MIN_SCENE_RATE`, at most the tick rate, as a whole number of ticks a frame.
:class:`SceneSampling` keeps the share of the vibration above the cutoff, which the
recording states.  A run whose elastic coordinates turn non-finite (a diverging run
kept up to its stop) is sampled and filtered on its finite prefix, the ticks from the
first non-finite one on drawn unfiltered (:func:`finite_prefix`; the recording says so).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.fft import dct
from scipy.signal import butter, sosfiltfilt

from coopctl.model.spatial import Array

__all__ = ["CONTENT_SHARE", "CUTOFF_MARGIN", "FILTER_ORDER", "MIN_SCENE_RATE", "SceneSampling",
           "finite_prefix", "lowpass", "scene_sampling"]

MIN_SCENE_RATE = 100.0
"""The automatic scene rate's floor [Hz] (the arms' and the object's motion)."""

CONTENT_SHARE = 0.99
"""Share of the vibration's displacement variance the automatic scene rate shows."""

CUTOFF_MARGIN = 2.0
"""The automatic rate's cutoff (rate / 4) over the frequency holding :data:`CONTENT_SHARE`."""

FILTER_ORDER = 4
"""Order of the Butterworth low-pass (run twice: forward and backward)."""


@dataclass(frozen=True)
class SceneSampling:
    """The ticks the scene draws and what the drawn deformation keeps.

    Attributes
    ----------
    idx
        Indices of the drawn ticks, (F,): every ``stride``-th tick from the first,
        plus the last.
    stride
        Ticks per frame.
    rate
        Frames per second of simulated time [Hz]: the tick rate / ``stride``.
    cutoff
        Frequency above which the drawn deformation is filtered out [Hz]
        (:func:`lowpass`): ``rate / 4``, so that what is drawn has four frames a
        period at least (also when every tick is drawn).
    removed_share
        Share of the vibration's nodal displacement variance (about the rest shape,
        mean removed) above ``cutoff``: what the scene does not draw [-].
    chosen
        ``"automatic"`` or ``"given"`` (the caller's rate, rounded to whole ticks).
    """

    idx: NDArray[np.intp]
    stride: int
    rate: float
    cutoff: float
    removed_share: float
    chosen: str


def finite_prefix(values: Array) -> int:
    """Return how many leading rows of ``values`` (K, ...) are finite in every entry."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 0:
        return int(np.isfinite(values))
    if values.size == 0:   # no ticks, or no columns: nothing non-finite
        return int(values.shape[0])
    bad = ~np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else int(values.shape[0])


def _frequencies(k: int, tick_rate: float) -> Array:
    """Frequency [Hz] of each DCT-II coefficient of ``k`` samples at ``tick_rate``."""
    return np.asarray(np.arange(k) * tick_rate / (2.0 * k), dtype=float)


def _power(vibration: Array, gram: Array) -> Array:
    """Displacement power of each DCT coefficient of the vibration, (K,) [m^2].

    ``vibration`` (K, N) are the elastic coordinates about the rest shape, ``gram``
    (N, N) the sum over the nodes of ``Phi_d(k)^T Phi_d(k)`` (so the power is the
    nodal displacement's, summed over nodes and axes); the mean is removed.  Only the
    finite prefix (:func:`finite_prefix`) is analysed.
    """
    vibration = vibration[:finite_prefix(vibration)]
    if vibration.shape[0] < 2 or vibration.shape[1] == 0:
        return np.zeros(vibration.shape[0])
    c = dct(vibration - vibration.mean(axis=0), type=2, axis=0, norm="ortho")
    return np.einsum("ki,ij,kj->k", c, gram, c)


def _ticks(k: int, stride: int) -> NDArray[np.intp]:
    if k == 0:
        return np.zeros(0, dtype=np.intp)
    idx = np.arange(0, k, stride)
    if idx[-1] != k - 1:
        idx = np.append(idx, k - 1)
    return np.asarray(idx, dtype=np.intp)


def scene_sampling(k: int, tick_rate: float, vibration: Array, gram: Array,
                   rate: float | None = None) -> SceneSampling:
    """Choose the scene's ticks for ``k`` ticks at ``tick_rate`` [Hz].

    Parameters
    ----------
    k
        Number of ticks.
    tick_rate
        Ticks per second [Hz] (1 / the result's tick).
    vibration
        The elastic coordinates about the rest shape, (k, N) (N = 0: no deformation).
    gram
        ``sum_k Phi_d(k)^T Phi_d(k)``, (N, N) [m^2 per unit coordinate^2].
    rate
        The caller's rate [Hz], or None: ``4 x`` :data:`CUTOFF_MARGIN` times the
        frequency below which :data:`CONTENT_SHARE` of the displacement variance lies
        (the spectrum of the mean-removed vibration, by DCT-II), at least
        :data:`MIN_SCENE_RATE`.  Either is rounded to a whole number of ticks a
        frame, at most the tick rate.
    """
    power = _power(vibration, gram)
    total = float(power.sum())
    freq = _frequencies(power.size, tick_rate)
    if rate is None:
        chosen = "automatic"
        wanted = MIN_SCENE_RATE
        if total > 0.0:
            share = np.cumsum(power) / total
            f_content = float(freq[int(np.searchsorted(share, CONTENT_SHARE))])
            wanted = max(MIN_SCENE_RATE, 4.0 * CUTOFF_MARGIN * f_content)
        stride = max(1, int(np.floor(tick_rate / wanted + 1e-9)))
    else:
        chosen = "given"
        stride = max(1, int(round(tick_rate / rate)))
    scene_rate = tick_rate / stride
    cutoff = scene_rate / 4.0
    removed = float(power[freq > cutoff].sum()) / total if total > 0.0 else 0.0
    return SceneSampling(idx=_ticks(k, stride), stride=stride, rate=scene_rate,
                         cutoff=cutoff, removed_share=removed, chosen=chosen)


def lowpass(values: Array, tick_rate: float, cutoff: float) -> Array:
    """Return ``values`` (K, N) low-pass filtered at ``cutoff`` [Hz] along the ticks.

    A :data:`FILTER_ORDER` Butterworth filter run forward and backward (zero phase;
    gain 1 at 0 Hz, 1/2 at ``cutoff``), the signal extended at each end by point
    reflection (its value and slope continue).  A cutoff at or above the tick rate's
    Nyquist frequency, or fewer than 3 ticks, returns the values as they are.  Only the
    finite prefix (:func:`finite_prefix`) is filtered: a non-finite tick would spread
    NaN over every tick of a forward-backward filter, so the ticks from the first
    non-finite one on are returned unfiltered.
    """
    values = np.asarray(values, dtype=float)
    out = values.copy()
    k = finite_prefix(values)
    if k < 3 or values.size == 0 or cutoff >= 0.5 * tick_rate:
        return out
    sos = butter(FILTER_ORDER, cutoff, fs=tick_rate, output="sos")
    pad = min(k - 1, 3 * (2 * sos.shape[0] + 1) * 4)
    out[:k] = sosfiltfilt(sos, values[:k], axis=0, padtype="odd", padlen=pad)
    return out
