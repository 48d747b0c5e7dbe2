r"""The time-varying start of the Kalman filter, computed once at design time.

The observer (:class:`~coopctl.control.observer.StateObserver`) starts from the
initial covariance ``P0`` on the time-varying Kalman recursion and switches to the
steady-state gain ``M`` once its gain is within
:data:`~coopctl.control.observer.GAIN_CONVERGENCE` of it.  A correction on the
a-priori covariance ``P`` is

.. math::

    K = P C^T (C P C^T + R)^{-1}, \qquad P^+ = P - K C P \ \text{(symmetrised)},

and between two corrections one tick apart ``P = A P^+ A^T + Q``.  With readings
every tick (the cells coopctl models) this sequence depends on the design alone, so
:func:`start_gains` computes it at design time and the observer reads its gains
instead of running the recursion in the loop: a start tick then costs what a
steady one does.  The gains read are those the recursion gives, bit for bit (the
same operations in the same order); a start that leaves the one-tick pattern (a
skipped sample) goes on with the recursion from where it was.
"""

from __future__ import annotations

import numpy as np

from coopctl.model.spatial import Array

#: At most this many start gains are kept with a design, and at most :data:`START_BYTES`
#: of them; a start longer than that goes on with the recursion after the last one.
START_MAX = 1000
START_BYTES = 8 * 2**20


def correction(c: Array, r: Array, m: Array, prior: Array, tolerance: float
               ) -> tuple[Array, Array | None]:
    """Return one correction's gain (nz, ny) and posterior covariance (nz, nz).

    The posterior is None when the gain is within ``tolerance`` (relative, max norm)
    of the steady gain ``m``: the recursion has converged.

    Parameters
    ----------
    c, r
        The readings' map (ny, nz) and noise covariance (ny, ny).
    m
        The steady-state filter gain (nz, ny).
    prior
        The a-priori covariance ``P`` (nz, nz).
    tolerance
        The convergence test's relative tolerance.
    """
    cp = c @ prior
    gain = np.asarray(np.linalg.solve(cp @ c.T + r, cp).T, dtype=float)
    post = prior - gain @ cp
    post = 0.5 * (post + post.T)
    scale = max(float(np.abs(m).max()), 1e-300)
    if float(np.abs(gain - m).max()) <= tolerance * scale:
        return gain, None
    return gain, post


def predict(a: Array, q: Array, post: Array) -> Array:
    """Return the a-priori covariance one tick after the posterior ``post``: A P A^T + Q."""
    return a @ post @ a.T + q


def start_gains(a: Array, c: Array, q: Array, r: Array, m: Array, p0: Array,
                tolerance: float) -> tuple[tuple[Array, ...], Array | None]:
    """Return the start's gains from ``p0``, one tick apart, and where they leave off.

    Returns
    -------
    (gains, end)
        The gains until the one that converges, or until :data:`START_MAX` or
        :data:`START_BYTES`; ``end`` is None when the last one converged, else the
        posterior covariance after it (the recursion's next prediction starts there).
    """
    gains: list[Array] = []
    per = m.size * m.itemsize
    prior = p0
    while True:
        gain, post = correction(c, r, m, prior, tolerance)
        gains.append(gain)
        if post is None:
            return tuple(gains), None
        if len(gains) >= START_MAX or (len(gains) + 1) * per > START_BYTES:
            return tuple(gains), post
        prior = predict(a, q, post)


def replay(a: Array, c: Array, q: Array, r: Array, m: Array, p0: Array, tolerance: float,
           count: int) -> Array | None:
    """Return the covariance after ``count`` corrections one tick apart from ``p0``.

    ``p0`` itself for ``count = 0``; the posterior after the last correction otherwise
    (None once converged).  What the recursion would hold there, for an observer that
    leaves the kept start (a skipped sample, a restart at a new design point).
    """
    cov: Array | None = p0
    for i in range(count):
        assert cov is not None
        prior = cov if i == 0 else predict(a, q, cov)
        _, cov = correction(c, r, m, prior, tolerance)
    return cov
