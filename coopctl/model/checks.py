"""Argument checks of the model's public functions, and the errors they raise."""

from __future__ import annotations

import numpy as np

from coopctl.errors import ConfigError, SingularSystemError
from coopctl.model.spatial import Array

#: Tolerance of a spatial pose's rotation: ``||R^T R - I||_F`` and the bottom row's
#: deviation from ``[0, 0, 0, 1]`` below it, and ``det R > 0``.
ROTATION_TOLERANCE = 1e-9


def check_rotation(name: str, rot: Array, bottom: Array | None = None) -> None:
    """Raise a ConfigError naming ``name`` unless ``rot`` is a rotation.

    With ``bottom``, the homogeneous matrix's bottom row must be ``[0, 0, 0, 1]``;
    both to :data:`ROTATION_TOLERANCE`.
    """
    gram = rot.T @ rot
    gram[np.diag_indices(3)] -= 1.0
    err = float(np.sqrt(np.sum(gram * gram)))
    if not err < ROTATION_TOLERANCE:
        raise ConfigError(name, f"its rotation is not orthonormal: ||R^T R - I|| = {err:.3g} "
                          f"(tolerance {ROTATION_TOLERANCE:g}); pass a rotation matrix (e.g. "
                          "re-orthonormalise it, or build it from rpy)")
    det = float(np.linalg.det(rot))
    if not det > 0:
        raise ConfigError(name, f"its rotation has determinant {det:.6g}: a reflection, not a "
                          "rotation; pass a right-handed rotation matrix (det R = +1)")
    if bottom is not None:
        off = float(np.abs(bottom - np.array([0.0, 0.0, 0.0, 1.0])).max())
        if not off < ROTATION_TOLERANCE:
            raise ConfigError(name, f"the bottom row of the 4x4 pose is {bottom.tolist()}, not "
                              "[0, 0, 0, 1]; pass a homogeneous transform")


def check_finite(*named: tuple[str, Array]) -> None:
    """Raise a ConfigError naming the first argument with a NaN or infinite entry."""
    for name, value in named:
        mask = ~np.isfinite(value)
        if mask.any():
            bad = np.argwhere(mask).tolist() if mask.ndim > 1 else np.flatnonzero(mask).tolist()
            raise ConfigError(name, f"entries {bad} are NaN or infinite; pass finite "
                              "values (a NaN often comes from a diverged simulation or "
                              "controller upstream)")


def mass_matrix_error(m_sys: Array) -> SingularSystemError:
    """Return the error for a system mass matrix M_sys that is not positive definite.

    Its Cholesky factorisation failed: some coordinate of the object moves
    without inertia (an object or arm links with zero mass or inertia about
    that axis, or a NaN in the model).
    """
    n = m_sys.shape[0]
    where = "has NaN or infinite entries" if not np.all(np.isfinite(m_sys)) else \
        "is not positive definite"
    return SingularSystemError(
        f"the system mass matrix M_sys ({n} x {n}) {where} at this state: some coordinate "
        "of the object moves without inertia; give the object a positive mass and inertia "
        "about every axis the task moves (object.mass, object.inertia) or the arms' links "
        "mass and inertia (arms[i].mdh[j].M, XX..ZZ)"
    )
