"""Each joint's rate from its encoder's samples: a filtered backward difference.

:class:`JointRateFilter`, the first step of the state a cell's encoders give
(:mod:`coopctl.control.kinematic_estimate` fits the object to the samples and these
rates); its state also passes to the compiled core's rigid tick and back
(:meth:`JointRateFilter.core_state`).
"""

from __future__ import annotations

import operator
from collections.abc import Sequence

import numpy as np

from coopctl.errors import ConfigError, DimensionError
from coopctl.model.spatial import Array

#: Default cut-off [Hz] of the joint-rate low-pass (as the sensors' ``rate_cutoff``).
#: At a 1 kHz encoder rate, difference and low-pass together attenuate a 5 Hz motion's
#: rate by 3.2e-4 and lag it by 0.9 ms (0.5 ms of it the backward difference's), while
#: the low-pass passes 0.56 of the differentiated noise at the Nyquist frequency.
DEFAULT_RATE_CUTOFF = 200.0


class JointRateFilter:
    """Joint rates from successive encoder readings, low-pass filtered.

    Per joint, at a new sample ``q_k`` taken at ``t_k``: the backward difference
    ``r_k = (q_k - q_{k-1}) / dt`` (``dt = t_k - t_{k-1}``) and the first-order
    low-pass ``y_k = y_{k-1} + alpha (r_k - y_{k-1})``, ``alpha = 1 - exp(-2 pi f_c
    dt)`` (unit gain at rest, cut-off ``f_c``).  A sample time not after the last one
    is no new sample: the last rates are given again.  A NaN position (switched-off
    joint) gives a NaN rate; when the joint comes back its rate is NaN until a
    difference exists, then the filter restarts at that difference.  The very first
    sample (after construction or :meth:`reset`) gives the reset rates (default zero:
    the cell starts at rest).

    Parameters
    ----------
    n_joints
        Number of joints m_i of each arm.
    cutoff
        The low-pass cut-off ``f_c`` [Hz], > 0 (default :data:`DEFAULT_RATE_CUTOFF`).
    """

    def __init__(self, n_joints: Sequence[int], cutoff: float = DEFAULT_RATE_CUTOFF) -> None:
        if not np.isfinite(cutoff) or cutoff <= 0:
            raise ConfigError("plant.sensors.encoders.rate_cutoff",
                              f"must be a finite frequency > 0 [Hz], got {cutoff}")
        self.n_joints = tuple(int(m) for m in n_joints)
        self.cutoff = float(cutoff)
        self._initial: list[Array] = []
        self._q_prev: list[Array | None] = []
        self._rate: list[Array | None] = []
        self._t_prev = -np.inf
        n = sum(self.n_joints)
        flat = np.zeros(2 * n + 1)
        offsets = np.cumsum((0, *self.n_joints))
        #: :meth:`core_state`'s array and its per-arm views of the samples and rates.
        spans = tuple(zip(offsets[:-1], self.n_joints, strict=True))
        self._core = (flat, tuple(flat[o:o + m] for o, m in spans),
                      tuple(flat[n + o:n + o + m] for o, m in spans))
        self.reset()

    def reset(self, rates: Sequence[Array] | None = None) -> None:
        """Forget the samples; the next one gives ``rates`` (per arm (m_i,); default zero)."""
        if rates is None:
            rates = [np.zeros(m) for m in self.n_joints]
        if len(rates) != len(self.n_joints):
            raise DimensionError("rates", (len(self.n_joints),), (len(rates),))
        self._initial = [np.array(r, dtype=float) for r in rates]
        self._q_prev = [None] * len(self.n_joints)
        self._rate = [None] * len(self.n_joints)
        self._t_prev = -np.inf

    def core_state(self) -> Array | None:
        """Return the filter's state as the core's tick updates it in place, or None.

        ``[q_prev; rates; t_prev]``, every arm's last sample and rates stacked
        (sum m_i each) and the last sample time [s]: one writable array whose parts the
        filter's own per-arm state then views, so that the core's update is the
        filter's.  None while an arm has no sample or no rates yet (before the first
        sample, after :meth:`reset` and after a sample without an arm's readings).
        """
        prev, rate = self._q_prev, self._rate
        buf, qv, rv = self._core
        # The usual case, every arm's state already the buffer's views, in one test.
        if all(map(operator.is_, prev, qv)) and all(map(operator.is_, rate, rv)):
            buf[-1] = self._t_prev
            return buf
        if any(p is None for p in prev) or any(r is None for r in rate):
            return None
        n = len(buf) // 2
        buf[:n] = np.concatenate(prev)  # type: ignore[arg-type]
        buf[n:2 * n] = np.concatenate(rate)  # type: ignore[arg-type]
        self._q_prev, self._rate = list(qv), list(rv)
        buf[-1] = self._t_prev
        return buf

    def __setstate__(self, state: dict[str, object]) -> None:
        """Restore a copy (pickle, copy, deepcopy): it owns its buffer and its state.

        The core's tick changes the buffer in place, so even a shallow copy takes its
        own buffer and per-arm arrays; the next :meth:`core_state` writes them into it.
        """
        self.__dict__.update(state)
        self._q_prev = [None if p is None else np.array(p) for p in self._q_prev]
        self._rate = [None if r is None else np.array(r) for r in self._rate]
        flat = np.array(self._core[0])
        n = len(flat) // 2
        offsets = np.cumsum((0, *self.n_joints))
        spans = tuple(zip(offsets[:-1], self.n_joints, strict=True))
        self._core = (flat, tuple(flat[o:o + m] for o, m in spans),
                      tuple(flat[n + o:n + o + m] for o, m in spans))

    def adopt_core_state(self) -> None:
        """Take the sample time the core's tick wrote into :meth:`core_state`'s array."""
        self._t_prev = float(self._core[0][-1])

    @property
    def rates(self) -> tuple[Array | None, ...]:
        """The last rates given, per arm (m_i,) [rad/s, m/s] (None: arm not read)."""
        return tuple(None if r is None else r.copy() for r in self._rate)

    def update(self, positions: Sequence[Array | None], t: float) -> tuple[Array | None, ...]:
        """Return the joint rates after the sample ``positions`` taken at ``t``.

        Parameters
        ----------
        positions
            Per arm, its encoder readings (m_i,) [rad, m] with NaN for a switched-off
            joint, or None for an arm without readings.
        t
            Their sample time [s] (:attr:`Readings.joint_time
            <coopctl.control.readings.Readings.joint_time>`).

        Returns
        -------
        tuple
            Per arm, its joint rates (m_i,) [rad/s, m/s] (NaN where unknown), or None.
        """
        if len(positions) != len(self.n_joints):
            raise DimensionError("joint_positions", (len(self.n_joints),), (len(positions),))
        if not t > self._t_prev:   # no new sample (NaN: no encoders at all)
            return self.rates
        dt = t - self._t_prev
        alpha = -np.expm1(-2.0 * np.pi * self.cutoff * dt) if np.isfinite(dt) else 1.0
        for k, q in enumerate(positions):
            self._rate[k] = self._advance(k, q, dt, alpha)
        self._t_prev = t
        return self.rates

    def _advance(self, k: int, q_in: Array | None, dt: float, alpha: float) -> Array | None:
        """Return arm ``k``'s rates after its sample ``q_in`` (and keep the sample)."""
        if q_in is None:
            self._q_prev[k] = None
            return None
        q = np.array(q_in, dtype=float)
        if q.shape != (self.n_joints[k],):
            raise DimensionError(f"joint_positions[{k}]", (self.n_joints[k],), q.shape)
        prev, rate = self._q_prev[k], self._rate[k]
        self._q_prev[k] = q
        if prev is None:
            # First sample of this arm: the reset rates once, NaN after a gap.
            out = np.where(np.isnan(q), np.nan, self._initial[k])
            self._initial[k] = np.full(self.n_joints[k], np.nan)
            return out
        raw = (q - prev) / dt
        if rate is None:
            return raw
        return np.where(np.isnan(rate), raw, rate + alpha * (raw - rate))
