"""Direct LAPACK calls for the model's small dense systems.

The closed chain solves many 3x3 to 30x30 systems a simulation step.  For
matrices this small, ``numpy.linalg.inv``/``solve`` and ``scipy.linalg``'s
``cho_factor``/``cho_solve`` spend most of their time in argument handling
(several microseconds a call, more than the factorisation).  These helpers
call the same LAPACK routines (``gesv``, ``getrs``, ``potrf``, ``potrs``)
directly on float64 arrays, without checking for NaN or infinite entries (as
``check_finite=False``): the results are those of the library calls they
replace, to round-off.

It also fixes what LAPACK leaves free, so that results do not depend on the
BLAS kernel: the sign of eigenvectors (:func:`canonical_signs`) and the choice
of an orthonormal basis of a subspace (:func:`canonical_basis`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dgesv, dgetrs, dpotrf, dpotrs

from coopctl.model.spatial import Array

__all__ = ["canonical_basis", "canonical_signs", "cho_factor", "cho_solve", "lu_inverse",
           "lu_solve", "solve"]

#: An entry of a vector decides its sign when its magnitude is at least this
#: fraction of the vector's largest (see :func:`canonical_signs`).
SIGN_ENTRY_RATIO = 1e-2
#: A projected unit vector joins :func:`canonical_basis` when its residual norm
#: exceeds this.
BASIS_RESIDUAL = 1e-2


def all_finite(x: Array) -> bool:
    """Return True when every entry of the 1-D float array ``x`` is finite.

    One ``math.fsum`` (exact, and it warns of nothing) for the common case, three times
    cheaper than ``numpy.isfinite(x).all()`` on a few entries; where the sum is not
    finite or fails (an entry NaN or infinite, ``inf - inf``, or an overflowing sum of
    entries above 1e308), each entry is looked at.
    """
    try:
        if math.isfinite(math.fsum(x)):
            return True
    except (OverflowError, ValueError):
        pass
    return bool(np.isfinite(x).all())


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


def canonical_signs(vectors: Array) -> Array:
    """Return the columns of ``vectors`` with a sign that does not depend on the BLAS kernel.

    An eigensolver returns each eigenvector up to its sign, and which sign comes
    out differs between LAPACK builds and kernels.  Each column ``v`` is returned
    as ``s v`` with ``s = sign(v_j)``, ``j`` the first index (in order) with
    ``|v_j| >= SIGN_ENTRY_RATIO max|v|``: an entry far above round-off, so the
    rule picks the same ``j`` and sign on every kernel.

    Parameters
    ----------
    vectors
        Shape (n, k); any units.

    Returns
    -------
    numpy.ndarray
        Shape (n, k), each column multiplied by +1 or -1 (a zero column unchanged).
    """
    out = np.array(vectors, dtype=float, copy=True)
    for c in range(out.shape[1]):
        col = out[:, c]
        big = np.abs(col)
        top = float(big.max()) if big.size else 0.0
        if top == 0.0:
            continue
        j = int(np.argmax(big >= SIGN_ENTRY_RATIO * top))
        if col[j] < 0:
            out[:, c] = -col
    return out


def canonical_basis(vectors: Array, tolerance: float = 1e-9) -> Array:
    """Return an orthonormal basis of ``span(vectors)`` fixed by the subspace alone.

    ``scipy.linalg.null_space`` (an SVD) returns an orthonormal basis of the
    subspace, but which basis (a rotation within it) depends on the LAPACK
    kernel when singular values coincide, as all the zero ones of a null space
    do.  Here the basis is built from the subspace's orthogonal projector
    ``P = U U^T`` (the same for every orthonormal ``U`` of it): Gram-Schmidt
    (done twice, for orthogonality to round-off) on ``P e_1, P e_2, ...`` in
    index order, keeping a vector when its residual norm exceeds
    ``BASIS_RESIDUAL`` (0.01), so each choice is far from round-off.  This
    always completes the basis for n < 10^4: the squared residuals of all
    ``P e_j`` add up to the dimensions still missing.

    Parameters
    ----------
    vectors
        Shape (n, k), columns spanning the subspace (orthonormal or not).
    tolerance
        Relative rank tolerance of the spanning set.

    Returns
    -------
    numpy.ndarray
        Shape (n, r), r the subspace's dimension, orthonormal columns.
    """
    vec = np.asarray(vectors, dtype=float)
    n = vec.shape[0]
    if vec.size == 0:
        return np.zeros((n, 0))
    u, s, _ = np.linalg.svd(vec, full_matrices=False)
    rank = int(np.sum(s > tolerance * max(float(s[0]), 1e-300)))
    u = u[:, :rank]
    proj = u @ u.T
    basis: list[Array] = []
    for j in range(n):
        if len(basis) == rank:
            break
        v = proj[:, j].copy()
        for _ in range(2):
            for b in basis:
                v -= (b @ v) * b
        norm = float(np.linalg.norm(v))
        if norm > BASIS_RESIDUAL:
            basis.append(v / norm)
    return np.column_stack(basis) if basis else np.zeros((n, 0))
