"""Small spatial-algebra helpers (world-axes twists and wrenches).

Twists are ``V = [v; w]`` with ``v`` the velocity of a frame's origin and
wrenches ``F = [f; n]`` with ``n`` about a given point, both in world axes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Rows of a 6-D twist or wrench kept by a planar (x-y plane) task: vx, vy, wz.
PLANAR_ROWS = (0, 1, 5)


def skew(r: Array) -> Array:
    """Return the cross-product matrix of a 3-vector, ``skew(r) @ x == r x x``."""
    return np.array(
        [[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]], dtype=float
    )


def twist_transport(r: Array) -> Array:
    """Screw transformation ``S`` with ``V_i = S V_p`` for ``r = p_i - p_p``.

    Parameters
    ----------
    r
        Vector from point p to point i [m], world axes, shape (3,).

    Returns
    -------
    numpy.ndarray
        ``[[I, -skew(r)], [0, I]]``, shape (6, 6).
    """
    s = np.eye(6)
    s[:3, 3:] = -skew(r)
    return s


def task_selection(dim: int) -> Array:
    """Selection ``P`` (dim x 6) from 6-D twists to task coordinates."""
    if dim == 6:
        return np.eye(6)
    if dim == 3:
        return np.eye(6)[list(PLANAR_ROWS), :]
    raise ValueError(f"task dimension must be 3 (planar) or 6 (spatial), got {dim}")


def rot_z(angle: float) -> Array:
    """Rotation matrix about z by ``angle`` [rad], shape (3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_matrix(rpy: Array) -> Array:
    """Rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` from roll, pitch, yaw [rad]."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return np.asarray(rz @ ry @ rx, dtype=float)


def cross(a: Array, b: Array) -> Array:
    """Cross product of two 3-vectors (numpy.cross without its axis handling)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def block_diag(*blocks: NDArray[Any]) -> Array:
    """Block-diagonal matrix of 2-D blocks (scipy.linalg.block_diag, lighter)."""
    rows = sum(b.shape[0] for b in blocks)
    cols = sum(b.shape[1] for b in blocks)
    out = np.zeros((rows, cols))
    r = c = 0
    for b in blocks:
        out[r:r + b.shape[0], c:c + b.shape[1]] = b
        r += b.shape[0]
        c += b.shape[1]
    return out
