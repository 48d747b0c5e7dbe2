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

#: At most this many start corrections are kept with a design, and at most
#: :data:`START_BYTES` of their gains and covariances; a start longer than that goes on
#: with the recursion after the last one kept.
START_MAX = 1000
START_BYTES = 16 * 2**20


def correction(c: Array, r: Array, m: Array, prior: Array, tolerance: float
               ) -> tuple[Array, Array | None]:
    """Return one correction's gain (nz, ny) and posterior covariance (nz, nz).

    The posterior is None when the gain is within ``tolerance`` (relative, max norm)
    of the steady gain ``m``: the recursion has converged.  The operations are the
    observer's recursion's, in its order (``(K C) P``, not ``K (C P)``), so that its
    numbers are the same to the bit.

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
    post = prior - gain @ c @ prior
    post = 0.5 * (post + post.T)
    scale = max(float(np.abs(m).max()), 1e-300)
    if float(np.abs(gain - m).max()) <= tolerance * scale:
        return gain, None
    return gain, post


def predict(a: Array, q: Array, post: Array) -> Array:
    """Return the a-priori covariance one tick after the posterior ``post``: A P A^T + Q."""
    return a @ post @ a.T + q


def start_gains(a: Array, c: Array, q: Array, r: Array, m: Array, p0: Array,
                tolerance: float) -> tuple[tuple[Array, ...], tuple[Array | None, ...]]:
    """Return the start's corrections from ``p0``, one tick apart.

    Returns
    -------
    (gains, posteriors)
        Each correction's gain and posterior covariance, until the one that converges
        (its posterior None), or until :data:`START_MAX` corrections or
        :data:`START_BYTES` (the last posterior then not None: the recursion's next
        prediction starts there).
    """
    gains: list[Array] = []
    posts: list[Array | None] = []
    per = (m.size + p0.size) * m.itemsize
    prior = p0
    while True:
        gain, post = correction(c, r, m, prior, tolerance)
        gains.append(gain)
        posts.append(post)
        if post is None or len(gains) >= START_MAX or (len(gains) + 1) * per > START_BYTES:
            return tuple(gains), tuple(posts)
        prior = predict(a, q, post)
