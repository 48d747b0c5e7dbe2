"""Direct LAPACK calls for the model's small dense systems.

The closed chain solves many 3x3 to 30x30 systems a simulation step.  For
matrices this small, ``numpy.linalg.inv``/``solve`` and ``scipy.linalg``'s
``cho_factor``/``cho_solve`` spend most of their time in argument handling
(several microseconds a call, more than the factorisation).  These helpers
call the same LAPACK routines (``gesv``, ``getrs``, ``potrf``, ``potrs``)
directly on float64 arrays, without checking for NaN or infinite entries (as
``check_finite=False``): the results are those of the library calls they
replace, to round-off.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgesv, dgetrs, dpotrf, dpotrs

from ._spatial import Array

__all__ = ["cho_factor", "cho_solve", "lu_inverse", "lu_solve", "solve"]


def cho_factor(a: Array) -> Array:
    """Upper Cholesky factor of a symmetric positive definite matrix.

    As ``scipy.linalg.cho_factor(a, check_finite=False)[0]``: only the upper
    triangle of ``a`` is read, and the strict lower triangle of the result is
    left as LAPACK leaves it (not zeroed).

    Parameters
    ----------
    a
        Symmetric positive definite matrix, shape (n, n), n >= 1.

    Returns
    -------
    numpy.ndarray
        The factor, shape (n, n), for :func:`cho_solve`.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``a`` is not positive definite.
    """
    c, info = dpotrf(a, lower=0, clean=0)
    if info > 0:
        raise np.linalg.LinAlgError(
            f"{info}-th leading minor of the array is not positive definite"
        )
    if info < 0:
        raise ValueError(f"LAPACK potrf: illegal value in argument {-info}")
    return np.asarray(c, dtype=float)


def cho_solve(c: Array, b: Array) -> Array:
    """Solve ``a x = b`` from the factor ``c = cho_factor(a)``; ``b`` (n,) or (n, k)."""
    x, info = dpotrs(c, b, lower=0)
    if info != 0:
        raise ValueError(f"LAPACK potrs: illegal value in argument {-info}")
    return np.asarray(x, dtype=float)


def lu_inverse(a: Array, eye: Array) -> tuple[Array, Array, Array]:
    """LU factors and inverse of a square matrix, as ``numpy.linalg.inv`` (LAPACK gesv).

    Parameters
    ----------
    a
        Square matrix, shape (n, n).
    eye
        The identity of the same size (passed in so that callers can keep one).

    Returns
    -------
    (lu, piv, inverse)
        The LU factors and pivots of ``a`` for :func:`lu_solve`, and ``a^-1``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``a`` is exactly singular.
    """
    return _gesv(a, eye)


def _gesv(a: Array, b: Array) -> tuple[Array, Array, Array]:
    """LAPACK gesv: LU factors, pivots and the solution of ``a x = b``."""
    lu, piv, x, info = dgesv(a, b)
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    if info < 0:
        raise ValueError(f"LAPACK gesv: illegal value in argument {-info}")
    return lu, piv, np.asarray(x, dtype=float)


def lu_solve(lu: Array, piv: Array, b: Array) -> Array:
    """Solve ``a x = b`` from the factors of :func:`lu_inverse`; ``b`` (n,) or (n, k)."""
    x, info = dgetrs(lu, piv, b)
    if info != 0:
        raise ValueError(f"LAPACK getrs: illegal value in argument {-info}")
    return np.asarray(x, dtype=float)


def solve(a: Array, b: Array) -> Array:
    """Solve the square system ``a x = b``, as ``numpy.linalg.solve`` (LAPACK gesv).

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``a`` is exactly singular.
    """
    return _gesv(a, b)[2]
