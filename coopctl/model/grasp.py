"""Grasps: the selection matrices L_i (paper eq. 18) and grasp poses on the object.

A grasp transmits ``c_i`` wrench components from arm i to the object, one per
column of ``L_i`` (6 x c_i, directions in the grasp frame, twist order
``[vx, vy, vz, wx, wy, wz]``).  Named types:

* ``weld``: all six directions;
* ``planar``: ``tx, ty, rz`` (eq. 18's L^p);
* ``point``: the three translations;
* a single direction such as ``ty`` (eq. 18's L^ty), or any list of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopctl.errors import ConfigError, ModelError
from coopctl.model.spatial import Array, task_selection

DIRECTIONS: dict[str, int] = {"tx": 0, "ty": 1, "tz": 2, "rx": 3, "ry": 4, "rz": 5}
GRASP_TYPES: dict[str, tuple[str, ...]] = {
    "weld": ("tx", "ty", "tz", "rx", "ry", "rz"),
    "planar": ("tx", "ty", "rz"),
    "point": ("tx", "ty", "tz"),
}


def grasp_directions(kind: str | Sequence[str]) -> tuple[str, ...]:
    """Direction names of a grasp type, a single direction, or a list of directions.

    Raises
    ------
    ConfigError
        For an unknown name.
    """
    names = [kind] if isinstance(kind, str) else list(kind)
    if isinstance(kind, str) and kind in GRASP_TYPES:
        return GRASP_TYPES[kind]
    out: list[str] = []
    for n in names:
        if n not in DIRECTIONS:
            raise ConfigError(
                "grasps.type",
                f"unknown grasp type '{n}'; use one of {sorted(GRASP_TYPES)} or "
                f"directions {list(DIRECTIONS)}",
            )
        if n in out:
            raise ConfigError("grasps.type", f"direction '{n}' is listed twice")
        out.append(n)
    return tuple(out)


def selection_matrix(kind: str | Sequence[str]) -> Array:
    """Return the selection matrix L_i (6 x c_i) of a grasp, paper eq. (18).

    Examples
    --------
    >>> selection_matrix("ty").ravel().tolist()
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]
    """
    dirs = grasp_directions(kind)
    sel = np.zeros((6, len(dirs)))
    for k, n in enumerate(dirs):
        sel[DIRECTIONS[n], k] = 1.0
    return sel


@dataclass(frozen=True)
class Grasp:
    """Arm ``arm`` holds the object at a point, with a given grasp type.

    Attributes
    ----------
    arm
        Index of the arm in the system.
    kind
        Grasp type name or tuple of direction names.
    position
        Grasp point in the object frame R_p at rest [m], shape (3,).
    rotation
        Grasp frame orientation in the object frame, shape (3, 3).
    load_share
        Share mu_i of the object's motion wrench this grasp carries in the
        non-squeezing load distribution (shares sum to 1).
    node
        FE node index of the grasp point for deformable objects, else None.
    """

    arm: int
    kind: str | tuple[str, ...]
    position: Array
    rotation: Array
    load_share: float
    node: int | None = None

    @property
    def directions(self) -> tuple[str, ...]:
        """Direction names of the grasp (columns of L_i)."""
        return grasp_directions(self.kind)

    @property
    def n_components(self) -> int:
        """Number of transmitted wrench components c_i."""
        return len(self.directions)

    def task_selection(self, dim: int) -> Array:
        """L_i in task coordinates (dim x c_i), world axes.

        The closed chain needs the grasp's direction set to be invariant under
        the object's rotations, so that L_i is the same in grasp and world
        axes: ``planar`` or ``point`` (x, y) in a planar task, ``weld`` or
        ``point`` in a spatial task.

        Raises
        ------
        ModelError
            For a direction set that rotates with the object (e.g. ``ty``).
        """
        dirs = set(self.directions)
        trans, rot = {"tx", "ty", "tz"} & dirs, {"rx", "ry", "rz"} & dirs
        if dim == 3:
            ok = dirs <= {"tx", "ty", "rz"} and trans in (set(), {"tx", "ty"})
        else:
            ok = trans in (set(), {"tx", "ty", "tz"}) and rot in (set(), {"rx", "ry", "rz"})
        if not ok:
            raise ModelError(
                f"grasp of arm {self.arm}: directions {sorted(dirs)} are not invariant under "
                f"the object's rotation in a {'planar' if dim == 3 else 'spatial'} task, "
                "so L_i would change with the pose; use 'weld' or 'point' (spatial) or "
                "'planar' (planar), or a 1-DOF arm aligned with a world axis"
            )
        return task_selection(dim) @ selection_matrix(self.kind)
