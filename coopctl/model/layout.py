"""Index layout of a cooperative system: where each grasp and arm sits in stacked vectors.

The closed chain stacks per-grasp quantities: the grasp wrench components
``f = [f_1; ...; f_n]`` (c,), the actuated torques ``tau`` (a,) arm by arm, and the
generalised velocity ``nu = [V_p; qd_e]`` (d + N) embedded in the object's 6-D
``[v; w; qd_e]`` (6 + N).  A :class:`SystemLayout` holds, once per system, the
selections and index arrays that map between them (all derived from the
description, never changed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from coopctl.model.grasp import DIRECTIONS, Grasp
from coopctl.model.spatial import PLANAR_ROWS, Array, task_selection

if TYPE_CHECKING:
    from coopctl.model.arms import Arm

#: ``np.ix_``-style pair of index arrays (rows (k, 1), columns (1, l)).
IndexPair = tuple[NDArray[np.intp], NDArray[np.intp]]


@dataclass(frozen=True, eq=False)
class SystemLayout:
    """Selections and index arrays of one system (module docstring).

    Attributes
    ----------
    selections
        Per grasp, its transmitted directions ``L_i`` in task coordinates, world axes,
        shape (d, c_i) (:meth:`Grasp.task_selection
        <coopctl.model.grasp.Grasp.task_selection>`).
    grasp_rows
        Per grasp, the 6-D twist rows (0-2 translation, 3-5 rotation) of ``L_i``'s
        columns, in the grasp's order, shape (c_i,).
    twist_selection
        ``P`` (d, 6): rows vx, vy, wz of ``[v; w]`` (planar) or the identity.
    nu_rows
        Rows of the 6-D generalised velocity ``[v; w; qd_e]`` that the task keeps,
        shape (d + N,).
    nu_ix
        ``np.ix_`` of :attr:`nu_rows`: the task block of a (6 + N)-square object matrix.
    grasp_ix
        Per grasp, ``np.ix_`` of (:attr:`nu_rows`, the grasp's rows): ``W_i``'s block in
        ``W_L``.
    task_ix
        ``np.ix_`` of the task rows of a 6-D twist, twice: a transport's task block.
    component_slices
        Per grasp, its components' slice in the stacked grasp vectors (c,).
    actuated_slices
        Per grasp, its arm's actuators' slice in the stacked torque vector (a,).
    grasp_eyes
        Per grasp, the identity of its (square) Jacobian's size (c_i, c_i).
    direct_slices
        Where the compiled core's stacked direct solution ``[Vdot_p (d); qdd_e (N); f
        (c); each grasp's arm's qdd (c_i)]`` keeps its parts: the object's slice, the
        elastic slice, per grasp its wrench's slice and its arm's joint accelerations'.
    step_slices
        Where the core's plant step keeps the step's end (``compiled.compiled_step``):
        ``[R (9, row-major); p (3); V_p (d); q_e (N); qd_e (N); each arm's q; each
        arm's qd; power, damping power, energy]``: the slices of R, p, V_p, q_e and
        qd_e, per arm its q's and its qd's, and the index of the power; the length is
        that index + 3.
    """

    selections: tuple[Array, ...]
    grasp_rows: tuple[NDArray[np.intp], ...]
    twist_selection: Array
    nu_rows: NDArray[np.intp]
    nu_ix: IndexPair
    grasp_ix: tuple[IndexPair, ...]
    task_ix: IndexPair
    component_slices: tuple[slice, ...]
    actuated_slices: tuple[slice, ...]
    grasp_eyes: tuple[Array, ...]
    direct_slices: tuple[slice, slice, tuple[slice, ...], tuple[slice, ...]]
    step_slices: tuple[tuple[slice, ...], tuple[slice, ...], tuple[slice, ...], int]

    @classmethod
    def of(cls, dim: int, arms: Sequence[Arm], grasps: Sequence[Grasp],
           n_elastic: int) -> SystemLayout:
        """Build the layout of ``grasps`` on ``arms`` for a task of dimension ``dim``.

        Parameters
        ----------
        dim
            Task dimension d: 3 (planar) or 6.
        arms
            The arms, in order.
        grasps
            One grasp per arm (``grasp.arm`` indexes ``arms``).
        n_elastic
            Number of elastic coordinates N.

        Returns
        -------
        SystemLayout
            The system's selections and index arrays.
        """
        grasp_rows = tuple(np.array([DIRECTIONS[d] for d in g.directions]) for g in grasps)
        task_rows = list(PLANAR_ROWS) if dim == 3 else list(range(6))
        nu_rows = np.array(task_rows + list(range(6, 6 + n_elastic)))
        comp = np.cumsum([0] + [g.n_components for g in grasps])
        act = np.cumsum([0] + [arms[g.arm].n_actuated for g in grasps])
        rows = nu_rows[:dim]
        n_nu, n_c = dim + n_elastic, int(comp[-1])
        o = np.cumsum([12, dim, n_elastic, n_elastic])
        joints = np.cumsum([int(o[-1])] + [a.model.nq for a in arms] * 2)
        n_arms = len(arms)
        return cls(
            selections=tuple(g.task_selection(dim) for g in grasps),
            grasp_rows=grasp_rows,
            twist_selection=task_selection(dim),
            nu_rows=nu_rows,
            nu_ix=(nu_rows[:, None], nu_rows[None, :]),
            grasp_ix=tuple((nu_rows[:, None], r[None, :]) for r in grasp_rows),
            task_ix=(rows[:, None], rows[None, :]),
            component_slices=tuple(slice(int(comp[k]), int(comp[k + 1]))
                                   for k in range(len(grasps))),
            actuated_slices=tuple(slice(int(act[k]), int(act[k + 1]))
                                  for k in range(len(grasps))),
            grasp_eyes=tuple(np.eye(g.n_components) for g in grasps),
            direct_slices=(
                slice(0, dim), slice(dim, n_nu),
                tuple(slice(n_nu + int(comp[k]), n_nu + int(comp[k + 1]))
                      for k in range(len(grasps))),
                tuple(slice(n_nu + n_c + int(comp[k]), n_nu + n_c + int(comp[k + 1]))
                      for k in range(len(grasps)))),
            step_slices=(
                (slice(0, 9), slice(9, 12), slice(12, int(o[1])),
                 slice(int(o[1]), int(o[2])), slice(int(o[2]), int(o[3]))),
                tuple(slice(int(joints[k]), int(joints[k + 1])) for k in range(n_arms)),
                tuple(slice(int(joints[n_arms + k]), int(joints[n_arms + k + 1]))
                      for k in range(n_arms)),
                int(joints[-1])),
        )
