"""Small spatial-algebra helpers (world-axes twists and wrenches).

Twists are ``V = [v; w]`` with ``v`` the velocity of a frame's origin and
wrenches ``F = [f; n]`` with ``n`` about a given point, both in world axes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from coopctl.errors import ModelError

Array = NDArray[np.float64]

#: Rows of a 6-D twist or wrench kept by a planar (x-y plane) task: vx, vy, wz.
PLANAR_ROWS = (0, 1, 5)


def floats3(v: Array) -> list[float]:
    """Return the three entries of a 3-vector as Python floats.

    Scalar arithmetic on them is IEEE double arithmetic, so it gives the same values as
    the same operations on float64 arrays, without numpy's per-element overhead.

    Parameters
    ----------
    v
        A 3-vector (any frame and unit), shape (3,).

    Returns
    -------
    list of float
        ``[v0, v1, v2]`` as float64 values, in ``v``'s frame and unit.
    """
    if type(v) is not np.ndarray or v.dtype != np.float64:
        v = np.asarray(v, dtype=float)
    out: list[float] = v.tolist()
    return out


def skew(r: Array) -> Array:
    """Return the cross-product matrix of a 3-vector, ``skew(r) @ x == r x x``."""
    # Python floats: one conversion instead of six numpy scalar indexings.
    r0, r1, r2 = floats3(r)
    return np.array([[0.0, -r2, r1], [r2, 0.0, -r0], [-r1, r0, 0.0]])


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
    r0, r1, r2 = floats3(r)
    return np.array([[1.0, 0.0, 0.0, 0.0, r2, -r1],
                     [0.0, 1.0, 0.0, -r2, 0.0, r0],
                     [0.0, 0.0, 1.0, r1, -r0, 0.0],
                     [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
                     [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                     [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])


def task_selection(dim: int) -> Array:
    """Return the selection ``P`` (dim x 6) from 6-D twists to task coordinates."""
    if dim == 6:
        return np.eye(6)
    if dim == 3:
        return np.eye(6)[list(PLANAR_ROWS), :]
    raise ModelError(f"task dimension dim must be 3 (task: planar) or 6 (task: spatial), "
                     f"got {dim}; pass 3 or 6")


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
    a0, a1, a2 = floats3(a)
    b0, b1, b2 = floats3(b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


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
