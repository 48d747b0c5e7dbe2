"""The names the plots and the recording give a run's components (one source for both).

:func:`pose_components`: the task's pose-error components; :func:`internal_directions`:
the system's named internal-wrench directions.
"""

from __future__ import annotations

import numpy as np

from coopctl.errors import ModelError
from coopctl.model.system import CooperativeSystem

__all__ = ["internal_directions", "pose_components"]


def pose_components(dim: int) -> tuple[str, ...]:
    """Return the names of the d = 3 (planar) or 6 (spatial) pose-error components."""
    return ("x", "y", "theta") if dim == 3 else ("x", "y", "z", "rx", "ry", "rz")


def internal_directions(system: CooperativeSystem, k: int, unnamed: str) -> list[str]:
    """Return the k names of ``system``'s internal basis at its nominal state.

    ``unnamed`` (a format with ``{j}``) names them all when the basis has no names of
    that count or cannot be built there (or the system has none: a stand-in).
    """
    if k == 0:
        return []
    try:
        names = list(system.internal_basis(system.nominal_state).names)
    except (ModelError, ValueError, AttributeError, np.linalg.LinAlgError):
        names = []
    return names if len(names) == k else [unnamed.format(j=j) for j in range(k)]
